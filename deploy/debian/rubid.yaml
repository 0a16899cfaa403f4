# rubid's configuration as installed by the rubi .deb (a conffile: `apt upgrade` keeps your
# edits). docs/configuration.md explains every key; /usr/share/doc/rubi/examples/rubid.example.yaml
# is a full example. After a change: `systemctl restart rubid`; `journalctl -u rubid` shows why
# rubid refused a configuration.
#
# Out of the box rubid listens on loopback only, so it starts without credentials. To serve the
# classroom LAN, set `listen: 0.0.0.0:50051` AND create credentials (rubid refuses a non-loopback
# listen without them):
#   rubictl credential new --name robot-1 --role robot --out-token robot-1.token \
#     | sudo tee -a /etc/rubi/credentials.yaml
# and uncomment `auth:` below; add `tls:` so tokens do not travel in clear.
listen: 127.0.0.1:50051
metrics_listen: 127.0.0.1:9464   # Prometheus /metrics; "" disables
log_level: info
# Every folder under this one that holds a manifest.json is an AOR object model (rubi-train).
# None there: ActiveRecognition answers FAILED_PRECONDITION, everything else works.
models_dir: /var/lib/rubi/models/aor
faces:
  enabled: auto                  # on when the weights exist: /usr/share/rubi/fetch-face-models
  faceapi_dir: /var/lib/rubi/models/face-api
store:
  path: /var/lib/rubi/rubi.db    # SQLite (WAL); store.backend: postgres for replicas
privacy:
  store_thumbnails: false
# auth:
#   credentials_file: /etc/rubi/credentials.yaml
# tls:
#   cert_file: /etc/rubi/server.crt
#   key_file: /etc/rubi/server.key   # readable by the rubi user only (chown rubi, chmod 0600)
