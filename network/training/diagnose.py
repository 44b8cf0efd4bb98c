#!/usr/bin/python3
"""Diagnose how a trained model finds its flow: does it match, or regress from context?

For the first N frames of a KITTI-layout folder, at a fixed LiDAR count (the validation draw):
  cost-volume share  per decoder level, RMS of what conv1 of the estimator receives from the
                     81 cost-volume channels divided by the RMS of what it receives from all
                     other inputs (F1, F2w, up-sampled flow and features). Near 0: the
                     estimator ignores the matching signal.
  matching accuracy  per decoder level, the share of pixels whose cost volume peaks at the
                     true displacement: the residual between the ground-truth flow (on that
                     level's grid) and the network's own warp, rounded to the nearest of the 81
                     search offsets, among the pixels where it lies inside the +-4 window
                     ("in window" %). Chance is 1/81 = 1.2 %; features that match give far more.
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


def matching_accuracy(net, x, gt, valid):
    """Per decoder level (6..2): (in-window %, accuracy %) of the cost volume's argmax: the
    share of the valid pixels whose true displacement is inside the search window, and among
    those the share where the cost volume is largest at it.

    x: network input [1, 2, H', W', 4]; gt [H, W, 4] (pixels of the original H x W image) and
    valid [H, W] bool. The true displacement at a level is the ground-truth flow brought to that
    level's grid (legacy bilinear resize, u scaled by W'/W and v by H'/H, divided by 2^level)
    minus the displacement the network warped frame t+1's features by there (0 at level 6)."""
    planes, warps = [], []
    orig_planes, orig_warp = ops.cost_volume_planes, ops.bilinear_warp

    def planes_hook(f1, f2w, search_range=ops.COST_VOLUME_RANGE):
        out = orig_planes(f1, f2w, search_range)
        planes.append(torch.stack(out, dim=1)[0].detach())
        return out

    def warp_hook(f2, flow):
        warps.append(flow[0].detach())
        return orig_warp(f2, flow)
    ops.cost_volume_planes, ops.bilinear_warp = planes_hook, warp_hook
    try:
        with torch.no_grad():
            net(x)
    finally:
        ops.cost_volume_planes, ops.bilinear_warp = orig_planes, orig_warp
    r = ops.COST_VOLUME_RANGE
    h_in, w_in = x.shape[2], x.shape[3]
    g = torch.from_numpy(np.ascontiguousarray(gt[..., :2])).permute(2, 0, 1)[None].float()
    g = g * torch.tensor([w_in / gt.shape[1], h_in / gt.shape[0]]).view(1, 2, 1, 1)
    m = torch.from_numpy(np.ascontiguousarray(valid))[None, None].float()
    out = {}
    for p, lv in enumerate(DECODER_LEVELS):
        cv = planes[p]
        h, w = cv.shape[1], cv.shape[2]
        res = ops.legacy_bilinear_resize(g, (h, w))[0] / 2 ** lv
        if p > 0:
            res = res - warps[p - 1]
        ok = ops.legacy_nearest_resize(m, (h, w))[0, 0] > 0
        n_valid = int(ok.sum())
        bins = torch.round(res)
        ok &= (bins.abs() <= r).all(dim=0)
        want = (bins[1] + r) * (2 * r + 1) + (bins[0] + r)
        n_ok = int(ok.sum())
        hit = (cv.argmax(dim=0) == want.long()) & ok
        out[lv] = (100.0 * n_ok / n_valid if n_valid else float("nan"),
                   100.0 * int(hit.sum()) / n_ok if n_ok else float("nan"))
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
    share, match, preds = [], [], []
    for i in range(min(args.frames, len(ds))):
        s = ds[i]
        l0, l1 = metrics.validation_lidar(s, args.points, args.seed, i)
        x = torch.from_numpy(preprocess.prepare_input(s["image0"], s["image1"], l0, l1))
        share.append(cost_volume_share(net, x))
        match.append(matching_accuracy(net, x, s["gt"], s["valid"]))
        with torch.no_grad():
            pred = preprocess.predict(net, s["image0"], s["image1"], l0, l1)
        preds.append((pred, s["gt"], s["valid"]))
    n = len(preds)
    print(f"{args.weights}: {n} frame(s) of {args.data}, {args.points} LiDAR points")
    print("level  cost-volume share  in window %  argmax = truth %  (chance 1.2 %)")
    for lv in DECODER_LEVELS:
        win = np.nanmean([r[lv][0] for r in match])
        acc = np.nanmean([r[lv][1] for r in match])
        print(f"{lv:5d}  {np.mean([r[lv] for r in share]):17.3f}  {win:11.1f}  {acc:15.1f}")
    pred = np.concatenate([q[0][q[2]] for q in preds])  # valid pixels of all frames [N, 4]
    gt = np.concatenate([q[1][q[2]] for q in preds])
    valid = np.ones(len(gt), bool)
    print("|flow| px   pixels %  EPE net  EPE zero   Fl %")
    for lo, hi, pct, e_net, e_zero, fl in flow_by_magnitude(pred, gt, valid):
        print(f"{lo:4.0f}-{hi:<5.0f}  {pct:8.1f}  {e_net:7.1f}  {e_zero:8.1f}  {fl:5.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
