apiVersion: 1
providers:
  - name: rubi
    folder: rubi
    type: file
    options:
      path: /var/lib/grafana/dashboards
