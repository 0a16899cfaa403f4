# Unit tests of rubi-alerts.yml on synthetic series: each alert fires where it
# should and stays quiet where it should not.
#   promtool test rules deploy/prometheus/rubi-alerts.test.yml
# (run by tests/deploy/test_alert_rules.py, label `deploy`). promtool compares
# the annotations too: after editing a summary or description, run the command
# above and copy the text it reports under "got" into exp_annotations.
rule_files:
  - rubi-alerts.yml
evaluation_interval: 1m

tests:
  # Replica a stops answering scrapes at 2m; b stays up.
  - interval: 1m
    input_series:
      - series: 'up{job="rubid", instance="a:9464"}'
        values: '1 1 0 0 0 0 0 0 0 0'
      - series: 'up{job="rubid", instance="b:9464"}'
        values: '1x9'
    alert_rule_test:
      - eval_time: 1m
        alertname: RubidDown
        exp_alerts: []
      - eval_time: 3m          # down for 1m: pending, not firing yet
        alertname: RubidDown
        exp_alerts: []
      - eval_time: 5m
        alertname: RubidDown
        exp_alerts:
          - exp_labels: {severity: critical, job: rubid, instance: "a:9464"}
            exp_annotations:
              summary: "rubid replica a:9464 is down"
              description: "Prometheus has failed to scrape rubid's /metrics on a:9464 for 2 minutes. Robots using this replica get no faces and no episodes. Check the process (`systemctl status rubid` or `docker compose ps rubid`) and its log: rubid logs one line saying why it refused to start (config, store, credentials, TLS). If it runs, check that metrics_listen is reachable from Prometheus. Behind HAProxy the other replicas take new calls; the episodes open on this one are lost (docs/deployment.md, \"What is lost when a replica dies\")."
      - eval_time: 5m
        alertname: RubidNoTargets
        exp_alerts: []

  # Observe: 1 OK and 0.5 INVALID_ARGUMENT per second -> a third fail.
  # StreamFrames: clients hanging up (CANCELLED) is not an error.
  # ListPeople: every call fails, but one a minute is below the traffic floor.
  - interval: 1m
    input_series:
      - series: 'rubi_rpc_requests_total{job="rubid", instance="a:9464", method="Observe", code="OK"}'
        values: '0+60x30'
      - series: 'rubi_rpc_requests_total{job="rubid", instance="a:9464", method="Observe", code="INVALID_ARGUMENT"}'
        values: '0+30x30'
      - series: 'rubi_rpc_requests_total{job="rubid", instance="a:9464", method="StreamFrames", code="OK"}'
        values: '0+6x30'
      - series: 'rubi_rpc_requests_total{job="rubid", instance="a:9464", method="StreamFrames", code="CANCELLED"}'
        values: '0+60x30'
      - series: 'rubi_rpc_requests_total{job="rubid", instance="a:9464", method="ListPeople", code="NOT_FOUND"}'
        values: '0+1x30'
    alert_rule_test:
      - eval_time: 10m         # true since 1m, but `for: 15m`
        alertname: RubidRpcErrorRatioHigh
        exp_alerts: []
      - eval_time: 20m
        alertname: RubidRpcErrorRatioHigh
        exp_alerts:
          - exp_labels: {severity: warning, job: rubid, instance: "a:9464", method: Observe}
            exp_annotations:
              summary: "Observe on a:9464: 33.33% of calls fail"
              description: "More than 10% of Observe calls on a:9464 have ended with a non-OK status for 15 minutes. See which code in Grafana or with `sum by (code) (rate(rubi_rpc_requests_total{method=\"Observe\",instance=\"a:9464\"}[5m]))`. INVALID_ARGUMENT / NOT_FOUND / FAILED_PRECONDITION / ABORTED mean a client sends calls rubid refuses (a robot on an old build, a bad model name, face models not installed: rubid's log says which); UNAUTHENTICATED / PERMISSION_DENIED mean wrong or missing tokens (see RubidAuthDenials); RESOURCE_EXHAUSTED means overload or a client cap (see RubidFramesShed); INTERNAL / UNAVAILABLE are rubid's own faults (see RubidRpcServerErrors)."
      - eval_time: 20m         # INVALID_ARGUMENT is the caller's fault
        alertname: RubidRpcServerErrors
        exp_alerts: []

  # Observe answers in 25-50 ms (p99 ~ 50 ms > 20 ms); GetModelInfo in < 10 ms.
  - interval: 1m
    input_series:
      - series: 'rubi_rpc_duration_seconds_bucket{job="rubid", instance="a:9464", method="Observe", le="0.01"}'
        values: '0x20'
      - series: 'rubi_rpc_duration_seconds_bucket{job="rubid", instance="a:9464", method="Observe", le="0.025"}'
        values: '0x20'
      - series: 'rubi_rpc_duration_seconds_bucket{job="rubid", instance="a:9464", method="Observe", le="0.05"}'
        values: '0+60x20'
      - series: 'rubi_rpc_duration_seconds_bucket{job="rubid", instance="a:9464", method="Observe", le="+Inf"}'
        values: '0+60x20'
      - series: 'rubi_rpc_duration_seconds_bucket{job="rubid", instance="a:9464", method="GetModelInfo", le="0.01"}'
        values: '0+60x20'
      - series: 'rubi_rpc_duration_seconds_bucket{job="rubid", instance="a:9464", method="GetModelInfo", le="0.025"}'
        values: '0+60x20'
      - series: 'rubi_rpc_duration_seconds_bucket{job="rubid", instance="a:9464", method="GetModelInfo", le="0.05"}'
        values: '0+60x20'
      - series: 'rubi_rpc_duration_seconds_bucket{job="rubid", instance="a:9464", method="GetModelInfo", le="+Inf"}'
        values: '0+60x20'
    alert_rule_test:
      - eval_time: 15m
        alertname: RubidAorLatencyP99High
        exp_alerts:
          - exp_labels: {severity: warning, job: rubid, instance: "a:9464", method: Observe}
            exp_annotations:
              summary: "Observe p99 on a:9464 is 49.75ms"
              description: "The 99th percentile of Observe handler time on a:9464 has been above 20 ms for 10 minutes; robots pause between moves while they wait. Check the replica's CPU (frame analysis shares it: see RubidFrameLatencyP99High), the number of open episodes (rubi_episodes_active) and whether HAProxy spreads episodes over all replicas (deploy/haproxy). Add a replica or move classrooms to one that is idle."

  # Replica a sheds 0.5 frames/s and its queue stays at 40; b shed once long
  # ago and its queue emptied once in the last 10 minutes.
  - interval: 1m
    input_series:
      - series: 'rubi_frames_shed_total{job="rubid", instance="a:9464"}'
        values: '0+30x15'
      - series: 'rubi_frames_shed_total{job="rubid", instance="b:9464"}'
        values: '5x15'
      - series: 'rubi_frame_queue_depth{job="rubid", instance="a:9464"}'
        values: '40x15'
      - series: 'rubi_frame_queue_depth{job="rubid", instance="b:9464"}'
        values: '40 40 40 40 40 40 0 40 40 40 40 40 40 40 40 40'
      - series: 'rubi_frame_queue_limit{job="rubid", instance="a:9464"}'
        values: '64x15'
      - series: 'rubi_frame_queue_limit{job="rubid", instance="b:9464"}'
        values: '64x15'
      # c runs with limits.frame_queue 100: 40 waiting is not half of it.
      - series: 'rubi_frame_queue_depth{job="rubid", instance="c:9464"}'
        values: '40x15'
      - series: 'rubi_frame_queue_limit{job="rubid", instance="c:9464"}'
        values: '100x15'
    alert_rule_test:
      - eval_time: 10m
        alertname: RubidFramesShed
        exp_alerts:
          - exp_labels: {severity: warning, job: rubid, instance: "a:9464"}
            exp_annotations:
              summary: "a:9464 is shedding frames (0.50/s)"
              description: "a:9464 has refused frames with RESOURCE_EXHAUSTED for 5 minutes because limits.frame_queue frames were already waiting for a worker: the replica gets more camera frames than it can analyse. Robots lose those frames (no sightings, gaps in analytics). Lower the robots' frame rate or cameras, move classrooms to another replica or add one (docs/operations.md, \"Capacity\"). Raising limits.frame_queue only adds latency."
      - eval_time: 12m
        alertname: RubidFrameQueueBacklog
        exp_alerts:
          - exp_labels: {severity: warning, job: rubid, instance: "a:9464"}
            exp_annotations:
              summary: "a:9464: frame queue has not drained in 10 minutes (40 waiting)"
              description: "More than half of limits.frame_queue frames or enrolments have been waiting for a frame worker on a:9464 at every scrape for 10 minutes: the workers never catch up, every frame waits behind the queue, and shedding (RubidFramesShed) follows when it reaches limits.frame_queue. Same remedies: fewer frames per second to this replica, or more replicas / CPU (docs/capacity.md says what one machine carries)."

  # SQLite commits on a take 200 ms (every transaction above the 0.1 bucket);
  # PostgreSQL on a and SQLite on b take under 10 ms.
  - interval: 1m
    input_series:
      - series: 'rubi_store_commit_seconds_bucket{job="rubid", instance="a:9464", backend="sqlite", le="0.01"}'
        values: '0x20'
      - series: 'rubi_store_commit_seconds_bucket{job="rubid", instance="a:9464", backend="sqlite", le="0.1"}'
        values: '0x20'
      - series: 'rubi_store_commit_seconds_bucket{job="rubid", instance="a:9464", backend="sqlite", le="0.25"}'
        values: '0+60x20'
      - series: 'rubi_store_commit_seconds_bucket{job="rubid", instance="a:9464", backend="sqlite", le="+Inf"}'
        values: '0+60x20'
      - series: 'rubi_store_commit_seconds_bucket{job="rubid", instance="a:9464", backend="postgres", le="0.01"}'
        values: '0+60x20'
      - series: 'rubi_store_commit_seconds_bucket{job="rubid", instance="a:9464", backend="postgres", le="+Inf"}'
        values: '0+60x20'
      - series: 'rubi_store_commit_seconds_bucket{job="rubid", instance="b:9464", backend="sqlite", le="0.01"}'
        values: '0+60x20'
      - series: 'rubi_store_commit_seconds_bucket{job="rubid", instance="b:9464", backend="sqlite", le="+Inf"}'
        values: '0+60x20'
    alert_rule_test:
      - eval_time: 16m
        alertname: RubidStoreCommitSlow
        exp_alerts:
          - exp_labels: {severity: warning, job: rubid, instance: "a:9464", backend: sqlite}
            exp_annotations:
              summary: "sqlite commit p99 on a:9464 is 248.5ms"
              description: "A sightings transaction has taken more than 100 ms at the 99th percentile on a:9464 for 10 minutes; every frame waits for its commit before it is answered. SQLite (store.backend sqlite): a slow or nearly full disk under store.path (synchronous=FULL waits for fsync). PostgreSQL: the server's load, locks held by purges, replication with synchronous_commit, or the network to it (docs/store-postgres.md)."
