#!/usr/bin/python3
"""Does the refinement's output teach the network? Fine-tune on pseudo-labels of some real frames,
score on those and on held-out ones.

The pseudo-labels are another method's estimate of the same frames (e.g. network + refined, from
`dlf-batch --methods network,network_refined`), made from the inputs alone. Each step takes one
adapted frame (in turn), runs the network forward at the frame's size (the inference input rule)
and minimises the section 5.2 robust penalty (sum_c |o - label| + 0.01)^0.4, in input pixels,
mean over the pixels where the label has flow, d0 and d1. Every `--score_every` steps the
network is scored (D1, SF, D1 at the LiDAR pixels, as real_probe.py) on the adapted frames and
on the held-out ones.

  /usr/bin/python3 network/training/experiments/pseudo_label_probe.py \\
      --model models/deeplidarflow-default.safetensors --real /tmp/real5000 \\
      --labels OUT/network_refined --adapt 000027,000074,000138 --steps 200 --lr 3e-5

docs/defaults.md, "Pseudo-labels from the refinement", has what it measured.
"""

import argparse
import os
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from dlf_torch import data, preprocess  # noqa: E402
import real_probe  # noqa: E402


def read_labels(folder, name):
    """A KITTI scene-flow estimate (flow/, disp_0/, disp_1/ PNGs of frame `name`) as NCHW
    [1, 4, H, W] (u, v, d0, d1, pixels) and its mask [1, 1, H, W] (flow valid, d0, d1 > 0)."""
    u, v, fv = data.read_kitti_flow(os.path.join(folder, "flow", name + "_10.png"))
    d0 = data.read_kitti_disparity(os.path.join(folder, "disp_0", name + "_10.png"))
    d1 = data.read_kitti_disparity(os.path.join(folder, "disp_1", name + "_10.png"))
    label = torch.from_numpy(np.stack([u, v, d0, d1])[None].astype(np.float32))
    return label, torch.from_numpy((fv & (d0 > 0) & (d1 > 0))[None, None])


def pseudo_label_loss(model, frame, label, mask):
    """The robust penalty of the network's full-resolution output (input pixels) against label,
    mean over mask; frame = (image0, image1, lidar0, lidar1, ...) as real_probe.real_frames."""
    im0, im1, l0, l1 = frame[:4]
    h, w = im0.shape[:2]
    x = torch.from_numpy(preprocess.prepare_input(im0, im1, l0, l1))
    out = preprocess.to_input_pixels(model(x, output_size=(h, w)).output, model.preprocessing)
    rho = ((out.permute(0, 3, 1, 2) - label).abs().sum(1, keepdim=True) + 0.01) ** 0.4
    m = mask.to(rho.dtype)
    return (rho * m).sum() / m.sum().clamp(min=1.0)


def score(model, frames, names):
    """real_probe.evaluate (D1, SF, D1 at the LiDAR pixels, %) of the network over frames[n] for
    n in names (NaN for an empty list)."""
    if not names:
        return {k: float("nan") for k in ("D1", "SF", "D1@LiDAR")}
    model.eval()
    return real_probe.evaluate(model, (frames[n] for n in names))


def run(model, frames, labels, adapt, held_out, steps, lr, score_every, log=print):
    """Adam (lr) on the adapted frames in turn; returns [(step, adapted score, held-out score)]
    from step 0 and every score_every steps."""
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    table = [(0, score(model, frames, adapt), score(model, frames, held_out))]
    t0 = time.time()
    for s in range(steps):
        model.train()
        n = adapt[s % len(adapt)]
        loss = pseudo_label_loss(model, frames[n], *labels[n])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if (s + 1) % score_every == 0 or s + 1 == steps:
            table.append((s + 1, score(model, frames, adapt), score(model, frames, held_out)))
            log(f"step {s + 1}: loss {float(loss):.3f}, {(time.time() - t0) / (s + 1):.2f} s per"
                " step")
    return table


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", required=True, help=".safetensors or a trainer .pt")
    ap.add_argument("--real", required=True, help="real set (dlf-kitti2012's layout)")
    ap.add_argument("--labels", required=True,
                    help="folder of the pseudo-labels (a method's folder of a dlf-batch run)")
    ap.add_argument("--adapt", required=True, help="comma-separated frame ids to adapt on")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--lr", type=float, default=3e-5)
    ap.add_argument("--score_every", type=int, default=100)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    names = sorted(f[:6] for f in os.listdir(os.path.join(a.real, "lidar_0"))
                   if f.endswith("_10.png"))
    frames = dict(zip(names, real_probe.real_frames(a.real)))
    adapt = a.adapt.split(",")
    missing = [n for n in adapt if n not in frames]
    if missing:
        sys.exit(f"pseudo_label_probe.py: frames {missing} are not in {a.real}")
    held_out = [n for n in names if n not in adapt]
    labels = {n: read_labels(a.labels, n) for n in adapt}
    model = real_probe.load_model(a.model)
    table = run(model, frames, labels, adapt, held_out, a.steps, a.lr, a.score_every)
    print("| step | adapted SF % (D1 at LiDAR) | held-out SF % (D1 at LiDAR) |")
    print("|---:|---:|---:|")
    for step, ad, ho in table:
        print(f"| {step} | {ad['SF']:.2f} ({ad['D1@LiDAR']:.2f}) | {ho['SF']:.2f}"
              f" ({ho['D1@LiDAR']:.2f}) |")


if __name__ == "__main__":
    main()
