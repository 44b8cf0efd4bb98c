#!/usr/bin/python3
"""Diagnose how a trained model finds its flow: does it match, or regress from context?

For the first N frames of a KITTI-layout folder, at a fixed LiDAR count (the validation draw):
  cost-volume share  per decoder level, RMS of what conv1 of the estimator receives from the
                     81 cost-volume channels divided by the RMS of what it receives from all
                     other inputs (F1, F2w, up-sampled flow and features). Near 0: the
                     estimator ignores the matching signal.
  flow by magnitude  end-point error of the network and of zero flow, and the Fl outlier rate,
                     in bins of the true flow magnitude.

  /usr/bin/python3 network/training/diagnose.py --weights models/deeplidarflow-default.safetensors \\
      --data /work/cache/dlf-synth/validation --frames 3
--weights also takes a training checkpoint (.pt).
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402
import torch  # noqa: E402
import torch.nn.functional as F  # noqa: E402

from dlf_torch import data, metrics, ops, preprocess, trainer  # noqa: E402
from dlf_torch.model import DECODER_LEVELS, DeepLiDARFlow  # noqa: E402

FLOW_BINS = (0, 5, 10, 20, 40, 80, 160, float("inf"))


def load_model(path):
    """A training checkpoint (.pt) or exported weights (.safetensors), fp32, eval mode."""
    if path.endswith(".pt"):
        net = trainer.model_from_checkpoint(trainer.load_checkpoint(path))
    else:
        net = DeepLiDARFlow.from_safetensors(path)[0]
    return net.float().eval()


def cost_volume_share(net, x):
    """Per decoder level (6..2): RMS of conv1's response to the cost-volume channels / RMS of
    its response to the other input channels (biases excluded), for network input x."""
    caps = {}
    hooks = [e["conv1"].register_forward_hook(
        lambda _m, inp, _o, p=p: caps.__setitem__(p, inp[0].detach()))
        for p, e in enumerate(net.estimators)]
    try:
        with torch.no_grad():
            net(x)
    finally:
        for h in hooks:
            h.remove()
    n_cv = (2 * ops.COST_VOLUME_RANGE + 1) ** 2
    out = {}
    for p, lv in enumerate(DECODER_LEVELS):
        w, y = net.estimators[p]["conv1"].weight.detach(), caps[p]

        def rms(sl):
            return F.conv2d(y[:, sl], w[:, sl], padding=1).pow(2).mean().sqrt().item()
        rest = rms(slice(n_cv, w.shape[1]))
        out[lv] = rms(slice(0, n_cv)) / rest if rest > 0 else float("nan")
    return out


def flow_by_magnitude(pred, gt, valid, bins=FLOW_BINS):
    """Rows (lo, hi, share of valid pixels %, EPE network, EPE zero flow, Fl %) per bin of the
    true flow magnitude; empty bins are left out."""
    mag = np.hypot(gt[..., 0], gt[..., 1])[valid]
    epe = np.hypot(pred[..., 0] - gt[..., 0], pred[..., 1] - gt[..., 1])[valid]
    rows = []
    for lo, hi in zip(bins[:-1], bins[1:]):
        sel = (mag >= lo) & (mag < hi)
        if not sel.any():
            continue
        fl = metrics.outlier(epe, mag)[sel].mean()
        rows.append((lo, hi, 100.0 * sel.mean(), float(epe[sel].mean()), float(mag[sel].mean()),
                     100.0 * float(fl)))
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--weights", required=True)
    p.add_argument("--data", required=True, help="KITTI-layout folder")
    p.add_argument("--frames", type=int, default=3)
    p.add_argument("--points", type=int, default=5000)
    p.add_argument("--seed", type=int, default=7, help="validation LiDAR seed (train.py's)")
    p.add_argument("--threads", type=int, default=None)
    args = p.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    try:
        net = load_model(args.weights)
        ds = data.KittiLayoutDataset(args.data)
    except (ValueError, OSError) as e:
        print(f"diagnose.py: {e}", file=sys.stderr)
        return 2
    share, preds = [], []
    for i in range(min(args.frames, len(ds))):
        s = ds[i]
        l0, l1 = metrics.validation_lidar(s, args.points, args.seed, i)
        x = torch.from_numpy(preprocess.prepare_input(s["image0"], s["image1"], l0, l1))
        share.append(cost_volume_share(net, x))
        with torch.no_grad():
            pred = preprocess.predict(net, s["image0"], s["image1"], l0, l1)
        preds.append((pred, s["gt"], s["valid"]))
    n = len(preds)
    print(f"{args.weights}: {n} frame(s) of {args.data}, {args.points} LiDAR points")
    print("level  cost-volume share")
    for lv in DECODER_LEVELS:
        print(f"{lv:5d}  {np.mean([r[lv] for r in share]):17.3f}")
    pred = np.concatenate([q[0][q[2]] for q in preds])  # valid pixels of all frames [N, 4]
    gt = np.concatenate([q[1][q[2]] for q in preds])
    valid = np.ones(len(gt), bool)
    print("|flow| px   pixels %  EPE net  EPE zero   Fl %")
    for lo, hi, pct, e_net, e_zero, fl in flow_by_magnitude(pred, gt, valid):
        print(f"{lo:4.0f}-{hi:<5.0f}  {pct:8.1f}  {e_net:7.1f}  {e_zero:8.1f}  {fl:5.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
