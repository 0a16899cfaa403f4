#!/usr/bin/env bash
# Configures and builds rubi into $RUBI_BUILD (default: build/).
set -euo pipefail
cd "$(dirname "$0")/.."
build=${RUBI_BUILD:-build}
jobs=${RUBI_JOBS:-$(nproc)}
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=${RUBI_BUILD_TYPE:-RelWithDebInfo} >/dev/null
cmake --build "$build" -j "$jobs"
