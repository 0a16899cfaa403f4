#!/usr/bin/env bash
# The demo: a real rubid driven by rubictl, printing accuracy after 0..N
# actions per policy over the same random starts.
#
#   - With COIL-20 at ../shared/data/objects/coil20 (relative to the repo; or
#     DEMO_COIL=DIR): a REALLY TRAINED model. `rubi-train coil` turns COIL-20
#     into the GERMS-like image benchmark, `rubi-train train` fits the image
#     classifier, DQL and BTS + LSTM (i1..i3), and `rubictl run-images` drives
#     episodes with the test tracks' IMAGES (the daemon classifies each one):
#     random vs infogain vs lstm-i3 vs dql (docs/aor-learning.md, "Demo").
#   - Without it (a fresh machine): still a REALLY TRAINED model, on
#     PROCEDURAL objects: `rubi-train make-procedural` renders 16 toy objects
#     into a GERMS-like image dataset (smaller than COIL's so that training
#     stays around a minute: 24 frames per track, LSTM 2 epochs, no
#     validation split; the output says so), then the same train +
#     run-images steps as above.
#   - Only if that training fails (or DEMO_SIMULATED=1): the SIMULATED toy
#     world (rubi-sim) with belief tracks and the random, sequential and
#     infogain policies, and the output says so.
#
#   RUBI_BUILD=build scripts/demo.sh      (run from the repository root)
#
# Env: RUBI_BUILD (build dir, default "build"), DEMO_EPISODES (default 300),
# DEMO_SEED (default 1), DEMO_DIR (default var/demo), RUBI_SHARED (the shared
# data directory, default ../shared next to the repo; point it at a missing
# directory to see what a fresh machine does), DEMO_COIL (COIL-20 directory,
# default $RUBI_SHARED/data/objects/coil20), DEMO_SIMULATED=1 (force the
# simulated world), DEMO_REUSE=1 (keep an already trained model instead of
# retraining).
set -euo pipefail

build="${RUBI_BUILD:-build}"
episodes="${DEMO_EPISODES:-300}"
seed="${DEMO_SEED:-1}"
dir="${DEMO_DIR:-var/demo}"
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
shared="${RUBI_SHARED:-$repo/../shared}"
coil="${DEMO_COIL:-$shared/data/objects/coil20}"

rubi_sim="$build/models/rubi-sim"
rubi_train="$build/models/aor_learn/rubi-train"
rubid="$build/server/rubid"
rubictl="$build/client/rubictl"
for bin in "$rubi_sim" "$rubid" "$rubictl"; do
  if [[ ! -x "$bin" ]]; then
    echo "demo: $bin is missing; build first (cmake --build $build -j2)" >&2
    exit 1
  fi
done

mode=simulated
if [[ "${DEMO_SIMULATED:-0}" != 1 ]]; then
  if [[ ! -x "$rubi_train" ]]; then
    echo "demo: $rubi_train is missing; using the simulated world"
  elif [[ -d "$coil" ]]; then
    mode=coil
  else
    mode=procedural
  fi
fi

mkdir -p "$dir"
start_s=$SECONDS
if [[ $mode == coil ]]; then
  model_dir="$dir/coil-train/model"
  model_name=coil20-aor-i3
  echo "== REAL DATA: COIL-20 at $coil -> a really trained model (seed $seed)"
  if [[ "${DEMO_REUSE:-0}" == 1 && -f "$model_dir/observation_classifier.json" ]]; then
    echo "== DEMO_REUSE=1: keeping the model already trained in $model_dir"
  else
    echo "== rubi-train coil: the GERMS-like image benchmark into $dir/coil-data"
    "$rubi_train" coil --coil "$coil" --out "$dir/coil-data" --seed "$seed"
    echo "== rubi-train train: observation model, DQL, BTS + LSTM, i2, i3 (about 2 minutes)"
    "$rubi_train" train --data "$dir/coil-data" --out "$dir/coil-train" --seed "$seed" \
      --relative-bts-height 0
  fi
  echo "== trained in $((SECONDS - start_s)) s"
elif [[ $mode == procedural ]]; then
  model_dir="$dir/procedural-train/model"
  model_name=procedural-aor-i3
  echo "== PROCEDURAL OBJECTS: no COIL-20 at $coil, so a really trained model on toy objects" \
       "rendered here (seed $seed)"
  if [[ "${DEMO_REUSE:-0}" == 1 && -f "$model_dir/observation_classifier.json" ]]; then
    echo "== DEMO_REUSE=1: keeping the model already trained in $model_dir"
  else
    echo "== rubi-train make-procedural: 16 objects (8 look-alike pairs), 3 training + 2 test" \
         "grasps per arm, 24 frames per track (the full benchmark uses 36) into $dir/procedural-data"
    rm -rf "$dir/procedural-data"
    if "$rubi_train" make-procedural --out "$dir/procedural-data" --objects 16 --frames 24 \
         --seed "$seed" &&
       echo "== rubi-train train: observation model, DQL, BTS + LSTM, i2, i3 (demo size:" \
            "LSTM 2 epochs, no validation split; about a minute on an idle 2-core machine)" &&
       "$rubi_train" train --data "$dir/procedural-data" --out "$dir/procedural-train" \
         --seed "$seed" --name procedural-aor --lstm-epochs 2 --no-validate \
         --relative-bts-height 0; then
      :
    else
      echo "== training on procedural objects FAILED (above); falling back to the simulated world"
      mode=simulated
    fi
  fi
  [[ $mode == procedural ]] && echo "== trained in $((SECONDS - start_s)) s"
fi
if [[ $mode == simulated ]]; then
  model_dir="$dir/model"
  model_name=sim-toys
  if [[ "${DEMO_SIMULATED:-0}" == 1 ]]; then
    echo "== SIMULATED WORLD (DEMO_SIMULATED=1)"
  else
    echo "== SIMULATED WORLD: no trained model (rubi-train missing or its training failed)"
  fi
  echo "   this demo uses rubi-sim's simulated toy model and belief tracks, not a trained model"
  echo "== generating the simulated world into $dir (seed $seed)"
  "$rubi_sim" --out-model "$model_dir" --out-tracks "$dir/test_tracks.csv" --seed "$seed" \
    --name sim-toys
fi

port_file="$dir/rubid.port"
log="$dir/rubid.log"
rm -f "$port_file"
echo "== starting rubid (log: $log)"
# A fresh store each run (the classroom part below enrols and records into it).
rm -f "$dir/rubi.db" "$dir/rubi.db-wal" "$dir/rubi.db-shm"
"$rubid" --listen 127.0.0.1:0 --port-file "$port_file" --metrics-listen "" \
  --model-dir "$model_dir" --store "$dir/rubi.db" >"$log" 2>&1 &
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
"$rubictl" --target "$target" models --model "$model_name"

if [[ $mode == coil || $mode == procedural ]]; then
  data_dir="$dir/coil-data"
  [[ $mode == procedural ]] && data_dir="$dir/procedural-data"
  echo "== $episodes image episodes per policy, 5 views each (4 actions), from the test tracks"
  "$rubictl" --target "$target" --timeout 10 run-images --model "$model_name" \
    --tracks "$data_dir" --policy random,infogain,lstm-i3,dql \
    --episodes "$episodes" --max-steps 5 --seed "$seed" --csv "$dir/accuracy.csv"
else
  echo "== $episodes episodes per policy, 6 views each (5 actions) [simulated world]"
  "$rubictl" --target "$target" --timeout 10 run --model sim-toys \
    --tracks "$dir/test_tracks.csv" --policy random,sequential,infogain \
    --episodes "$episodes" --max-steps 6 --seed "$seed" --csv "$dir/accuracy.csv"
fi

# The classroom side: the face-api demo photos play a classroom session (the
# people in them are enrolled, then 8 activities are replayed through
# StreamFrames), and the RUBIGram of who was seen with whom is printed.
robot_sim="$build/client/robot_sim/rubi-robot-sim"
demo_photos="${RUBI_MODELS:-var/models}/face-api-demo"
if [[ -x "$robot_sim" && -f "$demo_photos/sample1.jpg" ]]; then
  echo "== classroom session from the face-api demo photos (rubi-robot-sim demo)"
  if "$robot_sim" --target "$target" demo --demo-dir "$demo_photos" --speed 0 --start now \
       --crops-dir "$dir/crops" >"$dir/robot-sim.log" 2>&1; then
    tail -n 3 "$dir/robot-sim.log"
    echo "== RUBIGram: P(x) per child, then P(x,y) and the chance-corrected P(x,y)-P(x)P(y) per pair (first rows; the teacher dashboard, rubi-dashboard, draws it)"
    "$rubictl" --target "$target" analytics rubigram --classroom demo-classroom | awk 'NR <= 20'  # reads it all: head would SIGPIPE rubictl under pipefail
  else
    echo "demo: the classroom session failed; its log:" >&2
    cat "$dir/robot-sim.log" >&2
    exit 1
  fi
else
  echo "== classroom session skipped: face-api demo photos or rubi-robot-sim missing" \
       "(scripts/fetch-face-models.sh fetches the photos)"
fi

echo "== stopping rubid"
trap - EXIT
kill -TERM "$rubid_pid"
if ! wait "$rubid_pid"; then
  echo "demo: rubid exited with an error on SIGTERM; its log:" >&2
  cat "$log" >&2
  exit 1
fi
echo "== done in $((SECONDS - start_s)) s ($mode); table also in $dir/accuracy.csv"
