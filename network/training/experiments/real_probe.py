#!/usr/bin/python3
"""The network alone on real frames and on synthetic ones, for choosing between weights files.

For every model (exported .safetensors, or a trainer checkpoint .pt) and every set:
  - a real set in the KITTI layout with fixed LiDAR rasters (dlf-kitti2012's output: image_2,
    lidar_0, lidar_1, disp_occ_0, disp_occ_1, flow_occ); grey images are replicated to three
    channels, as the C++ pipeline does;
  - the synthetic validation split (exactly N uniform points, the trainer's validation draw),
    in colour and with each image replaced by its grey value replicated to three channels
    (what a grey camera costs the network);
prints D1, D2, Fl, SF (section 7, pixels with d0, d1 and flow ground truth) and D1 at the
pixels of frame t's LiDAR input (does the network honour its LiDAR: error > 3 px and > 5 %
of the LiDAR disparity there).

Two references beside the network (options):
  --nn_fill       the trivial baseline: every pixel takes the disparity of its nearest LiDAR
                  point of frame t (metrics.nearest_fill; D1 only: it has no flow); what the
                  network's d0 should beat;
  --blank_images  the network again with both images replaced by one constant grey, so its d0
                  comes from the LiDAR path alone: does the image help or mislead the depth?

  /usr/bin/python3 network/training/experiments/real_probe.py \
      --model models/deeplidarflow-default.safetensors [--model RUN/latest.pt ...] \
      --real /tmp/real5000 --real /tmp/real1000 [--synth $DLF_CACHE/dlf-synth/validation]

The C++ evaluation (dlf-batch --methods network) is the reference for reported numbers; this
script masks pixels the same way the trainer's validation does, so absolute values can differ
from dlf-batch's by a few tenths.
"""

import argparse
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from dlf_torch import data, metrics, preprocess  # noqa: E402
from dlf_torch.model import DeepLiDARFlow  # noqa: E402
from dlf_torch.trainer import model_from_checkpoint  # noqa: E402
import real_card  # noqa: E402


def load_model(path):
    """An exported .safetensors, or a trainer checkpoint .pt (its weight average when it kept
    one; PATH.pt:raw for the weights of its last step)."""
    raw = path.endswith(".pt:raw")
    if raw or path.endswith(".pt"):
        ck = torch.load(path[:-4] if raw else path, map_location="cpu")
        return model_from_checkpoint(ck, average=not raw).eval()
    model, _ = DeepLiDARFlow.from_safetensors(path)
    return model.eval()


def read_image(path):
    img = data.read_png(path, np.uint8, (1, 3, 4))
    if img.ndim == 2:
        return np.repeat(img[:, :, None], 3, axis=2)
    return np.ascontiguousarray(img[:, :, 2::-1])


def grey(rgb):
    g = (0.299 * rgb[..., 0] + 0.587 * rgb[..., 1] + 0.114 * rgb[..., 2] + 0.5)
    return np.repeat(np.clip(g, 0, 255).astype(np.uint8)[..., None], 3, axis=2)


BLANK_GREY = 100  # the constant of --blank_images (any mid grey; the images' mean is ~97)


def blank(image):
    return np.full_like(image, BLANK_GREY)


def lidar_d1(pred, lidar0):
    return real_card.d1_at_lidar(pred[..., 2], lidar0)[0]


def real_frames(root):
    names = sorted(f[:6] for f in os.listdir(os.path.join(root, "lidar_0")) if f.endswith("_10.png"))
    for n in names:
        p = lambda d, s="_10": os.path.join(root, d, n + s + ".png")  # noqa: E731
        u, v, fv = data.read_kitti_flow(p("flow_occ"))
        d0 = data.read_kitti_disparity(p("disp_occ_0"))
        d1 = data.read_kitti_disparity(p("disp_occ_1"))
        gt = np.stack([u, v, d0, d1], axis=2)
        yield (read_image(p("image_2")), read_image(p("image_2", "_11")),
               data.read_kitti_disparity(p("lidar_0")), data.read_kitti_disparity(p("lidar_1")),
               gt, (d0 > 0) & (d1 > 0) & fv)


def evaluate(model, frames, blank_images=False):
    rows, lid = [], []
    with torch.no_grad():
        for im0, im1, l0, l1, gt, valid in frames:
            if blank_images:
                im0, im1 = blank(im0), blank(im1)
            pred = preprocess.predict(model, im0, im1, l0, l1)
            rows.append(metrics.frame_metrics(pred, gt, valid))
            lid.append(lidar_d1(pred, l0))
    m = metrics.mean_metrics(rows)
    m["D1@LiDAR"] = float(np.nanmean(lid))
    return m


def synth_frames(root, n, count, colour):
    ds = data.KittiLayoutDataset(root)
    for i in range(min(count, len(ds))):
        s = ds[i]
        l0, l1 = metrics.validation_lidar(s, n, 7, i)
        im0, im1 = s["image0"], s["image1"]
        if not colour:
            im0, im1 = grey(im0), grey(im1)
        yield im0, im1, l0, l1, s["gt"], s["valid"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", action="append", required=True,
                    help=".safetensors, or a trainer .pt (PATH.pt:raw: its last step's weights,"
                    " not their average)")
    ap.add_argument("--real", action="append", default=[])
    ap.add_argument("--synth", default=None, help="synthetic validation folder")
    ap.add_argument("--synth_count", type=int, default=6)
    ap.add_argument("--synth_points", default="5000")
    ap.add_argument("--no_grey", action="store_true", help="skip the grey synthetic rows")
    ap.add_argument("--nn_fill", action="store_true",
                    help="also print D1 of the nearest-LiDAR-point fill of each set")
    ap.add_argument("--blank_images", action="store_true",
                    help="also run every model with both images a constant grey")
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    cols = ("D1", "D2", "Fl", "SF", "D1@LiDAR")
    print("| model | set | " + " | ".join(c + " %" for c in cols) + " |")
    print("|---|---|" + "---:|" * len(cols))
    sets = [(r, lambda r=r: real_frames(r)) for r in a.real]
    if a.synth:
        for n in (int(x) for x in a.synth_points.split(",")):
            sets.append((f"synthetic validation {n} pts colour",
                         lambda n=n: synth_frames(a.synth, n, a.synth_count, True)))
            if not a.no_grey:
                sets.append((f"synthetic validation {n} pts grey",
                             lambda n=n: synth_frames(a.synth, n, a.synth_count, False)))
    if a.nn_fill:
        for name, frames in sets:
            d1 = np.mean([real_card.d1_at_lidar(metrics.nearest_fill(l0), np.where(valid, gt[..., 2], 0))[0]
                          for _, _, l0, _, gt, valid in frames()])
            print(f"| nearest LiDAR point | {name} | {d1:.2f} | | | | |", flush=True)
    for path in a.model:
        model = load_model(path)
        for blank_images in (False, True) if a.blank_images else (False,):
            label = os.path.basename(path) + (", blank images" if blank_images else "")
            for name, frames in sets:
                m = evaluate(model, frames(), blank_images)
                print(f"| {label} | {name} | "
                      + " | ".join(f"{m[c]:.2f}" for c in cols) + " |", flush=True)


if __name__ == "__main__":
    main()
