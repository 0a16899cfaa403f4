# rubid + Prometheus + Grafana on one host (docker compose -f deploy/docker/compose.yaml up).
# Before the first start: create the credentials (hashes only) and the tokens, e.g.
#   rubictl credential new --name robot-1 --role robot --out-token robot-1.token >> deploy/docker/credentials.yaml
#   rubictl credential new --name dashboard --role teacher --out-token dashboard.token >> deploy/docker/credentials.yaml
# and the TLS files (README.md, "First start": rubictl tls new-ca / new-server into ./tls).
# The robot and the dashboard then connect to <host>:50051 with --token-file and --tls-ca ca.crt.
# Grafana on :3000 (admin password from GRAFANA_ADMIN_PASSWORD), Prometheus on 127.0.0.1:9090.
name: rubi
services:
  rubid:
    build:
      context: ../..
      dockerfile: deploy/docker/Dockerfile
    image: rubi/rubid
    restart: unless-stopped
    ports:
      - "50051:50051"
    volumes:
      - rubi-data:/var/lib/rubi
      - ./credentials.yaml:/etc/rubi/credentials.yaml:ro
      # TLS (on by default, rubid.yaml): server.crt, server.key (owned by the container's rubi
      # user, mode 0600) and ca.crt, made once by README.md's "First start".
      - ./tls:/etc/rubi/tls:ro
    stop_grace_period: 10s
  prometheus:
    image: prom/prometheus:v2.48.1
    restart: unless-stopped
    command:
      - --config.file=/etc/prometheus/prometheus.yml
      - --storage.tsdb.retention.time=30d
    ports:
      - "127.0.0.1:9090:9090"
    volumes:
      - ./prometheus.yml:/etc/prometheus/prometheus.yml:ro
      - prometheus-data:/prometheus
    depends_on:
      - rubid
  grafana:
    image: grafana/grafana:10.2.3
    restart: unless-stopped
    environment:
      GF_SECURITY_ADMIN_PASSWORD: ${GRAFANA_ADMIN_PASSWORD:?set GRAFANA_ADMIN_PASSWORD}
      GF_USERS_ALLOW_SIGN_UP: "false"
    ports:
      - "3000:3000"
    volumes:
      - ./grafana/provisioning:/etc/grafana/provisioning:ro
      - ./grafana/dashboards:/var/lib/grafana/dashboards:ro
      - grafana-data:/var/lib/grafana
    depends_on:
      - prometheus
volumes:
  rubi-data:
  prometheus-data:
  grafana-data:
