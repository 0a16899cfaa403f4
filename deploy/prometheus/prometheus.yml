# Example Prometheus configuration for rubid replicas (docs/operations.md).
#
# Copy next to rubi-alerts.yml (e.g. /etc/prometheus/ on Debian, whose
# `prometheus` package reads /etc/prometheus/prometheus.yml), replace the
# targets with your replicas' metrics_listen addresses, then
#   promtool check config /etc/prometheus/prometheus.yml
#   systemctl reload prometheus
# rubid serves /metrics on metrics_listen (default 127.0.0.1:9464: set it to
# an address Prometheus can reach, e.g. 0.0.0.0:9464, and firewall it to the
# Prometheus host: the endpoint has no authentication).
global:
  scrape_interval: 15s
  evaluation_interval: 15s

# Relative paths are relative to this file.
rule_files:
  - rubi-alerts.yml

# Where firing alerts go. Uncomment with your Alertmanager's address;
# without it the alerts are visible under Alerts in Prometheus's web UI.
# alerting:
#   alertmanagers:
#     - static_configs:
#         - targets: ["alertmanager.example.org:9093"]

scrape_configs:
  # The rules in rubi-alerts.yml select job="rubid": keep this job name.
  - job_name: rubid
    metrics_path: /metrics
    scrape_interval: 15s
    scrape_timeout: 5s
    static_configs:
      # One target per replica (docs/deployment.md: replicas on one
      # PostgreSQL behind deploy/haproxy). Scrape each replica directly, not
      # through the load balancer, so `instance` names the replica.
      - targets:
          - "rubi-1.example.org:9464"
          - "rubi-2.example.org:9464"
    # A single classroom box instead:
    #   - targets: ["127.0.0.1:9464"]
