#!/usr/bin/env bash
# Installs every dependency of DeepLiDARFlow-native by Debian 12 package name.
# Idempotent: when everything is present it only runs dpkg-query and exits.
set -euo pipefail
# ocl-icd-opencl-dev: Debian's dnnl-config.cmake calls find_package(OpenCL) (its GPU runtime);
# without the OpenCL headers and loader library configuring fails on a bare machine.
PKGS=(
  build-essential cmake pkg-config git
  libceres-dev libsuitesparse-dev libeigen3-dev
  libopencv-dev libopencv-contrib-dev
  libgflags-dev libgoogle-glog-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  nlohmann-json3-dev libssl-dev libsnappy-dev libdnnl-dev ocl-icd-opencl-dev libgoogle-perftools-dev
  python3-torch python3-numpy python3-opencv python3-tqdm python3-dev pybind11-dev
)
missing=()
for p in "${PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#PKGS[@]} packages present"
  exit 0
fi
echo "install-deps: installing ${missing[*]}"
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
