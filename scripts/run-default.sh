#!/usr/bin/env bash
# The README's main command: installs, builds, generates the embedded default example data
# (synthetic KITTI-layout frames of the fixed test split, with LiDAR and exact ground truth)
# and runs the whole pipeline on it with the default model (models/): network, network +
# refined, conventional (MonoLiDAR-Flow), conventional + refined, with the metrics table.
#   OUT (default out/default), FRAMES (default 2), BUILD_DIR (default build)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
BUILD_DIR=${BUILD_DIR:-build}
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release > /dev/null
cmake --build "$BUILD_DIR" -j"${JOBS:-2}" --target dlf-synth dlf-run dlf-eval
BIN="$BUILD_DIR/bin"
OUT=${OUT:-out/default}
DATA="$OUT/data"
mkdir -p "$OUT"
"$BIN/dlf-synth" --out "$DATA" --split test --count "${FRAMES:-2}" --lidar_points 5000
"$BIN/dlf-run" --root "$DATA" --out "$OUT/results"
echo "run-default: outputs in $OUT/results (KITTI PNGs, pictures, panels, summary JSON; PFM and PLY with dlf-run --pfm --ply)"
