#!/usr/bin/env bash
# Installs the library into a temporary prefix (cmake --install) and builds and runs
# examples/consumer against the installed package (find_package(deeplidarflow), dlf::dlf).
#   BUILD_DIR (default build): an already configured and built tree.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
PREFIX=$(mktemp -d /tmp/dlf-install.XXXXXX)
CONSUMER_BUILD=$(mktemp -d /tmp/dlf-consumer.XXXXXX)
trap 'rm -rf "$PREFIX" "$CONSUMER_BUILD"' EXIT
# cmake --install needs every installed target built (libraries and the dlf-* tools); in CI the
# tree is built already and this is a no-op. NO_BUILD=1 skips it.
if [ "${NO_BUILD:-0}" != 1 ]; then cmake --build "$BUILD_DIR" -j"${JOBS:-2}"; fi
cmake --install "$BUILD_DIR" --prefix "$PREFIX" > "$CONSUMER_BUILD/install.log"
test -f "$PREFIX/include/dlf/dlf.h"
test -f "$PREFIX/lib/cmake/deeplidarflow/deeplidarflowConfig.cmake" || test -f "$PREFIX/lib64/cmake/deeplidarflow/deeplidarflowConfig.cmake"
cmake -S examples/consumer -B "$CONSUMER_BUILD" -DCMAKE_PREFIX_PATH="$PREFIX" -DCMAKE_BUILD_TYPE=Release > "$CONSUMER_BUILD/configure.log"
cmake --build "$CONSUMER_BUILD" -j"${JOBS:-2}"
"$CONSUMER_BUILD/consumer"
# The Python module from the install (when it was built): imported from the prefix's
# site-packages with the installed default model, outside the build and source trees.
PYMOD=$(find "$PREFIX" -name 'deeplidarflow*.so' -print -quit)
if [ -n "$PYMOD" ]; then
  (cd /tmp && PYTHONPATH=$(dirname "$PYMOD") /usr/bin/python3 -c \
    "import deeplidarflow as d; import numpy as np; d.SceneFlowEstimator(d.Rig(721.5, 721.5, 609.6, 172.9, 0.54, np.eye(4)), methods=['network']); print('python module', d.__version__, 'imported from the install')")
fi
echo "check-install: OK (installed into $PREFIX, consumer built and ran)"
