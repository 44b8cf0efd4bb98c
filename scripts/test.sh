#!/usr/bin/env bash
# Installs dependencies, builds everything and runs all tests (the README's test command).
#   BUILD_DIR (default build), DLF_SANITIZE=1 for an ASan+UBSan build in build-asan,
#   CTEST_EXCLUDE (a ctest -E regex of tests to leave out; default none).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
BUILD_DIR=${BUILD_DIR:-build}
EXTRA=()
if [ "${DLF_SANITIZE:-0}" = 1 ]; then
  BUILD_DIR=${BUILD_DIR/#build/build-asan}
  EXTRA=(-DDLF_SANITIZE=ON -DCMAKE_BUILD_TYPE=RelWithDebInfo -DDLF_BUILD_BENCHMARKS=OFF)
fi
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release "${EXTRA[@]}"
cmake --build "$BUILD_DIR" -j"${JOBS:-2}"
EXCLUDE=()
[ -n "${CTEST_EXCLUDE:-}" ] && EXCLUDE=(-E "$CTEST_EXCLUDE")
ctest --test-dir "$BUILD_DIR" --output-on-failure -j"${JOBS:-2}" --timeout 900 "${EXCLUDE[@]}"
