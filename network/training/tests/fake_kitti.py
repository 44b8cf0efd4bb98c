"""Writes a tiny KITTI-2015-layout dataset (as the synthetic generator lays it out) for tests.

Frame i: random RGB images, disparity at t d0 = 10 + i + x / w (dense), d1 = d0 + 0.5, flow
(u, v) = (1.5, -0.25) everywhere, valid everywhere except pixel (0, 0) of the flow, where the
flow is marked invalid. disp_dense_1 = d1 (frame t+1's own view is not modelled).
"""

import os

import cv2
import numpy as np


def disp_png(d):
    return np.clip(np.rint(d * 256.0), 0, 65535).astype(np.uint16)


def write_frame(root, i, h, w, rng):
    fid = f"{i:06d}"
    for sub in ("image_2", "disp_occ_0", "disp_occ_1", "flow_occ", "disp_dense_1"):
        os.makedirs(os.path.join(root, sub), exist_ok=True)
    for suf in ("_10", "_11"):
        img = rng.integers(0, 256, size=(h, w, 3), dtype=np.uint8)
        cv2.imwrite(os.path.join(root, "image_2", fid + suf + ".png"), img)
    d0 = 10.0 + i + np.tile(np.arange(w) / w, (h, 1))
    d1 = d0 + 0.5
    cv2.imwrite(os.path.join(root, "disp_occ_0", fid + "_10.png"), disp_png(d0))
    cv2.imwrite(os.path.join(root, "disp_occ_1", fid + "_10.png"), disp_png(d1))
    cv2.imwrite(os.path.join(root, "disp_dense_1", fid + "_10.png"), disp_png(d1))
    flow = np.zeros((h, w, 3), np.uint16)  # B, G, R = valid, v, u
    flow[:, :, 2] = 32768 + int(1.5 * 64)
    flow[:, :, 1] = 32768 - int(0.25 * 64)
    flow[:, :, 0] = 1
    flow[0, 0, 0] = 0
    cv2.imwrite(os.path.join(root, "flow_occ", fid + "_10.png"), flow)


def make_dataset(root, count=3, h=64, w=128, seed=0):
    rng = np.random.default_rng(seed)
    for i in range(count):
        write_frame(root, i, h, w, rng)
    return root
