#!/usr/bin/python3
"""Optical flow of a weights file on the real KITTI flow pair in ../shared/data/kitti-flow
(frame1.png, frame2.png, flow_gt.png; no LiDAR or disparity comes with it), against zero flow.

  /usr/bin/python3 network/training/experiments/kitti_flow_probe.py \\
      --weights models/deeplidarflow-default.safetensors

The network runs with empty LiDAR inputs (both disparity channels 0, as in the trainer's
LiDAR dropout), so this measures the image branch's flow on real pixels only: a check that
what was learnt on synthetic frames transfers, not a scene-flow result. Prints Fl (section 7:
error > 3 px and > 5 % of |gt|) and the flow EPE over the ground truth's valid pixels.
"""

import argparse
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [os.path.dirname(HERE), HERE]  # dlf_torch, and the other experiments

import numpy as np  # noqa: E402
import torch  # noqa: E402

from dlf_torch import data, metrics, preprocess  # noqa: E402
from real_probe import load_model  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.dirname(HERE)))


def read_kitti_flow(path):
    """KITTI flow PNG -> (flow float32 [H, W, 2], valid bool [H, W]) (data.read_kitti_flow)."""
    u, v, valid = data.read_kitti_flow(path)
    return np.stack([u, v], axis=2), valid


def flow_scores(flow, gt, valid):
    err = np.linalg.norm(flow - gt, axis=2)[valid]
    mag = np.linalg.norm(gt, axis=2)[valid]
    return {"Fl": 100.0 * float(metrics.outlier(err, mag).mean()), "EPE": float(err.mean())}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--weights", action="append", required=True,
                   help="safetensors weights, or a trainer checkpoint .pt (its weight average;"
                        " PATH.pt:raw for its last step's weights); repeat to compare several")
    p.add_argument("--pair", default=os.environ.get(
        "DLF_SHARED_DATA", os.path.join(REPO, "..", "shared", "data")) + "/kitti-flow")
    p.add_argument("--threads", type=int, default=None)
    args = p.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    try:
        im0 = data.read_rgb(os.path.join(args.pair, "frame1.png"))
        im1 = data.read_rgb(os.path.join(args.pair, "frame2.png"))
        gt, valid = read_kitti_flow(os.path.join(args.pair, "flow_gt.png"))
        if im0.shape[:2] != gt.shape[:2] or im1.shape != im0.shape:
            raise data.DataError(f"{args.pair}: frames {im0.shape} / {im1.shape} and ground truth"
                                 f" {gt.shape} differ in size")
    except data.DataError as e:
        print(f"kitti_flow_probe.py: {e}", file=sys.stderr)
        return 2
    no_lidar = np.zeros(im0.shape[:2], np.float32)
    zero = flow_scores(np.zeros_like(gt), gt, valid)
    print(f"{int(valid.sum())} valid pixels, |gt| mean {np.linalg.norm(gt, axis=2)[valid].mean():.2f} px")
    print(f"| estimate | Fl % | EPE px |\n|---|---:|---:|\n| zero flow | {zero['Fl']:.2f} | {zero['EPE']:.3f} |")
    for w in args.weights:
        try:
            net = load_model(w)
        except (ValueError, OSError, RuntimeError) as e:
            print(f"kitti_flow_probe.py: {e}", file=sys.stderr)
            return 2
        pred = preprocess.predict(net, im0, im1, no_lidar, no_lidar)
        s = flow_scores(pred[..., :2], gt, valid)
        print(f"| network, no LiDAR, {os.path.basename(w)} | {s['Fl']:.2f} | {s['EPE']:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
