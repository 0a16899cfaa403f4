# Grafana next to compose.yaml, for hosts that reach an image registry (Grafana is not packaged
# in Debian, so this part is not built or tested here):
#   GRAFANA_ADMIN_PASSWORD=... docker-compose -f deploy/docker/compose.yaml \
#     -f deploy/docker/compose.grafana.yaml up -d
# The datasource and the rubid dashboard are provisioned from grafana/; Grafana on :3000.
services:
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
  grafana-data:
