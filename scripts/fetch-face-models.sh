#!/usr/bin/env bash
# Fetches the pretrained face nets of the npm package @vladmandic/face-api (MIT), pinned to one
# version and checked against its published sha512 integrity, and unpacks
#   package/model/*          -> ${RUBI_MODELS:-var/models}/face-api/
#   package/demo/sample*.jpg -> ${RUBI_MODELS:-var/models}/face-api-demo/
# The tarball is cached in ${RUBI_CACHE:-var/cache}. Idempotent: with a verified tarball in the
# cache it does not touch the network; it re-extracts only when the pinned version changed or files
# are missing. Any integrity mismatch aborts with a non-zero exit and removes the bad tarball.
# The daemon itself never downloads anything: it only reads ${RUBI_MODELS}/face-api.
set -euo pipefail

readonly PKG="@vladmandic/face-api"
readonly VERSION="1.7.15"
readonly INTEGRITY="sha512-WDMmK3CfNLo8jylWqMoQgf4nIst3M0fzx1dnac96wv/dvMTN4DxC/Pq1DGtduDk1lktCamQ3MIDXFnvrdHTXDw=="
readonly TARBALL="vladmandic-face-api-${VERSION}.tgz"

cd "$(dirname "$0")/.."
cache="${RUBI_CACHE:-var/cache}"
models="${RUBI_MODELS:-var/models}"
mkdir -p "$cache" "$models"

integrity_of() {
  printf 'sha512-%s' "$(openssl dgst -sha512 -binary "$1" | base64 -w0)"
}

tgz="$cache/$TARBALL"
if [ -f "$tgz" ] && [ "$(integrity_of "$tgz")" != "$INTEGRITY" ]; then
  echo "fetch-face-models: cached $tgz fails the integrity check; fetching again" >&2
  rm -f "$tgz"
fi
if [ ! -f "$tgz" ]; then
  command -v npm > /dev/null || { echo "fetch-face-models: npm not found (apt-get install npm)" >&2; exit 1; }
  echo "fetch-face-models: npm pack ${PKG}@${VERSION} into $cache"
  (cd "$cache" && npm pack --silent "${PKG}@${VERSION}" > /dev/null)
  [ -f "$tgz" ] || { echo "fetch-face-models: npm pack did not produce $tgz" >&2; exit 1; }
fi
actual="$(integrity_of "$tgz")"
if [ "$actual" != "$INTEGRITY" ]; then
  rm -f "$tgz"
  echo "fetch-face-models: INTEGRITY MISMATCH for ${PKG}@${VERSION}" >&2
  echo "  expected $INTEGRITY" >&2
  echo "  got      $actual" >&2
  exit 1
fi

stamp="$models/face-api/.version"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "${VERSION} ${INTEGRITY}" ] &&
   [ -f "$models/face-api/face_expression_model-weights_manifest.json" ] &&
   [ -f "$models/face-api-demo/sample1.jpg" ]; then
  echo "fetch-face-models: $models/face-api is up to date (${PKG}@${VERSION})"
  exit 0
fi

tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
tar -xzf "$tgz" -C "$tmp" package/model package/demo
rm -rf "$models/face-api" "$models/face-api-demo"
mkdir -p "$models/face-api" "$models/face-api-demo"
cp "$tmp"/package/model/* "$models/face-api/"
cp "$tmp"/package/demo/sample*.jpg "$models/face-api-demo/"
cp "$tmp"/package/LICENSE "$models/face-api/LICENSE" 2> /dev/null || true
echo "${VERSION} ${INTEGRITY}" > "$stamp"
echo "fetch-face-models: ${PKG}@${VERSION} -> $models/face-api ($(ls "$models/face-api" | wc -l) files)," \
  "$models/face-api-demo ($(ls "$models/face-api-demo" | wc -l) photos)"
