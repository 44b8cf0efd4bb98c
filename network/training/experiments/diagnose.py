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
  patch descriptor   the same argmax test for a fixed descriptor (3x3 block-averaged RGB,
                     no learning, no warp): how well the data can be matched at that scale.
  feature cosine     per decoder level, the mean cosine similarity of frame t's features at
                     random pairs of pixels. Near 1: every pixel has almost the same feature
                     vector, so the correlation measures feature energy, not similarity.
  offset spread      per decoder level, the standard deviation over the 81 search offsets of
                     mean_c(F1 * F2w) (the cost volume before its /81 and lrelu; the logits of
                     losses.matching_loss at temperature 1), averaged over all pixels. Far
                     below 1: at temperature 1 that loss's softmax is nearly flat and its
                     gradient small.
  flow by magnitude  end-point error of the network and of zero flow, and the Fl outlier rate,
                     in bins of the true flow magnitude.

  /usr/bin/python3 network/training/experiments/diagnose.py \\
      --weights models/deeplidarflow-default.safetensors \\
      --data ${DLF_CACHE:-/work/cache}/dlf-synth/validation --frames 3
--weights also takes a training checkpoint (.pt), or init:PRESET (e.g. init:light) for the
spec initialisation (seed 0) of a width preset, the starting point of a run from scratch.
"""

import argparse
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [os.path.dirname(HERE), HERE]  # dlf_torch, and the other experiments

import numpy as np  # noqa: E402
import torch  # noqa: E402
import torch.nn.functional as F  # noqa: E402

from dlf_torch import data, losses, metrics, ops, preprocess, trainer  # noqa: E402
from dlf_torch.model import DECODER_LEVELS, DeepLiDARFlow  # noqa: E402

FLOW_BINS = (0, 5, 10, 20, 40, 80, 160, float("inf"))


def load_model(path):
    """A training checkpoint (.pt), exported weights (.safetensors) or init:PRESET, fp32, eval
    mode."""
    if path.startswith("init:"):
        preset = path[len("init:"):]
        if preset not in trainer.WIDTH_PRESETS:
            raise ValueError(f"{path}: unknown width preset (known: "
                             f"{', '.join(sorted(trainer.WIDTH_PRESETS))})")
        net = DeepLiDARFlow(trainer.WIDTH_PRESETS[preset]).init_weights_(
            torch.Generator().manual_seed(0))
    elif path.endswith(".pt"):
        net = trainer.model_from_checkpoint(trainer.load_checkpoint(path))
    else:
        net = DeepLiDARFlow.from_safetensors(path)[0]
    return net.float().eval()


def inspect(net, x):
    """One forward pass of network input x that keeps what the diagnostics read: returns
    (the cost volume's inputs per level, NetworkOutputs.matching; the input of each
    estimator's conv1, {decoder index: [1, Cin, h, w]})."""
    caps = {}
    hooks = [e["conv1"].register_forward_hook(
        lambda _m, inp, _o, p=p: caps.__setitem__(p, inp[0].detach()))
        for p, e in enumerate(net.estimators)]
    try:
        with torch.no_grad():
            matching = net(x, keep_matching=True).matching
    finally:
        for h in hooks:
            h.remove()
    return matching, caps


def cost_volume_share(net, x, inspected=None):
    """Per decoder level (6..2): RMS of conv1's response to the cost-volume channels / RMS of
    its response to the other input channels (biases excluded), for network input x
    (`inspected`: inspect(net, x) when the caller already has it)."""
    _, caps = inspected or inspect(net, x)
    n_cv = (2 * ops.COST_VOLUME_RANGE + 1) ** 2
    out = {}
    for p, lv in enumerate(DECODER_LEVELS):
        w, y = net.estimators[p]["conv1"].weight.detach(), caps[p]

        def rms(sl):
            return F.conv2d(y[:, sl], w[:, sl], padding=1).pow(2).mean().sqrt().item()
        rest = rms(slice(n_cv, w.shape[1]))
        out[lv] = rms(slice(0, n_cv)) / rest if rest > 0 else float("nan")
    return out


def gt_tensors(gt, valid):
    """Ground-truth flow [1, 2, H, W] (u, v of gt [H, W, 4]) and validity [1, 1, H, W] (float)
    as torch tensors, for losses.level_residual."""
    g = torch.from_numpy(np.ascontiguousarray(gt[..., :2])).permute(2, 0, 1)[None].float()
    return g, torch.from_numpy(np.ascontiguousarray(valid))[None, None].float()


def matching_accuracy(net, x, gt, valid, inspected=None):
    """Per decoder level (6..2): (in-window %, accuracy %, feature cosine, offset spread): the
    share of the valid pixels whose true displacement is inside the search window, among those
    the share where the cost volume is largest at it, feature_cosine() of frame t's features
    and offset_spread() of the cost volume.

    x: network input [1, 2, H', W', 4]; gt [H, W, 4] (pixels of the original H x W image) and
    valid [H, W] bool. The true displacement at a level is the ground-truth flow brought to that
    level's grid (legacy bilinear resize, u scaled by W'/W and v by H'/H, divided by 2^level)
    minus the displacement the network warped frame t+1's features by there (0 at level 6).
    inspected: inspect(net, x) when the caller already has it."""
    matching, _ = inspected or inspect(net, x)
    h_in, w_in = x.shape[2], x.shape[3]
    g, m = gt_tensors(gt, valid)
    g = g * torch.tensor([w_in / gt.shape[1], h_in / gt.shape[0]]).view(1, 2, 1, 1)
    out = {}
    for (f1, f2w, disp), lv in zip(matching, DECODER_LEVELS):
        cv = ops.correlation(f1, f2w)[0]
        out[lv] = argmax_accuracy(cv, g, m, lv, None if disp is None else disp[0]) + (
            feature_cosine(f1), offset_spread(cv))
    return out


def offset_spread(cv, border=0):
    """Mean over the pixels at least `border` from the edge of the population standard
    deviation over the 81 offsets of 81 * cv, cv [81, h, w] the planes of
    ops.correlation (= mean_c(F1 * F2w[y+dy, x+dx]) / 81, zero padding included, as the
    matching loss sees it). NaN when no pixel is that far inside."""
    b = border
    inner = cv[:, b:cv.shape[1] - b, b:cv.shape[2] - b] * cv.shape[0]
    if inner.numel() == 0:
        return float("nan")
    return float(inner.std(dim=0, unbiased=False).mean())


def argmax_accuracy(cv, g, m, lv, warp=None):
    """(in-window %, accuracy %) of cost volume cv [81, h, w] at level lv for ground-truth flow
    g [1, 2, H, W] (pixels of the network grid), validity m [1, 1, H, W] and the warp [2, h, w]
    (level pixels) frame t+1 was sampled with (None: no warp)."""
    r = ops.COST_VOLUME_RANGE
    res, ok = losses.level_residual(g, m, lv, (cv.shape[1], cv.shape[2]),
                                    None if warp is None else warp[None])
    res, ok = res[0], ok[0]
    n_valid = int(ok.sum())
    bins = torch.round(res)
    ok &= (bins.abs() <= r).all(dim=0)
    want = (bins[1] + r) * (2 * r + 1) + (bins[0] + r)
    n_ok = int(ok.sum())
    hit = (cv.argmax(dim=0) == want.long()) & ok
    return (100.0 * n_ok / n_valid if n_valid else float("nan"),
            100.0 * int(hit.sum()) / n_ok if n_ok else float("nan"))


def patch_descriptor_accuracy(image0, image1, gt, valid, levels=DECODER_LEVELS):
    """The same argmax test for a fixed, unlearned descriptor, to tell whether the data can be
    matched at a level's scale: per level, the RGB (in [0, 1]) averaged over 2^lv x 2^lv blocks,
    its 3x3 neighbourhood (27 values, zero outside) minus their mean, L2-normalised, correlated
    like the network's features, without a warp. Returns {level: (in-window %, accuracy %)}."""
    def descriptor(img, lv):
        t = torch.from_numpy(np.ascontiguousarray(img, np.float32) / 255.0).permute(2, 0, 1)[None]
        t = F.avg_pool2d(t, 2 ** lv)
        p = F.unfold(t, 3, padding=1).view(1, 27, t.shape[2], t.shape[3])
        return F.normalize(p - p.mean(dim=1, keepdim=True), dim=1)
    g, m = gt_tensors(gt, valid)
    out = {}
    for lv in levels:
        d0, d1 = descriptor(image0, lv), descriptor(image1, lv)
        hb, wb = d0.shape[2] * 2 ** lv, d0.shape[3] * 2 ** lv   # the pooled part of the image
        cv = ops.correlation(d0, d1)[0]
        out[lv] = argmax_accuracy(cv, g[..., :hb, :wb], m[..., :hb, :wb], lv)
    return out


def feature_cosine(f, pairs=2000, seed=0):
    """Mean cosine similarity of the feature vectors f [1, C, h, w] at `pairs` random pixel
    pairs (fixed seed; pairs of one pixel with itself included, weight 1 / (h w))."""
    c, n = f.shape[1], f.shape[2] * f.shape[3]
    v = F.normalize(f[0].reshape(c, n), dim=0)
    g = torch.Generator().manual_seed(seed)
    i = torch.randint(n, (pairs,), generator=g)
    j = torch.randint(n, (pairs,), generator=g)
    return float((v[:, i] * v[:, j]).sum(dim=0).mean())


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
    share, match, patch, preds = [], [], [], []
    for i in range(min(args.frames, len(ds))):
        s = ds[i]
        l0, l1 = metrics.validation_lidar(s, args.points, args.seed, i)
        x = torch.from_numpy(preprocess.prepare_input(s["image0"], s["image1"], l0, l1))
        seen = inspect(net, x)
        share.append(cost_volume_share(net, x, seen))
        match.append(matching_accuracy(net, x, s["gt"], s["valid"], seen))
        patch.append(patch_descriptor_accuracy(s["image0"], s["image1"], s["gt"], s["valid"]))
        with torch.no_grad():
            pred = preprocess.predict(net, s["image0"], s["image1"], l0, l1)
        preds.append((pred, s["gt"], s["valid"]))
    n = len(preds)
    print(f"{args.weights}: {n} frame(s) of {args.data}, {args.points} LiDAR points")
    print("level  cost-volume share  in window %  argmax = truth %  feature cosine"
          "  offset spread  | patch descriptor: in window %  argmax = truth %  (chance 1.2 %)")
    for lv in DECODER_LEVELS:
        win = np.nanmean([r[lv][0] for r in match])
        acc = np.nanmean([r[lv][1] for r in match])
        cos = np.mean([r[lv][2] for r in match])
        spread = np.nanmean([r[lv][3] for r in match])
        pwin = np.nanmean([r[lv][0] for r in patch])
        pacc = np.nanmean([r[lv][1] for r in patch])
        print(f"{lv:5d}  {np.mean([r[lv] for r in share]):17.3f}  {win:11.1f}  {acc:15.1f}"
              f"  {cos:14.3f}  {spread:13.4f}  | {pwin:29.1f}  {pacc:15.1f}")
    pred = np.concatenate([q[0][q[2]] for q in preds])  # valid pixels of all frames [N, 4]
    gt = np.concatenate([q[1][q[2]] for q in preds])
    valid = np.ones(len(gt), bool)
    print("|flow| px   pixels %  EPE net  EPE zero   Fl %")
    for lo, hi, pct, e_net, e_zero, fl in flow_by_magnitude(pred, gt, valid):
        print(f"{lo:4.0f}-{hi:<5.0f}  {pct:8.1f}  {e_net:7.1f}  {e_zero:8.1f}  {fl:5.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
