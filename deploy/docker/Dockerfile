# rubid image. Stage 1 builds rubi on Debian 12 with the repository's own scripts (the same ones
# CI runs) and fetches the pinned face-api weights (npm registry, integrity checked); stage 2 is a
# slim runtime with only the shared libraries rubid links, the weights and a really trained object
# model (procedurally rendered toys, `rubi-train make-procedural`; replace it with one trained on
# your own recordings by mounting a model directory and listing it in `models`).
# Build from the repository root:  docker build -f deploy/docker/Dockerfile -t rubi/rubid .
FROM debian:12 AS build
WORKDIR /src
COPY . .
RUN bash scripts/setup.sh \
    && bash scripts/fetch-face-models.sh \
    && RUBI_BUILD=/build RUBI_BUILD_TYPE=Release bash scripts/build.sh \
    && /build/models/aor_learn/rubi-train make-procedural --out /tmp/toys --seed 1 \
    && /build/models/aor_learn/rubi-train train --data /tmp/toys --out /tmp/toys-train --seed 1 \
       --name procedural-aor

FROM debian:12-slim
RUN apt-get update \
    && apt-get install -y --no-install-recommends \
       ca-certificates opencv-data libgrpc++1.51 libprotobuf32 libabsl20220623 libssl3 \
       libopencv-core406 libopencv-imgproc406 libopencv-imgcodecs406 libopencv-dnn406 \
       libopencv-objdetect406 libxnnpack0 libyaml-cpp0.7 libspdlog1.10 libfmt9 \
       libprometheus-cpp-core1.0 libprometheus-cpp-pull1.0 libsqlite3-0 \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --home-dir /var/lib/rubi --create-home rubi
COPY --from=build /build/server/rubid /build/client/rubictl /build/models/aor_learn/rubi-train \
     /usr/local/bin/
COPY --from=build /tmp/toys-train/model /usr/share/rubi/models/aor
COPY --from=build /src/var/models/face-api /usr/share/rubi/models/face-api
COPY deploy/docker/rubid.yaml /etc/rubi/rubid.yaml
USER rubi
VOLUME ["/var/lib/rubi"]
# gRPC API and Prometheus metrics.
EXPOSE 50051 9464
# rubid serves TLS (rubid.yaml): the check trusts the mounted CA; the server certificate names
# 127.0.0.1 (README.md, "First start").
HEALTHCHECK --interval=30s --timeout=5s CMD ["rubictl", "--target", "127.0.0.1:50051", "--tls-ca", "/etc/rubi/tls/ca.crt", "health"]
ENTRYPOINT ["rubid", "--config", "/etc/rubi/rubid.yaml"]
