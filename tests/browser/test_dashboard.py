#!/usr/bin/python3
"""Drives the teacher dashboard in headless Chromium against a real rubid.

Starts rubid (fresh SQLite store), replays the demo session with
rubi-robot-sim (face-api demo photos), starts rubi-dashboard, then
  1. checks malformed dashboard requests answer HTTP 400 with a JSON error;
  2. loads the page with `chromium --dump-dom` and asserts the RUBIGram nodes
     and edges, the preference rows and the joy timeline are in the DOM and
     that no view reported an error;
  3. takes a 1280x900 screenshot (RUBI_SCREENSHOT or a temp file) and checks
     it is a real PNG of that size.
Environment: RUBID, RUBI_DASHBOARD, RUBI_ROBOT_SIM (binaries), RUBI_REPO (the
source tree, for var/models). Exits 77 (ctest: skipped) with a message when
chromium, the face-api weights or the demo photos are missing.
"""
import json
import os
import re
import shutil
import struct
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request

SKIP = 77
# rubid needs one object model to start; reuse the Python tests' toy model writer.
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                "python"))
import test_python_client as toy  # noqa: E402


def skip(msg):
    print("SKIP: " + msg)
    sys.exit(SKIP)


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


def http(url, data=None):
    req = urllib.request.Request(url, data=data, method="POST" if data is not None else "GET")
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status, r.read().decode()
    except urllib.error.HTTPError as e:
        return e.code, e.read().decode()


def chromium_args(profile):
    return ["--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync",
            "--user-data-dir=" + profile]


def main():
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if not chromium:
        skip("chromium is not installed (scripts/setup.sh installs Debian's chromium)")
    repo = os.environ.get("RUBI_REPO", os.getcwd())
    faceapi = os.path.join(repo, "var/models/face-api")
    demo = os.path.join(repo, "var/models/face-api-demo")
    if not os.path.isdir(faceapi) or not os.path.isfile(os.path.join(demo, "sample1.jpg")):
        skip(f"face-api weights or demo photos missing under {repo}/var/models "
             "(run scripts/fetch-face-models.sh)")
    rubid, dashboard, sim = (os.environ[k] for k in ("RUBID", "RUBI_DASHBOARD", "RUBI_ROBOT_SIM"))

    tmp = tempfile.mkdtemp(prefix="rubi_browser_")
    procs = []
    failures = []

    def check(cond, msg):
        print(("ok   " if cond else "FAIL ") + msg)
        if not cond:
            failures.append(msg)

    try:
        toy.write_model(os.path.join(tmp, "models", "toy"))
        log = open(os.path.join(tmp, "rubid.log"), "w")
        procs.append(subprocess.Popen(
            [rubid, "--listen", "127.0.0.1:0", "--port-file", os.path.join(tmp, "port"),
             "--metrics-listen", "127.0.0.1:0", "--metrics-port-file",
             os.path.join(tmp, "mport"), "--store", os.path.join(tmp, "rubi.db"),
             "--model-dir", os.path.join(tmp, "models", "toy"),
             "--faces", "true", "--faceapi-dir", faceapi, "--max-clock-skew", "100000000"],
            stdout=log, stderr=log))
        port = wait_port(os.path.join(tmp, "port"), procs[-1], "rubid", 60)
        target = f"127.0.0.1:{port}"
        r = subprocess.run([sim, "--target", target, "demo", "--demo-dir", demo, "--speed", "0",
                            "--crops-dir", os.path.join(tmp, "crops")],
                           capture_output=True, text=True, timeout=600)
        print(r.stdout[-2000:], r.stderr[-2000:])
        check(r.returncode == 0, "demo session replayed")

        token = os.path.join(tmp, "token")
        with open(token, "w") as f:
            f.write("teacher-secret\n")
        dlog = open(os.path.join(tmp, "dashboard.log"), "w")
        procs.append(subprocess.Popen(
            [dashboard, "--listen", "127.0.0.1:0", "--port-file", os.path.join(tmp, "dport"),
             "--target", target, "--token-file", token], stdout=dlog, stderr=dlog))
        dport = wait_port(os.path.join(tmp, "dport"), procs[-1], "rubi-dashboard")
        base = f"http://127.0.0.1:{dport}"

        # Malformed requests: 400 with a JSON message naming the problem.
        for path, needle in [
                ("/api/rubigram", "classroom"),
                ("/api/rubigram?classroom=demo-classroom&weighting=hours", "weighting"),
                ("/api/preferences?classroom=demo-classroom&threshold=abc", "threshold"),
                ("/api/preferences?classroom=demo-classroom&channel=glee", "channel"),
                ("/api/timeline?classroom=demo-classroom&activity=Bus%20Song&bin=x", "bin"),
                ("/api/rubigram?classroom=demo-classroom&from=yesterday", "from"),
                ("/api/rubigram?classroom=demo-classroom&treshold=1", "treshold"),
                ("/api/rubigram?classroom=demo-classroom&from=2030-01-01T00:00:00Z"
                 "&to=2020-01-01T00:00:00Z", "")]:
            status, body = http(base + path)
            ok = status == 400
            try:
                ok = ok and needle in json.loads(body)["error"]
            except (ValueError, KeyError):
                ok = False
            check(ok, f"GET {path} -> 400 naming '{needle}' (got {status} {body[:120]})")
        status, body = http(base + "/api/compare", b"{not json")
        check(status == 400 and "JSON" in body, f"POST /api/compare bad body -> 400 ({status})")
        status, body = http(base + "/api/compare",
                            json.dumps({"classroom": "demo-classroom", "judges": [
                                {"judge": "T1", "ranks": {"Bus Song": 1, "Animals": 2}}]}).encode())
        check(status == 400 and "3" in body, f"compare with 2 ranked activities -> 400 ({body[:160]})")
        status, body = http(base + "/api/rubigram?classroom=no-such-room")
        check(status == 404, f"unknown classroom -> 404 ({status} {body[:120]})")

        status, body = http(base + "/api/rubigram?classroom=demo-classroom")
        check(status == 200, f"rubigram JSON ({status})")
        gram = json.loads(body) if status == 200 else {"nodes": [], "edges": []}
        check(len(gram["nodes"]) >= 2, f"demo RUBIGram has nodes ({len(gram['nodes'])})")

        url = base + "/?classroom=demo-classroom&activity=Bus%20Song"
        profile = tempfile.mkdtemp(prefix="chromium_", dir=tmp)
        dom = subprocess.run([chromium] + chromium_args(profile) +
                             ["--virtual-time-budget=15000", "--dump-dom", url],
                             capture_output=True, text=True, timeout=120).stdout
        check('data-ready="ok"' in dom, "page finished loading every view without error")
        nodes = len(re.findall(r'<circle[^>]*class="node"', dom))
        check(nodes == len(gram["nodes"]), f"one SVG circle per RUBIGram node ({nodes})")
        edges = len(re.findall(r'<line[^>]*class="edge (positive|negative)"', dom))
        check(edges >= 1, f"RUBIGram edges drawn ({edges})")
        rows = re.findall(r'<tr class="pref" data-activity="([^"]+)"', dom)
        check(set(rows) >= {"Bus Song", "Animals", "Give and Take", "Photos"},
              f"preference rows for the demo activities ({rows})")
        check('class="mean"' in dom and 'class="band"' in dom, "joy timeline line and band")
        check("http://" not in dom.replace("http://www.w3.org/2000/svg", "")
              and "https://" not in dom, "the page references no external URL")

        shot = os.environ.get("RUBI_SCREENSHOT") or os.path.join(tmp, "dashboard.png")
        profile2 = tempfile.mkdtemp(prefix="chromium_", dir=tmp)
        subprocess.run([chromium] + chromium_args(profile2) +
                       ["--virtual-time-budget=15000", "--window-size=1280,900",
                        "--screenshot=" + shot, url],
                       capture_output=True, text=True, timeout=120)
        with open(shot, "rb") as f:
            png = f.read()
        w, h = struct.unpack(">II", png[16:24]) if png[:8] == b"\x89PNG\r\n\x1a\n" else (0, 0)
        check((w, h) == (1280, 900) and len(png) > 20000,
              f"screenshot {shot}: {w}x{h}, {len(png)} bytes")
    finally:
        for p in reversed(procs):
            p.terminate()
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
        if not failures and not os.environ.get("RUBI_KEEP_TMP"):
            shutil.rmtree(tmp, ignore_errors=True)
    print(f"{0 if failures else 1} passed, {1 if failures else 0} failed")
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
