#!/usr/bin/env bash
# Builds rubi's container images on a machine with a Docker engine and no image registry:
#   1. base images debian:12 and debian:12-slim (the Dockerfiles' FROM names) from a Debian
#      bootstrap: `debootstrap --variant=minbase bookworm` + `docker import`; skipped when the
#      image exists. The root file system is cached as a tarball in ${RUBI_CACHE:-var/cache}.
#   2. the inputs the rubid image copies, staged in var/docker/ (the only part of var/ that
#      .dockerignore lets into the context): the rubi .deb (`cpack -G DEB` from the build dir,
#      or $RUBI_DEB), the face-api weights fetched and checked on THIS host by
#      scripts/fetch-face-models.sh (a container cannot reach the npm registry), and optionally
#      AOR models (every model folder under $RUBI_AOR_MODELS).
#   3. rubi/rubid (deploy/docker/Dockerfile), rubi/postgres and rubi/prometheus (for compose.yaml),
#      installing only Debian packages inside.
# Usage: deploy/docker/build-images.sh [--base-only] [--no-compose-images]
# Env: DOCKER (CLI; default: Debian's /usr/bin/docker when present), RUBI_BUILD (build dir,
# default build), RUBI_DEBIAN_MIRROR / RUBI_DEBIAN_SECURITY_MIRROR (default: the ones this host's
# apt uses, read from /etc/apt/sources.list{,.d/*}), RUBI_DEB, RUBI_AOR_MODELS, RUBI_CACHE.
set -euo pipefail
cd "$(dirname "$0")/../.."

base_only=0
compose_images=1
for arg in "$@"; do
  case "$arg" in
    --base-only) base_only=1 ;;
    --no-compose-images) compose_images=0 ;;
    *) echo "build-images: unknown argument $arg" >&2; exit 2 ;;
  esac
done

if [ -z "${DOCKER:-}" ]; then
  if [ -x /usr/bin/docker ]; then DOCKER=/usr/bin/docker; else DOCKER=docker; fi
fi
export DOCKER_BUILDKIT=0   # the classic builder: Debian's docker.io has no buildx
build=${RUBI_BUILD:-build}
cache=${RUBI_CACHE:-var/cache}
log() { echo "build-images: $*"; }

# The first URI this host's apt uses for a suite (deb822 .sources or one-line .list files).
host_mirror() {
  local suite=$1 f
  for f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list /etc/apt/sources.list.d/*.sources; do
    [ -f "$f" ] || continue
    case "$f" in
      *.sources)
        awk -v s="$suite" '
          /^[[:space:]]*$/ { if (uri != "" && hit && deb) { print uri; exit } uri=""; hit=0; deb=0; next }
          /^URIs:/ { uri=$2 }
          /^Types:/ { for (i=2;i<=NF;i++) if ($i=="deb") deb=1 }
          /^Suites:/ { for (i=2;i<=NF;i++) if ($i==s) hit=1 }
          END { if (uri != "" && hit && deb) print uri }' "$f" | head -n1 ;;
      *)
        sed -e 's/\[[^]]*\]//' "$f" | awk -v s="$suite" '$1=="deb" && $3==s { print $2; exit }' ;;
    esac
  done | head -n1
}

mirror=${RUBI_DEBIAN_MIRROR:-$(host_mirror bookworm)}
mirror=${mirror:-http://deb.debian.org/debian}
security=${RUBI_DEBIAN_SECURITY_MIRROR:-$(host_mirror bookworm-security)}

have_image() { "$DOCKER" image inspect "$1" > /dev/null 2>&1; }

make_base() {
  if have_image debian:12 && have_image debian:12-slim; then
    log "debian:12 and debian:12-slim exist; not bootstrapping"
    return
  fi
  command -v debootstrap > /dev/null || { echo "build-images: debootstrap not found (apt-get install debootstrap)" >&2; exit 1; }
  mkdir -p "$cache"
  local key tarball
  key=$(printf '%s %s' "$mirror" "$security" | sha256sum | cut -c1-12)
  tarball="$cache/debian-bookworm-minbase-$key.tar"
  if [ ! -s "$tarball" ]; then
    local root
    root=$(mktemp -d)
    trap 'rm -rf "$root"' RETURN
    log "debootstrap --variant=minbase bookworm from $mirror (about a minute)"
    debootstrap --variant=minbase bookworm "$root" "$mirror" > "$root.log" 2>&1 ||
      { tail -n 20 "$root.log" >&2; rm -f "$root.log"; exit 1; }
    rm -f "$root.log"
    {
      echo "deb $mirror bookworm main"
      echo "deb $mirror bookworm-updates main"
      [ -n "$security" ] && echo "deb $security bookworm-security main"
    } > "$root/etc/apt/sources.list"
    # as in Debian's own images: no package lists, no apt caches, no documentation
    rm -rf "$root"/var/lib/apt/lists/* "$root"/var/cache/apt/*.bin "$root"/usr/share/doc/* \
      "$root"/usr/share/man/* "$root"/usr/share/info/*
    tar --numeric-owner -C "$root" -cf "$tarball.tmp" . && mv "$tarball.tmp" "$tarball"
  else
    log "reusing the bootstrap $tarball"
  fi
  for tag in debian:12 debian:12-slim; do
    if have_image "$tag"; then continue; fi
    "$DOCKER" import --change 'CMD ["bash"]' "$tarball" "$tag" > /dev/null
    log "imported $tag"
  done
}

stage_inputs() {
  local stage=var/docker
  rm -rf "$stage"
  mkdir -p "$stage/aor"
  if [ -n "${RUBI_DEB:-}" ]; then
    cp "$RUBI_DEB" "$stage/rubi.deb"
  else
    [ -x "$build/server/rubid" ] || { echo "build-images: $build/server/rubid is not built (scripts/build.sh)" >&2; exit 1; }
    local pkg
    pkg=$(mktemp -d)
    (cd "$build" && cpack -G DEB -B "$pkg" > "$pkg/cpack.log") ||
      { cat "$pkg/cpack.log" >&2; exit 1; }
    cp "$pkg"/rubi_*.deb "$stage/rubi.deb"
    rm -rf "$pkg"
  fi
  # The weights: fetched and integrity-checked here, on the host (idempotent, offline when cached).
  scripts/fetch-face-models.sh
  cp -r "${RUBI_MODELS:-var/models}/face-api" "$stage/face-api"
  if [ -n "${RUBI_AOR_MODELS:-}" ]; then
    local m
    for m in "$RUBI_AOR_MODELS"/*/; do
      [ -f "$m/manifest.json" ] && cp -r "$m" "$stage/aor/$(basename "$m")"
    done
  fi
  log "staged $(du -sh "$stage" | cut -f1) in $stage: rubi.deb, face-api ($(ls "$stage/face-api" | wc -l) files), aor ($(ls "$stage/aor" | wc -l) models)"
}

make_base
[ "$base_only" -eq 1 ] && exit 0
stage_inputs
log "docker build rubi/rubid"
"$DOCKER" build -q -f deploy/docker/Dockerfile -t rubi/rubid . > /dev/null
if [ "$compose_images" -eq 1 ]; then
  log "docker build rubi/postgres, rubi/prometheus"
  "$DOCKER" build -q -f deploy/docker/postgres/Dockerfile -t rubi/postgres deploy/docker/postgres > /dev/null
  "$DOCKER" build -q -f deploy/docker/prometheus/Dockerfile -t rubi/prometheus deploy/docker > /dev/null
fi
log "done: $("$DOCKER" image ls --format '{{.Repository}}:{{.Tag}}' | grep -E '^(rubi|debian)/?' | sort | tr '\n' ' ')"
