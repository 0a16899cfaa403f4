# Prometheus from Debian's package (2.42) on debian:12, scraping rubid (compose.yaml mounts
# prometheus.yml; the copy here is the default). Build context: deploy/docker.
FROM debian:12
RUN apt-get update \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends prometheus \
    && rm -rf /var/lib/apt/lists/*
COPY prometheus.yml /etc/prometheus/prometheus.yml
USER prometheus
VOLUME ["/var/lib/prometheus/metrics2"]
EXPOSE 9090
ENTRYPOINT ["/usr/bin/prometheus", "--config.file=/etc/prometheus/prometheus.yml", "--storage.tsdb.path=/var/lib/prometheus/metrics2", "--storage.tsdb.retention.time=30d"]
