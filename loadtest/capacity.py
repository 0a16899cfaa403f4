#!/usr/bin/python3
"""Capacity of one rubid on this machine, measured with rubi-loadgen.

Starts its own rubid (faces on, SQLite store in a temporary directory, a
simulated 20-object AOR model from rubi-sim, metrics on loopback) and runs, in
order, each part a series of rubi-loadgen runs against it:

  frames    camera streams at --fps frames/s each (StreamFrames, DROP_OLDEST),
            each a classroom scene of --faces-per-frame children (default 3)
            drifting smoothly, so rubid's face tracks follow them;
            1, 2, 3, ... streams until a run misses the goal: frame p99 <
            --frame-p99-ms with no frame dropped or failed; then the robots
            that fit (streams / --cameras) are run as robots with --cameras
            streams on one connection each, one robot fewer while that misses.
  episodes  AOR episode chains at --episode-rate calls/s each (StartEpisode,
            Observe until done, EndEpisode), doubling from --episodes-start,
            then bisecting between the last pass and the first miss; goal:
            Observe p99 < --observe-p99-ms with no error.
  overload  twice the frame capacity (camera streams), as AnalyzeFrame calls (so that shedding
            shows as a status: RESOURCE_EXHAUSTED once limits.frame_queue
            frames wait), then as streams (DROP_OLDEST replaces waiting
            frames); rubid's RSS is sampled throughout and it must answer a
            health check afterwards.
  soak      70% of the frame capacity (in camera streams)
            together with 10% of the episode capacity (the frames are what
            fills the cores; both at 70% would be 140% of one machine), for
            --soak-minutes consecutive one-minute runs against the same rubid:
            p99, errors, drops and RSS per minute.

rubid's resident set size (VmRSS) is sampled every 0.5 s for the whole run.
Everything lands in --out (results.json, one loadgen JSON per run, a
markdown summary, and PNG plots when matplotlib is installed). Usage:

  loadtest/capacity.py --build build --out /tmp/capacity            # ~25 min
  loadtest/capacity.py --build build --out /tmp/cap --quick         # ~3 min

Only loopback addresses are used. docs/capacity.md has the published figures.
"""

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time


def log(*args):
    print(time.strftime("%H:%M:%S"), *args, flush=True)


class Rss:
    """Samples a process's VmRSS (MiB) from /proc in a thread."""

    def __init__(self, pid, period=0.5):
        self.pid, self.period = pid, period
        self.samples = []  # (seconds since start, MiB, phase)
        self.phase = "start"
        self._stop = threading.Event()
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _read(self):
        try:
            with open(f"/proc/{self.pid}/status") as f:
                for line in f:
                    if line.startswith("VmRSS:"):
                        return int(line.split()[1]) / 1024.0
        except OSError:
            return None
        return None

    def _run(self):
        while not self._stop.wait(self.period):
            mib = self._read()
            if mib is not None:
                self.samples.append((time.monotonic() - self._t0, mib, self.phase))

    def max_in(self, phase):
        values = [m for _, m, p in self.samples if p == phase]
        return max(values) if values else None

    def stop(self):
        self._stop.set()
        self._thread.join()


def copy_binaries(build, tmp):
    """Copies the four tools into tmp, so a rebuild during the run cannot swap them."""
    bins = {}
    for name, sub in (("rubid", "server"), ("rubictl", "client"), ("rubi-loadgen", "loadtest"),
                      ("rubi-sim", "models")):
        src = os.path.join(build, sub, name)
        if not os.path.exists(src):
            sys.exit(f"{src} is missing: build it first (cmake --build {build})")
        bins[name] = shutil.copy2(src, os.path.join(tmp, name))
    return bins


class Rubid:
    def __init__(self, args, tmp):
        self.args, self.tmp = args, tmp
        port_file = os.path.join(tmp, "port")
        metrics_file = os.path.join(tmp, "metrics_port")
        model_dir = os.path.join(tmp, "models", "sim-toys")
        os.makedirs(os.path.dirname(model_dir))
        subprocess.run([args.bins["rubi-sim"], "--out-model", model_dir,
                        "--out-tracks", os.path.join(tmp, "tracks.csv"), "--objects", "20"],
                       check=True, stdout=subprocess.DEVNULL)
        cmd = [args.bins["rubid"], "--listen", "127.0.0.1:0",
               "--port-file", port_file, "--metrics-listen", "127.0.0.1:0",
               "--metrics-port-file", metrics_file, "--model-dir", model_dir,
               "--store", os.path.join(tmp, "rubi.db"), "--faces", "true",
               "--faceapi-dir", args.faceapi_dir, "--max-episodes", "100000",
               "--episodes-per-client", "0", "--log-level", "warn"]
        self.log = open(os.path.join(tmp, "rubid.log"), "w")
        self.proc = subprocess.Popen(cmd, stdout=self.log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                sys.exit(f"rubid exited with {self.proc.returncode}; see {self.log.name}")
            if os.path.exists(port_file) and os.path.exists(metrics_file):
                with open(port_file) as f, open(metrics_file) as g:
                    p, m = f.read().strip(), g.read().strip()
                if p and m:
                    self.target, self.metrics = f"127.0.0.1:{p}", f"127.0.0.1:{m}"
                    return
            time.sleep(0.1)
        sys.exit("rubid did not start within 60 s")

    def healthy(self):
        r = subprocess.run([self.args.bins["rubictl"], "--target",
                            self.target, "health"], capture_output=True, text=True, timeout=30)
        return self.proc.poll() is None and r.returncode == 0

    def stop(self):
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.log.close()


def kind(report, name):
    for k in report.get("kinds", []):
        if k["kind"] == name:
            return k
    return None


LOADGEN_MAX_EPISODES = 5000  # rubi-loadgen's limit per process (ValidateOptions, loadgen.cc)


def loadgen_cmd(args, rubid, out, name, extra, duration, seed=7):
    path = os.path.join(out, f"{name}.json")
    return path, [args.bins["rubi-loadgen"], "--target", rubid.target,
                  "--metrics", rubid.metrics, "--duration", duration, "--json", path,
                  "--dashboard-qps", "0", "--max-error-ratio", "1", "--seed", str(seed)] + extra


def loadgen_finish(out, name, path, cmd, proc):
    stdout, stderr = proc.communicate()
    with open(os.path.join(out, f"{name}.txt"), "w") as f:
        f.write(" ".join(cmd) + "\n\n" + stdout + stderr)
    if proc.returncode not in (0, 1) or not os.path.exists(path):
        sys.exit(f"rubi-loadgen failed ({proc.returncode}) in {name}: {stderr[-2000:]}")
    with open(path) as f:
        return json.load(f)


def loadgen(args, rubid, out, name, extra, duration):
    """One rubi-loadgen run; returns its JSON report."""
    path, cmd = loadgen_cmd(args, rubid, out, name, extra, duration)
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return loadgen_finish(out, name, path, cmd, proc)


def loadgen_episodes(args, rubid, out, name, n, duration):
    """n episode chains, from as many concurrent rubi-loadgen processes as its per-process
    limit needs. One process: its report. Several: per kind the counts summed and each latency
    percentile the largest of the processes' (an upper bound of the pooled percentile)."""
    parts = -(-n // LOADGEN_MAX_EPISODES)
    runs = []
    for i in range(parts):
        share = n // parts + (1 if i < n % parts else 0)
        part = name if parts == 1 else f"{name}-part{i + 1}"
        path, cmd = loadgen_cmd(args, rubid, out, part, episodes_extra(args, share), duration,
                                seed=7 + i)
        runs.append((part, path, cmd,
                     subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                      text=True)))
    reports = [loadgen_finish(out, part, path, cmd, proc) for part, path, cmd, proc in runs]
    if parts == 1:
        return reports[0]
    merged = {"kinds": [], "processes": parts}
    for k0 in reports[0]["kinds"]:
        ks = [kind(r, k0["kind"]) for r in reports if kind(r, k0["kind"])]
        errors = {}
        for k in ks:
            for code, count in k["errors"].items():
                errors[code] = errors.get(code, 0) + count
        merged["kinds"].append({
            "kind": k0["kind"], "errors": errors,
            **{f: sum(k[f] for k in ks) for f in ("sent", "ok", "dropped", "skipped")},
            "latency_ms": {q: max(k["latency_ms"][q] for k in ks) for q in k0["latency_ms"]}})
    return merged


def summarize(k):
    """The figures of one kind of a loadgen report (errors: by gRPC code name)."""
    return {"sent": k["sent"], "ok": k["ok"], "errors": sum(k["errors"].values()),
            "error_codes": k["errors"], "dropped": k["dropped"], "skipped": k["skipped"],
            "p50_ms": k["latency_ms"]["p50"], "p99_ms": k["latency_ms"]["p99"],
            "max_ms": k["latency_ms"]["max"]}


def frames_extra(args, robots, rpc="stream", cameras=None):
    cameras = args.cameras if cameras is None else cameras
    return ["--robots", str(robots), "--cameras", str(cameras), "--fps", str(args.fps),
            "--faces-per-frame", str(args.faces_per_frame), "--frames-rpc", rpc, "--episodes", "0"]


def episodes_extra(args, n):
    return ["--robots", "0", "--episodes", str(n), "--episode-rate", str(args.episode_rate)]


def frames_pass(args, s):
    return s["p99_ms"] < args.frame_p99_ms and s["dropped"] == 0 and s["errors"] == 0 and \
        s["ok"] > 0


def observe_pass(args, r):
    obs = summarize(kind(r, "Observe"))
    errs = sum(summarize(kind(r, k))["errors"] for k in ("StartEpisode", "Observe", "EndEpisode"))
    return obs["p99_ms"] < args.observe_p99_ms and errs == 0 and obs["ok"] > 0, obs


def loadavg():
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--build", default="build")
    ap.add_argument("--faceapi-dir", default="var/models/face-api")
    ap.add_argument("--out", required=True)
    ap.add_argument("--cameras", type=int, default=3)
    ap.add_argument("--fps", type=float, default=5)
    ap.add_argument("--faces-per-frame", type=int, default=3,
                    help="children in view: rubi-loadgen's classroom scenes (1: single images)")
    ap.add_argument("--frame-p99-ms", type=float, default=250)
    ap.add_argument("--episode-rate", type=float, default=2)
    ap.add_argument("--observe-p99-ms", type=float, default=20)
    ap.add_argument("--episodes-start", type=int, default=100)
    ap.add_argument("--episodes-max", type=int, default=20000)
    ap.add_argument("--step-seconds", default="20s")
    ap.add_argument("--soak-minutes", type=int, default=10)
    ap.add_argument("--quick", action="store_true",
                    help="10 s steps, 1-minute soak: checks the script, not the machine")
    args = ap.parse_args()
    if args.quick:
        args.step_seconds, args.soak_minutes = "10s", 1
    if not os.path.isdir(args.faceapi_dir):
        sys.exit(f"--faceapi-dir {args.faceapi_dir} is missing (scripts/fetch-face-models.sh)")
    os.makedirs(args.out, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix="rubi-capacity-")
    args.bins = copy_binaries(args.build, tmp)
    results = {"started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
               "loadavg_before": loadavg(), "cores": os.cpu_count(),
               "goal": {"cameras": args.cameras, "fps": args.fps,
                        "faces_per_frame": args.faces_per_frame,
                        "frame_p99_ms": args.frame_p99_ms, "episode_rate": args.episode_rate,
                        "observe_p99_ms": args.observe_p99_ms},
               "step": args.step_seconds}
    rubid = Rubid(args, tmp)
    rss = Rss(rubid.proc.pid)
    try:
        # Frames: 1, 2, 3, ... camera streams (each on its own connection),
        # then the robots that fit, confirmed as robots with --cameras each.
        rss.phase = "frames"
        results["frames"] = []
        max_streams = 0
        for streams in range(1, 200):
            r = loadgen(args, rubid, args.out, f"frames-{streams}",
                        frames_extra(args, streams, cameras=1), args.step_seconds)
            s = summarize(kind(r, "StreamFrames"))
            s["streams"] = streams
            s["passed"] = frames_pass(args, s)
            results["frames"].append(s)
            log(f"frames: {streams} camera streams: p99 {s['p99_ms']:.1f} ms, dropped "
                f"{s['dropped']}, errors {s['errors']} -> {'pass' if s['passed'] else 'miss'}")
            if not s["passed"]:
                break
            max_streams = streams
        results["max_streams"] = max_streams
        capacity_robots = max_streams // args.cameras
        results["robots_confirm"] = []
        while capacity_robots > 0:
            r = loadgen(args, rubid, args.out, f"robots-{capacity_robots}",
                        frames_extra(args, capacity_robots), args.step_seconds)
            s = summarize(kind(r, "StreamFrames"))
            s["robots"] = capacity_robots
            s["passed"] = frames_pass(args, s)
            results["robots_confirm"].append(s)
            log(f"robots: {capacity_robots} x {args.cameras} cameras: p99 {s['p99_ms']:.1f} ms, "
                f"dropped {s['dropped']} -> {'pass' if s['passed'] else 'miss'}")
            if s["passed"]:
                break
            capacity_robots -= 1
        results["capacity_robots"] = capacity_robots

        # Episodes: double, then bisect.
        rss.phase = "episodes"
        results["episodes"] = []
        passed, failed = 0, None
        n = args.episodes_start

        def try_episodes(n):
            r = loadgen_episodes(args, rubid, args.out, f"episodes-{n}", n, args.step_seconds)
            ok, obs = observe_pass(args, r)
            obs.update({"episodes": n, "passed": ok, "processes": r.get("processes", 1)})
            results["episodes"].append(obs)
            log(f"episodes: {n} at {args.episode_rate}/s ({obs['processes']} rubi-loadgen): "
                f"Observe p99 {obs['p99_ms']:.2f} ms, errors {obs['errors']} -> "
                f"{'pass' if ok else 'miss'}")
            return ok

        while n <= args.episodes_max:
            if try_episodes(n):
                passed, n = n, n * 2
            else:
                failed = n
                break
        if failed is not None:
            for _ in range(2 if args.quick else 3):
                mid = (passed + failed) // 2
                if mid <= passed or failed - passed <= max(10, passed // 20):
                    break
                if try_episodes(mid):
                    passed = mid
                else:
                    failed = mid
        results["capacity_episodes"] = passed
        results["episodes_missed_at"] = failed  # None: no step missed up to --episodes-max

        # Overload: twice the frame capacity in camera streams, unary then stream.
        over = max(2, 2 * max_streams)
        results["overload"] = {"streams": over}
        for rpc, name in (("unary", "AnalyzeFrame"), ("stream", "StreamFrames")):
            rss.phase = f"overload-{rpc}"
            r = loadgen(args, rubid, args.out, f"overload-{rpc}", frames_extra(args, over, rpc, cameras=1),
                        "60s" if not args.quick else "15s")
            s = summarize(kind(r, name))
            s["rss_max_mib"] = rss.max_in(rss.phase)
            s["server"] = r.get("server")
            results["overload"][rpc] = s
            log(f"overload ({rpc}, {over} camera streams): ok {s['ok']} of {s['sent']}, errors "
                f"{s['error_codes']}, dropped {s['dropped']}, p99 {s['p99_ms']:.0f} ms, RSS max "
                f"{s['rss_max_mib']:.0f} MiB")
        results["overload"]["healthy_after"] = rubid.healthy()
        log(f"overload: rubid healthy afterwards: {results['overload']['healthy_after']}")

        # Soak: 70% of the frames, 10% of the episodes, one-minute runs.
        soak_cameras = max(1, int(0.7 * max_streams))
        soak_episodes = max(1, int(0.1 * passed))
        results["soak"] = {"cameras": soak_cameras, "episodes": soak_episodes, "minutes": []}
        soak_traffic = ["--robots", str(soak_cameras), "--cameras", "1", "--fps", str(args.fps),
                        "--faces-per-frame", str(args.faces_per_frame),
                        "--episodes", str(soak_episodes), "--episode-rate", str(args.episode_rate)]
        for minute in range(args.soak_minutes):
            rss.phase = f"soak-{minute}"
            r = loadgen(args, rubid, args.out, f"soak-{minute}", soak_traffic, "60s")
            frames = summarize(kind(r, "StreamFrames"))
            obs = summarize(kind(r, "Observe"))
            errors = sum(summarize(kind(r, k))["errors"]
                         for k in ("StreamFrames", "StartEpisode", "Observe", "EndEpisode"))
            row = {"minute": minute + 1, "frame_p99_ms": frames["p99_ms"],
                   "frames_dropped": frames["dropped"], "observe_p99_ms": obs["p99_ms"],
                   "errors": errors, "rss_max_mib": rss.max_in(rss.phase)}
            results["soak"]["minutes"].append(row)
            log(f"soak minute {minute + 1}: frame p99 {row['frame_p99_ms']:.0f} ms, Observe p99 "
                f"{row['observe_p99_ms']:.2f} ms, errors {errors}, dropped "
                f"{row['frames_dropped']}, RSS {row['rss_max_mib']:.0f} MiB")
        results["soak"]["healthy_after"] = rubid.healthy()
    finally:
        rss.stop()
        rubid.stop()
        results["loadavg_after"] = loadavg()
        results["rss_samples"] = rss.samples
        with open(os.path.join(args.out, "results.json"), "w") as f:
            json.dump(results, f, indent=1)
        shutil.rmtree(tmp, ignore_errors=True)
    write_summary(args, results)
    plot(args, results)
    log(f"wrote {args.out}/results.json and summary.md")


def write_summary(args, res):
    lines = [f"Run {res['started']}, {res['cores']} cores, load average before {res['loadavg_before']}"
             f", after {res['loadavg_after']}; {res['step']} per step.", "",
             f"**Frames**: at most **{res['max_streams']}** camera streams at {args.fps:g} frames/s "
             f"with {args.faces_per_frame} face(s) in view "
             f"(frame p99 < {args.frame_p99_ms:g} ms, nothing dropped or failed), so "
             f"**{res['capacity_robots']}** robots with {args.cameras} cameras each", "",
             "| camera streams | frames/s | sent | ok | dropped | errors | p50 ms | p99 ms | max ms | goal |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for s in res["frames"]:
        lines.append(f"| {s['streams']} | {s['streams'] * args.fps:g} | {s['sent']} | "
                     f"{s['ok']} | {s['dropped']} | {s['errors']} | {s['p50_ms']:.1f} | "
                     f"{s['p99_ms']:.1f} | {s['max_ms']:.1f} | {'pass' if s['passed'] else 'miss'} |")
    for s in res["robots_confirm"]:
        lines.append(f"| {s['robots']} robots x {args.cameras} | "
                     f"{s['robots'] * args.cameras * args.fps:g} | {s['sent']} | {s['ok']} | "
                     f"{s['dropped']} | {s['errors']} | {s['p50_ms']:.1f} | {s['p99_ms']:.1f} | "
                     f"{s['max_ms']:.1f} | {'pass' if s['passed'] else 'miss'} |")
    bound = "" if res.get("episodes_missed_at") else " at least (no step missed up to --episodes-max)"
    lines += ["", f"**AOR episodes** ({args.episode_rate:g} calls/s each): capacity{bound} "
              f"**{res['capacity_episodes']}** (Observe p99 < {args.observe_p99_ms:g} ms, no error)",
              "", "| episodes | rubi-loadgen processes | Observe sent | errors | p50 ms | p99 ms | "
              "max ms | goal |", "|---|---|---|---|---|---|---|---|"]
    for s in sorted(res["episodes"], key=lambda s: s["episodes"]):
        lines.append(f"| {s['episodes']} | {s.get('processes', 1)} | {s['sent']} | {s['errors']} | "
                     f"{s['p50_ms']:.2f} | {s['p99_ms']:.2f} | {s['max_ms']:.1f} | "
                     f"{'pass' if s['passed'] else 'miss'} |")
    if any(s.get("processes", 1) > 1 for s in res["episodes"]):
        lines += ["", f"(Above {LOADGEN_MAX_EPISODES} episodes the chains come from several "
                  "concurrent rubi-loadgen processes; p50/p99/max are the largest of theirs.)"]
    o = res["overload"]
    lines += ["", f"**Overload** ({o['streams']} camera streams, 2x capacity), rubid healthy afterwards: "
              f"{o['healthy_after']}", "",
              "| frames as | sent | ok | errors by code | dropped | p99 ms | RSS max MiB |",
              "|---|---|---|---|---|---|---|"]
    for rpc in ("unary", "stream"):
        s = o[rpc]
        lines.append(f"| {rpc} | {s['sent']} | {s['ok']} | {json.dumps(s['error_codes'])} | "
                     f"{s['dropped']} | {s['p99_ms']:.0f} | {s['rss_max_mib']:.0f} |")
    so = res["soak"]
    lines += ["", f"**Soak** ({so['cameras']} camera streams at {args.fps:g} frames/s, 70% of "
              f"the frame capacity, and {so['episodes']} episodes), rubid "
              f"healthy afterwards: {so['healthy_after']}", "",
              "| minute | frame p99 ms | dropped | Observe p99 ms | errors | RSS max MiB |",
              "|---|---|---|---|---|---|"]
    for m in so["minutes"]:
        lines.append(f"| {m['minute']} | {m['frame_p99_ms']:.0f} | {m['frames_dropped']} | "
                     f"{m['observe_p99_ms']:.2f} | {m['errors']} | {m['rss_max_mib']:.0f} |")
    if so["minutes"]:
        first, last = so["minutes"][0], so["minutes"][-1]
        lines += ["", f"RSS max in the first soak minute {first['rss_max_mib']:.0f} MiB, in the "
                  f"last {last['rss_max_mib']:.0f} MiB; errors in the first {first['errors']}, in "
                  f"the last {last['errors']}."]
    with open(os.path.join(args.out, "summary.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


def plot(args, res):
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        log("matplotlib not installed (apt-get install python3-matplotlib): no plots")
        return
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    f = res["frames"]
    axes[0].plot([s["streams"] for s in f], [s["p99_ms"] for s in f], "o-", label="p99")
    axes[0].plot([s["streams"] for s in f], [s["p50_ms"] for s in f], "s--", label="p50")
    axes[0].axhline(args.frame_p99_ms, color="red", lw=0.8, label="goal")
    axes[0].set(xlabel=f"camera streams ({args.fps:g} frames/s each)",
                ylabel="frame latency (ms)", yscale="log", title="Frames")
    axes[0].legend()
    e = sorted(res["episodes"], key=lambda s: s["episodes"])
    axes[1].plot([s["episodes"] for s in e], [s["p99_ms"] for s in e], "o-", label="p99")
    axes[1].plot([s["episodes"] for s in e], [s["p50_ms"] for s in e], "s--", label="p50")
    axes[1].axhline(args.observe_p99_ms, color="red", lw=0.8, label="goal")
    axes[1].set(xlabel=f"AOR episodes ({args.episode_rate:g} calls/s each)",
                ylabel="Observe latency (ms)", xscale="log", yscale="log", title="Episodes")
    axes[1].legend()
    t = [s[0] / 60 for s in res["rss_samples"]]
    axes[2].plot(t, [s[1] for s in res["rss_samples"]], lw=0.8)
    for phase, color in (("overload", "orange"), ("soak", "green")):
        ts = [s[0] / 60 for s in res["rss_samples"] if s[2].startswith(phase)]
        if ts:
            axes[2].axvspan(min(ts), max(ts), color=color, alpha=0.15, label=phase)
    axes[2].set(xlabel="minutes since rubid started", ylabel="rubid RSS (MiB)", title="Memory")
    axes[2].set_ylim(bottom=0)
    axes[2].legend()
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, "capacity.png"), dpi=90)
    log(f"wrote {args.out}/capacity.png")


if __name__ == "__main__":
    main()
