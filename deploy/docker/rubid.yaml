# rubid inside the container (deploy/docker/Dockerfile). It listens on all interfaces, so it must
# have credentials: mount the file at /etc/rubi/credentials.yaml (rubictl credential new ...,
# docs/configuration.md "Credentials"); without it rubid refuses to start.
listen: 0.0.0.0:50051
metrics_listen: 0.0.0.0:9464
models_dir: /usr/share/rubi/models/aor   # every model folder under it (build-images.sh RUBI_AOR_MODELS; or mount one)
faces:
  enabled: auto
  faceapi_dir: /usr/share/rubi/models/face-api
  net_backend: xnnpack
store:
  path: /var/lib/rubi/rubi.db
privacy:
  store_thumbnails: false
auth:
  credentials_file: /etc/rubi/credentials.yaml
# TLS is on: tokens, frames and children's identities never cross the LAN in clear. The files
# are made once before the first start (deploy/docker/README.md, "First start": rubictl tls
# new-ca / new-server) in deploy/docker/tls/, which compose.yaml mounts at /etc/rubi/tls; without
# them rubid refuses to start ("cannot read tls.cert_file ..."). Add client_ca_file for mutual TLS.
tls:
  cert_file: /etc/rubi/tls/server.crt
  key_file: /etc/rubi/tls/server.key
#  client_ca_file: /etc/rubi/tls/ca.crt
