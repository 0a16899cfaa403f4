# Example rubid configuration for a deployment (docs/configuration.md explains
# every key). Flags override these values, e.g. `rubid --config rubid.yaml
# --log-level debug`. Unknown keys are a startup error.
listen: 0.0.0.0:50051          # gRPC; with `tls` below it is encrypted on the LAN
metrics_listen: 0.0.0.0:9464   # Prometheus /metrics; "" disables
port_file: ""                  # write the bound gRPC port here (useful with port 0)
metrics_port_file: ""
log_level: info                # trace | debug | info | warn | error | critical | off
models:
  - /var/lib/rubi/models/sim-toys
episodes:
  idle_timeout_seconds: 60     # unary episodes untouched this long are dropped; a StreamEpisode
                               # stream with no message this long ends DEADLINE_EXCEEDED
  capacity: 10000              # open episodes; more -> RESOURCE_EXHAUSTED
  default_max_steps: 6         # when StartEpisode leaves max_steps at 0
  tombstones: 100000           # closed ids remembered for precise NOT_FOUND messages
grpc:
  max_message_bytes: 8388608   # largest request or response accepted (a raw 640x480 frame is ~0.9 MB)
  shutdown_grace_seconds: 5    # in-flight calls get this long after SIGTERM
faces:
  enabled: auto                # auto: on when the face-api weights exist; true: missing weights stop startup
  faceapi_dir: /var/lib/rubi/models/face-api   # scripts/fetch-face-models.sh
  detector: auto               # auto | tiny | ssd | haar | yunet
  identity: deep               # deep (128-d descriptor) | fused (deep + classic) | classic (LBP pyramid + PCA + LR)
  age_gender: all              # all | unknown | off: faces that get the age/gender estimate
  net_backend: xnnpack         # xnnpack | opencv: inference library of the face-api nets
  workers: 0                   # 0 = one per core
  max_pixels: 16777216         # refuse larger images before decoding
  max_clock_skew_seconds: 300  # capture_time this far from the clock is refused
  stream_drop_policy: drop_oldest
  cluster_unknown: false       # true keeps unknown faces' descriptors so a teacher can name clusters
  unknown_retention_days: 14   # ...for this long (docs/faces.md, "Naming unknown faces")
store:
  path: /var/lib/rubi/rubi.db  # SQLite (WAL): people, features, activities, sightings
privacy:
  store_thumbnails: false      # no face image is ever written unless this is true
retention:                     # docs/data-lifecycle.md; 0 days keeps that kind forever
  sightings_days: 365          # a school year and its summer
  thumbnail_days: 30           # only with privacy.store_thumbnails
  # unknown_descriptor_days: 14  # = faces.unknown_retention_days above (give one of the two)
  purge_interval_seconds: 3600 # the scheduled purge; rubictl admin purge-expired runs it now
auth:
  # Required here because listen is not loopback; `rubictl credential new --name robot-1
  # --role robot --out-token robot-1.token >> /etc/rubi/credentials.yaml` adds an entry.
  credentials_file: /etc/rubi/credentials.yaml
  allow_unauthenticated: false # true: serve a non-loopback listen without credentials
tls:
  # rubictl tls new-ca, then rubictl tls new-server --ca-cert ca.crt --ca-key ca.key
  # --host rubi.school.lan --host 10.0.0.5; clients pass --tls-ca ca.crt. Checked at startup
  # (missing, not PEM, key of another certificate, expired: rubid exits 1).
  cert_file: /etc/rubi/server.crt
  key_file: /etc/rubi/server.key  # mode 0600 (rubid warns otherwise)
  # client_ca_file: /etc/rubi/ca.crt   # mutual TLS: clients need a certificate from this CA
limits:                        # docs/configuration.md, "Limits"
  frame_queue: 64              # frames waiting per replica; more -> RESOURCE_EXHAUSTED (overloaded)
  streams_per_client: 100      # concurrent streams per credential (or connection); 0: no cap
  episodes_per_client: 1000    # open episodes per credential (or connection); 0: no cap
  frame_stream_idle_seconds: 300  # a StreamFrames stream with no frame this long is ended
