#!/usr/bin/env bash
# The README's test command (and what CI runs): install, build, run every test.
# Tests that need ../shared (datasets, detector files) skip with a message when
# it is absent.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/fetch-face-models.sh
scripts/build.sh
build=${RUBI_BUILD:-build}
ctest --test-dir "$build" --output-on-failure --timeout 300 -j "${RUBI_TEST_JOBS:-2}"
