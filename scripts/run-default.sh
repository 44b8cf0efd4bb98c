#!/usr/bin/env bash
# The README's main command: installs, builds, generates the embedded default example data
# (synthetic KITTI-layout frames) and runs the pipeline on it with the default model.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
BUILD_DIR=${BUILD_DIR:-build}
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release -DDLF_BUILD_TESTS=OFF > /dev/null
cmake --build "$BUILD_DIR" -j"${JOBS:-2}"
OUT=${OUT:-out/default}
mkdir -p "$OUT"
BIN="$BUILD_DIR/bin"
echo "run-default: tools built in $BIN: $(ls "$BIN" | tr '\n' ' ')"
