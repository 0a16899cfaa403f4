#!/usr/bin/python3
"""A foreign (Python grpcio) client against a real rubid.

Generates stubs from $RUBI_PROTO_DIR (protoc + grpc_python_plugin), writes a tiny
object model directory itself (manifest.json + .npy written without numpy, per
docs/object-model-format.md), starts $RUBID on 127.0.0.1:0 with --port-file,
runs a whole episode, checks error codes, and stops rubid with SIGTERM.
CredentialsTest starts a second rubid with a credentials file whose SHA-256
hashes Python's hashlib computed, and checks the codes of calls with and
without `authorization: Bearer <token>` metadata.

Run: RUBID=build/server/rubid RUBI_PROTO_DIR=proto /usr/bin/python3 tests/python/test_python_client.py
"""
import hashlib
import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
import unittest

LABELS = ["ball", "cube", "duck"]


def write_npy(path, shape, values):
    """Writes float32 C-order .npy (format 1.0) without numpy."""
    header = "{'descr': '<f4', 'fortran_order': False, 'shape': (%s), }" % (
        "".join("%d, " % d for d in shape))
    # Magic (6) + version (2) + length (2) + header + "\n" must be a multiple of 64.
    pad = 64 - (10 + len(header) + 1) % 64
    header = header + " " * (pad % 64) + "\n"
    with open(path, "wb") as f:
        f.write(b"\x93NUMPY\x01\x00")
        f.write(struct.pack("<H", len(header)))
        f.write(header.encode("latin1"))
        f.write(struct.pack("<%df" % len(values), *values))


def write_model(directory):
    """3 labels, 4 relative actions, an observation model with 2 angle bins:
    bin 0 is uninformative, bin 1 recognises the true label with p = 0.9."""
    os.makedirs(directory)
    c = len(LABELS)
    probs = []
    for b in range(2):
        acc = 1.0 / c if b == 0 else 0.9
        for true in range(c):
            for pred in range(c):
                probs.append(acc if pred == true else (1.0 - acc) / (c - 1))
    for arm in ("left", "right"):
        write_npy(os.path.join(directory, "obs_%s.npy" % arm), (2, c, c), probs)
    manifest = {
        "format": "rubi.object_model",
        "format_version": 1,
        "name": "pytoys",
        "description": "written by tests/python/test_python_client.py",
        "provenance": "hand-made test model",
        "labels": LABELS,
        "actions": {"kind": "relative", "values": [-0.8, -0.4, 0.4, 0.8]},
        "angle_tolerance": 0.01,
        "arms": {
            arm: {"min_angle": 0.0, "max_angle": 3.14159265,
                  "observation_model": "obs_%s.npy" % arm}
            for arm in ("left", "right")
        },
        "default_policy": "infogain",
    }
    with open(os.path.join(directory, "manifest.json"), "w") as f:
        json.dump(manifest, f, indent=2)


def generate_stubs(proto_dir, out_dir):
    """Debian 12's python3-grpc-tools bundles protoc 3.5.1, which predates
    proto3 `optional` (used by the contract), so the system protoc (3.21, the
    one the C++ build uses) with Debian's grpc_python_plugin generates the
    stubs; grpc_tools.protoc is the fallback where it is new enough."""
    proto = os.path.join(proto_dir, "rubi", "v1", "active_recognition.proto")
    # active_recognition.proto imports perception.proto (ImageObservation).
    perception = os.path.join(proto_dir, "rubi", "v1", "perception.proto")
    protoc = shutil.which("protoc")
    plugin = shutil.which("grpc_python_plugin")
    if protoc and plugin:
        cmd = [protoc, "--plugin=protoc-gen-grpc_python=" + plugin, "-I", proto_dir,
               "--python_out", out_dir, "--grpc_python_out", out_dir, proto, perception]
        rc = subprocess.call(cmd)
    else:
        from grpc_tools import protoc as grpc_protoc
        rc = grpc_protoc.main(["grpc_tools.protoc", "-I", proto_dir, "--python_out", out_dir,
                               "--grpc_python_out", out_dir, proto, perception])
    if rc != 0:
        raise RuntimeError("generating Python stubs from %s failed with %d" % (proto, rc))
    sys.path.insert(0, out_dir)


def read_log(log):
    """Everything written to an open (w+) log file so far."""
    log.flush()
    log.seek(0)
    return log.read()


def start_rubid(tmp, model_dir, extra_args=(), timeout=20):
    """Starts $RUBID on 127.0.0.1:0 with `model_dir` and an in-memory store.

    Returns (process, log file, port); raises with rubid's log if it exits or
    writes no port file within `timeout` seconds.
    """
    port_file = os.path.join(tmp, "port")
    log = open(os.path.join(tmp, "rubid.log"), "w+")
    proc = subprocess.Popen(
        [os.environ["RUBID"], "--listen", "127.0.0.1:0", "--port-file", port_file,
         "--metrics-listen", "", "--model-dir", model_dir, "--store", ":memory:",
         *extra_args],
        stdout=log, stderr=subprocess.STDOUT)

    deadline = time.time() + timeout
    while time.time() < deadline:
        if proc.poll() is not None:
            raise RuntimeError("rubid exited: " + read_log(log))
        if os.path.exists(port_file):
            with open(port_file) as f:
                text = f.read().strip()
            if text:
                return proc, log, int(text)
        time.sleep(0.02)
    proc.kill()
    raise RuntimeError("rubid wrote no port file: " + read_log(log))


class PythonClientTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        for var in ("RUBID", "RUBI_PROTO_DIR"):
            if not os.environ.get(var):
                raise RuntimeError("set %s (ctest does)" % var)
        cls.tmp = tempfile.mkdtemp(prefix="rubi_py_")
        generate_stubs(os.environ["RUBI_PROTO_DIR"], cls.tmp)
        global grpc, pb, pb_grpc
        import grpc
        from rubi.v1 import active_recognition_pb2 as pb
        from rubi.v1 import active_recognition_pb2_grpc as pb_grpc

        model_dir = os.path.join(cls.tmp, "pytoys")
        write_model(model_dir)
        cls.proc, cls.log, port = start_rubid(cls.tmp, model_dir)
        cls.channel = grpc.insecure_channel("127.0.0.1:%d" % port)
        cls.stub = pb_grpc.ActiveRecognitionStub(cls.channel)

    @classmethod
    def tearDownClass(cls):
        if getattr(cls, "proc", None) and cls.proc.poll() is None:
            cls.proc.kill()
            cls.proc.wait()
        if getattr(cls, "channel", None):
            cls.channel.close()
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def test_1_model_info(self):
        info = self.stub.GetModelInfo(pb.GetModelInfoRequest(), timeout=5)
        self.assertEqual([m.name for m in info.models], ["pytoys"])
        model = info.models[0]
        self.assertEqual(list(model.labels), LABELS)
        self.assertIn("infogain", model.policies)
        self.assertTrue(model.has_observation_model)
        self.assertEqual(model.default_policy, "infogain")

    def test_2_whole_episode(self):
        start = self.stub.StartEpisode(pb.StartEpisodeRequest(
            arm=pb.ARM_RIGHT, model="pytoys", policy="infogain", max_steps=4, seed=3,
            initial_wrist_angle=1.0), timeout=5)
        self.assertRegex(start.episode_id, r"^ep_[0-9a-f]{32}$")
        self.assertEqual(start.num_labels, 3)
        self.assertEqual(start.max_steps, 4)
        # infogain plans from the prior: from 1.0 the targets are 0.2, 0.6,
        # 1.4 and 1.8, and only 1.8 lies in the informative bin (>= pi/2).
        self.assertTrue(start.HasField("first_action"))
        self.assertEqual(start.first_action.index, 3)
        self.assertAlmostEqual(start.first_action.target_angle, 1.8, places=9)
        self.assertAlmostEqual(start.first_action.offset, 0.8, places=9)
        angle = start.first_action.target_angle

        steps = 0
        done = False
        while not done:
            steps += 1
            resp = self.stub.Observe(pb.ObserveRequest(
                episode_id=start.episode_id, wrist_angle=angle, step=steps,
                belief=pb.BeliefObservation(probabilities=[0.1, 0.2, 0.7]),
                include_posterior=True), timeout=5)
            self.assertEqual(resp.step, steps)
            self.assertEqual(resp.predicted_label, "duck")
            self.assertAlmostEqual(sum(resp.posterior), 1.0, places=5)
            done = resp.done
            if not done:
                self.assertTrue(resp.HasField("next_action"))
                angle = resp.next_action.target_angle
            self.assertLessEqual(steps, 4)
        self.assertEqual(steps, 4)
        self.assertEqual(resp.done_reason, pb.DONE_REASON_BUDGET)
        self.assertFalse(resp.HasField("next_action"))
        # After 4 views of [.1 .2 .7]: .7^4 / (.1^4 + .2^4 + .7^4).
        expected = 0.7 ** 4 / (0.1 ** 4 + 0.2 ** 4 + 0.7 ** 4)
        self.assertAlmostEqual(resp.confidence, expected, places=5)

        end = self.stub.EndEpisode(pb.EndEpisodeRequest(episode_id=start.episode_id), timeout=5)
        self.assertEqual(end.summary.steps, 4)
        self.assertEqual(len(end.summary.visited_angles), 4)
        self.assertEqual(end.summary.final_label, "duck")
        self.assertTrue(end.summary.done)

        with self.assertRaises(grpc.RpcError) as ctx:
            self.stub.EndEpisode(pb.EndEpisodeRequest(episode_id=start.episode_id), timeout=5)
        self.assertEqual(ctx.exception.code(), grpc.StatusCode.NOT_FOUND)
        self.assertIn("was ended at", ctx.exception.details())

    def test_3_errors(self):
        start = self.stub.StartEpisode(pb.StartEpisodeRequest(
            arm=pb.ARM_LEFT, model="pytoys", policy="random"), timeout=5)
        with self.assertRaises(grpc.RpcError) as ctx:
            self.stub.Observe(pb.ObserveRequest(
                episode_id=start.episode_id, wrist_angle=1.0,
                belief=pb.BeliefObservation(probabilities=[0.5, 0.5])), timeout=5)
        self.assertEqual(ctx.exception.code(), grpc.StatusCode.INVALID_ARGUMENT)
        self.assertIn("belief has 2 entries but model has 3 labels", ctx.exception.details())

        with self.assertRaises(grpc.RpcError) as ctx:
            self.stub.StartEpisode(pb.StartEpisodeRequest(arm=pb.ARM_LEFT, model="nope"),
                                   timeout=5)
        self.assertEqual(ctx.exception.code(), grpc.StatusCode.NOT_FOUND)
        self.assertIn("available models: pytoys", ctx.exception.details())

        with self.assertRaises(grpc.RpcError) as ctx:
            self.stub.StartEpisode(pb.StartEpisodeRequest(model="pytoys"), timeout=5)
        self.assertEqual(ctx.exception.code(), grpc.StatusCode.INVALID_ARGUMENT)
        self.assertIn("arm must be ARM_LEFT or ARM_RIGHT", ctx.exception.details())

    def test_4_streaming_episode(self):
        def requests():
            yield pb.EpisodeStreamRequest(start=pb.StartEpisodeRequest(
                arm=pb.ARM_RIGHT, model="pytoys", policy="sequential", max_steps=2))
            yield pb.EpisodeStreamRequest(observe=pb.ObserveRequest(
                wrist_angle=1.0, belief=pb.BeliefObservation(probabilities=[1, 1])))
            yield pb.EpisodeStreamRequest(observe=pb.ObserveRequest(
                wrist_angle=1.0, belief=pb.BeliefObservation(probabilities=[8, 1, 1])))
            yield pb.EpisodeStreamRequest(observe=pb.ObserveRequest(
                wrist_angle=1.4, belief=pb.BeliefObservation(probabilities=[8, 1, 1])))
            yield pb.EpisodeStreamRequest(end=pb.EndEpisodeRequest())

        kinds = [r.WhichOneof("kind") for r in
                 list(self.stub.StreamEpisode(requests(), timeout=10))]
        self.assertEqual(kinds, ["started", "error", "observed", "observed", "ended"])

    def test_9_sigterm_exits_zero(self):
        self.channel.close()
        self.proc.send_signal(signal.SIGTERM)
        rc = self.proc.wait(timeout=10)
        self.assertEqual(rc, 0, read_log(self.log))
        self.assertIn("shutting down", read_log(self.log))


class CredentialsTest(unittest.TestCase):
    TOKENS = {"robot-1": ("robot", "r0b0t-t0ken"), "teacher-1": ("teacher", "teach-t0ken")}

    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="rubi_py_auth_")
        generate_stubs(os.environ["RUBI_PROTO_DIR"], cls.tmp)
        global grpc, pb, pb_grpc
        import grpc
        from rubi.v1 import active_recognition_pb2 as pb
        from rubi.v1 import active_recognition_pb2_grpc as pb_grpc
        model_dir = os.path.join(cls.tmp, "pytoys")
        write_model(model_dir)
        creds = os.path.join(cls.tmp, "credentials.yaml")
        with open(creds, "w") as f:
            for name, (role, token) in cls.TOKENS.items():
                f.write("- {name: %s, role: %s, token_sha256: %s}\n" % (
                    name, role, hashlib.sha256(token.encode()).hexdigest()))
        cls.proc, cls.log, port = start_rubid(cls.tmp, model_dir,
                                              ["--credentials-file", creds])
        cls.channel = grpc.insecure_channel("127.0.0.1:%d" % port)
        cls.stub = pb_grpc.ActiveRecognitionStub(cls.channel)

    @classmethod
    def tearDownClass(cls):
        PythonClientTest.tearDownClass.__func__(cls)

    def bearer(self, name):
        return [("authorization", "Bearer " + self.TOKENS[name][1])]

    def code_of(self, call, *args, **kwargs):
        try:
            call(*args, timeout=5, **kwargs)
        except grpc.RpcError as e:
            return e.code(), e.details()
        return grpc.StatusCode.OK, ""

    def test_codes_by_token(self):
        start = pb.StartEpisodeRequest(arm=pb.ARM_RIGHT, model="pytoys", max_steps=2, seed=1,
                                       initial_wrist_angle=1.0)
        code, details = self.code_of(self.stub.GetModelInfo, pb.GetModelInfoRequest())
        self.assertEqual(code, grpc.StatusCode.UNAUTHENTICATED)
        self.assertIn("missing 'authorization: Bearer <token>' metadata", details)
        code, details = self.code_of(self.stub.GetModelInfo, pb.GetModelInfoRequest(),
                                     metadata=[("authorization", "Bearer wrong")])
        self.assertEqual(code, grpc.StatusCode.UNAUTHENTICATED)
        self.assertIn("unknown token", details)
        # GetModelInfo is read-only: any role; episodes are the robot's.
        self.assertEqual(self.code_of(self.stub.GetModelInfo, pb.GetModelInfoRequest(),
                                      metadata=self.bearer("teacher-1"))[0],
                         grpc.StatusCode.OK)
        self.assertEqual(self.code_of(self.stub.StartEpisode, start,
                                      metadata=self.bearer("robot-1"))[0], grpc.StatusCode.OK)
        code, details = self.code_of(self.stub.StartEpisode, start,
                                     metadata=self.bearer("teacher-1"))
        self.assertEqual(code, grpc.StatusCode.PERMISSION_DENIED)
        self.assertEqual(details, "credential 'teacher-1' has role teacher; "
                                  "rubi.v1.ActiveRecognition needs robot or admin")
        # The token never reaches the log; the credential's name does.
        log = read_log(self.log)
        self.assertIn("credential 'teacher-1'", log)
        self.assertNotIn(self.TOKENS["teacher-1"][1], log)


if __name__ == "__main__":
    unittest.main(verbosity=2)
