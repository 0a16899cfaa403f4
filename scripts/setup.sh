#!/usr/bin/env bash
# Installs everything rubi needs to build and test on Debian 12 (bookworm).
# Idempotent: a machine that already has the packages spends a few seconds here.
# Needs root (or sudo) for apt-get; a fresh minimal Debian 12 has neither a
# compiler nor git, so this installs those too.
set -euo pipefail

packages=(
  # toolchain
  build-essential cmake git pkg-config ca-certificates openssl clang-format
  # gRPC + protobuf
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler libabsl-dev
  # core libraries
  libeigen3-dev libspdlog-dev prometheus-cpp-dev libyaml-cpp-dev libcli11-dev nlohmann-json3-dev
  libsqlite3-dev libopencv-dev opencv-data
  # XNNPACK: the face nets' default inference library (models/faces/net_backend.h)
  libxnnpack-dev libpthreadpool-dev
  # DAOR training (models/daor, rubi-train-daor): C++ PyTorch 1.13, CPU; optional for
  # CMake (DAOR is skipped without it), installed here so CI builds and tests it
  libtorch-dev
  # real photos (OpenCV's sample images) used as clutter by `rubi-train coil`
  opencv-doc
  # tests and benchmarks
  libgtest-dev libgmock-dev libbenchmark-dev
  # PostgreSQL store backend: the server the tests start themselves
  # (tests/support/postgres_server.h) and the libpq / libpqxx client libraries
  postgresql-15 libpq-dev libpqxx-dev
  # gRPC load balancer in front of rubid replicas (deploy/haproxy)
  haproxy
  # promtool, which checks the alert rules in deploy/prometheus (tests/deploy)
  prometheus
  # foreign client test (Python grpcio)
  python3 python3-grpcio python3-grpc-tools
  # the Python client package (client/python): pip installs it from the checkout
  python3-protobuf python3-pip python3-setuptools python3-wheel
  # the plots of loadtest/capacity.py (docs/capacity.md)
  python3-matplotlib
  # teacher dashboard (cpp-httplib) and its headless-browser test
  libcpp-httplib-dev chromium
  # deployment tests (tests/deploy): the .deb (cpack + dpkg-shlibdeps), its systemd unit
  # (systemd-analyze), containers (dockerd started by the test, base images from debootstrap,
  # Debian's docker-compose)
  dpkg-dev systemd docker.io debootstrap docker-compose
)

# Node.js + npm fetch the pinned face-api weights (scripts/fetch-face-models.sh)
# and run the JS reference the agreement tests compare against. A machine that
# already has a node on PATH (e.g. a newer one) keeps it.
if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
  packages+=(nodejs npm)
fi

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#packages[@]} packages present"
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "setup: need root or sudo to install: ${missing[*]}" >&2; exit 1; }
  SUDO=sudo
fi
echo "setup: installing ${#missing[@]} packages: ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"

# Debian's prometheus package enables and starts a Prometheus server on :9090
# (on a machine that runs systemd). rubi needs only its promtool, and a server
# of its own would hold :9090 and fill /var/lib/prometheus; so when this run
# installed the package, stop and disable that service again. A Prometheus
# that was installed before is left as it is.
for p in "${missing[@]}"; do
  if [ "$p" = prometheus ] && [ -d /run/systemd/system ] && command -v systemctl >/dev/null; then
    echo "setup: stopping and disabling the prometheus service the package started (only promtool is used)"
    $SUDO systemctl disable --now prometheus.service || true
  fi
done
