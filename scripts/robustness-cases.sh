#!/usr/bin/env bash
# Runs the bad-input cases of docs/robustness.md against the built tools and prints the table
# (case, exit code, first line of stderr). Needs build/bin (scripts/test.sh builds it).
#   scripts/robustness-cases.sh [BUILD_DIR]
set -uo pipefail
cd "$(dirname "$0")/.."
BIN=${1:-build}/bin
W=$(mktemp -d /tmp/dlf-robust.XXXXXX)
trap 'rm -rf "$W"' EXIT
"$BIN/dlf-synth" --out "$W/d" --split test --count 2 --width 320 --height 96 --lidar_points 500 --quiet
"$BIN/dlf-run" --write_demo_weights "$W/demo.safetensors" >/dev/null 2>&1
FAST="--model $W/demo.safetensors --levels 1 --iterations 2 --threads 1 --pfm=false --ply=false --pictures=false --panel=false"
D=$W/d
CAL="--calib_cam_to_cam $D/calib_cam_to_cam/000000.txt --calib_velo_to_cam $D/calib_velo_to_cam/000000.txt"
/usr/bin/python3 - "$W" <<'PY'
import sys, numpy as np, cv2, os
w = sys.argv[1]
cv2.imwrite(f"{w}/tiny.png", np.full((3, 500, 3), 90, np.uint8))
cv2.imwrite(f"{w}/huge.png", np.full((3000, 8000, 3), 90, np.uint8))
l = np.zeros((3, 500), np.uint16); l[1, 250] = 20 * 256; cv2.imwrite(f"{w}/tiny_l.png", l)
l = np.zeros((3000, 8000), np.uint16); l[1500, 4000] = 20 * 256; cv2.imwrite(f"{w}/huge_l.png", l)
PY
mkdir -p "$W/empty/image_2"
: > "$W/empty.bin"
cp -r "$D" "$W/badcal"; printf 'P_rect_02: x\n' > "$W/badcal/calib_cam_to_cam/000000.txt"
cp -r "$D" "$W/far"; /usr/bin/python3 - "$W/far/lidar_0/000000_10.png" <<'PY'
import sys, numpy as np, cv2
p = sys.argv[1]; a = cv2.imread(p, cv2.IMREAD_UNCHANGED); a[a > 0] = 65535; cv2.imwrite(p, a)
PY
"$BIN/dlf-synth" --out "$W/dense" --split test --count 1 --width 640 --height 192 --lidar_points 500 --quiet
cp "$W/dense/disp_occ_0/000000_10.png" "$W/dense/lidar_0/000000_10.png"
cp "$W/dense/disp_dense_1/000000_10.png" "$W/dense/lidar_1/000000_10.png"
/usr/bin/python3 - "$W/st" <<'PY'
import sys, struct
b = sys.argv[1]
def f(name, header, data):
    h = header.encode(); open(f"{b}_{name}.safetensors", "wb").write(struct.pack("<Q", len(h)) + h + data)
f("dup", '{"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]},"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]}}', b"\0" * 4)
f("trailing", '{"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]}}', b"\0" * 8)
PY
row() {  # row "case" command...
  local name="$1"; shift
  local err; err=$("$@" 2>&1 >/dev/null | grep -v '^\[' | head -1 | cut -c1-150)
  local rc=${PIPESTATUS[0]}
  "$@" >/dev/null 2>&1; rc=$?
  printf '| %s | %s | %s |\n' "$name" "$rc" "${err//|/\\|}"
}
echo "| case | exit code | message (first line) |"
echo "|---|---|---|"
row "dense LiDAR (GT as LiDAR, 122,880 points at 640x192), conventional" "$BIN/dlf-run" --root "$W/dense" --frames 000000 --out "$W/o1" $FAST --methods conventional
row "500x3 images" "$BIN/dlf-run" --image0 "$W/tiny.png" --image1 "$W/tiny.png" --lidar0 "$W/tiny_l.png" --lidar1 "$W/tiny_l.png" --out "$W/o2" $FAST
row "8000x3000 images" "$BIN/dlf-run" --image0 "$W/huge.png" --image1 "$W/huge.png" --lidar0 "$W/huge_l.png" --lidar1 "$W/huge_l.png" --out "$W/o3" $FAST
row "dlf-project --width 2e9 --height 2e9" "$BIN/dlf-project" --velodyne "$D/velodyne/000000_10.bin" $CAL --width 2000000000 --height 2000000000 --out_disparity "$W/p.png"
row "--id ../../escaped" "$BIN/dlf-run" --image0 "$D/image_2/000000_10.png" --image1 "$D/image_2/000000_11.png" --lidar0 "$D/lidar_0/000000_10.png" --lidar1 "$D/lidar_1/000000_10.png" --id ../../escaped --out "$W/o4" $FAST
row "empty image_2/ (dlf-run)" "$BIN/dlf-run" --root "$W/empty" --out "$W/o5" $FAST
row "empty scan (dlf-project)" "$BIN/dlf-project" --velodyne "$W/empty.bin" $CAL --width 320 --height 96 --out_disparity "$W/e.png"
row "every LiDAR disparity 255.99 px" "$BIN/dlf-run" --root "$W/far" --frames 000000 --out "$W/o6" $FAST --methods conventional
row "broken calib_cam_to_cam (dlf-densify)" "$BIN/dlf-densify" --root "$W/badcal" --out "$W/o7" --quiet
row "broken calib_cam_to_cam (dlf-infer)" "$BIN/dlf-infer" --root "$W/badcal" --out "$W/o8" --weights "$W/demo.safetensors"
row "safetensors: duplicate key" "$BIN/dlf-infer" --root "$D" --out "$W/o9" --weights "$W/st_dup.safetensors"
row "safetensors: trailing bytes" "$BIN/dlf-infer" --root "$D" --out "$W/o10" --weights "$W/st_trailing.safetensors"
row "unknown flag" "$BIN/dlf-run" --bogus_flag
row "--max_memory_gb 0.35 on 320x96" "$BIN/dlf-run" --root "$D" --frames 000000 --out "$W/o11" $FAST --max_memory_gb 0.35
