#!/usr/bin/env python3
"""The rubi .deb (cmake/Packaging.cmake) and its systemd unit, checked on the host.

1. `systemd-analyze verify` of deploy/systemd/rubid.service against a root that holds the
   package's files (so ExecStart's /usr/bin/rubid exists there, whatever the host has) and a copy
   of the host's own unit files (sysinit.target etc.); any complaint fails, warnings included.
2. `cpack -G DEB` from the build directory (into a temporary folder): the .deb lists the three
   programs, the config as a conffile, the unit, the maintainer scripts that make the rubi user,
   and shared-library dependencies from dpkg-shlibdeps.
3. `systemd-analyze security --offline` of the packaged unit: exposure below 3.0.

Env: RUBI_BUILD (build dir), RUBI_REPO (checkout). Exit 77 (skipped) without cpack,
dpkg-deb, dpkg-shlibdeps or systemd-analyze. Made installable in a fresh Debian by
test_containers.py.
"""
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

REPO = os.environ.get("RUBI_REPO") or os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
BUILD = os.environ.get("RUBI_BUILD") or os.path.join(REPO, "build")
UNIT = os.path.join(REPO, "deploy", "systemd", "rubid.service")
HOST_UNITS = "/usr/lib/systemd/system"

failures = []
passes = []


def check(cond, what):
    print(("ok   " if cond else "FAIL ") + what, flush=True)
    (passes if cond else failures).append(what)


def run(cmd, **kw):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=kw.pop("timeout", 300), **kw)


def make_deb(out_dir):
    """cpack -G DEB from BUILD into out_dir; returns the .deb's path."""
    r = run(["cpack", "-G", "DEB", "-B", out_dir], cwd=BUILD, timeout=600)
    if r.returncode != 0:
        sys.stdout.write(r.stdout + r.stderr)
        raise SystemExit("FAIL cpack -G DEB exited %d" % r.returncode)
    debs = [f for f in os.listdir(out_dir) if f.endswith(".deb")]
    if len(debs) != 1:
        raise SystemExit("FAIL cpack made %r, expected one .deb" % debs)
    return os.path.join(out_dir, debs[0])


def verify_root(root, unit_path):
    """systemd-analyze verify of unit_path inside root (which must hold its ExecStart)."""
    units = os.path.join(root, "lib", "systemd", "system")
    os.makedirs(units, exist_ok=True)
    for name in os.listdir(HOST_UNITS):
        dst = os.path.join(units, name)
        if not os.path.lexists(dst):
            src = os.path.join(HOST_UNITS, name)
            if os.path.islink(src):
                os.symlink(os.readlink(src), dst)
            elif os.path.isdir(src):
                shutil.copytree(src, dst, symlinks=True)
            else:
                shutil.copy2(src, dst)
    return run(["systemd-analyze", "verify", "--root=" + root, unit_path])


def main():
    for tool in ("cpack", "dpkg-deb", "dpkg-shlibdeps", "systemd-analyze"):
        if not shutil.which(tool):
            print("SKIP: %s not found (scripts/setup.sh installs cmake, dpkg-dev and systemd)" % tool)
            return 77
    if not os.path.isdir(HOST_UNITS):
        print("SKIP: no %s to verify against" % HOST_UNITS)
        return 77
    for prog in ("server/rubid", "client/rubictl", "client/dashboard/rubi-dashboard"):
        if not os.access(os.path.join(BUILD, prog), os.X_OK):
            print("FAIL: %s/%s is not built" % (BUILD, prog))
            return 1

    with tempfile.TemporaryDirectory(prefix="rubi-deb-") as tmp:
        # 1. the unit from the checkout, with the package's programs in place.
        root = os.path.join(tmp, "root")
        os.makedirs(os.path.join(root, "usr", "bin"))
        shutil.copy2(os.path.join(BUILD, "server", "rubid"), os.path.join(root, "usr", "bin", "rubid"))
        os.makedirs(os.path.join(root, "lib", "systemd", "system"))
        unit_in_root = os.path.join(root, "lib", "systemd", "system", "rubid.service")
        shutil.copy2(UNIT, unit_in_root)
        r = verify_root(root, unit_in_root)
        out = (r.stdout + r.stderr).strip()
        check(r.returncode == 0 and out == "",
              "systemd-analyze verify deploy/systemd/rubid.service (rc %d)%s" % (r.returncode, ": " + out if out else ""))
        # The check itself can fail: a unit whose ExecStart is missing is refused.
        broken = os.path.join(root, "lib", "systemd", "system", "rubid-broken.service")
        with open(UNIT) as f, open(broken, "w") as g:
            g.write(f.read().replace("ExecStart=/usr/bin/rubid", "ExecStart=/usr/bin/rubid-missing"))
        r = verify_root(root, broken)
        check(r.returncode != 0 and "rubid-missing" in r.stdout + r.stderr,
              "systemd-analyze verify refuses a unit whose ExecStart does not exist")

        # 2. the package.
        t0 = time.monotonic()
        deb = make_deb(os.path.join(tmp, "pkg"))
        print("     cpack -G DEB: %s in %.1f s" % (os.path.basename(deb), time.monotonic() - t0))
        listing = run(["dpkg-deb", "-c", deb]).stdout
        paths = {line.split()[-1].lstrip(".") for line in listing.splitlines() if line.strip()}
        for p in ("/usr/bin/rubid", "/usr/bin/rubictl", "/usr/bin/rubi-dashboard",
                  "/etc/rubi/rubid.yaml", "/lib/systemd/system/rubid.service",
                  "/usr/share/rubi/fetch-face-models", "/usr/share/rubi/scripts/fetch-face-models.sh",
                  "/usr/share/doc/rubi/examples/rubid.example.yaml"):
            check(p in paths, "the .deb holds " + p)
        check(not any("face-api/" in p or p.endswith(".bin") for p in paths),
              "the .deb ships no downloaded weights")
        info = run(["dpkg-deb", "-I", deb]).stdout
        for member in ("conffiles", "postinst", "prerm", "postrm"):
            check(re.search(r"^\s+\d+ bytes,\s+\d+ lines\s+\*?\s+%s\b" % member, info, re.M) is not None,
                  "control archive has " + member)
        ctrl = os.path.join(tmp, "ctrl")
        check(run(["dpkg-deb", "-e", deb, ctrl]).returncode == 0, "dpkg-deb -e")
        with open(os.path.join(ctrl, "conffiles")) as f:
            conffiles = f.read().split()
        check(conffiles == ["/etc/rubi/rubid.yaml"], "conffiles is /etc/rubi/rubid.yaml (%r)" % conffiles)
        with open(os.path.join(ctrl, "postinst")) as f:
            postinst = f.read()
        check("adduser --system --group" in postinst and "/var/lib/rubi" in postinst,
              "postinst creates the rubi system user and /var/lib/rubi")
        with open(os.path.join(ctrl, "postrm")) as f:
            postrm = f.read()
        check('"purge"' in postrm and "deluser" in postrm, "postrm purge removes the rubi user")
        depends = run(["dpkg-deb", "-f", deb, "Depends"]).stdout
        for lib in ("libgrpc++1.51", "libopencv-core406", "libyaml-cpp0.7", "adduser"):
            check(lib in depends, "Depends names " + lib)

        # 3. the packaged unit, verified and scored in a root made of the package's files.
        pkgroot = os.path.join(tmp, "pkgroot")
        check(run(["dpkg-deb", "-x", deb, pkgroot]).returncode == 0, "dpkg-deb -x")
        with open(os.path.join(pkgroot, "lib/systemd/system/rubid.service")) as f:
            packaged = f.read()
        with open(UNIT) as f:
            check(packaged == f.read(), "the packaged unit is deploy/systemd/rubid.service")
        for line in ("ExecStart=/usr/bin/rubid --config /etc/rubi/rubid.yaml", "User=rubi",
                     "StateDirectory=rubi", "ConfigurationDirectory=rubi", "ProtectSystem=strict",
                     "NoNewPrivileges=yes", "RestrictAddressFamilies=AF_INET AF_INET6 AF_UNIX",
                     "CapabilityBoundingSet=\n", "SystemCallFilter=@system-service"):
            check(line in packaged, "unit has " + line.strip())
        r = verify_root(pkgroot, os.path.join(pkgroot, "lib/systemd/system/rubid.service"))
        out = (r.stdout + r.stderr).strip()
        check(r.returncode == 0 and out == "", "systemd-analyze verify of the packaged unit%s" % (": " + out if out else ""))
        r = run(["systemd-analyze", "security", "--offline=yes", "--root=" + pkgroot, "rubid.service"])
        m = re.search(r"Overall exposure level for rubid\.service: ([0-9.]+)", r.stdout + r.stderr)
        check(m is not None and float(m.group(1)) < 3.0,
              "systemd-analyze security exposure %s < 3.0" % (m.group(1) if m else "?"))
        # The packaged rubid runs and reads the packaged config.
        r = run([os.path.join(pkgroot, "usr/bin/rubid"), "--help"])
        check(r.returncode == 0 and "--config" in r.stdout, "packaged rubid --help")

    print("%d passed, %d failed" % (len(passes), len(failures)))
    for f in failures:
        print("failed: " + f)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
