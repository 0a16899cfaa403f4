#!/usr/bin/python3
"""promtool checks of deploy/prometheus (label `deploy`, docs/operations.md).

- `promtool check rules` on every rule file under deploy/prometheus;
- `promtool check config` on the example prometheus.yml (which loads the rules);
- `promtool test rules rubi-alerts.test.yml`: the alerts fire on synthetic
  series where they should and stay quiet where they should not;
- every Grafana dashboard's "expr" under deploy/ is valid PromQL (each is
  written into a temporary rule file for `promtool check rules`; Grafana's
  $__rate_interval / $__interval / $__range become fixed durations);
- and that those checks can fail: a copy of the rules with one threshold
  changed fails the unit tests, a copy with a broken expression fails
  `check rules`.

promtool comes with Debian's `prometheus` package (scripts/setup.sh). Without
it this test exits 77, which CTest reports as skipped.

Run: /usr/bin/python3 tests/deploy/test_alert_rules.py
"""
import json
import os
import shutil
import subprocess
import sys
import tempfile
import unittest

REPO = os.environ.get("RUBI_REPO") or os.path.abspath(
    os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
PROM_DIR = os.path.join(REPO, "deploy", "prometheus")
RULES = os.path.join(PROM_DIR, "rubi-alerts.yml")
RULES_TEST = os.path.join(PROM_DIR, "rubi-alerts.test.yml")
CONFIG = os.path.join(PROM_DIR, "prometheus.yml")
PROMTOOL = os.environ.get("PROMTOOL") or shutil.which("promtool")


def promtool(*args, cwd=None):
    """Runs promtool; returns (exit code, stdout + stderr)."""
    proc = subprocess.run([PROMTOOL, *args], cwd=cwd, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True, timeout=120)
    return proc.returncode, proc.stdout


def rule_files():
    """Every rule file in deploy/prometheus: a YAML file with top-level `groups:`."""
    found = []
    for name in sorted(os.listdir(PROM_DIR)):
        if not name.endswith((".yml", ".yaml")):
            continue
        with open(os.path.join(PROM_DIR, name)) as f:
            if any(line.startswith("groups:") for line in f):
                found.append(os.path.join(PROM_DIR, name))
    return found


def dashboard_exprs():
    """[(dashboard path, expr)] for every "expr" in every Grafana dashboard under deploy/."""
    found = []

    def walk(path, node):
        if isinstance(node, dict):
            for k, v in node.items():
                if k == "expr" and isinstance(v, str):
                    found.append((path, v))
                else:
                    walk(path, v)
        elif isinstance(node, list):
            for v in node:
                walk(path, v)

    for root, _, names in os.walk(os.path.join(REPO, "deploy")):
        for name in sorted(names):
            if not name.endswith(".json"):
                continue
            path = os.path.join(root, name)
            with open(path) as f:
                doc = json.load(f)
            if isinstance(doc, dict) and "panels" in doc:
                walk(path, doc)
    return found


GRAFANA_VARIABLES = {"$__rate_interval": "5m", "$__interval": "1m", "$__range": "1h"}


def exprs_as_rules(exprs):
    """A rule file with one recording rule per expression (JSON is YAML)."""
    rules = []
    for i, expr in enumerate(exprs):
        for var, value in GRAFANA_VARIABLES.items():
            expr = expr.replace(var, value)
        rules.append({"record": "dashboard:expr_%d" % i, "expr": expr})
    return json.dumps({"groups": [{"name": "dashboard", "rules": rules}]}, indent=1)


class PromtoolTest(unittest.TestCase):
    def test_rule_files_pass_check_rules(self):
        files = rule_files()
        self.assertIn(RULES, files)
        for path in files:
            rc, out = promtool("check", "rules", path)
            self.assertEqual(rc, 0, "promtool check rules %s:\n%s" % (path, out))
            self.assertIn("SUCCESS", out)

    def test_example_config_passes_check_config(self):
        # Also checks the rule files the config names (rule_files:).
        rc, out = promtool("check", "config", CONFIG)
        self.assertEqual(rc, 0, "promtool check config %s:\n%s" % (CONFIG, out))
        self.assertIn("1 rule files found", out, out)

    def test_alert_unit_tests_pass(self):
        rc, out = promtool("test", "rules", RULES_TEST)
        self.assertEqual(rc, 0, "promtool test rules %s:\n%s" % (RULES_TEST, out))

    def test_dashboard_exprs_are_valid_promql(self):
        found = dashboard_exprs()
        self.assertTrue(found, "no Grafana dashboard with expressions under deploy/")
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "dashboard-exprs.yml")
            for dashboard, expr in found:
                with open(path, "w") as f:
                    f.write(exprs_as_rules([expr]))
                rc, out = promtool("check", "rules", path)
                self.assertEqual(rc, 0, "%s: %r is not valid PromQL:\n%s" % (
                    os.path.relpath(dashboard, REPO), expr, out))
            # ... and the check notices a broken one.
            with open(path, "w") as f:
                f.write(exprs_as_rules(["sum by (method (rate(rubi_rpc_requests_total[1m]))"]))
            rc, out = promtool("check", "rules", path)
            self.assertNotEqual(rc, 0, out)

    def test_unit_tests_catch_a_changed_threshold(self):
        # The error-ratio alert's unit test has a third of Observe calls
        # failing: with the threshold raised to 50% it must no longer fire,
        # and promtool must say so.
        with open(RULES) as f:
            rules = f.read()
        self.assertEqual(rules.count(") > 0.10\n"), 1,
                         "the error-ratio threshold this test edits is not in %s" % RULES)
        with tempfile.TemporaryDirectory() as tmp:
            with open(os.path.join(tmp, "rubi-alerts.yml"), "w") as f:
                f.write(rules.replace(") > 0.10\n", ") > 0.50\n"))
            shutil.copy(RULES_TEST, tmp)
            rc, out = promtool("test", "rules", "rubi-alerts.test.yml", cwd=tmp)
        self.assertNotEqual(rc, 0, "the unit tests pass with a 50%% threshold:\n%s" % out)
        self.assertIn("RubidRpcErrorRatioHigh", out)

    def test_check_rules_catches_a_broken_expression(self):
        with open(RULES) as f:
            rules = f.read()
        broken = rules.replace("expr: up{job=\"rubid\"} == 0",
                               "expr: up{job=\"rubid\" == 0", 1)
        self.assertNotEqual(broken, rules)
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "rubi-alerts.yml")
            with open(path, "w") as f:
                f.write(broken)
            rc, out = promtool("check", "rules", path)
        self.assertNotEqual(rc, 0, out)


if __name__ == "__main__":
    if not PROMTOOL:
        print("SKIP: promtool not found (install Debian's `prometheus` package: "
              "scripts/setup.sh does); deploy/prometheus was not checked")
        sys.exit(77)
    if not os.path.isfile(RULES):
        print("FAIL: %s is missing" % RULES)
        sys.exit(1)
    unittest.main(verbosity=2)
