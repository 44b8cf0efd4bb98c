#!/usr/bin/env bash
# Fault test: kills dlf-batch and dlf-synth with SIGKILL at random moments, N times each
# (default 50), resumes them, and checks that the result equals an uninterrupted run: every
# output readable, no frame lost or counted twice, no temporary file left, the final metrics
# table and the synthetic files byte-identical.
#   scripts/kill-loop.sh [N] [BUILD_DIR]
set -uo pipefail
cd "$(dirname "$0")/.."
N=${1:-50}
BIN=${2:-build}/bin
W=$(mktemp -d /tmp/dlf-kill.XXXXXX)
trap 'rm -rf "$W"' EXIT
fail() { echo "kill-loop: FAIL: $*"; exit 1; }
rand_sleep() { sleep "$(awk -v s=$RANDOM 'BEGIN { srand(s); printf "%.2f", 0.05 + rand() * '"$1"' }')"; }

SYNTH=(--split test --count 6 --width 320 --height 96 --lidar_points 500 --quiet)
"$BIN/dlf-synth" --out "$W/ref_data" "${SYNTH[@]}" >/dev/null || fail "reference dlf-synth"
"$BIN/dlf-run" --write_demo_weights "$W/demo.safetensors" >/dev/null 2>&1
BATCH=(--root "$W/ref_data" --model "$W/demo.safetensors" --levels 1 --iterations 2 --threads 1
       --methods conventional,conventional_refined --ply=false --pfm=false)
"$BIN/dlf-batch" "${BATCH[@]}" --out "$W/ref_out" >/dev/null 2>&1 || fail "reference dlf-batch"

# dlf-synth: killed N times while writing 24 frames into the same root, then one complete run.
SYNTH24=(--split test --count 24 --width 320 --height 96 --lidar_points 500 --quiet)
"$BIN/dlf-synth" --out "$W/ref_data24" "${SYNTH24[@]}" >/dev/null || fail "reference dlf-synth (24 frames)"
kills=0
for i in $(seq 1 "$N"); do
  "$BIN/dlf-synth" --out "$W/data" "${SYNTH24[@]}" >/dev/null 2>&1 &
  pid=$!
  rand_sleep 0.8
  kill -9 "$pid" 2>/dev/null && kills=$((kills + 1))
  wait "$pid" 2>/dev/null
done
"$BIN/dlf-synth" --out "$W/data" "${SYNTH24[@]}" >/dev/null || fail "resumed dlf-synth"
left=$(find "$W/data" -name '*.dlf-tmp.*' | wc -l)
[ "$left" -eq 0 ] || fail "dlf-synth left $left temporary files"
diff -r "$W/ref_data24" "$W/data" >/dev/null || fail "dlf-synth output differs from the uninterrupted run"
echo "kill-loop: dlf-synth: $kills kills, resumed output byte-identical, no temporary left"

# dlf-batch: killed N times, then resumed to the end (complete frames are skipped). Four runs
# in five recompute every frame (--force) so that a kill always finds work in flight; every
# fifth resumes as a user would.
kills=0
for i in $(seq 1 "$N"); do
  force=--force
  [ $((i % 5)) -eq 0 ] && force=--noforce
  "$BIN/dlf-batch" "${BATCH[@]}" --out "$W/out" "$force" >/dev/null 2>&1 &
  pid=$!
  rand_sleep 3
  kill -9 "$pid" 2>/dev/null && kills=$((kills + 1))
  wait "$pid" 2>/dev/null
done
"$BIN/dlf-batch" "${BATCH[@]}" --out "$W/out" > "$W/final.txt" 2>&1 || fail "resumed dlf-batch: $(tail -1 "$W/final.txt")"
left=$(find "$W/out" -name '*.dlf-tmp.*' | wc -l)
[ "$left" -eq 0 ] || fail "dlf-batch left $left temporary files"
# Every estimate readable and the table as uninterrupted (times aside: they are measured).
for m in conventional conventional_refined; do
  "$BIN/dlf-eval" --gt "$W/ref_data" --est "$W/out/$m" --json "$W/eval_$m.json" --quiet || fail "dlf-eval $m"
done
# metrics.json without its measured times.
strip_times() {
  /usr/bin/python3 -c '
import json, sys
def drop(x):
    if isinstance(x, dict):
        return {k: drop(v) for k, v in x.items() if "time" not in k and "seconds" not in k}
    if isinstance(x, list):
        return [drop(v) for v in x]
    return x
print(json.dumps(drop(json.load(open(sys.argv[1]))), sort_keys=True, indent=1))' "$1"
}
diff <(strip_times "$W/ref_out/metrics.json") <(strip_times "$W/out/metrics.json") >/dev/null ||
  fail "final table differs from the uninterrupted run"
frames=$(grep -o '"num_frames": *[0-9]*' "$W/eval_conventional.json" | grep -o '[0-9]*$')
[ "$frames" = 6 ] || fail "dlf-eval counted $frames frames, expected 6"
echo "kill-loop: dlf-batch: $kills kills, resumed table identical (times aside), 6 frames once each, no temporary left"
echo "kill-loop: PASS"
