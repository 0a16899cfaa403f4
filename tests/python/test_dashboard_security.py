#!/usr/bin/python3
"""rubi-dashboard attacked over HTTP (Python's http.client), against a real rubid.

Starts rubid with a credentials file (tests/browser/dashboard_harness.py: two
scoped teachers, a robot, an admin) and rubi-dashboard processes, then checks
what an attacker on the machine or the LAN, or a hostile web page in the
teacher's browser, would try (docs/dashboard.md, "Security model"):
  - no session -> 401 on every /api/ endpoint (and a forged cookie is no session);
  - a Host header not in the allow-list (DNS rebinding) -> 421, even with a
    valid session cookie; no Host -> 421;
  - a cross-site form/text/plain POST -> 415, a foreign Origin -> 403;
  - a POST without (or with a wrong) X-CSRF-Token -> 403; a request hidden
    in a refused POST's body is not run;
  - sign-in: an unknown token -> 401, a robot's token -> 403, a teacher's
    token -> a 64-hex session cookie with HttpOnly, SameSite=Strict, Path=/
    (no Secure over HTTP); a new session id on every sign-in;
  - logout needs the CSRF token and kills the session (old cookie -> 401);
  - an idle session ends (--session-idle-timeout 2);
  - bodies above 256 KiB -> 413; security headers on every response;
  - teacher A asking for classroom B -> 403 from rubid's scope check;
  - --listen 0.0.0.0 without TLS -> exit 1 naming --https-cert;
  - HTTPS with a `rubictl tls` certificate: works, the cookie is
    __Host-rubi_session with Secure; 0.0.0.0 with TLS starts and warns;
  - --users-file: `rubi-dashboard user-entry` stores PBKDF2-HMAC-SHA256 (checked
    against Python's hashlib), a password sign-in forwards the teacher's own
    token (still scoped), wrong password = unknown user, 5 failures lock a name.
Environment: RUBID, RUBICTL, RUBI_DASHBOARD (ctest sets them).
"""
import hashlib
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                "browser"))
import dashboard_harness as h  # noqa: E402

JSON = {"Content-Type": "application/json"}
READS = ["/api/session", "/api/activities?classroom=room-a", "/api/rubigram?classroom=room-a",
         "/api/preferences?classroom=room-a",
         "/api/timeline?classroom=room-a&activity=Bus%20Song"]
POSTS = ["/api/compare", "/api/logout"]
COMPARE = json.dumps({"classroom": "room-a", "judges": [
    {"judge": "T1", "ranks": {"Bus Song": 1, "Animals": 2, "Photos": 3}}]})


def main():
    for var in ("RUBID", "RUBICTL", "RUBI_DASHBOARD"):
        if not os.environ.get(var):
            raise SystemExit(f"set {var} (ctest does)")
    tmp = tempfile.mkdtemp(prefix="rubi_dash_sec_")
    procs, failures = [], []
    completed = False

    def check(cond, msg):
        print(("ok   " if cond else "FAIL ") + msg)
        if not cond:
            failures.append(msg)

    def headers_ok(r, what):
        csp = r.header("Content-Security-Policy")
        check(r.header("Cache-Control") == "no-store"
              and r.header("X-Content-Type-Options") == "nosniff"
              and r.header("X-Frame-Options") == "DENY"
              and "default-src 'self'" in csp and "frame-ancestors 'none'" in csp
              and "unsafe-inline" not in csp,
              f"security headers on {what} ({r.status}: {r.headers})")

    try:
        tokens, _ = h.write_credentials(tmp)
        target = h.start_rubid(tmp, procs)
        port = h.start_dashboard(tmp, procs, target)

        # --- no session ---
        for path in READS:
            r = h.request(port, "GET", path)
            check(r.status == 401 and r.json().get("code") == "UNAUTHENTICATED",
                  f"GET {path} without a session -> 401 ({r})")
        for path in POSTS:
            r = h.request(port, "POST", path, COMPARE, JSON)
            check(r.status == 401, f"POST {path} without a session -> 401 ({r})")
        forged = "rubi_session=" + "ab" * 32
        r = h.request(port, "GET", "/api/session", headers={"Cookie": forged})
        check(r.status == 401, f"a forged session cookie -> 401 ({r})")
        headers_ok(r, "a 401")
        r = h.request(port, "GET", "/")
        check(r.status == 200 and 'data-view="login"' in r.body and "csrf" not in r.body.lower(),
              f"GET / without a session is the sign-in view ({r})")
        headers_ok(r, "the sign-in page")

        # --- sign-in ---
        r, cookie, csrf = h.login(port, "f" * 64)
        check(r.status == 401 and cookie is None, f"an unknown token -> 401, no cookie ({r})")
        r, cookie, csrf = h.login(port, tokens["rubi-1"])
        check(r.status == 403 and cookie is None and "robot" in r.body,
              f"a robot's token -> 403, no cookie ({r})")
        r = h.request(port, "POST", "/api/login", "token=" + tokens["ms-a"],
                      {"Content-Type": "application/x-www-form-urlencoded"})
        check(r.status == 415 and not r.set_cookies, f"a form-encoded sign-in -> 415 ({r})")
        r = h.request(port, "POST", "/api/login", json.dumps({"token": tokens["ms-a"]}),
                      {"Content-Type": "application/json", "Origin": "http://evil.example"})
        check(r.status == 403 and not r.set_cookies, f"a cross-site sign-in -> 403 ({r})")
        r, cookie, csrf = h.login(port, tokens["ms-a"])
        check(r.status == 200 and cookie and csrf, f"teacher ms-a signs in ({r})")
        set_cookie = r.set_cookies[0] if r.set_cookies else ""
        attrs = [a.strip() for a in set_cookie.split(";")[1:]]
        check(re.fullmatch(r"rubi_session=[0-9a-f]{64}", cookie or "") is not None,
              f"the session id is 32 random bytes as hex ({cookie})")
        check("HttpOnly" in attrs and "SameSite=Strict" in attrs and "Path=/" in attrs
              and "Secure" not in attrs, f"cookie HttpOnly, SameSite=Strict, Path=/ ({set_cookie})")
        check(tokens["ms-a"] not in r.body and re.fullmatch(r"[0-9a-f]{64}", csrf or ""),
              "the sign-in answer has a CSRF token and not the rubid token")
        ok_headers = {"Cookie": cookie}
        r = h.request(port, "GET", "/api/session", headers=ok_headers)
        check(r.status == 200 and r.json().get("csrf_token") == csrf,
              f"GET /api/session returns the session's CSRF token ({r})")
        headers_ok(r, "a 200")
        r = h.request(port, "GET", "/", headers=ok_headers)
        check('data-view="dashboard"' in r.body, "GET / with a session is the dashboard")

        # --- Host / Origin ---
        for host in ["evil.example", f"evil.example:{port}", f"127.0.0.2:{port}",
                     f"127.0.0.1:{port + 1 if port < 65535 else 1}"]:
            r = h.request(port, "GET", "/api/session", headers=ok_headers, host=host)
            check(r.status == 421 and "Host" in r.json().get("error", ""),
                  f"Host {host} -> 421 even with a session ({r})")
        headers_ok(r, "a 421")
        with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
            s.sendall((f"GET /api/session HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
                       f"Host: evil.example\r\nCookie: {cookie}\r\nConnection: close\r\n\r\n"
                       ).encode())
            answer = s.makefile("rb").readline()
        check(b" 421 " in answer, f"two Host headers -> 421 ({answer!r})")
        r = h.request(port, "GET", "/api/session", headers={"Cookie": cookie, "Host": None})
        check(r.status == 421, f"no Host header -> 421 ({r})")
        r = h.request(port, "GET", "/api/session", headers=ok_headers, host=f"localhost:{port}")
        check(r.status == 200, f"Host localhost:{port} is allowed by default ({r})")
        for origin in ["http://evil.example", f"http://evil.example:{port}", "null",
                       f"https://127.0.0.1:{port}", f"http://127.0.0.1:{port}.evil.example"]:
            r = h.request(port, "GET", "/api/session", headers={**ok_headers, "Origin": origin})
            check(r.status == 403, f"Origin {origin} -> 403 ({r})")
        r = h.request(port, "GET", "/api/session",
                      headers={**ok_headers, "Origin": f"http://127.0.0.1:{port}"})
        check(r.status == 200, f"our own Origin passes ({r})")

        # --- cross-site POSTs, CSRF ---
        for ctype in ["text/plain", "application/x-www-form-urlencoded", "multipart/form-data",
                      None]:
            r = h.request(port, "POST", "/api/compare", COMPARE,
                          {"Cookie": cookie, "X-CSRF-Token": csrf, "Content-Type": ctype})
            check(r.status == 415, f"POST /api/compare as {ctype} -> 415 ({r})")
        r = h.request(port, "POST", "/api/compare", COMPARE,
                      {"Cookie": cookie, "Content-Type": "text/plain",
                       "Origin": "http://evil.example"})
        check(r.status in (403, 415), f"a cross-site text/plain POST is refused ({r})")
        r = h.request(port, "POST", "/api/compare", COMPARE, {**JSON, **ok_headers})
        check(r.status == 403 and "CSRF" in r.body, f"POST without X-CSRF-Token -> 403 ({r})")
        r = h.request(port, "POST", "/api/compare", COMPARE,
                      {**JSON, **ok_headers, "X-CSRF-Token": "0" * 64})
        check(r.status == 403, f"POST with a wrong X-CSRF-Token -> 403 ({r})")
        r = h.request(port, "POST", "/api/compare", "{not json",
                      {**JSON, **ok_headers, "X-CSRF-Token": csrf})
        check(r.status == 400, f"with the CSRF token the request reaches the API: 400 ({r})")
        r = h.request(port, "POST", "/api/compare", "[" + "1," * 150000 + "1]",
                      {**JSON, **ok_headers, "X-CSRF-Token": csrf})
        check(r.status == 413, f"a 300 KB body -> 413 ({r})")
        headers_ok(r, "a 413")
        # A refused POST's unread body must not run as a request of its own.
        inner = (f"POST /api/logout HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nCookie: {cookie}\r\n"
                 f"Content-Type: application/json\r\nX-CSRF-Token: {csrf}\r\n"
                 "Content-Length: 2\r\n\r\n{}")
        raw = (f"POST /api/compare HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
               f"Content-Type: text/plain\r\nContent-Length: {len(inner)}\r\n\r\n{inner}")
        answers = b""
        with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
            s.sendall(raw.encode())
            try:
                while chunk := s.recv(65536):
                    answers += chunk
            except socket.timeout:
                pass
        r = h.request(port, "GET", "/api/session", headers=ok_headers)
        check(answers.count(b"HTTP/1.1 ") == 1 and b" 415 " in answers and r.status == 200,
              f"a smuggled logout in a refused body is not run ({answers.count(b'HTTP/1.1 ')} "
              f"answers; the session answers {r.status})")
        r = h.request(port, "DELETE", "/api/session", headers=ok_headers)
        check(r.status == 405, f"DELETE -> 405 ({r})")
        r = h.request(port, "GET", "/api/nothing", headers=ok_headers)
        headers_ok(r, "a 404")

        # --- scope (enforced by rubid with the teacher's own token) ---
        r = h.request(port, "GET", "/api/rubigram?classroom=room-b", headers=ok_headers)
        check(r.status == 403 and r.json().get("code") == "PERMISSION_DENIED",
              f"teacher ms-a asking for room-b -> 403 ({r})")
        r = h.request(port, "GET", "/api/rubigram?classroom=room-a", headers=ok_headers)
        check(r.status in (200, 404), f"teacher ms-a asking for room-a is not refused ({r})")

        # --- a new session id on every sign-in; logout ---
        r, cookie2, csrf2 = h.login(port, tokens["ms-a"])
        check(cookie2 and cookie2 != cookie and csrf2 != csrf,
              "signing in again issues a new session id and CSRF token")
        r = h.request(port, "POST", "/api/logout", "{}", {**JSON, "Cookie": cookie2})
        check(r.status == 403, f"logout without the CSRF token -> 403 ({r})")
        r = h.request(port, "POST", "/api/logout", "{}",
                      {**JSON, "Cookie": cookie2, "X-CSRF-Token": csrf})
        check(r.status == 403, f"logout with another session's CSRF token -> 403 ({r})")
        r = h.request(port, "POST", "/api/logout", "{}",
                      {**JSON, "Cookie": cookie2, "X-CSRF-Token": csrf2})
        check(r.status == 200 and any("Max-Age=0" in c for c in r.set_cookies),
              f"logout -> 200 and the cookie is cleared ({r} {r.set_cookies})")
        for path in READS:
            r = h.request(port, "GET", path, headers={"Cookie": cookie2})
            check(r.status == 401, f"after logout the old cookie -> 401 on {path} ({r})")
        r = h.request(port, "GET", "/api/session", headers=ok_headers)
        check(r.status == 200, f"the other session of ms-a is still live ({r})")

        # --- idle timeout ---
        iport = h.start_dashboard(tmp, procs, target, ["--session-idle-timeout", "2"], "idle")
        r, icookie, _ = h.login(iport, tokens["mr-b"])
        check(r.status == 200 and r.json().get("idle_timeout_seconds") == 2,
              f"mr-b signs in on a dashboard with a 2 s idle timeout ({r})")
        r = h.request(iport, "GET", "/api/session", headers={"Cookie": icookie})
        check(r.status == 200, f"used within 2 s: live ({r})")
        time.sleep(3)
        r = h.request(iport, "GET", "/api/session", headers={"Cookie": icookie})
        check(r.status == 401, f"idle for 3 s: ended -> 401 ({r})")

        # --- username/password sign-in (--users-file) ---
        r = h.request(port, "POST", "/api/login",
                      json.dumps({"username": "ms-a", "password": "x" * 16}), JSON)
        check(r.status == 400, f"without --users-file a password sign-in -> 400 ({r})")
        passwords = {"ms-a": "correct horse battery a", "mr-b": "correct horse battery b"}
        entries = []
        for name, pw in passwords.items():
            out = subprocess.run([os.environ["RUBI_DASHBOARD"], "user-entry", "--name", name,
                                  "--token-file", name + ".token"], input=pw + "\n",
                                 capture_output=True, text=True, cwd=tmp, timeout=60)
            check(out.returncode == 0, f"user-entry for {name} ({out.stderr.strip()})")
            entries.append(json.loads(out.stdout))
        scheme, iters, salt, key = entries[0]["password"].split("$")
        check(scheme == "pbkdf2-sha256" and int(iters) >= 100000 and len(salt) == 32
              and hashlib.pbkdf2_hmac("sha256", passwords["ms-a"].encode(), bytes.fromhex(salt),
                                      int(iters)).hex() == key,
              f"the stored password is PBKDF2-HMAC-SHA256 with {iters} iterations and a salt")
        users_text = json.dumps({"users": entries})
        check(not any(pw in users_text for pw in passwords.values())
              and not any(t in users_text for t in tokens.values()),
              "the users file holds neither a password nor a token")
        with open(os.path.join(tmp, "users.json"), "w") as f:
            f.write(users_text)
        uport = h.start_dashboard(tmp, procs, target,
                                  ["--users-file", os.path.join(tmp, "users.json")], "users")
        r = h.request(uport, "GET", "/")
        check('data-password="on"' in r.body, "the sign-in view offers the password form")

        def pw_login(name, pw):
            return h.request(uport, "POST", "/api/login",
                             json.dumps({"username": name, "password": pw}), JSON)

        r = pw_login("ms-a", passwords["ms-a"])
        pcookie = r.set_cookies[0].split(";", 1)[0] if r.set_cookies else ""
        check(r.status == 200 and r.json().get("user") == "ms-a" and pcookie,
              f"ms-a signs in with her password ({r})")
        r = h.request(uport, "GET", "/api/rubigram?classroom=room-b", headers={"Cookie": pcookie})
        check(r.status == 403, f"after a password sign-in rubid still scopes ms-a: room-b -> 403 "
              f"({r})")
        wrong, unknown = pw_login("ms-a", "wrong password!!"), pw_login("nobody", "whatever123!")
        check(wrong.status == 401 and unknown.status == 401
              and wrong.json().get("error") == unknown.json().get("error"),
              f"a wrong password and an unknown user: the same 401 ({wrong}; {unknown})")
        guesses = [pw_login("mr-b", "guess guess guess").status for _ in range(5)]
        check(guesses == [401] * 5, f"5 wrong guesses for mr-b -> 401 each ({guesses})")
        r = pw_login("mr-b", passwords["mr-b"])
        check(r.status == 429 and not r.set_cookies,
              f"after 5 failed guesses the name is locked, even for the right password ({r})")

        # --- listening beyond loopback ---
        r = subprocess.run([os.environ["RUBI_DASHBOARD"], "--listen", "0.0.0.0:0",
                            "--target", target], capture_output=True, text=True, timeout=30)
        check(r.returncode == 1 and "--https-cert" in r.stderr and "loopback" in r.stderr,
              f"--listen 0.0.0.0 without TLS -> exit 1 naming --https-cert ({r.returncode}: "
              f"{r.stderr.strip()[:300]})")

        # --- HTTPS ---
        p = lambda name: os.path.join(tmp, name)  # noqa: E731
        for args in (["tls", "new-ca", "--out-cert", p("ca.crt"), "--out-key", p("ca.key")],
                     ["tls", "new-server", "--ca-cert", p("ca.crt"), "--ca-key", p("ca.key"),
                      "--host", "127.0.0.1", "--host", "localhost", "--out-cert", p("dash.crt"),
                      "--out-key", p("dash.key")]):
            out = subprocess.run([os.environ["RUBICTL"], *args], capture_output=True, text=True)
            if out.returncode != 0:
                raise SystemExit(f"rubictl {' '.join(args)}: {out.stdout}{out.stderr}")
        https = ["--https-cert", p("dash.crt"), "--https-key", p("dash.key")]
        sport = h.start_dashboard(tmp, procs, target, https, "https")
        r, scookie, scsrf = h.login(sport, tokens["ms-a"], https_ca=p("ca.crt"))
        set_cookie = r.set_cookies[0] if r.set_cookies else ""
        attrs = [a.strip() for a in set_cookie.split(";")[1:]]
        check(r.status == 200 and (scookie or "").startswith("__Host-rubi_session=")
              and "Secure" in attrs and "HttpOnly" in attrs and "SameSite=Strict" in attrs,
              f"HTTPS sign-in: __Host- cookie with Secure, HttpOnly, SameSite=Strict ({set_cookie})")
        r = h.request(sport, "GET", "/api/session", headers={"Cookie": scookie},
                      https_ca=p("ca.crt"))
        check(r.status == 200 and r.json().get("csrf_token") == scsrf,
              f"HTTPS: the session works ({r})")
        r = h.request(sport, "GET", "/api/session", https_ca=p("ca.crt"),
                      headers={"Cookie": scookie, "Origin": f"http://127.0.0.1:{sport}"})
        check(r.status == 403, f"HTTPS: an http:// Origin -> 403 ({r})")
        try:
            r = h.request(sport, "GET", "/healthz")
            plain = r.status
        except Exception as e:  # noqa: BLE001  (any failure is the expected outcome)
            plain = type(e).__name__
        check(plain != 200, f"plain HTTP to the HTTPS port does not work ({plain})")

        wport = h.start_dashboard(tmp, procs, target, ["--listen", "0.0.0.0:0", *https], "wide")
        r = h.request(wport, "GET", "/healthz", https_ca=p("ca.crt"))
        with open(p("wide.log")) as f:
            log = f.read()
        check(r.status == 200 and "WARNING" in log and "network" in log,
              f"--listen 0.0.0.0 with TLS starts and warns ({r}; {log.strip()[-300:]})")
        completed = True
    finally:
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
