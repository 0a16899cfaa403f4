# Scrapes rubid's metrics endpoint (metrics_listen in rubid.yaml) inside the compose network.
global:
  scrape_interval: 15s
scrape_configs:
  - job_name: rubid
    static_configs:
      - targets: ["rubid:9464"]
