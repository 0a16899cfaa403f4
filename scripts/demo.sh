#!/usr/bin/env bash
# The demo: a SIMULATED toy world (rubi-sim), served by a real rubid, driven by
# rubictl. Prints accuracy after 0..5 actions for the random, sequential and
# infogain policies over the same random starts.
#
#   RUBI_BUILD=build scripts/demo.sh      (run from the repository root)
#
# Env: RUBI_BUILD (build dir, default "build"), DEMO_EPISODES (default 300),
# DEMO_SEED (default 1), DEMO_DIR (default var/demo).
set -euo pipefail

build="${RUBI_BUILD:-build}"
episodes="${DEMO_EPISODES:-300}"
seed="${DEMO_SEED:-1}"
dir="${DEMO_DIR:-var/demo}"

rubi_sim="$build/models/rubi-sim"
rubid="$build/server/rubid"
rubictl="$build/client/rubictl"
for bin in "$rubi_sim" "$rubid" "$rubictl"; do
  if [[ ! -x "$bin" ]]; then
    echo "demo: $bin is missing; build first (cmake --build $build -j2)" >&2
    exit 1
  fi
done

mkdir -p "$dir"
echo "== generating the simulated world into $dir (seed $seed)"
"$rubi_sim" --out-model "$dir/model" --out-tracks "$dir/test_tracks.csv" --seed "$seed" \
  --name sim-toys

port_file="$dir/rubid.port"
log="$dir/rubid.log"
rm -f "$port_file"
echo "== starting rubid (log: $log)"
"$rubid" --listen 127.0.0.1:0 --port-file "$port_file" --metrics-listen "" \
  --model-dir "$dir/model" >"$log" 2>&1 &
rubid_pid=$!

stop_rubid() {
  if kill -0 "$rubid_pid" 2>/dev/null; then
    kill -TERM "$rubid_pid"
    wait "$rubid_pid" || true
  fi
}
trap 'stop_rubid' EXIT

for _ in $(seq 1 100); do
  if [[ -s "$port_file" ]]; then break; fi
  if ! kill -0 "$rubid_pid" 2>/dev/null; then
    echo "demo: rubid exited during start-up; its log:" >&2
    cat "$log" >&2
    exit 1
  fi
  sleep 0.1
done
if [[ ! -s "$port_file" ]]; then
  echo "demo: rubid wrote no port file within 10 s; its log:" >&2
  cat "$log" >&2
  exit 1
fi
target="127.0.0.1:$(cat "$port_file")"

healthy=0
for _ in $(seq 1 50); do
  if "$rubictl" --target "$target" --timeout 1 health >/dev/null 2>&1; then
    healthy=1
    break
  fi
  sleep 0.1
done
if [[ $healthy -ne 1 ]]; then
  echo "demo: rubid at $target never reported SERVING" >&2
  "$rubictl" --target "$target" health >&2 || true
  exit 1
fi
echo "== rubid serving on $target"
"$rubictl" --target "$target" models --model sim-toys

echo "== $episodes episodes per policy, 6 views each (5 actions)"
"$rubictl" --target "$target" --timeout 10 run --model sim-toys \
  --tracks "$dir/test_tracks.csv" --policy random,sequential,infogain \
  --episodes "$episodes" --max-steps 6 --seed "$seed" --csv "$dir/accuracy.csv"

echo "== stopping rubid"
trap - EXIT
kill -TERM "$rubid_pid"
if ! wait "$rubid_pid"; then
  echo "demo: rubid exited with an error on SIGTERM; its log:" >&2
  cat "$log" >&2
  exit 1
fi
echo "== done; table also in $dir/accuracy.csv"
