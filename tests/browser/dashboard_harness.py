"""Shared by the dashboard tests (tests/browser/test_dashboard.py,
tests/python/test_dashboard_security.py): a credentials file with scoped
teachers, rubid and rubi-dashboard as real processes, and an HTTP client that
sets any Host/Origin/Cookie header it is told to.

Credentials (tokens random per run; rubid gets only their SHA-256):
  ms-a    teacher  classrooms [room-a]
  mr-b    teacher  classrooms [room-b]
  rubi-1  robot    robots [rubi-1], classrooms [room-a]
  seeder  admin    (the robot simulator's demo enrols people: People needs a
                    teacher or admin, frames need a robot or admin)
"""
import hashlib
import http.client
import json
import os
import secrets
import ssl
import subprocess
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                "python"))
import test_python_client as toy  # noqa: E402  (rubid's toy object model writer)

SKIP = 77


def skip(msg):
    print("SKIP: " + msg)
    sys.exit(SKIP)


def write_credentials(tmp):
    """Writes credentials.yaml and one token file per credential; returns
    {name: token} and {name: token_file}."""
    entries = [("ms-a", "teacher", {"classrooms": ["room-a"]}),
               ("mr-b", "teacher", {"classrooms": ["room-b"]}),
               ("rubi-1", "robot", {"robots": ["rubi-1"], "classrooms": ["room-a"]}),
               ("seeder", "admin", {})]
    tokens, files, lines = {}, {}, []
    for name, role, scope in entries:
        token = secrets.token_hex(32)
        tokens[name] = token
        files[name] = os.path.join(tmp, name + ".token")
        with open(files[name], "w") as f:
            f.write(token + "\n")
        extra = "".join(", %s: [%s]" % (k, ", ".join(v)) for k, v in scope.items())
        lines.append('- {name: "%s", role: %s, token_sha256: "%s"%s}' % (
            name, role, hashlib.sha256(token.encode()).hexdigest(), extra))
    with open(os.path.join(tmp, "credentials.yaml"), "w") as f:
        f.write("\n".join(lines) + "\n")
    return tokens, files


def wait_port(path, proc, what, timeout=30):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if proc.poll() is not None:
            raise SystemExit(f"{what} exited early with {proc.returncode}")
        try:
            with open(path) as f:
                text = f.read().strip()
            if text:
                return int(text)
        except FileNotFoundError:
            pass
        time.sleep(0.1)
    raise SystemExit(f"{what} did not write {path} in {timeout} s")


def start_rubid(tmp, procs, extra=()):
    """rubid on 127.0.0.1:0 with tmp/credentials.yaml and a fresh store."""
    model = os.path.join(tmp, "models", "toy")
    if not os.path.isdir(model):
        toy.write_model(model)
    log = open(os.path.join(tmp, "rubid.log"), "w")
    procs.append(subprocess.Popen(
        [os.environ["RUBID"], "--listen", "127.0.0.1:0", "--port-file",
         os.path.join(tmp, "port"), "--metrics-listen", "127.0.0.1:0", "--metrics-port-file",
         os.path.join(tmp, "mport"), "--store", os.path.join(tmp, "rubi.db"),
         "--model-dir", model, "--credentials-file", os.path.join(tmp, "credentials.yaml"),
         *extra], stdout=log, stderr=log))
    port = wait_port(os.path.join(tmp, "port"), procs[-1], "rubid", 60)
    return f"127.0.0.1:{port}"


def start_dashboard(tmp, procs, target, extra=(), name="dashboard"):
    """rubi-dashboard on 127.0.0.1:0 (unless `extra` says otherwise); returns its port."""
    port_file = os.path.join(tmp, name + ".port")
    log = open(os.path.join(tmp, name + ".log"), "w")
    listen = [] if "--listen" in extra else ["--listen", "127.0.0.1:0"]
    procs.append(subprocess.Popen(
        [os.environ["RUBI_DASHBOARD"], *listen, "--port-file", port_file, "--target", target,
         *extra], stdout=log, stderr=log))
    return wait_port(port_file, procs[-1], "rubi-dashboard")


def stop(procs):
    for p in reversed(procs):
        if p.poll() is None:
            p.terminate()
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()


class Reply:
    def __init__(self, status, headers, body):
        self.status, self.headers, self.body = status, headers, body

    def json(self):
        try:
            return json.loads(self.body)
        except ValueError:
            return {}

    def header(self, name):
        return self.headers.get(name.lower(), "")

    def __repr__(self):
        return f"{self.status} {self.body[:160]!r}"


def request(port, method, path, body=None, headers=None, https_ca=None, host=None):
    """One request on a fresh connection to 127.0.0.1:port; `headers` are sent
    exactly (Host defaults to 127.0.0.1:port). Never raises on HTTP errors."""
    if https_ca:
        ctx = ssl.create_default_context(cafile=https_ca)
        conn = http.client.HTTPSConnection("127.0.0.1", port, timeout=30, context=ctx)
    else:
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    try:
        conn.putrequest(method, path, skip_host=True, skip_accept_encoding=True)
        hdrs = {"Host": host or f"127.0.0.1:{port}"}
        hdrs.update(headers or {})
        if body is not None:
            data = body if isinstance(body, bytes) else body.encode()
            hdrs["Content-Length"] = str(len(data))
        for k, v in hdrs.items():
            if v is not None:
                conn.putheader(k, v)
        conn.endheaders()
        if body is not None:
            conn.send(data)
        r = conn.getresponse()
        out = Reply(r.status, {k.lower(): v for k, v in r.getheaders()},
                    r.read().decode(errors="replace"))
        out.set_cookies = r.headers.get_all("Set-Cookie") or []
        return out
    finally:
        conn.close()


def login(port, token, https_ca=None):
    """POST /api/login; returns (reply, cookie header value or None, csrf)."""
    r = request(port, "POST", "/api/login", json.dumps({"token": token}),
                {"Content-Type": "application/json"}, https_ca=https_ca)
    cookie = None
    for c in r.set_cookies:
        cookie = c.split(";", 1)[0]
    return r, cookie, r.json().get("csrf_token")
