# Example rubid configuration for a deployment (docs/configuration.md explains
# every key). Flags override these values, e.g. `rubid --config rubid.yaml
# --log-level debug`. Unknown keys are a startup error.
listen: 0.0.0.0:50051          # gRPC; put it behind TLS termination if it leaves the host
metrics_listen: 0.0.0.0:9464   # Prometheus /metrics; "" disables
port_file: ""                  # write the bound gRPC port here (useful with port 0)
metrics_port_file: ""
log_level: info                # trace | debug | info | warn | error | critical | off
models:
  - /var/lib/rubi/models/sim-toys
episodes:
  idle_timeout_seconds: 60     # unary episodes untouched this long are dropped
  capacity: 10000              # open episodes; more -> RESOURCE_EXHAUSTED
  default_max_steps: 6         # when StartEpisode leaves max_steps at 0
  tombstones: 100000           # closed ids remembered for precise NOT_FOUND messages
grpc:
  max_message_bytes: 4194304   # largest request or response accepted
  shutdown_grace_seconds: 5    # in-flight calls get this long after SIGTERM
