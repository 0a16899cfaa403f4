#!/usr/bin/python3
"""Drives the teacher dashboard in headless Chromium against a real rubid.

Starts rubid (fresh SQLite store) with a credentials file of two scoped
teachers (ms-a: room-a, mr-b: room-b), a robot and an admin
(tests/browser/dashboard_harness.py), replays the demo session with
rubi-robot-sim into room-a and into room-b (as the admin: the demo enrols
people and streams frames), starts rubi-dashboard, then
  1. checks malformed dashboard requests (with a signed-in session) answer
     HTTP 400 with a JSON error;
  2. in Chromium, driven over the DevTools protocol (tests/browser/cdp.py):
     opens /?classroom=room-a and gets the sign-in view; types ms-a's token
     and clicks "Sign in"; the dashboard then draws room-a's RUBIGram nodes
     and edges, preference rows and joy timeline with no error and no CSP
     violation; none of room-b's person ids is anywhere in the page; the
     session cookie is HttpOnly and SameSite=Strict (document.cookie is
     empty); opening /?classroom=room-b shows rubid's PERMISSION_DENIED in
     every view and no data; "Sign out" shows the sign-in view again, and
     the old URL stays on it; a robot's token is refused in the form; mr-b
     signs in and sees room-b;
  3. takes a 1280x900 screenshot of room-a's dashboard (RUBI_SCREENSHOT or a
     temp file) and checks it is a real PNG of that size.
Environment: RUBID, RUBI_DASHBOARD, RUBI_ROBOT_SIM (binaries), RUBI_REPO (the
source tree, for var/models). Exits 77 (ctest: skipped) with a message when
chromium, the face-api weights or the demo photos are missing.
"""
import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import cdp  # noqa: E402
import dashboard_harness as h  # noqa: E402


def main():
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if not chromium:
        h.skip("chromium is not installed (scripts/setup.sh installs Debian's chromium)")
    repo = os.environ.get("RUBI_REPO", os.getcwd())
    faceapi = os.path.join(repo, "var/models/face-api")
    demo = os.path.join(repo, "var/models/face-api-demo")
    if not os.path.isdir(faceapi) or not os.path.isfile(os.path.join(demo, "sample1.jpg")):
        h.skip(f"face-api weights or demo photos missing under {repo}/var/models "
               "(run scripts/fetch-face-models.sh)")
    sim = os.environ["RUBI_ROBOT_SIM"]

    tmp = tempfile.mkdtemp(prefix="rubi_browser_")
    procs, failures = [], []
    completed = False
    browser = None

    def check(cond, msg):
        print(("ok   " if cond else "FAIL ") + msg)
        if not cond:
            failures.append(msg)

    try:
        tokens, token_files = h.write_credentials(tmp)
        target = h.start_rubid(tmp, procs, ["--faces", "true", "--faceapi-dir", faceapi,
                                            "--max-clock-skew", "100000000"])
        for room, robot in (("room-a", "rubi-1"), ("room-b", "rubi-2")):
            r = subprocess.run([sim, "--target", target, "--token-file", token_files["seeder"],
                                "demo", "--demo-dir", demo, "--speed", "0", "--classroom", room,
                                "--robot", robot, "--crops-dir", os.path.join(tmp, "crops-" + room)],
                               capture_output=True, text=True, timeout=600)
            print(r.stdout[-1500:], r.stderr[-1500:])
            check(r.returncode == 0, f"demo session replayed into {room}")

        port = h.start_dashboard(tmp, procs, target)
        base = f"http://127.0.0.1:{port}"

        # room-b's children, as teacher B sees them (to look for them in A's page).
        r, b_cookie, _ = h.login(port, tokens["mr-b"])
        check(r.status == 200, f"mr-b signs in over HTTP ({r})")
        r = h.request(port, "GET", "/api/rubigram?classroom=room-b", headers={"Cookie": b_cookie})
        check(r.status == 200, f"mr-b reads room-b's RUBIGram ({r})")
        b_ids = {n["person_id"] for n in r.json().get("nodes", [])}
        check(len(b_ids) >= 2, f"room-b has children ({len(b_ids)})")

        # 1. Malformed requests: 400 with a JSON message naming the problem.
        r, a_cookie, a_csrf = h.login(port, tokens["ms-a"])
        check(r.status == 200, f"ms-a signs in over HTTP ({r})")
        auth = {"Cookie": a_cookie}
        for path, needle in [
                ("/api/rubigram", "classroom"),
                ("/api/rubigram?classroom=room-a&weighting=hours", "weighting"),
                ("/api/preferences?classroom=room-a&threshold=abc", "threshold"),
                ("/api/preferences?classroom=room-a&channel=glee", "channel"),
                ("/api/timeline?classroom=room-a&activity=Bus%20Song&bin=x", "bin"),
                ("/api/rubigram?classroom=room-a&from=yesterday", "from"),
                ("/api/rubigram?classroom=room-a&treshold=1", "treshold"),
                ("/api/rubigram?classroom=room-a&from=2030-01-01T00:00:00Z"
                 "&to=2020-01-01T00:00:00Z", "")]:
            r = h.request(port, "GET", path, headers=auth)
            check(r.status == 400 and needle in r.json().get("error", "\0"),
                  f"GET {path} -> 400 naming '{needle}' ({r})")
        post = {**auth, "Content-Type": "application/json", "X-CSRF-Token": a_csrf}
        r = h.request(port, "POST", "/api/compare", "{not json", post)
        check(r.status == 400 and "JSON" in r.body, f"POST /api/compare bad body -> 400 ({r})")
        r = h.request(port, "POST", "/api/compare", json.dumps(
            {"classroom": "room-a", "judges": [{"judge": "T1",
                                                 "ranks": {"Bus Song": 1, "Animals": 2}}]}), post)
        check(r.status == 400 and "3" in r.body, f"compare with 2 ranked activities -> 400 ({r})")
        r = h.request(port, "GET", "/api/rubigram?classroom=room-a", headers=auth)
        check(r.status == 200, f"ms-a reads room-a's RUBIGram ({r})")
        a_nodes = r.json().get("nodes", [])
        a_ids = {n["person_id"] for n in a_nodes}
        check(len(a_ids) >= 2 and not a_ids & b_ids,
              f"room-a has its own children ({len(a_ids)}, {len(a_ids & b_ids)} shared with room-b)")
        r = h.request(port, "GET", "/api/rubigram?classroom=room-b", headers=auth)
        check(r.status == 403 and r.json().get("code") == "PERMISSION_DENIED"
              and not any(f'"{i}"' in r.body for i in b_ids),
              f"ms-a asking for room-b over HTTP -> 403 without room-b's data ({r})")

        # 2. The browser.
        profile = tempfile.mkdtemp(prefix="chromium_", dir=tmp)
        browser = cdp.Browser(chromium, profile)
        browser.call("Page.addScriptToEvaluateOnNewDocument", {"source": (
            "window.__csp = []; document.addEventListener('securitypolicyviolation', "
            "e => window.__csp.push(e.violatedDirective + ' ' + e.blockedURI));")})
        url_a = base + "/?classroom=room-a&activity=Bus%20Song"
        browser.navigate(url_a)
        view = browser.wait_for("document.body && document.body.dataset.ready === 'login' && "
                                "document.body.dataset.view")
        check(view == "login", f"without a session the page is the sign-in view ({view})")
        check(browser.evaluate("document.querySelectorAll('circle.node, #rubigram').length") == 0,
              "the sign-in view holds no dashboard")

        browser.type_into("#token", tokens["rubi-1"])
        browser.click("#sign-in")
        err = browser.wait_for("document.getElementById('login-error') && "
                               "document.getElementById('login-error').textContent")
        check(err and "PERMISSION_DENIED" in err, f"a robot's token is refused in the form ({err})")
        browser.evaluate("document.getElementById('token').value = ''")

        browser.type_into("#token", tokens["ms-a"])
        browser.click("#sign-in")
        ready = browser.wait_for("document.body && document.body.dataset.view === 'dashboard' && "
                                 "document.body.dataset.ready", timeout=90)
        check(ready == "ok", f"signed in as ms-a, every room-a view loaded without error ({ready})")
        dom = browser.evaluate("document.documentElement.outerHTML") or ""
        nodes = browser.evaluate("document.querySelectorAll('#rubigram circle.node').length")
        check(nodes == len(a_nodes), f"one SVG circle per room-a RUBIGram node ({nodes})")
        drawn = set(browser.evaluate("[...document.querySelectorAll('circle.node')]"
                                     ".map(c => c.dataset.person)") or [])
        check(drawn == a_ids, "the circles are room-a's children")
        edges = browser.evaluate("document.querySelectorAll('line.edge.positive, "
                                 "line.edge.negative').length")
        check(edges >= 1, f"RUBIGram edges drawn ({edges})")
        rows = browser.evaluate("[...document.querySelectorAll('tr.pref')]"
                                ".map(r => r.dataset.activity)") or []
        check(set(rows) >= {"Bus Song", "Animals", "Give and Take", "Photos"},
              f"preference rows for the demo activities ({rows})")
        check(browser.evaluate("!!document.querySelector('#timeline path.mean') && "
                               "!!document.querySelector('#timeline polygon.band')"),
              "joy timeline line and band")
        check(not any(f'"{i}"' in dom for i in b_ids), "no room-b person id anywhere in the page")
        check("http://" not in dom.replace("http://www.w3.org/2000/svg", "")
              and "https://" not in dom, "the page references no external URL")
        csp = browser.evaluate("window.__csp")
        check(csp == [], f"no Content-Security-Policy violation ({csp})")
        check(browser.evaluate("document.cookie") == "",
              "the session cookie is invisible to scripts (HttpOnly)")
        cookies = browser.call("Network.getCookies", {"urls": [base + "/"]})["cookies"]
        sess = [c for c in cookies if c["name"] == "rubi_session"]
        check(len(sess) == 1 and sess[0]["httpOnly"] and sess[0].get("sameSite") == "Strict"
              and sess[0]["path"] == "/",
              f"the browser holds one HttpOnly, SameSite=Strict session cookie ({sess})")

        shot = os.environ.get("RUBI_SCREENSHOT") or os.path.join(tmp, "dashboard.png")
        png = browser.screenshot()
        with open(shot, "wb") as f:
            f.write(png)
        w, hgt = struct.unpack(">II", png[16:24]) if png[:8] == b"\x89PNG\r\n\x1a\n" else (0, 0)
        check((w, hgt) == (1280, 900) and len(png) > 20000,
              f"screenshot {shot}: {w}x{hgt}, {len(png)} bytes")

        browser.navigate(base + "/?classroom=room-b&activity=Bus%20Song")
        ready = browser.wait_for("document.body && document.body.dataset.view === 'dashboard' && "
                                 "document.body.dataset.ready", timeout=90)
        errors = browser.evaluate("document.getElementById('rubigram-error').textContent + ' | ' "
                                  "+ document.getElementById('prefs-error').textContent") or ""
        check(ready == "error" and errors.count("PERMISSION_DENIED") == 2,
              f"room-b as ms-a: every view refused by rubid ({ready}: {errors[:200]})")
        dom = browser.evaluate("document.documentElement.outerHTML") or ""
        check(browser.evaluate("document.querySelectorAll('circle.node, tr.pref').length") == 0
              and not any(f'"{i}"' in dom for i in b_ids), "room-b as ms-a: no room-b data in the page")

        browser.click("#logout")
        view = browser.wait_for("document.body && document.body.dataset.ready === 'login' && "
                                "document.body.dataset.view")
        check(view == "login", f"after 'Sign out' the sign-in view is back ({view})")
        browser.navigate(url_a)
        view = browser.wait_for("document.body && document.body.dataset.ready === 'login' && "
                                "document.body.dataset.view")
        check(view == "login", f"room-a's URL after sign-out: the sign-in view ({view})")
        status = browser.evaluate("fetch('/api/rubigram?classroom=room-a').then(r => r.status)",
                                  await_promise=True)
        check(status == 401, f"after sign-out the API answers 401 ({status})")

        browser.type_into("#token", tokens["mr-b"])
        browser.click("#sign-in")
        browser.wait_for("document.body && document.body.dataset.view === 'dashboard'")
        browser.navigate(base + "/?classroom=room-b&activity=Bus%20Song")
        ready = browser.wait_for("document.body && document.body.dataset.view === 'dashboard' && "
                                 "document.body.dataset.ready", timeout=90)
        drawn = set(browser.evaluate("[...document.querySelectorAll('circle.node')]"
                                     ".map(c => c.dataset.person)") or [])
        check(ready == "ok" and drawn == b_ids, f"mr-b sees room-b's children ({ready})")
        completed = True
    finally:
        if browser:
            browser.close()
        h.stop(procs)
        if failures or not completed or os.environ.get("RUBI_KEEP_TMP"):
            for name in sorted(os.listdir(tmp)):
                if name.endswith(".log"):
                    with open(os.path.join(tmp, name)) as f:
                        print(f"--- {name}\n" + f.read()[-3000:])
        else:
            shutil.rmtree(tmp, ignore_errors=True)
    print(f"{len(failures)} failed")
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
