# Prometheus alerting rules for rubid (docs/operations.md).
#
# Load: list this file under `rule_files:` in prometheus.yml (the example
# deploy/prometheus/prometheus.yml beside it does) and reload Prometheus
# (SIGHUP, or POST /-/reload with --web.enable-lifecycle). Every rule assumes
# rubid is scraped by a job named `rubid`; change `job="rubid"` below if yours
# is called otherwise.
#
# Checked by tests/deploy (label `deploy`): `promtool check rules` on this
# file, `promtool test rules rubi-alerts.test.yml` (the alerts fire on
# synthetic series), and every rubi_ series and label value named in an
# `expr` exists in a real rubid's /metrics.
#
# Thresholds are starting points: the capacity targets in docs/operations.md
# and the defaults in docs/configuration.md (limits.frame_queue = 64); tune
# them to what your classrooms do. Severity: `critical` pages someone,
# `warning` is for the next working hour, `info` is a ticket.
#
# The series (docs/configuration.md, "What the daemon serves"):
#   rubi_rpc_requests_total{method,code}   finished RPCs, code = gRPC status name
#   rubi_rpc_duration_seconds{method}      histogram: handler time (unary) or
#                                          stream lifetime (StreamEpisode, StreamFrames)
#   rubi_frame_stage_seconds{stage}        histogram per frame stage; stage="total"
#                                          is a whole frame, stage="store" the
#                                          commit of its sightings to the store
#   rubi_frames_total{outcome}             frames by outcome
#   rubi_frames_shed_total                 frames refused because the frame queue was full
#   rubi_frame_queue_depth                 frames and enrolments waiting for a worker
#   rubi_models_loaded                     object models served
#   rubi_auth_denied_total{reason}         calls refused by the credentials check
groups:
  - name: rubid-availability
    rules:
      - alert: RubidDown
        expr: up{job="rubid"} == 0
        for: 2m
        labels:
          severity: critical
        annotations:
          summary: "rubid replica {{ $labels.instance }} is down"
          description: >-
            Prometheus has failed to scrape rubid's /metrics on {{ $labels.instance }} for
            2 minutes. Robots using this replica get no faces and no episodes. Check the
            process (`systemctl status rubid` or `docker compose ps rubid`) and its log:
            rubid logs one line saying why it refused to start (config, store, credentials,
            TLS). If it runs, check that metrics_listen is reachable from Prometheus.
            Behind HAProxy the other replicas take new calls; the episodes open on this
            one are lost (docs/deployment.md, "What is lost when a replica dies").

      - alert: RubidNoTargets
        expr: absent(up{job="rubid"})
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "Prometheus has no rubid target to scrape"
          description: >-
            No series up{job="rubid"} exists: the scrape config lost its rubid targets
            (service discovery, a renamed job, an edited prometheus.yml), so RubidDown
            cannot fire either. Check Status > Targets in Prometheus and the `rubid` job in
            prometheus.yml (deploy/prometheus/prometheus.yml is the example).

  - name: rubid-errors
    rules:
      - alert: RubidRpcErrorRatioHigh
        # Every non-OK status except CANCELLED (the client hung up), per
        # replica and method, once the method sees at least 0.1 calls/s.
        expr: |
          (
            sum by (job, instance, method) (rate(rubi_rpc_requests_total{job="rubid", code!~"OK|CANCELLED"}[5m]))
          /
            sum by (job, instance, method) (rate(rubi_rpc_requests_total{job="rubid"}[5m]))
          ) > 0.10
          and
          sum by (job, instance, method) (rate(rubi_rpc_requests_total{job="rubid"}[5m])) > 0.1
        for: 15m
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.method }} on {{ $labels.instance }}: {{ $value | humanizePercentage }} of calls fail"
          description: >-
            More than 10% of {{ $labels.method }} calls on {{ $labels.instance }} have ended
            with a non-OK status for 15 minutes. See which code in Grafana or with
            `sum by (code) (rate(rubi_rpc_requests_total{method="{{ $labels.method }}",instance="{{ $labels.instance }}"}[5m]))`.
            INVALID_ARGUMENT / NOT_FOUND / FAILED_PRECONDITION / ABORTED mean a client
            sends calls rubid refuses (a robot on an old build, a bad model name, face
            models not installed: rubid's log says which); UNAUTHENTICATED /
            PERMISSION_DENIED mean wrong or missing tokens (see RubidAuthDenials);
            RESOURCE_EXHAUSTED means overload or a client cap (see RubidFramesShed);
            INTERNAL / UNAVAILABLE are rubid's own faults (see RubidRpcServerErrors).

      - alert: RubidRpcServerErrors
        # Codes that are rubid's (or its store's) fault, not the caller's.
        expr: |
          (
            sum by (job, instance, method) (rate(rubi_rpc_requests_total{job="rubid", code=~"INTERNAL|UNKNOWN|DATA_LOSS|UNAVAILABLE|DEADLINE_EXCEEDED"}[5m]))
          /
            sum by (job, instance, method) (rate(rubi_rpc_requests_total{job="rubid"}[5m]))
          ) > 0.01
        for: 5m
        labels:
          severity: critical
        annotations:
          summary: "{{ $labels.method }} on {{ $labels.instance }}: {{ $value | humanizePercentage }} server errors"
          description: >-
            More than 1% of {{ $labels.method }} calls on {{ $labels.instance }} have ended
            INTERNAL, UNKNOWN, DATA_LOSS, UNAVAILABLE or DEADLINE_EXCEEDED for 5 minutes.
            Read rubid's log on that replica for the cause. Most often the store: a full disk or an unwritable store.path (SQLite), or
            PostgreSQL down or out of connections (docs/deployment.md, "PostgreSQL restarts
            and outages"). DEADLINE_EXCEEDED alone means calls outlive their client's
            deadline: see RubidFrameLatencyP99High and RubidFramesShed.

      - alert: RubidFrameErrors
        # Frames that failed inside rubid, whichever RPC carried them
        # (StreamFrames keeps its stream open, so its frames' errors show here
        # and not in rubi_rpc_requests_total).
        expr: |
          (
            sum by (job, instance) (rate(rubi_frames_total{job="rubid", outcome="internal"}[5m]))
          /
            sum by (job, instance) (rate(rubi_frames_total{job="rubid"}[5m]))
          ) > 0.01
        for: 5m
        labels:
          severity: critical
        annotations:
          summary: "{{ $labels.instance }}: {{ $value | humanizePercentage }} of frames fail internally"
          description: >-
            More than 1% of the frames analysed on {{ $labels.instance }} failed with an
            internal error for 5 minutes (rubi_frames_total{outcome="internal"}). Read rubid's
            log: a failed store write (disk, PostgreSQL) or a face model failing to run.
            Robots get an error per frame and their sightings are not recorded.

  - name: rubid-latency
    rules:
      - alert: RubidAorLatencyP99High
        # The AOR round trip a robot waits for between two wrist moves.
        # 20 ms is the Observe target (docs/operations.md).
        expr: |
          histogram_quantile(0.99,
            sum by (job, instance, method, le) (rate(rubi_rpc_duration_seconds_bucket{job="rubid", method=~"StartEpisode|Observe|EndEpisode|GetModelInfo"}[5m]))
          ) > 0.02
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.method }} p99 on {{ $labels.instance }} is {{ $value | humanizeDuration }}"
          description: >-
            The 99th percentile of {{ $labels.method }} handler time on {{ $labels.instance }}
            has been above 20 ms for 10 minutes; robots pause between moves while they
            wait. Check the replica's CPU (frame analysis shares it: see
            RubidFrameLatencyP99High), the number of open episodes (rubi_episodes_active)
            and whether HAProxy spreads episodes over all replicas (deploy/haproxy).
            Add a replica or move classrooms to one that is idle.

      - alert: RubidRpcLatencyP99High
        # Every other unary method. Streams are left out: their histogram
        # records the stream's lifetime, not a response time. The Admin
        # purges and exports are left out: they walk whole classrooms.
        expr: |
          histogram_quantile(0.99,
            sum by (job, instance, method, le) (rate(rubi_rpc_duration_seconds_bucket{job="rubid", method!~"StartEpisode|Observe|EndEpisode|GetModelInfo|StreamEpisode|StreamFrames|PurgeExpired|PurgeClassroom|ExportPerson"}[5m]))
          ) > 2.5
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.method }} p99 on {{ $labels.instance }} is {{ $value | humanizeDuration }}"
          description: >-
            The 99th percentile of {{ $labels.method }} on {{ $labels.instance }} has been
            above 2.5 s for 10 minutes. Enrolment (EnrollPerson, AddImages) and analytics
            (GetRubiGram and friends) run on the frame workers and the store: look at
            rubi_frame_queue_depth (workers busy with frames) and at the store
            (RubidStoreCommitSlow, PostgreSQL load). Teachers see a slow dashboard.

      - alert: RubidFrameLatencyP99High
        # A whole frame (decode to stored sightings), AnalyzeFrame and
        # StreamFrames alike. 250 ms is the frame target (docs/operations.md).
        expr: |
          histogram_quantile(0.99,
            sum by (job, instance, le) (rate(rubi_frame_stage_seconds_bucket{job="rubid", stage="total"}[5m]))
          ) > 0.25
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "frame p99 on {{ $labels.instance }} is {{ $value | humanizeDuration }}"
          description: >-
            The 99th percentile time to analyse a frame on {{ $labels.instance }} has been
            above 250 ms for 10 minutes, so robots see faces late. Find the slow stage with
            `histogram_quantile(0.99, sum by (stage, le) (rate(rubi_frame_stage_seconds_bucket{instance="{{ $labels.instance }}"}[5m])))`:
            detect/landmarks/identity/expression mean the CPU is short (more cameras than
            the box carries; check faces.net_backend is xnnpack), store
            means the store (RubidStoreCommitSlow).

  - name: rubid-saturation
    rules:
      - alert: RubidFramesShed
        expr: sum by (job, instance) (rate(rubi_frames_shed_total{job="rubid"}[5m])) > 0
        for: 5m
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.instance }} is shedding frames ({{ printf `%.2f` $value }}/s)"
          description: >-
            {{ $labels.instance }} has refused frames with RESOURCE_EXHAUSTED for 5 minutes
            because limits.frame_queue frames were already waiting for a worker: the
            replica gets more camera frames than it can analyse. Robots lose those frames
            (no sightings, gaps in analytics). Lower the robots' frame rate or cameras,
            move classrooms to another replica or add one (docs/operations.md, "Capacity").
            Raising limits.frame_queue only adds latency.

      - alert: RubidFrameQueueBacklog
        # The queue stayed above half of the replica's own limits.frame_queue
        # (rubi_frame_queue_limit) at every sample for 10 minutes.
        expr: |
          min_over_time(rubi_frame_queue_depth{job="rubid"}[10m])
            > on (job, instance) (0.5 * rubi_frame_queue_limit{job="rubid"})
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.instance }}: frame queue has not drained in 10 minutes ({{ $value }} waiting)"
          description: >-
            More than half of limits.frame_queue frames or enrolments have been waiting
            for a frame worker on {{ $labels.instance }} at every scrape for 10 minutes:
            the workers never catch up, every frame waits behind the queue, and shedding
            (RubidFramesShed) follows when it reaches limits.frame_queue. Same remedies:
            fewer frames per second to this replica, or more replicas / CPU
            (docs/capacity.md says what one machine carries).

  - name: rubid-store
    rules:
      - alert: RubidStoreCommitSlow
        # One group-commit transaction of sightings (BEGIN to COMMIT), by
        # backend; a frame also waits for the transaction before its own.
        expr: |
          histogram_quantile(0.99,
            sum by (job, instance, backend, le) (rate(rubi_store_commit_seconds_bucket{job="rubid"}[5m]))
          ) > 0.1
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.backend }} commit p99 on {{ $labels.instance }} is {{ $value | humanizeDuration }}"
          description: >-
            A sightings transaction has taken more than 100 ms at the 99th percentile
            on {{ $labels.instance }} for 10 minutes; every frame waits for its commit
            before it is answered. SQLite (store.backend sqlite): a slow or nearly full disk
            under store.path (synchronous=FULL waits for fsync). PostgreSQL: the server's
            load, locks held by purges, replication with synchronous_commit, or the
            network to it (docs/store-postgres.md).

  - name: rubid-config
    rules:
      - alert: RubidNoObjectModels
        expr: rubi_models_loaded{job="rubid"} == 0
        for: 15m
        labels:
          severity: info
        annotations:
          summary: "{{ $labels.instance }} serves no object models"
          description: >-
            rubid on {{ $labels.instance }} loaded no active-recognition model, so
            rubi.v1.ActiveRecognition answers FAILED_PRECONDITION (faces, people and
            analytics still work). If robots there inspect toys, train a model
            (rubi-train) and start rubid with --model-dir, or put it under models_dir
            (docs/configuration.md). Silence this alert where AOR is not used.

      - alert: RubidAuthDenials
        expr: sum by (job, instance, reason) (rate(rubi_auth_denied_total{job="rubid"}[5m])) > 0.2
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.instance }} refuses calls: {{ $labels.reason }} ({{ printf `%.2f` $value }}/s)"
          description: >-
            rubid on {{ $labels.instance }} has refused more than one call in five seconds
            for 10 minutes because of credentials (reason {{ $labels.reason }}). missing: a
            client sends no token (a robot started without --token-file);
            unknown_token: a token that is not in auth.credentials_file (revoked, or the file
            was replaced); role: a robot or teacher calling what its role may not. rubid's
            log names the credential. Steady unknown_token from an unknown address may be
            someone guessing: check the network.
