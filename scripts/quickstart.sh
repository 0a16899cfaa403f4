#!/usr/bin/env bash
# The README's main job: install, build, start rubid with embedded defaults and
# the demo object model, and drive it with episodes (scripts/demo.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/fetch-face-models.sh
scripts/build.sh
exec scripts/demo.sh
