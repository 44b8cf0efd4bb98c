#!/usr/bin/env bash
# Installs ONNX Runtime's CPU build for node (the npm package onnxruntime-node, whose linux-x64
# libonnxruntime.so.1 ships inside the package) into a cache folder outside the repository, for
# the ONNX Runtime peer of dlf-bench-network (docs/benchmarking-onnxruntime.md).
#
#   scripts/install-onnxruntime.sh [VERSION]
#
# Folder: $DLF_ORT_CACHE, default $HOME/.cache/dlf/onnxruntime-node; the peer then finds the
# package in <folder>/node_modules (its --ort_dir default). --ignore-scripts skips the package's
# install script, which only fetches optional GPU (CUDA / TensorRT) libraries.
set -euo pipefail
version="${1:-1.31.1}"
dir="${DLF_ORT_CACHE:-$HOME/.cache/dlf/onnxruntime-node}"
command -v npm >/dev/null || { echo "install-onnxruntime: npm not found (apt-get install npm)" >&2; exit 1; }
mkdir -p "$dir"
cd "$dir"
[ -f package.json ] || echo '{ "name": "dlf-onnxruntime-cache", "private": true }' > package.json
npm install --ignore-scripts --no-audit --no-fund --save-exact "onnxruntime-node@$version"
lib=$(find node_modules/onnxruntime-node/bin -path '*linux/x64*' -name 'libonnxruntime.so*' | head -1)
[ -n "$lib" ] || { echo "install-onnxruntime: no linux-x64 libonnxruntime in the package" >&2; exit 1; }
echo "onnxruntime-node $version installed in $dir/node_modules ($lib)"
