# rubid + PostgreSQL (its store) + Prometheus on one host, every image built from Debian packages
# by build-images.sh (no registry needed):
#   deploy/docker/build-images.sh
#   docker-compose -f deploy/docker/compose.yaml up -d        # Debian's docker-compose 1.29
# Grafana (not in Debian; needs a registry): add -f deploy/docker/compose.grafana.yaml.
# Before the first start, make the secrets in ${RUBI_SECRETS:-deploy/docker} (README.md,
# "First start"): credentials.yaml (rubictl credential new), tls/ (rubictl tls new-ca /
# new-server; server.key owned by the container's rubi user) and pg-password (one line; read by
# PostgreSQL's first start and by rubid, never in a flag or the dsn). A missing one stops the
# service that needs it with a message naming the file.
# Robots connect to <host>:50051 with --token-file and --tls-ca ca.crt; rubi-dashboard
# connects with --tls-ca ca.crt and forwards each signed-in teacher's own token;
# Prometheus answers on 127.0.0.1:9090.
services:
  rubid:
    build:
      context: ../..
      dockerfile: deploy/docker/Dockerfile
    image: rubi/rubid
    restart: unless-stopped
    # the image's rubid.yaml, with the store moved to PostgreSQL
    command:
      - --store-backend=postgres
      - --postgres-dsn=host=postgres port=5432 dbname=rubi user=rubi connect_timeout=5
      - --postgres-password-file=/etc/rubi/pg-password
    ports:
      - "${RUBI_GRPC_PUBLISH:-50051}:50051"
    volumes:
      - rubi-data:/var/lib/rubi
      - ${RUBI_SECRETS:-.}/credentials.yaml:/etc/rubi/credentials.yaml:ro
      # TLS (on by default, rubid.yaml): server.crt, server.key (owned by the container's rubi
      # user, mode 0600) and ca.crt, made once by README.md's "First start".
      - ${RUBI_SECRETS:-.}/tls:/etc/rubi/tls:ro
      - ${RUBI_SECRETS:-.}/pg-password:/etc/rubi/pg-password:ro
    depends_on:
      postgres:
        condition: service_healthy
    stop_grace_period: 10s
  postgres:
    build:
      context: postgres
    image: rubi/postgres
    restart: unless-stopped
    environment:
      POSTGRES_PASSWORD_FILE: /run/secrets/pg-password
    volumes:
      - postgres-data:/var/lib/rubi-postgres
      - ${RUBI_SECRETS:-.}/pg-password:/run/secrets/pg-password:ro
  prometheus:
    build:
      context: .
      dockerfile: prometheus/Dockerfile
    image: rubi/prometheus
    restart: unless-stopped
    ports:
      - "${RUBI_PROMETHEUS_PUBLISH:-127.0.0.1:9090}:9090"
    volumes:
      - ./prometheus.yml:/etc/prometheus/prometheus.yml:ro
      - prometheus-data:/var/lib/prometheus/metrics2
    depends_on:
      - rubid
volumes:
  rubi-data:
  postgres-data:
  prometheus-data:
