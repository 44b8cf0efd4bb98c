#!/usr/bin/python3
"""How the network's estimate depends on the way a frame becomes a network input and on the
units of its output flow (docs/defaults.md, "The network's flow units").

For every model and set (real sets in the KITTI layout with LiDAR rasters, as real_probe.py
reads them; or the synthetic validation split, SYNTH_DIR,POINTS) it prints D1, D2, Fl, SF and
D1 at the LiDAR pixels of frame t for these variants:
  - file:        preprocess.predict with the preprocessing the file declares;
  - input-units: resize64, u and v taken as input pixels (no rescale);
  - network-units: resize64, u scaled by W / W', v by H / H';
  - network-units+dd: as network-units, and d1 - d0 scaled by W / W' as well;
  - pad-zero / pad-edge: no resize, the frame padded at the bottom and right to multiples of 64
    (normalised image 0 = the mean colour, or edge-replicated; LiDAR missing in the padding);
  - pad-reflect-centre: reflected padding around the centred frame;
  - mirror-mean: the mean of the network-units estimate and that of the left-right mirrored
    pair (its u negated).

  /usr/bin/python3 network/training/experiments/input_rule_probe.py \
      --model models/deeplidarflow-default.safetensors --set /tmp/real5000 \
      --set $DLF_CACHE/dlf-synth/validation,5000 [--synth_count 6]
"""

import argparse
import os
import sys

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [HERE, os.path.join(HERE, "..")]

from dlf_torch import metrics, preprocess  # noqa: E402
import real_probe  # noqa: E402

VARIANTS = ("file", "input-units", "network-units", "network-units+dd", "pad-zero", "pad-edge",
            "pad-reflect-centre", "mirror-mean")


def pad_predict(model, im0, im1, l0, l1, mode, centre=False):
    """The network on the frame padded to multiples of 64 (no resize); mode "zero", "edge" or
    "reflect" for the normalised image channels; the LiDAR channel is 0 (missing) in the
    padding. Returns [H, W, 4] in pixels, the padding cut off."""
    h, w = im0.shape[:2]
    hh, ww = -(-h // 64) * 64, -(-w // 64) * 64
    top, left = ((hh - h) // 2, (ww - w) // 2) if centre else (0, 0)
    frames = []
    for im, lid in ((im0, l0), (im1, l1)):
        x = preprocess.normalize_frame(im, lid, model.preprocessing)
        pads = ((top, hh - h - top), (left, ww - w - left), (0, 0))
        y = np.pad(x, pads, mode="constant" if mode == "zero" else mode)
        y[..., 3] = 0.0
        y[top:top + h, left:left + w, 3] = x[..., 3]
        frames.append(y)
    x = torch.from_numpy(np.stack(frames)[None])
    with torch.no_grad():
        out = model(x, output_size=(hh, ww)).output[0].numpy()
    return np.ascontiguousarray(out[top:top + h, left:left + w])


def mirrored(model, im0, im1, l0, l1, prep):
    """The estimate of the left-right mirrored pair, mirrored back (u negated)."""
    def m(a):
        return np.ascontiguousarray(a[:, ::-1])
    p = m(preprocess.predict(model, m(im0), m(im1), m(l0), m(l1), prep))
    p[..., 0] *= -1.0
    return p


def variants(model, im0, im1, l0, l1):
    h, w = im0.shape[:2]
    prep_in = dict(model.preprocessing, flow_units="input")
    prep_net = dict(model.preprocessing, flow_units="network")
    raw = preprocess.predict(model, im0, im1, l0, l1, prep_in)
    net = preprocess.to_input_pixels(raw, prep_net)
    dd = net.copy()
    dd[..., 3] = raw[..., 2] + (raw[..., 3] - raw[..., 2]) * preprocess.flow_gain(h, w, prep_net)[0]
    return {"file": preprocess.predict(model, im0, im1, l0, l1),
            "input-units": raw, "network-units": net, "network-units+dd": dd,
            "pad-zero": pad_predict(model, im0, im1, l0, l1, "zero"),
            "pad-edge": pad_predict(model, im0, im1, l0, l1, "edge"),
            "pad-reflect-centre": pad_predict(model, im0, im1, l0, l1, "reflect", True),
            "mirror-mean": 0.5 * (net + mirrored(model, im0, im1, l0, l1, prep_net))}


def evaluate(model, frames):
    """{variant: metrics dict with D1@LiDAR} over the frames."""
    rows = {v: ([], []) for v in VARIANTS}
    for im0, im1, l0, l1, gt, valid in frames:
        for v, pred in variants(model, im0, im1, l0, l1).items():
            rows[v][0].append(metrics.frame_metrics(pred, gt, valid))
            rows[v][1].append(real_probe.lidar_d1(pred, l0))
    out = {}
    for v, (m, lid) in rows.items():
        out[v] = metrics.mean_metrics(m)
        out[v]["D1@LiDAR"] = float(np.nanmean(lid)) if lid else float("nan")
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", action="append", required=True)
    ap.add_argument("--set", action="append", required=True,
                    help="a real set folder, or SYNTH_DIR,POINTS for the synthetic split")
    ap.add_argument("--synth_count", type=int, default=6)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    cols = ("D1", "D2", "Fl", "SF", "D1@LiDAR")
    print("| model | set | variant | " + " | ".join(c + " %" for c in cols) + " |")
    print("|---|---|---|" + "---:|" * len(cols))
    for path in a.model:
        model = real_probe.load_model(path)
        for s in a.set:
            if "," in s:
                root, n = s.rsplit(",", 1)
                frames = real_probe.synth_frames(root, int(n), a.synth_count, True)
            else:
                frames = real_probe.real_frames(s)
            for v, m in evaluate(model, frames).items():
                print(f"| {os.path.basename(path)} | {s} | {v} | "
                      + " | ".join(f"{m[c]:.2f}" for c in cols) + " |", flush=True)


if __name__ == "__main__":
    main()
