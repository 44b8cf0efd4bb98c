#!/usr/bin/env bash
# Builds the libFuzzer targets (clang, ASan + UBSan, build folder build-fuzz) and runs each for
# SECONDS (default 60) on a seed corpus made from ../shared/data and generated files.
#   scripts/fuzz.sh [SECONDS] [TARGET ...]      e.g. scripts/fuzz.sh 600 safetensors ply
# Corpora grow in build-fuzz/corpus/<target>; crashes land in build-fuzz/crashes/<target>/ (then
# the script exits 1 and names them); a summary line per target is printed (executions,
# coverage, new crashes). Regression inputs that once crashed live in fuzz/regressions/<target>/
# and are replayed first.
set -euo pipefail
cd "$(dirname "$0")/.."
SECONDS_PER_TARGET=${1:-60}
shift || true
ALL=(kitti_png pfm flo velodyne ply pcd rig calibration safetensors tf_bundle summary_json)
TARGETS=("$@")
[ ${#TARGETS[@]} -eq 0 ] && TARGETS=("${ALL[@]}")
BUILD=${FUZZ_BUILD_DIR:-build-fuzz}
SHARED=${DLF_SHARED_DATA:-../shared/data}
bash scripts/install-deps.sh >/dev/null
if ! command -v clang++ >/dev/null; then
  echo "fuzz.sh: installing clang and libclang-rt-14-dev"
  apt-get update -qq && apt-get install -y -qq --no-install-recommends clang libclang-rt-14-dev >/dev/null
fi
CC=clang CXX=clang++ cmake -S . -B "$BUILD" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DDLF_BUILD_FUZZERS=ON \
  -DDLF_BUILD_TESTS=OFF -DDLF_BUILD_BENCHMARKS=OFF -DDLF_BUILD_EXAMPLES=OFF -DDLF_BUILD_APPS=ON \
  -DDLF_NATIVE_ARCH=OFF >/dev/null
cmake --build "$BUILD" -j"${JOBS:-2}" --target $(printf 'fuzz_%s ' "${TARGETS[@]}") dlf-synth >/dev/null

# Seed corpora: real files from ../shared/data and one generated frame's files.
SEEDS="$BUILD/seeds"
if [ ! -d "$SEEDS/frame" ]; then
  "$BUILD/bin/dlf-synth" --out "$SEEDS/frame" --split test --count 1 --width 96 --height 64 --lidar_points 100 --quiet
fi
seed() {  # seed TARGET FILE...
  local dir="$BUILD/corpus/$1"; shift
  mkdir -p "$dir"
  for f in "$@"; do [ -f "$f" ] && cp -n "$f" "$dir/" 2>/dev/null || true; done
}
F="$SEEDS/frame"
seed kitti_png "$F"/disp_occ_0/*.png "$F"/flow_occ/*.png "$F"/obj_map/*.png "$SHARED"/kitti-flow/flow_gt.png
seed pfm "$SHARED"/ft3d-disparity/*.pfm
seed velodyne "$F"/velodyne/*.bin
seed calibration "$F"/calib_cam_to_cam/*.txt
seed summary_json "$F"/synth_meta/*.json
seed tf_bundle "$SHARED"/tf-bundles/saved_model_half_plus_two_cpu/variables.index
seed safetensors models/deeplidarflow-default.safetensors
if [ ! -f "$BUILD/corpus/flo/seed.flo" ]; then  # a 2x1 Middlebury .flo
  mkdir -p "$BUILD/corpus/flo"
  printf 'PIEH\x02\x00\x00\x00\x01\x00\x00\x00\x00\x00\x80\x3f\x00\x00\x00\x40\x00\x00\x40\x40\x00\x00\x80\x40' \
    > "$BUILD/corpus/flo/seed.flo"
fi
if [ ! -f "$BUILD/corpus/ply/seed.ply" ]; then
  mkdir -p "$BUILD/corpus/ply"
  printf 'ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n' \
    > "$BUILD/corpus/ply/seed.ply"
fi
if [ ! -f "$BUILD/corpus/pcd/seed.pcd" ]; then
  mkdir -p "$BUILD/corpus/pcd"
  printf 'VERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n1 2 3 0.5\nnan nan nan 0\n' \
    > "$BUILD/corpus/pcd/seed.pcd"
  printf 'VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary\n\x00\x00\x80\x3f\x00\x00\x00\x40\x00\x00\x40\x40' \
    > "$BUILD/corpus/pcd/seed_binary.pcd"
fi
if [ ! -f "$BUILD/corpus/rig/seed.json" ]; then
  mkdir -p "$BUILD/corpus/rig"
  printf '{"camera": {"width": 64, "height": 48, "fx": 50, "fy": 50, "cx": 32, "cy": 24, "distortion": [0.1, 0, 0, 0]}, "camera_from_lidar": [[0,-1,0,0],[0,0,-1,0],[1,0,0,0]]}\n' \
    > "$BUILD/corpus/rig/seed.json"
fi

# Every committed regression input is also a seed (they are small: headers that claim huge
# sizes); the PCD header whose record size times point count wraps to 0 (2^34 bytes x 2^30
# points, about 5.5 MB of header) is generated here and replayed, not fuzzed.
for d in fuzz/regressions/*/; do
  t=$(basename "$d")
  seed "$t" "$d"*
done
GEN="$BUILD/regressions-generated/pcd"
if [ ! -f "$GEN/record_wrap.pcd" ]; then
  mkdir -p "$GEN"
  /usr/bin/python3 - "$GEN/record_wrap.pcd" <<'PY'
import sys
n = 1 << 19
names = "FIELDS x y z" + " p" * (n - 3)
with open(sys.argv[1], "w") as f:
    f.write(names + "\nSIZE" + " 8" * n + "\nTYPE" + " F" * n + "\nCOUNT" + " 4096" * n +
            "\nWIDTH 1073741824\nHEIGHT 1\nPOINTS 1073741824\nDATA binary\n")
PY
fi

status=0
for t in "${TARGETS[@]}"; do
  exe="$BUILD/bin/fuzz_$t"
  mkdir -p "$BUILD/corpus/$t" "$BUILD/crashes/$t"
  for r in fuzz/regressions/$t/* "$BUILD"/regressions-generated/$t/*; do
    [ -f "$r" ] || continue
    "$exe" "$r" >/dev/null 2>&1 || { echo "fuzz.sh: $t: regression input $r crashes again"; status=1; }
  done
  # -max_len covers the largest seed (at least 1 MiB), so header-driven seeds are not cut.
  max_len=$(find "$BUILD/corpus/$t" -type f -printf '%s\n' | sort -n | tail -1)
  if [ -z "$max_len" ] || [ "$max_len" -lt 1048576 ]; then max_len=1048576; fi
  log="$BUILD/fuzz_$t.log"
  set +e
  "$exe" "$BUILD/corpus/$t" -max_total_time="$SECONDS_PER_TARGET" -rss_limit_mb=2048 -max_len="$max_len" \
    -artifact_prefix="$BUILD/crashes/$t/" -print_final_stats=1 > "$log" 2>&1
  rc=$?
  set -e
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo '?')
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | grep -o '[0-9]*' || echo '?')
  crashes=$(ls "$BUILD/crashes/$t" 2>/dev/null | wc -l)
  echo "fuzz.sh: $t: ${SECONDS_PER_TARGET} s, $execs executions, coverage $cov edges, corpus $(ls "$BUILD/corpus/$t" | wc -l) inputs, max_len $max_len, crash files $crashes (rc $rc)"
  if [ "$rc" -ne 0 ] || [ "$crashes" -gt 0 ]; then status=1; ls "$BUILD/crashes/$t"; fi
done
exit $status
