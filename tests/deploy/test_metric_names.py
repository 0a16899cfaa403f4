#!/usr/bin/python3
"""The alert rules and Grafana dashboards name only series rubid exports.

Starts $RUBID on 127.0.0.1:0 with metrics on 127.0.0.1:0 and an in-memory
store, makes a few calls (grpc.health.v1.Health/Check, GetModelInfo, calls
that end with an error code), scrapes /metrics, and checks every PromQL
expression

- in the Prometheus rule files under deploy/ (YAML with top-level `groups:`,
  deploy/prometheus/rubi-alerts.yml) and
- in every Grafana dashboard JSON under deploy/ (every "expr" in its panels,
  deploy/docker/grafana/dashboards/rubid.json):

each rubi_ series name must be a sample name in the scrape (so a histogram is
named with _bucket, _sum or _count, as PromQL needs), each label matcher on it
must name a label that series has and, for literal values (`=`, `!=`, and
`=~`/`!~` with a plain a|b|c alternation), values it takes; each label in a
`by (...)` clause must be a label of a rubi_ series of that expression. The
target labels Prometheus adds (job, instance) are not checked. A rule or panel
that names a series rubid does not export fails this test; so does a file
whose expressions cannot be found or name no rubi_ series at all (other
names, e.g. Prometheus's own `up`, are left alone).

Calls are made with grpcio (Debian's python3-grpcio) on raw bytes, so no
stubs are generated. Label `deploy`; docs/operations.md.

Run: RUBID=build/server/rubid /usr/bin/python3 tests/deploy/test_metric_names.py
"""
import json
import os
import re
import subprocess
import sys
import tempfile
import time
import unittest
import urllib.request

REPO = os.environ.get("RUBI_REPO") or os.path.abspath(
    os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
DEPLOY = os.path.join(REPO, "deploy")
# Labels Prometheus attaches at scrape time, absent from rubid's own output.
TARGET_LABELS = {"job", "instance"}


# ---- the exposition format ----

SAMPLE = re.compile(r"^([a-zA-Z_:][a-zA-Z0-9_:]*)(\{(.*)\})?\s+(\S+)")
LABEL_PAIR = re.compile(r'([a-zA-Z_][a-zA-Z0-9_]*)="((?:[^"\\]|\\.)*)"')


def parse_scrape(text):
    """{sample name: [({label: value}, float value), ...]} of a text exposition."""
    samples = {}
    for line in text.splitlines():
        if not line or line.startswith("#"):
            continue
        m = SAMPLE.match(line)
        if not m:
            raise ValueError("unparsable /metrics line: %r" % line)
        labels = dict(LABEL_PAIR.findall(m.group(3) or ""))
        samples.setdefault(m.group(1), []).append((labels, float(m.group(4))))
    return samples


# ---- finding expressions ----

def rule_exprs(path):
    """Every `expr:` of a Prometheus rule file, inline or a block scalar (| or >).

    A small reader for the YAML rule files use, not a YAML parser: it checks
    that it found one expression per `- alert:` / `- record:` entry.
    """
    with open(path) as f:
        lines = f.read().split("\n")
    exprs = []
    key = re.compile(r"^(\s*)(?:-\s+)?expr:\s*(.*?)\s*$")
    i = 0
    while i < len(lines):
        m = key.match(lines[i])
        i += 1
        if not m:
            continue
        indent, value = len(m.group(1)), m.group(2)
        if value[:1] in ("|", ">"):
            body = []
            while i < len(lines) and (not lines[i].strip() or
                                      len(lines[i]) - len(lines[i].lstrip()) > indent):
                body.append(lines[i].strip())
                i += 1
            exprs.append(" ".join(body).strip())
        else:
            if len(value) >= 2 and value[0] == value[-1] and value[0] in "'\"":
                value = value[1:-1]
            exprs.append(value)
    entries = sum(1 for line in lines if re.match(r"^\s*-\s+(alert|record):", line))
    if entries != len(exprs):
        raise ValueError("%s: %d rules but %d expressions read" % (path, entries, len(exprs)))
    return exprs


def dashboard_exprs(path):
    """Every "expr" string anywhere in a Grafana dashboard (panels, rows, targets)."""
    with open(path) as f:
        doc = json.load(f)
    found = []

    def walk(node):
        if isinstance(node, dict):
            for k, v in node.items():
                if k == "expr" and isinstance(v, str):
                    found.append(v)
                else:
                    walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)

    walk(doc)
    return found


def deploy_files():
    """(rule files, dashboard files) under deploy/."""
    rules, dashboards = [], []
    for root, _, names in os.walk(DEPLOY):
        for name in sorted(names):
            path = os.path.join(root, name)
            if name.endswith((".yml", ".yaml")):
                with open(path) as f:
                    if any(line.startswith("groups:") for line in f):
                        rules.append(path)
            elif name.endswith(".json"):
                with open(path) as f:
                    try:
                        doc = json.load(f)
                    except ValueError:
                        continue
                if isinstance(doc, dict) and "panels" in doc:
                    dashboards.append(path)
    return sorted(rules), sorted(dashboards)


# ---- checking an expression against a scrape ----

SERIES = re.compile(r"\b(rubi_[a-zA-Z0-9_]*)\s*(\{[^}]*\})?")
MATCHER = re.compile(r'([a-zA-Z_][a-zA-Z0-9_]*)\s*(=~|!~|!=|=)\s*"((?:[^"\\]|\\.)*)"')
BY = re.compile(r"\b(?:by|without)\s*\(([^)]*)\)")
LITERAL_ALTERNATION = re.compile(r"^[A-Za-z0-9_.+-]+(\|[A-Za-z0-9_.+-]+)*$")


def strip_strings(expr):
    """The expression with "..." literals emptied, so names inside them do not count."""
    return re.sub(r'"(?:[^"\\]|\\.)*"', '""', expr)


def check_expr(expr, samples):
    """Problems (strings) with one PromQL expression against parsed samples."""
    problems = []
    names = []
    for m in SERIES.finditer(expr):
        name, selector = m.group(1), m.group(2) or ""
        if name not in strip_strings(expr):
            continue  # inside a string literal
        names.append(name)
        if name not in samples:
            problems.append("%s: no such series in rubid's /metrics" % name)
            continue
        values = {}
        for labels, _ in samples[name]:
            for k, v in labels.items():
                values.setdefault(k, set()).add(v)
        for label, op, value in MATCHER.findall(selector):
            if label in TARGET_LABELS or label == "le":
                continue
            if label not in values:
                problems.append("%s has no label %r (it has %s)" %
                                (name, label, sorted(values) or "none"))
                continue
            if op in ("=", "!="):
                wanted = [value]
            elif LITERAL_ALTERNATION.match(value):
                wanted = value.split("|")
            else:
                wanted = []  # a real regular expression: only the label is checked
            for v in wanted:
                if v not in values[label]:
                    problems.append("%s{%s%s\"%s\"}: rubid exports no %s=%r (it has %s)" %
                                    (name, label, op, value, label, v,
                                     ", ".join(sorted(values[label]))))
    if not names:
        return problems  # e.g. up{job="rubid"}: Prometheus's own series
    have = set()
    for name in names:
        for labels, _ in samples.get(name, []):
            have.update(labels)
    for m in BY.finditer(strip_strings(expr)):
        for label in (s.strip() for s in m.group(1).split(",")):
            if label and label not in TARGET_LABELS and label != "le" and label not in have:
                problems.append("by/without (%s): no rubi_ series of this expression has "
                                "label %r" % (m.group(1).strip(), label))
    return problems


# ---- a real rubid ----

def start_rubid(tmp, timeout=30):
    """$RUBID with gRPC and metrics on 127.0.0.1:0; returns (process, log, port, metrics port)."""
    port_file = os.path.join(tmp, "port")
    metrics_port_file = os.path.join(tmp, "metrics_port")
    log = open(os.path.join(tmp, "rubid.log"), "w+")
    # cwd is the empty temporary folder, so the relative default model folders
    # (var/models/...) hold nothing and rubid starts in a second.
    proc = subprocess.Popen(
        [os.environ["RUBID"], "--listen", "127.0.0.1:0", "--port-file", port_file,
         "--metrics-listen", "127.0.0.1:0", "--metrics-port-file", metrics_port_file,
         "--store", ":memory:"],
        cwd=tmp, stdout=log, stderr=subprocess.STDOUT)
    deadline = time.time() + timeout
    while time.time() < deadline:
        if proc.poll() is not None:
            log.seek(0)
            raise RuntimeError("rubid exited with %d:\n%s" % (proc.returncode, log.read()))
        try:
            with open(port_file) as f:
                port = int(f.read().strip())
            with open(metrics_port_file) as f:
                metrics_port = int(f.read().strip())
            return proc, log, port, metrics_port
        except (OSError, ValueError):
            time.sleep(0.05)
    proc.kill()
    log.seek(0)
    raise RuntimeError("rubid wrote no port files in %d s:\n%s" % (timeout, log.read()))


def scrape(metrics_port):
    url = "http://127.0.0.1:%d/metrics" % metrics_port
    with urllib.request.urlopen(url, timeout=10) as r:
        return r.read().decode("utf-8")


def call(channel, method, request=b""):
    """A unary call on raw bytes; returns the status code's name."""
    import grpc
    stub = channel.unary_unary(method, request_serializer=lambda b: b,
                               response_deserializer=lambda b: b)
    try:
        stub(request, timeout=10)
        return "OK"
    except grpc.RpcError as e:
        return e.code().name


class MetricNamesTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        import grpc
        cls.tmp = tempfile.TemporaryDirectory()
        cls.proc, cls.log, port, metrics_port = start_rubid(cls.tmp.name)
        try:
            with grpc.insecure_channel("127.0.0.1:%d" % port) as channel:
                cls.codes = {
                    "health": call(channel, "/grpc.health.v1.Health/Check"),
                    "model_info": call(channel, "/rubi.v1.ActiveRecognition/GetModelInfo"),
                    # GetModelInfoRequest{model: "no-such-model"}: field 1, a string.
                    "model_info_unknown": call(channel, "/rubi.v1.ActiveRecognition/GetModelInfo",
                                               b"\x0a\x0dno-such-model"),
                    # ObserveRequest without an episode id.
                    "observe": call(channel, "/rubi.v1.ActiveRecognition/Observe"),
                    "list_people": call(channel, "/rubi.v1.People/ListPeople"),
                }
            cls.text = scrape(metrics_port)
        finally:
            cls.proc.terminate()
            try:
                cls.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                cls.proc.kill()
                cls.proc.wait()
        cls.samples = parse_scrape(cls.text)
        cls.rule_files, cls.dashboards = deploy_files()

    @classmethod
    def tearDownClass(cls):
        cls.log.close()
        cls.tmp.cleanup()

    def count(self, name, **labels):
        return sum(v for l, v in self.samples.get(name, [])
                   if all(l.get(k) == want for k, want in labels.items()))

    def test_calls_are_counted_by_method_and_code(self):
        self.assertEqual(self.codes["health"], "OK", self.codes)
        self.assertNotEqual(self.codes["observe"], "OK", self.codes)
        self.assertNotEqual(self.codes["model_info_unknown"], "OK", self.codes)
        self.assertEqual(self.count("rubi_rpc_requests_total", method="GetModelInfo"), 2)
        self.assertEqual(self.count("rubi_rpc_requests_total", method="Observe"), 1)
        self.assertEqual(self.count("rubi_rpc_requests_total", method="Observe",
                                    code=self.codes["observe"]), 1)
        self.assertEqual(self.count("rubi_rpc_duration_seconds_count", method="GetModelInfo"), 2)
        self.assertGreaterEqual(self.count("rubi_rpc_duration_seconds_bucket",
                                           method="GetModelInfo", le="+Inf"), 2)

    def check_files(self, files, read):
        self.assertTrue(files)
        report = []
        for path in files:
            exprs = read(path)
            self.assertTrue(exprs, "%s: no expressions found" % path)
            self.assertTrue(any(SERIES.search(e) for e in exprs),
                            "%s: no expression names a rubi_ series" % path)
            for expr in exprs:
                for problem in check_expr(expr, self.samples):
                    report.append("%s:\n    %s\n    -> %s" %
                                  (os.path.relpath(path, REPO), " ".join(expr.split()), problem))
        if report:
            self.fail("series rubid does not export:\n" + "\n".join(report))

    def test_alert_rules_name_exported_series(self):
        self.assertIn(os.path.join(DEPLOY, "prometheus", "rubi-alerts.yml"), self.rule_files)
        self.check_files(self.rule_files, rule_exprs)

    def test_dashboards_name_exported_series(self):
        self.check_files(self.dashboards, dashboard_exprs)

    def test_checker_reports_what_does_not_exist(self):
        bad = {
            "sum(rate(rubi_no_such_total[5m]))": "no such series",
            "rate(rubi_rpc_duration_seconds[5m])": "no such series",  # histogram without _bucket
            'rubi_rpc_requests_total{code="Ok"}': "no code='Ok'",
            'rubi_rpc_requests_total{methd="Observe"}': "no label 'methd'",
            'rubi_rpc_duration_seconds_bucket{method=~"Observe|Obsrve"}': "no method='Obsrve'",
            "sum by (stage) (rate(rubi_rpc_requests_total[5m]))": "label 'stage'",
        }
        for expr, why in bad.items():
            problems = check_expr(expr, self.samples)
            self.assertTrue(any(why in p for p in problems), "%s: %s" % (expr, problems))
        good = ('histogram_quantile(0.99, sum by (le, method) '
                '(rate(rubi_rpc_duration_seconds_bucket{job="rubid", method!~"StreamEpisode"}[5m])))')
        self.assertEqual(check_expr(good, self.samples), [])

    def test_rule_reader_reads_block_and_inline_expressions(self):
        with tempfile.NamedTemporaryFile("w", suffix=".yml", delete=False) as f:
            f.write("groups:\n  - name: g\n    rules:\n"
                    "      - alert: A\n        expr: rubi_models_loaded == 0\n"
                    "      - alert: B\n        expr: |\n          sum(rubi_faces_total)\n"
                    "          > 1\n        for: 5m\n"
                    "      - record: c\n        expr: 'rubi_episodes_active'\n")
        try:
            self.assertEqual(rule_exprs(f.name), ["rubi_models_loaded == 0",
                                                  "sum(rubi_faces_total) > 1",
                                                  "rubi_episodes_active"])
        finally:
            os.unlink(f.name)


if __name__ == "__main__":
    if not os.environ.get("RUBID"):
        print("FAIL: set RUBID to the rubid binary (CTest does)")
        sys.exit(1)
    try:
        import grpc  # noqa: F401
    except ImportError:
        print("SKIP: python3-grpcio is not installed (scripts/setup.sh installs it)")
        sys.exit(77)
    unittest.main(verbosity=2)
