#!/usr/bin/python3
"""How well can a quarter-resolution output honour the LiDAR at all?

The authors' graph predicts d0 on a 1/4-resolution grid and resizes it to the image
(reference-network.md). This probe builds the best such output the ground truth allows: the
ground-truth disparity averaged over each 4x4 cell (cells without ground truth take the nearest
filled cell's value), bilinearly upsampled back. It prints that oracle's D1 (error > 3 px and
> 5 %) at the LiDAR pixels (lidar_0) and over all ground-truth pixels (disp_occ_0), for each
dataset root in the KITTI layout (e.g. dlf-kitti2012's output):

  /usr/bin/python3 network/training/experiments/quarter_oracle.py /tmp/real5000 [/tmp/real1000 ...]

If the oracle's D1 at the LiDAR pixels is far below the network's, the output grid is not what
keeps the network from honouring its LiDAR.
"""

import os
import sys

import cv2
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import real_card  # noqa: E402
from dlf_torch import data  # noqa: E402


def quarter_oracle(gt, f=4):
    """gt: disparity [H, W] float32, 0 = none. Returns the f-times coarser cell means (empty
    cells filled from the nearest filled cell), bilinearly upsampled back to [H, W]."""
    h, w = gt.shape
    hh, ww = (h + f - 1) // f, (w + f - 1) // f
    pad = np.zeros((hh * f, ww * f), np.float32)
    pad[:h, :w] = gt
    valid = (pad > 0).astype(np.float32)
    s = pad.reshape(hh, f, ww, f).sum((1, 3))
    n = valid.reshape(hh, f, ww, f).sum((1, 3))
    cell = np.where(n > 0, s / np.maximum(n, 1), 0).astype(np.float32)
    empty = (n == 0).astype(np.uint8)
    if empty.all():
        return np.zeros_like(gt)
    if empty.any():
        _, labels = cv2.distanceTransformWithLabels(empty, cv2.DIST_L2, 5,
                                                    labelType=cv2.DIST_LABEL_PIXEL)
        ys, xs = np.nonzero(empty == 0)
        lut = np.zeros(labels.max() + 1, np.float32)
        lut[labels[ys, xs]] = cell[ys, xs]
        cell = np.where(empty == 1, lut[labels], cell)
    return cv2.resize(cell, (ww * f, hh * f), interpolation=cv2.INTER_LINEAR)[:h, :w]


def probe(root):
    """(D1 % at the LiDAR pixels, their count, D1 % over the ground-truth pixels)."""
    bad = n = bad_all = n_all = 0.0
    for name in sorted(os.listdir(os.path.join(root, "lidar_0"))):
        if not name.endswith("_10.png"):
            continue
        gt = data.read_kitti_disparity(os.path.join(root, "disp_occ_0", name))
        lidar = data.read_kitti_disparity(os.path.join(root, "lidar_0", name))
        o = quarter_oracle(gt)
        d, k = real_card.d1_at_lidar(o, lidar)
        bad, n = bad + d * k / 100, n + k
        d, k = real_card.d1_at_lidar(o, gt)
        bad_all, n_all = bad_all + d * k / 100, n_all + k
    return 100 * bad / max(n, 1), int(n), 100 * bad_all / max(n_all, 1)


def main(argv):
    if not argv:
        sys.exit("usage: quarter_oracle.py ROOT [ROOT ...]")
    for root in argv:
        if not os.path.isdir(os.path.join(root, "lidar_0")):
            sys.exit(f"quarter_oracle.py: error: {root}: no lidar_0 folder")
        d1, n, d1_all = probe(root)
        print(f"{root}: quarter-resolution oracle D1 {d1:.2f} % at {n} LiDAR pixels,"
              f" {d1_all:.2f} % over the ground-truth pixels")


if __name__ == "__main__":
    main(sys.argv[1:])
