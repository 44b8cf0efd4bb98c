#!/usr/bin/env bash
# Writes the synthetic training data into a cache outside the repository (the repository never
# holds a data set): builds dlf-synth when it is missing, then generates the fixed-seed splits.
#
#   network/training/prepare_data.sh [--train N] [--validation N] [--test N]
#                                    [--fast_train N] [--fast_first I] [--fast_ego_forward_max M]
#                                    [--out DIR] [--build DIR] [--threads T]
# Defaults: 400 train, 20 validation, 20 test frames (1242x375, the generator's defaults),
# out /work/cache/dlf-synth (or $DLF_CACHE/dlf-synth), build dir <repo>/build-trainer, 1 thread.
# --fast_train N (default 0): N more training frames in OUT/train-fast, frames I .. I+N-1 of the
# train split (--fast_first, default 800: after the 800 of the default recipe) with the camera
# moving up to M metres per frame (--fast_ego_forward_max, default 2.5; the generator's 1.5).
# Frames already complete (synth_meta/NNNNNN.json is written last) are kept, so the script can
# be re-run to grow a split. Seeds: split s, index i -> fixed seed (synth/dataset_writer.h:
# train 1000000 + i, validation 2000000 + i, test 3000000 + i).
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
OUT="${DLF_CACHE:-/work/cache}/dlf-synth"
BUILD="$REPO/build-trainer"
N_TRAIN=400 N_VAL=20 N_TEST=20 THREADS=1 N_FAST=0 FAST_FIRST=800 FAST_EGO=2.5
while [ $# -gt 0 ]; do
  case "$1" in
    --train) N_TRAIN="$2"; shift 2 ;;
    --validation) N_VAL="$2"; shift 2 ;;
    --test) N_TEST="$2"; shift 2 ;;
    --fast_train) N_FAST="$2"; shift 2 ;;
    --fast_first) FAST_FIRST="$2"; shift 2 ;;
    --fast_ego_forward_max) FAST_EGO="$2"; shift 2 ;;
    --out) OUT="$2"; shift 2 ;;
    --build) BUILD="$2"; shift 2 ;;
    --threads) THREADS="$2"; shift 2 ;;
    -h|--help) sed -n '2,15p' "$0"; exit 0 ;;
    *) echo "prepare_data.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
case "$OUT" in
  "$REPO"|"$REPO"/*) echo "prepare_data.sh: --out $OUT is inside the repository; use a cache" \
                          "folder outside it" >&2; exit 2 ;;
esac
SYNTH="$BUILD/bin/dlf-synth"
if [ ! -x "$SYNTH" ]; then
  echo "prepare_data.sh: building dlf-synth in $BUILD"
  cmake -S "$REPO" -B "$BUILD" -DCMAKE_BUILD_TYPE=Release -DDLF_BUILD_BENCHMARKS=OFF >/dev/null
  cmake --build "$BUILD" --target dlf-synth -j2
  # What the binary was built from (the generator's output depends on its version).
  {
    echo "generator_commit=$(git -C "$REPO" log -1 --format=%H -- synth apps/dlf-synth.cc 2>/dev/null || echo unknown)"
    echo "generator_dirty_files=$(git -C "$REPO" status --porcelain -- synth apps/dlf-synth.cc 2>/dev/null | wc -l)"
    echo "built=$(date -u +%Y-%m-%dT%H:%M:%SZ)"
  } > "$SYNTH.provenance"
fi
# folder:split:first index:frames wanted:extra dlf-synth options
specs=("train:train:0:$N_TRAIN:" "validation:validation:0:$N_VAL:" "test:test:0:$N_TEST:")
if [ "$N_FAST" -gt 0 ]; then
  specs+=("train-fast:train:$FAST_FIRST:$N_FAST:--ego_forward_max=$FAST_EGO")
fi
for spec in "${specs[@]}"; do
  IFS=: read -r folder split first want extra <<< "$spec"
  dir="$OUT/$folder"
  mkdir -p "$dir"
  # First index without a complete frame (frames are written in index order).
  have="$first"
  printf -v id %06d "$have"
  while [ -f "$dir/synth_meta/$id.json" ]; do have=$((have + 1)); printf -v id %06d "$have"; done
  end=$((first + want))
  if [ "$have" -ge "$end" ]; then
    echo "prepare_data.sh: $dir has frames $first .. $((have - 1)) (>= $want)"
    continue
  fi
  echo "prepare_data.sh: $split frames $have .. $((end - 1)) $extra -> $dir"
  # shellcheck disable=SC2086  # $extra is empty or one option
  "$SYNTH" --out "$dir" --split "$split" --first "$have" --count "$((end - have))" \
    --threads "$THREADS" --quiet $extra
done
# Provenance for the model card: generator commit (last change under synth/) and the splits.
{
  if [ -f "$SYNTH.provenance" ]; then
    cat "$SYNTH.provenance"
  else
    # A binary this script did not build: name the source it most likely came from, and say so.
    echo "generator_commit=$(git -C "$REPO" log -1 --format=%H -- synth apps/dlf-synth.cc 2>/dev/null || echo unknown)"
    echo "generator_commit_source=checkout at $(git -C "$REPO" rev-parse --short HEAD 2>/dev/null || echo '?'); $SYNTH was not built by this script (unverified)"
  fi
  if [ -d "$OUT/train-fast/synth_meta" ]; then
    echo "profile=driving (the dlf-synth default); train-fast: --ego_forward_max $FAST_EGO"
  else
    echo "profile=driving (the dlf-synth default)"
  fi
  echo "options=defaults (1242x375), --threads $THREADS"
  for split in train validation test; do
    n=$(ls "$OUT/$split/synth_meta" 2>/dev/null | wc -l)
    echo "$split=$n frames"
  done
  if [ -d "$OUT/train-fast/synth_meta" ]; then
    n=$(ls "$OUT/train-fast/synth_meta" | wc -l)
    echo "train-fast=$n frames of split train from index $FAST_FIRST, --ego_forward_max $FAST_EGO"
  fi
} > "$OUT/GENERATOR.txt"
echo "prepare_data.sh: done ($OUT)"
