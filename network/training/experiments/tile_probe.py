#!/usr/bin/python3
"""Does a model trained on crops work on whole frames? Flow of a weights file run once on the
whole frame (through the resize64 rule, as the C++ pipeline and the trainer's validation run
it) against the same weights run on overlapping tiles of the training crop size, the tile
outputs averaged where they overlap. A model that generalises across image sizes gives about
the same error both ways; a model whose coarse levels only learnt the context of small crops
is much worse on the whole frame.

  /usr/bin/python3 network/training/experiments/tile_probe.py \\
      --weights models/deeplidarflow-default.safetensors \\
      --data ${DLF_CACHE:-/work/cache}/dlf-synth/test --frames 20 --tile 192x384

LiDAR input: the trainer's validation draw (metrics.validation_lidar with train.py's
validation seed, --points per frame).
Prints per frame and in the mean: flow EPE and Fl (error > 3 px and > 5 % of |gt|) over the
frame's valid pixels, whole frame vs tiled. The tiled run is a diagnostic, not an inference
mode of the project.
"""

import argparse
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [os.path.dirname(HERE), HERE]  # dlf_torch, and the other experiments

import numpy as np  # noqa: E402
import torch  # noqa: E402

from dlf_torch import data, metrics, preprocess, trainer  # noqa: E402
from dlf_torch.paths import cache_path  # noqa: E402
import kitti_flow_probe  # noqa: E402
from diagnose import load_model  # noqa: E402


def tile_origins(size, tile):
    """Start offsets of the fewest tiles of length `tile` that cover [0, size), spread evenly,
    the first at 0 and the last at size - tile. size >= tile > 0."""
    if tile <= 0 or size < tile:
        raise ValueError(f"tile {tile} must be positive and at most the image side {size}")
    n = -(-size // tile)  # ceil
    if n == 1:
        return [0]
    return [int(round(i * (size - tile) / (n - 1))) for i in range(n)]


def tiled(predict_fn, arrays, tile):
    """Run predict_fn(*crops) -> [h, w, C] on every tile of tile_origins in y and x and average
    the outputs where tiles overlap. arrays: per-frame arrays sharing [H, W] as first axes."""
    h, w = arrays[0].shape[:2]
    th, tw = tile
    acc = cnt = None
    for y0 in tile_origins(h, th):
        for x0 in tile_origins(w, tw):
            win = (slice(y0, y0 + th), slice(x0, x0 + tw))
            out = np.asarray(predict_fn(*(a[win] for a in arrays)), np.float64)
            if acc is None:
                acc = np.zeros((h, w) + out.shape[2:])
                cnt = np.zeros((h, w, 1))
            acc[win] += out
            cnt[win] += 1
    return acc / cnt


def flow_scores(pred, gt, valid):
    """(flow EPE px, Fl %) of pred's u, v against gt's over valid (kitti_flow_probe's scores)."""
    s = kitti_flow_probe.flow_scores(pred[..., :2], gt[..., :2], valid)
    return s["EPE"], s["Fl"]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--weights", required=True,
                   help="safetensors weights, a checkpoint (.pt) or init:PRESET")
    p.add_argument("--data", default=cache_path("dlf-synth", "test"),
                   help="KITTI-layout folder")
    p.add_argument("--frames", type=int, default=20)
    p.add_argument("--tile", default="192x384", help="tile size HxW (multiples of 64)")
    p.add_argument("--points", type=int, default=5000, help="LiDAR points per frame")
    p.add_argument("--threads", type=int, default=None)
    args = p.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    try:
        tile = trainer.parse_crop(args.tile)
        dataset = data.KittiLayoutDataset(args.data)
        net = load_model(args.weights)
    except (ValueError, OSError, RuntimeError) as e:
        print(f"tile_probe.py: {e}", file=sys.stderr)
        return 2

    def run(im0, im1, l0, l1):
        with torch.no_grad():
            return preprocess.predict(net, im0, im1, l0, l1)

    rows = []
    print("| frame | whole EPE px | whole Fl % | tiled EPE px | tiled Fl % |\n|---|---:|---:|---:|---:|")
    for i in range(min(args.frames, len(dataset))):
        try:
            s = dataset[i]
            l0, l1 = metrics.validation_lidar(s, args.points, trainer.Config().val_seed, i)
            arrays = (s["image0"], s["image1"], l0, l1)
            whole = flow_scores(run(*arrays), s["gt"], s["valid"])
            tiles = flow_scores(tiled(run, arrays, tile), s["gt"], s["valid"])
        except (ValueError, OSError) as e:
            print(f"tile_probe.py: {e}", file=sys.stderr)
            return 2
        rows.append(whole + tiles)
        print(f"| {os.path.basename(s['name'])} | {whole[0]:.2f} | {whole[1]:.1f} | "
              f"{tiles[0]:.2f} | {tiles[1]:.1f} |", flush=True)
    m = np.mean(rows, axis=0)
    print(f"| mean of {len(rows)} | {m[0]:.2f} | {m[1]:.2f} | {m[2]:.2f} | {m[3]:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
