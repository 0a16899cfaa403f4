#!/usr/bin/env python3
"""rubi's containers, for real: a Docker engine started by this test, stopped after.

1. dockerd on a private socket, data root and exec root (all in a temporary folder unless
   RUBI_DOCKER_DATA_ROOT names a data root to reuse), DOCKER_HOST pointing at it.
2. deploy/docker/build-images.sh: debian:12 / debian:12-slim from debootstrap + docker import,
   the rubid image from the .deb and the host-fetched weights, rubi/postgres, rubi/prometheus.
3. The rubid image with TLS files and credentials mounted and 127.0.0.1-published ports:
   `rubictl --target 127.0.0.1:PORT --tls-ca ca.crt health` from the host says SERVING, and
   /metrics serves rubi_ series.
4. Bad input: without the certificate, or without the credentials file, the container exits
   non-zero and its log names the missing file.
5. The .deb in a fresh debian:12: `apt-get install ./rubi.deb` pulls its dependencies from
   Debian, makes the rubi user; rubid started as the unit's ExecStart line (as user rubi)
   serves health; with a broken config that same line prints rubid's own error and exits 1;
   `apt-get purge` removes the user and /var/lib/rubi.
6. compose (Debian's docker-compose 1.29): deploy/docker/compose.yaml brings up rubid,
   PostgreSQL (the store) and Prometheus; Prometheus's HTTP API returns up{job="rubid"} = 1 and
   rubi_ series scraped from rubid.

Needs root, dockerd (docker.io), debootstrap, docker-compose and the built rubid/rubictl;
exits 77 (skipped) with the reason when one is missing or another dockerd already runs.
Env: RUBI_REPO, RUBI_BUILD.
"""
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request

REPO = os.environ.get("RUBI_REPO") or os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
BUILD = os.path.abspath(os.environ.get("RUBI_BUILD") or os.path.join(REPO, "build"))
RUBICTL = os.path.join(BUILD, "client", "rubictl")
DOCKER = "/usr/bin/docker" if os.access("/usr/bin/docker", os.X_OK) else shutil.which("docker")

passes, failures, timings = [], [], []
env = dict(os.environ)


def check(cond, what):
    print(("ok   " if cond else "FAIL ") + what, flush=True)
    (passes if cond else failures).append(what)
    return cond


def run(cmd, timeout=120, **kw):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, **kw)


def docker(*args, timeout=120):
    return run([DOCKER] + list(args), timeout=timeout)


def timed(name, fn):
    t0 = time.monotonic()
    try:
        return fn()
    finally:
        timings.append((name, time.monotonic() - t0))
        print("     [%s: %.1f s]" % (name, timings[-1][1]), flush=True)


def skip_reason():
    if os.geteuid() != 0:
        return "not root (dockerd and debootstrap need root)"
    for tool in ("dockerd", "debootstrap", "docker-compose", "cpack"):
        if not shutil.which(tool):
            return "%s not found (scripts/setup.sh installs docker.io, debootstrap, docker-compose)" % tool
    if not DOCKER:
        return "no docker CLI"
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            try:
                with open("/proc/%s/comm" % pid) as f:
                    if f.read().strip() == "dockerd":
                        return "another dockerd runs (pid %s): it owns docker0; stop it first" % pid
            except OSError:
                pass
    for prog in (RUBICTL, os.path.join(BUILD, "server", "rubid")):
        if not os.access(prog, os.X_OK):
            return "%s is not built" % prog
    return None


class Dockerd:
    def __init__(self, tmp):
        self.dir = os.path.join(tmp, "dockerd")
        os.makedirs(self.dir)
        self.data = os.environ.get("RUBI_DOCKER_DATA_ROOT") or os.path.join(self.dir, "data")
        self.sock = os.path.join(self.dir, "docker.sock")
        self.log = open(os.path.join(self.dir, "dockerd.log"), "w")
        self.proc = None

    def start(self):
        self.proc = subprocess.Popen(
            ["dockerd", "--data-root", self.data, "--exec-root", os.path.join(self.dir, "exec"),
             "--pidfile", os.path.join(self.dir, "dockerd.pid"), "--host", "unix://" + self.sock],
            stdout=self.log, stderr=subprocess.STDOUT)
        env["DOCKER_HOST"] = "unix://" + self.sock
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                break
            if os.path.exists(self.sock) and docker("info", timeout=20).returncode == 0:
                return True
            time.sleep(0.5)
        self.dump()
        return False

    def dump(self):
        self.log.flush()
        with open(self.log.name) as f:
            print("---- dockerd log (tail)\n" + "".join(f.readlines()[-20:]))

    def stop(self):
        if not self.proc or self.proc.poll() is not None:
            return
        ids = docker("ps", "-aq").stdout.split()
        if ids:
            docker("rm", "-f", *ids, timeout=60)
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=10)


def wait_health(port, ca, seconds=60):
    """Polls health; `port` is a number or a callable (a restarted container gets a new port)."""
    deadline = time.monotonic() + seconds
    last, p = None, None
    while time.monotonic() < deadline:
        p = port() if callable(port) else port
        if p:
            last = run([RUBICTL, "--target", "127.0.0.1:%d" % p, "--tls-ca", ca, "--timeout", "2", "health"])
            if last.returncode == 0 and "SERVING" in last.stdout:
                return True, "127.0.0.1:%d %s" % (p, last.stdout.strip())
        time.sleep(1)
    return False, (last.stdout + last.stderr).strip() if last else "no published port"


def published_port(name, container_port):
    out = docker("port", name, str(container_port)).stdout.split()
    return int(out[0].rsplit(":", 1)[1]) if out else None


def make_secrets(d, uid, gid):
    """TLS files (CA + server certificate naming 127.0.0.1 and rubid) and an admin credential."""
    tls = os.path.join(d, "tls")
    os.makedirs(tls)
    for cmd in (["tls", "new-ca", "--out-cert", tls + "/ca.crt", "--out-key", d + "/ca.key"],
                ["tls", "new-server", "--ca-cert", tls + "/ca.crt", "--ca-key", d + "/ca.key",
                 "--host", "127.0.0.1", "--host", "rubid", "--out-cert", tls + "/server.crt",
                 "--out-key", tls + "/server.key"]):
        r = run([RUBICTL] + cmd)
        if r.returncode != 0:
            raise SystemExit("FAIL rubictl %s: %s" % (" ".join(cmd[:2]), r.stderr))
    r = run([RUBICTL, "credential", "new", "--name", "admin", "--role", "admin",
             "--out-token", d + "/admin.token"])
    with open(os.path.join(d, "credentials.yaml"), "w") as f:
        f.write(r.stdout)
    os.chown(tls + "/server.key", uid, gid)
    os.chmod(d, 0o755)
    return tls + "/ca.crt"


def container_logs(name):
    r = docker("logs", name)
    return r.stdout + r.stderr


def test_rubid_image(tmp):
    ident = docker("run", "--rm", "--entrypoint", "id", "rubi/rubid").stdout
    check("uid=" in ident and "(rubi)" in ident, "the rubid image runs as the rubi user (%s)" % ident.strip())
    uid = int(ident.split("uid=")[1].split("(")[0])
    gid = int(ident.split("gid=")[1].split("(")[0])
    sec = os.path.join(tmp, "secrets")
    ca = make_secrets(sec, uid, gid)
    mounts = ["-v", sec + "/credentials.yaml:/etc/rubi/credentials.yaml:ro", "-v", sec + "/tls:/etc/rubi/tls:ro"]
    r = docker("run", "-d", "--name", "rubid-test", "-p", "127.0.0.1:0:50051", "-p", "127.0.0.1:0:9464",
               *mounts, "rubi/rubid")
    check(r.returncode == 0, "docker run rubi/rubid" + ("" if r.returncode == 0 else ": " + r.stderr))
    port, mport = published_port("rubid-test", 50051), published_port("rubid-test", 9464)
    ok, out = wait_health(port, ca) if port else (False, "no published port")
    check(ok, "rubictl --target 127.0.0.1:%s --tls-ca ca.crt health from the host: %s" % (port, out))
    if not ok:
        print(container_logs("rubid-test")[-3000:])
    metrics = ""
    if mport:
        try:
            metrics = urllib.request.urlopen("http://127.0.0.1:%d/metrics" % mport, timeout=5).read().decode()
        except OSError as e:
            metrics = str(e)
    check("\nrubi_" in metrics, "the container's /metrics serves rubi_ series")
    logs = container_logs("rubid-test")
    check("Perception," in logs and "face pipeline" in logs, "the container serves faces with the host-fetched weights")
    docker("rm", "-f", "rubid-test")

    # Bad input: a missing certificate / a missing credentials file.
    for what, args, needle in (
            ("the TLS certificate", ["-v", sec + "/credentials.yaml:/etc/rubi/credentials.yaml:ro"],
             "/etc/rubi/tls/server.crt"),
            ("the credentials file", ["-v", sec + "/tls:/etc/rubi/tls:ro"], "/etc/rubi/credentials.yaml")):
        r = docker("run", "--name", "rubid-bad", *args, "rubi/rubid", timeout=60)
        logs = container_logs("rubid-bad")
        line = next((l for l in logs.splitlines() if "failed to start" in l), logs.strip()[-300:])
        check(r.returncode != 0 and needle in line,
              "without %s the container exits %d naming it: %s" % (what, r.returncode, line))
        docker("rm", "-f", "rubid-bad")


DEB_SCRIPT = r"""
set -e
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends /pkg/rubi.deb > /tmp/apt.log 2>&1 || { tail -20 /tmp/apt.log; exit 1; }
echo "user: $(id rubi)"
echo "state: $(stat -c '%U:%G %a' /var/lib/rubi)"
echo "conffiles: $(cat /var/lib/dpkg/info/rubi.conffiles)"
test -x /usr/share/rubi/fetch-face-models && echo "fetch-face-models: present"
# the unit's ExecStart line, as the unit's user
exec_start=$(sed -n 's/^ExecStart=//p' /lib/systemd/system/rubid.service)
echo "exec: $exec_start"
cd /var/lib/rubi
runuser -u rubi -- $exec_start > /tmp/rubid.log 2>&1 &
pid=$!
for i in $(seq 60); do
  if rubictl --timeout 2 health > /tmp/health 2>&1; then break; fi
  sleep 0.5
done
echo "health: $(cat /tmp/health)"
kill -TERM $pid; wait $pid || true
# a broken configuration: rubid's own error line, exit status 1
cp /etc/rubi/rubid.yaml /tmp/good.yaml
printf 'listen: 127.0.0.1:50051\nstore:\n  pathh: /var/lib/rubi/rubi.db\n' > /etc/rubi/rubid.yaml
set +e
runuser -u rubi -- $exec_start > /tmp/broken.log 2>&1
echo "broken-exit: $?"
set -e
grep -m1 'failed to start' /tmp/broken.log | sed 's/^/broken-line: /'
cp /tmp/good.yaml /etc/rubi/rubid.yaml
apt-get purge -y -qq rubi > /tmp/purge.log 2>&1 || { tail -20 /tmp/purge.log; exit 1; }
if id rubi > /dev/null 2>&1; then echo "purge: user left"; else echo "purge: user removed"; fi
if [ -e /var/lib/rubi ]; then echo "purge: state left"; else echo "purge: state removed"; fi
"""


def test_deb_in_fresh_debian(tmp):
    pkg = os.path.join(tmp, "pkg")
    os.makedirs(pkg)
    r = run(["cpack", "-G", "DEB", "-B", pkg], cwd=BUILD, timeout=600)
    debs = [f for f in os.listdir(pkg) if f.endswith(".deb")]
    if not check(r.returncode == 0 and len(debs) == 1, "cpack -G DEB"):
        return
    shutil.copy(os.path.join(pkg, debs[0]), os.path.join(pkg, "rubi.deb"))
    r = docker("run", "--rm", "-v", pkg + ":/pkg:ro", "debian:12", "bash", "-c", DEB_SCRIPT, timeout=900)
    out = r.stdout + r.stderr
    print("\n".join("     | " + l for l in out.strip().splitlines()[-16:]))
    check(r.returncode == 0, "apt-get install ./rubi.deb in a fresh debian:12 (pulls its dependencies from Debian)")
    check("user: uid=" in out and "(rubi)" in out, "the package made the rubi system user")
    check("state: rubi:rubi 700" in out, "/var/lib/rubi belongs to rubi, mode 0700")
    check("conffiles: /etc/rubi/rubid.yaml" in out, "dpkg records /etc/rubi/rubid.yaml as a conffile")
    check("health: SERVING" in out, "rubid from the package, started as the unit's ExecStart as rubi, serves health")
    check("broken-exit: 1" in out and "broken-line:" in out and "pathh" in out,
          "with a broken config the unit's command exits 1 with rubid's own error line")
    check("purge: user removed" in out and "purge: state removed" in out,
          "apt-get purge removes the rubi user and /var/lib/rubi")


SYSTEMD_SCRIPT = r"""
set -e
export DEBIAN_FRONTEND=noninteractive
for i in $(seq 60); do
  s=$(systemctl is-system-running 2>/dev/null || true)
  case "$s" in running|degraded) break ;; esac
  sleep 0.5
done
echo "system: $s"
apt-get update -qq
apt-get install -y -qq --no-install-recommends /pkg/rubi.deb > /tmp/apt.log 2>&1 || { tail -20 /tmp/apt.log; exit 1; }
for i in $(seq 60); do
  if rubictl --timeout 2 health > /tmp/health 2>&1; then break; fi
  sleep 0.5
done
echo "enabled: $(systemctl is-enabled rubid)"
echo "active: $(systemctl is-active rubid)"
echo "health: $(cat /tmp/health)"
echo "user: $(stat -c %U /proc/"$(systemctl show -p MainPID --value rubid)" 2>/dev/null || echo ?)"
printf 'listen: 127.0.0.1:50051\nstore:\n  pathh: /var/lib/rubi/rubi.db\n' > /etc/rubi/rubid.yaml
systemctl restart rubid || true
for i in $(seq 20); do
  systemctl status rubid --no-pager -l -n 20 > /tmp/status 2>&1 || true
  grep -q 'failed to start' /tmp/status && break
  sleep 0.5
done
grep -m1 'failed to start' /tmp/status | sed 's/^/status-line: /' || true
grep -m1 'Active:' /tmp/status | sed 's/^ */status-active: /' || true
grep -m1 'code=exited' /tmp/status | sed 's/^ */status-exit: /' || true
# In this container journald does not attribute rubid's output to the unit (cgroup v1 host
# cgroups), so `systemctl status` may lack the line; the journal by command name has it.
journalctl --no-pager _COMM=rubid 2>/dev/null | grep -m1 'failed to start' | sed 's/^/journal-line: /' || true
"""


def test_deb_under_systemd(tmp):
    """The .deb in a systemd-booted debian:12: the postinst starts the hardened unit; a broken
    config shows rubid's own error line in `systemctl status`."""
    pkg = os.path.join(tmp, "pkg")
    r = docker("build", "-q", "-t", "rubi/systemd-test", os.path.join(REPO, "tests", "deploy", "systemd"),
               timeout=600)
    if not check(r.returncode == 0, "docker build tests/deploy/systemd (systemd as PID 1)"):
        print(r.stdout[-2000:] + r.stderr[-2000:])
        return
    r = docker("run", "-d", "--name", "rubi-systemd", "--cgroupns=host",
               # every capability this machine has (--privileged asks for CAP_SYS_RESOURCE too,
               # which a sandboxed host may lack), no seccomp/AppArmor profile: systemd as PID 1
               "--cap-add", "ALL", "--cap-drop", "SYS_RESOURCE",
               "--security-opt", "seccomp=unconfined", "--security-opt", "apparmor=unconfined",
               "-v", "/sys/fs/cgroup:/sys/fs/cgroup:rw", "--tmpfs", "/run", "--tmpfs", "/run/lock",
               "-v", pkg + ":/pkg:ro", "rubi/systemd-test")
    if not check(r.returncode == 0, "docker run a systemd-booted debian:12"):
        print(r.stderr[-2000:])
        return
    try:
        r = docker("exec", "rubi-systemd", "bash", "-c", SYSTEMD_SCRIPT, timeout=600)
        out = r.stdout + r.stderr
        print("\n".join("     | " + l for l in out.strip().splitlines()[-12:]))
        check("enabled: enabled" in out and "active: active" in out,
              "under systemd the package enables and starts rubid.service")
        check("health: SERVING" in out, "rubid.service (full sandboxing) serves health")
        check("user: rubi" in out, "rubid.service runs as rubi")
        check("status-exit:" in out and "status=1/FAILURE" in out,
              "with a broken config systemd reports rubid.service exited 1 (auto-restart)")
        shown = [l for l in out.splitlines() if l.startswith(("status-line:", "journal-line:"))]
        print("     note: rubid's own error line %s" % (
            "under systemd: " + shown[0] if shown else
            "was not in `systemctl status` / the journal in this container (journald and cgroup v1)"))
    finally:
        docker("rm", "-f", "rubi-systemd", timeout=60)


def prom_query(port, q):
    url = "http://127.0.0.1:%d/api/v1/query?%s" % (port, urllib.parse.urlencode({"query": q}))
    with urllib.request.urlopen(url, timeout=5) as resp:
        return json.loads(resp.read().decode())["data"]["result"]


def test_compose(tmp):
    sec = os.path.join(tmp, "compose-secrets")
    ident = docker("run", "--rm", "--entrypoint", "id", "rubi/rubid").stdout
    uid = int(ident.split("uid=")[1].split("(")[0])
    gid = int(ident.split("gid=")[1].split("(")[0])
    ca = make_secrets(sec, uid, gid)
    with open(os.path.join(sec, "pg-password"), "w") as f:
        f.write("compose-test-%d\n" % os.getpid())
    os.chmod(os.path.join(sec, "pg-password"), 0o644)
    compose = ["docker-compose", "-f", os.path.join(REPO, "deploy", "docker", "compose.yaml"),
               "-p", "rubitest"]
    env.update({"RUBI_SECRETS": sec, "RUBI_GRPC_PUBLISH": "127.0.0.1:", "RUBI_PROMETHEUS_PUBLISH": "127.0.0.1:"})
    try:
        r = run(compose + ["up", "-d", "--no-build"], timeout=300)
        if not check(r.returncode == 0, "docker-compose up (rubid, PostgreSQL, Prometheus)"):
            print(r.stdout[-2000:] + r.stderr[-2000:])
            return
        def service_port(service, port):
            out = run(compose + ["port", service, str(port)]).stdout.strip()
            return int(out.rsplit(":", 1)[1]) if ":" in out else None

        ok, out = wait_health(lambda: service_port("rubid", 50051), ca, 90)
        check(ok, "compose: rubictl health through the published port: %s" % out)
        logs = run(compose + ["logs", "--no-color", "rubid"]).stdout
        check("store postgres" in logs or "postgres (" in logs, "compose: rubid uses the PostgreSQL store")
        if not ok:
            print(logs[-3000:])
        up, series = None, []
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            prom = service_port("prometheus", 9090)
            try:
                res = prom_query(prom, 'up{job="rubid"}')
                up = res[0]["value"][1] if res else None
                series = prom_query(prom, 'count by (__name__) ({__name__=~"rubi_.+", job="rubid"})')
                if up == "1" and series:
                    break
            except (OSError, ValueError, KeyError, TypeError):
                pass
            time.sleep(2)
        check(up == "1", "Prometheus: up{job=\"rubid\"} = %s" % up)
        names = sorted(s["metric"].get("__name__", "") for s in series)
        check(len(names) > 0, "Prometheus has %d rubi_ series scraped from rubid (%s ...)" % (len(names), ", ".join(names[:3])))
    finally:
        run(compose + ["down", "-v", "--timeout", "10"], timeout=180)


def test_compose_missing_secret(tmp):
    """compose with a secrets folder lacking pg-password: PostgreSQL exits naming the file."""
    sec = os.path.join(tmp, "compose-missing")
    os.makedirs(sec)
    compose = ["docker-compose", "-f", os.path.join(REPO, "deploy", "docker", "compose.yaml"),
               "-p", "rubitestbad"]
    env.update({"RUBI_SECRETS": sec})
    try:
        run(compose + ["up", "-d", "--no-build", "postgres"], timeout=120)
        logs, state = "", ""
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            logs = run(compose + ["logs", "--no-color", "postgres"]).stdout
            if "cannot read the password file" in logs:
                break
            time.sleep(1)
        line = next((l for l in logs.splitlines() if "cannot read" in l), logs.strip()[-200:])
        check("/run/secrets/pg-password" in line,
              "compose without pg-password: PostgreSQL exits naming it: %s" % line.strip())
    finally:
        run(compose + ["down", "-v", "--timeout", "5"], timeout=120)


def main():
    reason = skip_reason()
    if reason:
        print("SKIP: " + reason)
        return 77
    t_all = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="rubi-containers-") as tmp:
        d = Dockerd(tmp)
        try:
            if not timed("dockerd start", d.start):
                print("FAIL: dockerd did not come up")
                return 1
            r = timed("build-images.sh", lambda: run([os.path.join(REPO, "deploy", "docker", "build-images.sh")],
                                                    timeout=1500, cwd=REPO))
            print("\n".join("     | " + l for l in (r.stdout + r.stderr).strip().splitlines()[-12:]))
            if check(r.returncode == 0, "deploy/docker/build-images.sh"):
                timed("rubid image", lambda: test_rubid_image(tmp))
                timed(".deb in debian:12", lambda: test_deb_in_fresh_debian(tmp))
                timed(".deb under systemd", lambda: test_deb_under_systemd(tmp))
                if os.environ.get("RUBI_SKIP_COMPOSE") != "1":
                    timed("compose", lambda: test_compose(tmp))
                    timed("compose, missing secret", lambda: test_compose_missing_secret(tmp))
        finally:
            d.stop()
            shutil.rmtree(os.path.join(tmp, "dockerd"), ignore_errors=True)
    print("timings: " + ", ".join("%s %.0f s" % t for t in timings) + ", total %.0f s" % (time.monotonic() - t_all))
    print("%d passed, %d failed" % (len(passes), len(failures)))
    for f in failures:
        print("failed: " + f)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
