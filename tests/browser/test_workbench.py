#!/usr/bin/python3
"""The teacher's workbench in headless Chromium against a real rubid.

rubid (fresh SQLite store, faces on, privacy.store_thumbnails and
faces.cluster_unknown on) gets the demo session of rubi-robot-sim in room-a
on two days of one week (fixed dates), then rubi-dashboard starts and
Chromium, signed in as the teacher ms-a (scope room-a), does what a teacher
does, every step through the page's controls:
  1. People: the list shows every enrolled person with role and photo
     count; enrol "Workbench Child" from three uploaded files - one face crop,
     one group photo, one text file - and see the group photo and the text
     file refused with rubid's reason and the person enrolled from the one
     good photo;
  2. unknown faces: the clusters show faces (thumbnails) and "This is ..."
     names the first cluster as a new person, who then is in the list;
  3. a child's page: opened from the list - minutes per day, partners, joy
     per activity against the class, top/bottom joy faces with pictures;
  4. the RUBIGram: top-k and |chance-corrected| filters change what is
     drawn, the layout is the same on every draw, and SVG, PNG and CSV
     exports hold the drawn data; week against week and time per child per
     day draw;
  5. keyboard and layout: every visible control has a label, a tab opens
     with Enter, and at 1024 px the page does not scroll sideways;
  6. delete a person: the dialog names them and what goes; after "Delete"
     they are gone from the list, the RUBIGram, the pickers, the
     per-day chart, and rubid answers NOT_FOUND for their page.
Screenshots: RUBI_SCREENSHOT_DIR (else a temp dir) gets workbench-people.png,
workbench-child.png and workbench-class.png (docs/dashboard.md shows two).
Environment: RUBID, RUBI_DASHBOARD, RUBI_ROBOT_SIM, RUBI_REPO. Exits 77
(skipped) with a message when chromium, the face-api weights or the demo
photos are missing.
"""
import json
import re
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import urllib.parse

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import cdp  # noqa: E402
import dashboard_harness as h  # noqa: E402

DAYS = ("2024-03-04T09:00:00Z", "2024-03-06T09:00:00Z")
WEEK = "2024-03-04"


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
    tmp = tempfile.mkdtemp(prefix="rubi_workbench_")
    shots = os.environ.get("RUBI_SCREENSHOT_DIR") or tmp
    procs, failures = [], []
    completed = False
    browser = None

    def check(cond, msg):
        print(("ok   " if cond else "FAIL ") + msg)
        if not cond:
            failures.append(msg)

    def shot(name):
        browser.evaluate("window.scrollTo(0, 0)")
        png = browser.screenshot()
        path = os.path.join(shots, name)
        with open(path, "wb") as f:
            f.write(png)
        w, hgt = struct.unpack(">II", png[16:24]) if png[:8] == b"\x89PNG\r\n\x1a\n" else (0, 0)
        check(w >= 1024 and len(png) > 20000, f"screenshot {path}: {w}x{hgt}, {len(png)} bytes")

    try:
        tokens, token_files = h.write_credentials(tmp)
        target = h.start_rubid(tmp, procs, ["--faces", "true", "--faceapi-dir", faceapi,
                                            "--max-clock-skew", "100000000",
                                            "--store-thumbnails", "true",
                                            "--cluster-unknown", "true"])
        crops = os.path.join(tmp, "crops")
        for i, start in enumerate(DAYS):
            # The second replay enrols nobody new (the names exist) and adds a day.
            r = subprocess.run([sim, "--target", target, "--token-file", token_files["seeder"],
                                "demo", "--demo-dir", demo, "--speed", "0", "--classroom",
                                "room-a", "--robot", "rubi-1", "--start", start,
                                "--crops-dir", crops if i == 0 else crops + "-2"],
                               capture_output=True, text=True, timeout=600)
            print(r.stdout[-800:], r.stderr[-800:])
            check(r.returncode == 0, f"demo session replayed into room-a at {start}")
        port = h.start_dashboard(tmp, procs, target)
        base = f"http://127.0.0.1:{port}"
        _, cookie, csrf = h.login(port, tokens["ms-a"])
        auth = {"Cookie": cookie}
        listed = h.request(port, "GET", "/api/people?classroom=room-a", headers=auth).json()
        people = listed.get("people", [])
        check(len(people) >= 3, f"the demo enrolled people in room-a ({len(people)})")

        browser = cdp.Browser(chromium, os.path.join(tmp, "profile"))
        browser.call("Page.addScriptToEvaluateOnNewDocument", {"source": (
            "window.__csp = []; document.addEventListener('securitypolicyviolation', "
            "e => window.__csp.push(e.violatedDirective + ' ' + e.blockedURI));")})
        browser.navigate(base + "/?classroom=room-a&view=people")
        browser.wait_for("document.body && document.body.dataset.ready === 'login'")
        browser.type_into("#token", tokens["ms-a"])
        browser.click("#sign-in")
        ready = browser.wait_for("document.body && document.body.dataset.readyPeople", 120)
        check(ready == "ok", f"the People view loaded ({ready})")

        # 1. The list and enrolment.
        rows = browser.evaluate("[...document.querySelectorAll('#people-table tr.person')].map("
                                "r => [r.dataset.person, r.querySelector('.role').textContent, "
                                "r.querySelector('.photos').textContent])") or []
        check(sorted(r[0] for r in rows) == sorted(p["person_id"] for p in people)
              and all(r[1] in ("child", "adult", "teacher") and int(r[2]) >= 1 for r in rows),
              f"one row per person with role and enrolment photo count ({rows[:3]})")
        crop = sorted(os.path.join(crops, f) for f in os.listdir(crops))[0]
        text_file = os.path.join(tmp, "notes.jpg")
        with open(text_file, "w") as f:
            f.write("this is not a photo\n")
        browser.type_into("#enrol-name", "Workbench Child")
        browser.set_files("#enrol-photos", [crop, os.path.join(demo, "sample1.jpg"), text_file])
        picked = browser.evaluate("document.getElementById('enrol-photos').files.length")
        check(picked == 3, f"three files chosen in the photo picker ({picked})")
        browser.click("#enrol-submit")
        enrolled = browser.wait_for("document.body.dataset.enrolled", 120)
        results = browser.evaluate("[...document.querySelectorAll('#enrol-result li')].map("
                                   "l => l.className + ': ' + l.textContent)") or []
        print("\n".join(results))
        bad = [r for r in results if r.startswith("photo-bad")]
        check(enrolled and enrolled.startswith("p_"), f"enrolled from the browser ({enrolled})")
        check(len(bad) == 2 and any("sample1.jpg" in r for r in bad)
              and any("notes.jpg" in r for r in bad) and all(" - " in r for r in bad),
              "the group photo and the text file are refused, each with rubid's reason")
        check(browser.evaluate(f"!!document.querySelector('#people-table tr.person"
                               f"[data-person=\"{enrolled}\"]')"),
              "the new person is in the list")
        refused = h.request(port, "POST", "/api/people/enroll", json.dumps(
            {"classroom": "room-a", "name": "Nobody", "photos": [{"name": "x", "data": "!!"}]}),
            {**auth, "Content-Type": "application/json", "X-CSRF-Token": csrf})
        check(refused.status == 400 and refused.json().get("photos", [{}])[0].get("ok") is False,
              f"no usable photo: HTTP 400 listing each photo ({refused})")

        post = {**auth, "Content-Type": "application/json", "X-CSRF-Token": csrf}
        both = h.request(port, "POST", "/api/people/relabel", json.dumps(
            {"sighting_id": "s_1", "track_id": "t_1", "person_id": ""}), post)
        check(both.status == 400 and "exactly one" in both.body,
              f"relabel with a sighting and a track: 400 ({both})")
        track = h.request(port, "POST", "/api/people/relabel", json.dumps(
            {"track_id": "t_999999", "person_id": ""}), post)
        check(track.status == 404 and track.json().get("code") == "NOT_FOUND",
              f"relabel of a track rubid never saw reaches rubid: 404 ({track})")

        # 2. Unknown faces.
        clusters = browser.evaluate("document.querySelectorAll('#clusters .cluster').length")
        check(clusters >= 1, f"unknown-face clusters listed ({clusters})")
        browser.wait_for("[...document.querySelectorAll('#clusters img.face')].some("
                         "i => i.complete && i.naturalWidth > 0)", 30)
        faces = browser.evaluate("[...document.querySelectorAll('#clusters img.face')].filter("
                                 "i => i.complete && i.naturalWidth > 0).length")
        check(faces >= 1, f"cluster faces shown as thumbnails ({faces})")
        shot("workbench-people.png")
        if clusters:
            browser.type_into("#cluster-name-0", "Group Named")
            browser.click("#clusters .cluster button.name-cluster")
            named = browser.wait_for("document.querySelector('#clusters .cluster').dataset.named",
                                     60)
            check(named and named.startswith("p_"), f"'This is ...' named the cluster ({named})")
            browser.wait_for(f"!!document.querySelector('#people-table tr.person"
                             f"[data-person=\"{named}\"]')", 30)
            check(browser.evaluate(f"!!document.querySelector('#people-table tr.person"
                                   f"[data-person=\"{named}\"]')"),
                  "the named cluster's person is in the list")

        # 3. A child's page, from the list.
        gram = h.request(port, "GET", "/api/rubigram?classroom=room-a", headers=auth).json()
        child = max(gram["nodes"], key=lambda n: n["seconds_with_rubi"])
        cid = child["person_id"]
        browser.evaluate(f"document.querySelector('a.child-link[data-person=\"{cid}\"]').click()")
        ready = browser.wait_for("document.body.dataset.tab === 'child' && "
                                 "document.body.dataset.readyChild", 60)
        check(ready == "ok", f"{child['name']}'s page opened from the list ({ready})")
        days = browser.evaluate("document.querySelectorAll('#child-days rect.day').length")
        check(days == 2, f"time with RUBI on each of the two days ({days} bars)")
        partners = browser.evaluate("[...document.querySelectorAll('#child-partners tr.partner')]"
                                    ".map(r => r.dataset.person)") or []
        mine = [e for e in gram["edges"] if cid in (e["person_id_a"], e["person_id_b"])]
        check(len(partners) >= 1 and len(partners) <= 6 and all(
            any(p in (e["person_id_a"], e["person_id_b"]) for e in mine) for p in partners),
            f"strongest partners from the RUBIGram ({len(partners)})")
        joy = browser.evaluate("document.querySelectorAll('#child-joy-table tr.joy').length")
        check(joy >= 1, f"joy per activity against the class ({joy} activities)")
        browser.wait_for("[...document.querySelectorAll('#child-top img.face')].some("
                         "i => i.complete && i.naturalWidth > 0)", 30)
        top = browser.evaluate("[...document.querySelectorAll('#child-top figure')].map("
                               "f => f.querySelector('figcaption').textContent)") or []
        check(len(top) >= 1 and all(" - " in t and "2024-03-0" in t for t in top),
              f"top-joy faces with time and activity ({top[:2]})")
        check(browser.evaluate("document.querySelectorAll('#child-bottom figure').length") >= 1,
              "bottom-joy faces")
        shot("workbench-child.png")

        # 4. The RUBIGram.
        browser.evaluate("document.getElementById('tab-class').click()")
        browser.wait_for("document.body.dataset.tab === 'class'")
        n_nodes = len(gram["nodes"])
        browser.evaluate("document.getElementById('edge-mode').value = 'all';"
                         "document.getElementById('edge-mode').dispatchEvent(new Event('change'))")
        all_edges = browser.evaluate("document.querySelectorAll('#rubigram line.edge').length")
        check(all_edges == len(gram["edges"]), f"every edge drawn when asked ({all_edges})")
        browser.evaluate("document.getElementById('edge-mode').value = 'topk';"
                         "document.getElementById('topk').value = '1';"
                         "document.getElementById('edge-mode').dispatchEvent(new Event('change'))")
        topk = browser.evaluate("document.querySelectorAll('#rubigram line.edge').length")
        check(1 <= topk <= n_nodes and topk < max(all_edges, 2),
              f"top-1 per child draws at most one edge per child ({topk} of {all_edges})")
        browser.evaluate("document.getElementById('edge-mode').value = 'threshold';"
                         "document.getElementById('cc-threshold').value = '0.25';"
                         "document.getElementById('edge-mode').dispatchEvent(new Event('change'))")
        strong = sum(1 for e in gram["edges"] if abs(e["chance_corrected"]) >= 0.25)
        drawn = browser.evaluate("document.querySelectorAll('#rubigram line.edge').length")
        check(drawn == strong, f"|chance-corrected| >= 0.25 keeps {strong} edges ({drawn})")
        pos = "[...document.querySelectorAll('#rubigram circle.node')].map(c => c.dataset.person " \
              "+ '@' + c.getAttribute('cx') + ',' + c.getAttribute('cy')).join(' ')"
        first = browser.evaluate(pos)
        browser.evaluate("document.getElementById('layout').dispatchEvent(new Event('change'))")
        check(first and browser.evaluate(pos) == first, "the layout is the same on every draw")
        csv = browser.evaluate("rubiDashboard.exportText('rubigram', 'csv')") or ""
        check(len(csv.strip().split("\r\n")) == len(gram["edges"]) + 1
              and csv.startswith("person_a,"), "the RUBIGram CSV has one row per pair")
        svg = browser.evaluate("rubiDashboard.exportText('rubigram', 'svg')") or ""
        check(svg.startswith("<svg") and svg.count("<circle") == n_nodes,
              "the RUBIGram SVG export holds every child")
        png = browser.evaluate("rubiDashboard.pngOf('rubigram')") or ""
        check(png.startswith("data:image/png;base64,") and len(png) > 5000,
              f"the RUBIGram PNG export ({len(png)} characters)")
        for chart in ("timeline", "prefs"):
            text = browser.evaluate(f"rubiDashboard.exportText('{chart}', 'csv')") or ""
            check(len(text.strip().split("\r\n")) >= 2, f"{chart} CSV export has data rows")
            svg = browser.evaluate(f"rubiDashboard.exportText('{chart}', 'svg')") or ""
            check(svg.startswith("<svg") and len(svg) > 500, f"{chart} SVG export")
        shot("workbench-class.png")

        browser.navigate(base + f"/?classroom=room-a&view=weeks&week-a={WEEK}&week-b=2024-02-26")
        ready = browser.wait_for("document.body.dataset.readyWeeks", 90)
        check(ready == "ok", f"the over-time view loaded ({ready})")
        week_nodes = browser.evaluate("document.querySelectorAll('#rubigram-a circle.node').length")
        check(week_nodes == n_nodes, f"week A's RUBIGram ({week_nodes} children)")
        changes = browser.evaluate("document.querySelectorAll('#weeks-changes tr.change').length")
        check(changes >= 1, f"what changed between the weeks ({changes} pairs)")
        day_bars = browser.evaluate("document.querySelectorAll('#days-chart rect.child-day').length")
        check(day_bars >= 2, f"time per child per day drawn ({day_bars} bars)")

        # 5. Keyboard and width.
        unlabelled = browser.evaluate(
            "[...document.querySelectorAll('input, select, button')].filter(e => "
            "e.offsetParent !== null && !(e.labels && e.labels.length) && "
            "!e.getAttribute('aria-label') && !(e.tagName === 'BUTTON' && "
            "e.textContent.trim())).map(e => e.id || e.outerHTML.slice(0, 60))")
        check(unlabelled == [], f"every visible control has a label ({unlabelled})")
        browser.evaluate("document.getElementById('tab-people').focus()")
        browser.key("Enter", text="\r")
        check(browser.wait_for("document.body.dataset.tab === 'people'", 10),
              "Enter on the focused 'People' tab opens it")
        browser.resize(1024, 768)
        wide = browser.evaluate("document.documentElement.scrollWidth")
        check(wide is not None and wide <= 1024, f"no sideways scrolling at 1024 px ({wide})")
        browser.resize(1280, 900)

        # 6. Delete, and gone everywhere.
        browser.navigate(base + "/?classroom=room-a&view=people")
        browser.wait_for("document.body.dataset.readyPeople", 60)
        browser.evaluate(f"document.querySelector('tr.person[data-person=\"{cid}\"] "
                         f"button.delete').click()")
        text = browser.wait_for("document.getElementById('confirm-delete').open && "
                                "document.getElementById('confirm-text').textContent", 30) or ""
        check(child["name"] in text and "cannot be undone" in text and "recorded face" in text,
              f"the confirmation names the person and what goes ({text[:160]})")
        browser.click("#confirm-yes")
        deleted = browser.wait_for("document.body.dataset.deleted", 60)
        check(deleted == cid, f"deleted ({deleted})")
        browser.wait_for(f"!document.querySelector('tr.person[data-person=\"{cid}\"]')", 30)
        where = browser.evaluate(
            f"[['list', '#people-table tr.person[data-person=\"{cid}\"]'],"
            f" ['rubigram', '#rubigram circle.node[data-person=\"{cid}\"]'],"
            f" ['child picker', '#child-person option[value=\"{cid}\"]'],"
            f" ['relabel picker', '#relabel-person option[value=\"{cid}\"]'],"
            f" ['cluster picker', 'select.cluster-person option[value=\"{cid}\"]']]"
            ".filter(([, s]) => document.querySelector(s)).map(([n]) => n)")
        check(where == [], f"{child['name']} is gone from every view ({where})")
        browser.navigate(base + f"/?classroom=room-a&view=weeks&week-a={WEEK}&week-b=2024-02-26")
        browser.wait_for("document.body.dataset.readyWeeks", 90)
        dom = browser.evaluate("document.querySelector('main').innerHTML") or ""
        gone = not re.search(re.escape(cid) + r"(?![0-9])", dom) and not re.search(
            re.escape(child["name"]) + r"(?![0-9])", dom)
        check(gone,
              "gone from the over-time view too (RUBIGrams, changes, per-day chart)")
        summary = h.request(port, "GET", "/api/person-summary?" + urllib.parse.urlencode(
            {"person": cid}), headers=auth)
        check(summary.status == 404, f"rubid: the deleted child's page is NOT_FOUND ({summary})")
        other = h.request(port, "GET", "/api/thumbnail?sighting=s_1", headers={
            "Cookie": h.login(port, tokens["mr-b"])[1]})
        check(other.status in (403, 404) and "image" not in other.header("content-type"),
              f"mr-b (room-b) gets no room-a face ({other.status})")
        check(browser.evaluate("window.__csp") == [], "no Content-Security-Policy violation")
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
