#!/usr/bin/python3
"""Write the C++/PyTorch parity fixtures described in network/FORMAT.md ("Parity fixtures").

  make_parity_fixtures.py --out DIR [--seed S] [--weights FILE]

writes DIR/weights.safetensors (random weights, authors' widths, KITTI preprocessing metadata),
DIR/case_128x256.safetensors, DIR/case_192x320.safetensors (graph-level cases) and
DIR/case_raw_150x300.safetensors (preprocessing + resize64 case). Deterministic for a given
seed (torch and numpy generators seeded from it).

Weights follow the spec's initialisation (truncated-normal xavier with factor 1.3 for conv and
deconv kernels, Glorot uniform for raw nconv kernels), except that every bias is drawn uniformly
from [-0.1, 0.1] instead of 0 so that every tensor influences the outputs and the frame-t and
frame-t+1 nconv biases differ. No further scaling is needed: with this init the outputs are far
from degenerate (the script checks it and fails otherwise).
"""

import argparse
import json
import os
import shutil
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from dlf_torch import preprocess, safetensors_io  # noqa: E402
from dlf_torch.model import KITTI_PREPROCESSING, DeepLiDARFlow  # noqa: E402

# With --weights FILE the fixtures use that weights file (e.g. the shipped fp16 model) instead of
# random weights: DIR/weights.safetensors is a byte copy of it, the cases are computed by the
# PyTorch model loaded from it (fp16 tensors are widened to fp32 by both readers).

GRAPH_CASES = ((128, 256), (192, 320))
RAW_CASE = (150, 300)
LIDAR_FRACTION = 0.05
BIAS_RANGE = 0.1


def synthetic_pair(rng, h, w):
    """A textured RGB pair (frame t+1 = frame t shifted by a few pixels plus noise) and two
    smooth disparity maps in pixels, each sparsified independently to about 5 % of the pixels
    (0 = missing)."""
    yy, xx = np.mgrid[0:h + 8, 0:w + 8].astype(np.float64)
    img = np.zeros((h + 8, w + 8, 3))
    for c in range(3):
        for _ in range(4):
            fy, fx = rng.uniform(0.02, 0.25, size=2)
            ph = rng.uniform(0, 2 * np.pi)
            img[:, :, c] += np.sin(fy * yy + fx * xx + ph) * rng.uniform(0.1, 0.25)
    img = np.clip(0.45 + img + rng.normal(0, 0.03, img.shape), 0, 1)
    dy, dx = 3, 5
    im0 = img[4:4 + h, 4:4 + w]
    im1 = np.clip(img[4 + dy:4 + dy + h, 4 - dx + 2:4 - dx + 2 + w]
                  + rng.normal(0, 0.02, (h, w, 3)), 0, 1)
    to_u8 = lambda a: np.round(a * 255).astype(np.uint8)  # noqa: E731
    base = 30 + 20 * np.sin(yy[:h, :w] / 17.0) * np.cos(xx[:h, :w] / 29.0) + yy[:h, :w] * 0.1
    disps = []
    for shift in (0.0, -1.5):
        d = (base + shift).astype(np.float32)
        d[rng.random((h, w)) >= LIDAR_FRACTION] = 0.0
        disps.append(d)
    return to_u8(im0), to_u8(im1), disps[0], disps[1]


def check_not_degenerate(name, arr):
    std = float(np.std(arr))
    if not np.all(np.isfinite(arr)) or std < 1e-3 or np.ptp(arr) == 0:
        raise RuntimeError(f"{name}: degenerate fixture output (std {std:.3g})")
    return std


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[1])
    ap.add_argument("--out", required=True, help="output directory (created if missing)")
    ap.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    ap.add_argument("--quiet", action="store_true", help="do not print statistics")
    ap.add_argument("--weights", default="", help="use this weights file instead of random weights")
    args = ap.parse_args(argv)

    t0 = time.time()
    os.makedirs(args.out, exist_ok=True)
    gen = torch.Generator().manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)

    if args.weights:
        model, _ = DeepLiDARFlow.from_safetensors(args.weights)
        model = model.eval()
        shutil.copyfile(args.weights, os.path.join(args.out, "weights.safetensors"))
    else:
        model = DeepLiDARFlow().init_weights_(gen, bias_range=BIAS_RANGE).eval()
        model.save_safetensors(
            os.path.join(args.out, "weights.safetensors"), KITTI_PREPROCESSING,
            provenance=f"make_parity_fixtures.py --seed {args.seed}: spec initialisation (2.1/2.3)"
                       f" with biases uniform in [-{BIAS_RANGE}, {BIAS_RANGE}]; not trained")
    case_meta = {"dlf.format": "deeplidarflow-parity-case", "dlf.format_version": "1",
                 "dlf.provenance": f"make_parity_fixtures.py --seed {args.seed}"}
    stats = {}

    for h, w in GRAPH_CASES:
        im0, im1, d0, d1 = synthetic_pair(rng, h, w)
        x = preprocess.prepare_input(im0, im1, d0, d1, model.preprocessing)
        with torch.no_grad():
            out = model(torch.from_numpy(x), output_size=(h, w))
        tensors = {"input": x}
        for lv, f in zip((6, 5, 4, 3), out.multiscale[:4]):
            tensors[f"flow{lv}"] = f.numpy()
        tensors["flow2"] = out.flow2.numpy()
        tensors["refined2"] = out.multiscale[4].numpy()
        tensors["output"] = out.output.numpy()
        name = f"case_{h}x{w}"
        stats[name] = {k: (check_not_degenerate(f"{name}/{k}", v), float(np.abs(v).max()))
                       for k, v in tensors.items() if k != "input"}
        safetensors_io.save(os.path.join(args.out, name + ".safetensors"), tensors, case_meta)

    h, w = RAW_CASE
    im0, im1, d0, d1 = synthetic_pair(rng, h, w)
    # The file's own preprocessing (its flow_units included), as the C++ reader applies it.
    sf = preprocess.predict(model, im0, im1, d0, d1, model.preprocessing)
    name = f"case_raw_{h}x{w}"
    stats[name] = {"output": (check_not_degenerate(name + "/output", sf),
                              float(np.abs(sf).max()))}
    safetensors_io.save(os.path.join(args.out, name + ".safetensors"),
                        {"image0": im0, "image1": im1, "disp0": d0, "disp1": d1,
                         "output": sf}, case_meta)

    if not args.quiet:
        print(json.dumps({"seconds": round(time.time() - t0, 2),
                          "std_and_maxabs": stats}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
