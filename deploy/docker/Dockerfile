# rubid image: the rubi .deb (cmake/Packaging.cmake) installed into debian:12-slim, so the
# runtime holds exactly the shared libraries dpkg-shlibdeps found, pulled from Debian's apt.
# Build it with deploy/docker/build-images.sh, which first stages var/docker/ on the host: the
# .deb made by `cpack` from the CI build's binaries (compiling inside the image would take ~25
# minutes on 2 cores), the face-api weights fetched and integrity-checked on the host (a container
# cannot reach the npm registry), and any AOR models (RUBI_AOR_MODELS). Nothing here downloads
# anything but Debian packages.
#   deploy/docker/build-images.sh        # then: docker build -f deploy/docker/Dockerfile -t rubi/rubid .
FROM debian:12-slim
COPY var/docker/rubi.deb /tmp/rubi.deb
RUN apt-get update \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends /tmp/rubi.deb \
    && rm -rf /var/lib/apt/lists/* /tmp/rubi.deb
COPY var/docker/face-api /usr/share/rubi/models/face-api
COPY var/docker/aor /usr/share/rubi/models/aor
COPY deploy/docker/rubid.yaml /etc/rubi/rubid.yaml
USER rubi
WORKDIR /var/lib/rubi
VOLUME ["/var/lib/rubi"]
# gRPC API and Prometheus metrics.
EXPOSE 50051 9464
# rubid serves TLS (rubid.yaml): the check trusts the mounted CA; the server certificate names
# 127.0.0.1 (README.md, "First start").
HEALTHCHECK --interval=30s --timeout=5s CMD ["rubictl", "--target", "127.0.0.1:50051", "--tls-ca", "/etc/rubi/tls/ca.crt", "health"]
ENTRYPOINT ["rubid", "--config", "/etc/rubi/rubid.yaml"]
