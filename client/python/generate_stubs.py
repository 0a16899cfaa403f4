#!/usr/bin/python3
"""Generates rubi_client/v1/*_pb2.py and *_pb2_grpc.py from proto/rubi/v1/*.proto.

The stubs are committed, so installing the package needs no protoc: a robot
only needs grpcio and protobuf. Run this after changing a .proto file;
tests/python/test_client_package.py fails while the committed stubs differ
from what this script generates.

    client/python/generate_stubs.py           # rewrite the stubs
    client/python/generate_stubs.py --check   # exit 1 when they are stale

Uses the system protoc with grpc_python_plugin (Debian: protobuf-compiler and
protobuf-compiler-grpc, 3.21 and 1.51 on Debian 12: the same versions as
python3-protobuf and python3-grpcio). Debian 12's grpc_tools.protoc bundles
protoc 3.5.1, which rejects proto3 `optional`, so it is used only when it
is the only protoc there is (and then fails on these files).

protoc writes `from rubi.v1 import x_pb2`; the stubs live in the package
rubi_client.v1, so those imports are rewritten to `from rubi_client.v1 import
x_pb2` (the only change made to protoc's output). The descriptors keep their
proto names (rubi/v1/perception.proto, package rubi.v1).
"""
import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_PROTO_DIR = os.path.join(os.path.dirname(os.path.dirname(HERE)), "proto")
OUT_DIR = os.path.join(HERE, "rubi_client", "v1")
HAND_WRITTEN = {"__init__.py"}
IMPORT = re.compile(r"^from rubi\.v1 import ", re.MULTILINE)


def protos(proto_dir):
    d = os.path.join(proto_dir, "rubi", "v1")
    names = sorted(n for n in os.listdir(d) if n.endswith(".proto"))
    if not names:
        raise SystemExit("generate_stubs: no .proto files in %s" % d)
    return [os.path.join(d, n) for n in names]


def run_protoc(proto_dir, out_dir):
    files = protos(proto_dir)
    protoc = shutil.which("protoc")
    plugin = shutil.which("grpc_python_plugin")
    if protoc and plugin:
        cmd = [protoc, "--plugin=protoc-gen-grpc_python=" + plugin, "-I", proto_dir,
               "--python_out", out_dir, "--grpc_python_out", out_dir] + files
        rc = subprocess.call(cmd)
    else:
        try:
            from grpc_tools import protoc as grpc_protoc
        except ImportError:
            raise SystemExit("generate_stubs: need protoc and grpc_python_plugin "
                             "(apt-get install protobuf-compiler protobuf-compiler-grpc)")
        rc = grpc_protoc.main(["grpc_tools.protoc", "-I", proto_dir, "--python_out", out_dir,
                               "--grpc_python_out", out_dir] + files)
    if rc != 0:
        raise SystemExit("generate_stubs: protoc failed with %d" % rc)
    generated = os.path.join(out_dir, "rubi", "v1")
    result = {}
    for name in sorted(os.listdir(generated)):
        if not name.endswith(".py"):
            continue
        with open(os.path.join(generated, name)) as f:
            result[name] = IMPORT.sub("from rubi_client.v1 import ", f.read())
    return result


def committed():
    return sorted(n for n in os.listdir(OUT_DIR)
                  if n.endswith(".py") and n not in HAND_WRITTEN)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--proto-dir", default=DEFAULT_PROTO_DIR,
                    help="folder holding rubi/v1/*.proto (default: the checkout's proto/)")
    ap.add_argument("--check", action="store_true",
                    help="compare instead of writing; exit 1 when the committed stubs are stale")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="rubi_stubs_") as tmp:
        fresh = run_protoc(args.proto_dir, tmp)
        if args.check:
            stale = []
            for name, text in fresh.items():
                path = os.path.join(OUT_DIR, name)
                if not os.path.exists(path):
                    stale.append(name + " (missing)")
                    continue
                with open(path) as f:
                    if f.read() != text:
                        stale.append(name + " (differs)")
            stale += [n + " (no .proto for it)" for n in committed() if n not in fresh]
            if stale:
                print("generate_stubs: the committed stubs in %s are stale versus %s: %s\n"
                      "run client/python/generate_stubs.py and commit the result"
                      % (OUT_DIR, args.proto_dir, ", ".join(stale)), file=sys.stderr)
                return 1
            print("generate_stubs: %d stubs match %s" % (len(fresh), args.proto_dir))
            return 0
        for name in committed():
            if name not in fresh:
                os.remove(os.path.join(OUT_DIR, name))
        for name, text in fresh.items():
            with open(os.path.join(OUT_DIR, name), "w") as f:
                f.write(text)
        print("generate_stubs: wrote %d files to %s" % (len(fresh), OUT_DIR))
    return 0


if __name__ == "__main__":
    sys.exit(main())
