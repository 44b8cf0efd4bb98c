"""Evaluation metrics of reference-network.md section 7 (per frame; datasets average frames).

D1 (disparity at t), D2 (disparity at t+1, on frame t's grid), Fl (optical flow) outliers:
error > 3 px and error > 5 % of the true magnitude; SF = any of them; all in percent of the
valid pixels. SF-EPE = mean 4-D Euclidean error of (u, v, d0, d1) in pixels. A zero d1 (or
zero flow) magnitude makes the relative test true, so only the 3 px test applies there.
Fl-EPE = mean 2-D flow error in pixels; flow-ratio = Fl-EPE / mean |true flow| (the flow error
of zero flow), the learning signal of the training pilots: 1 = no better than predicting no
motion.
"""

import numpy as np

from . import sampling

NAMES = ("D1", "D2", "Fl", "SF", "SF-EPE", "Fl-EPE", "flow-ratio")


def outlier(err, mag):
    """Section 7 outlier test: error > 3 px and > 5 % of the true magnitude."""
    return (err > 3.0) & (err > 0.05 * mag)


def frame_metrics(pred, gt, valid):
    """pred, gt float [H, W, 4] (u, v, d0, d1 in px), valid bool [H, W]. Returns a dict of
    NAMES (NaN when no pixel is valid). Non-finite predictions count as outliers with an
    infinite error."""
    pred = np.asarray(pred, np.float64)
    gt = np.asarray(gt, np.float64)
    m = np.asarray(valid, bool)
    n = int(m.sum())
    if n == 0:
        return {k: float("nan") for k in NAMES}
    p, g = pred[m], gt[m]
    bad = ~np.isfinite(p).all(axis=1)
    p = np.where(np.isfinite(p), p, 0.0)
    diff = p - g
    epe = np.hypot(diff[:, 0], diff[:, 1])
    d0 = np.abs(diff[:, 2])
    d1 = np.abs(diff[:, 3])
    o_d0 = outlier(d0, np.abs(g[:, 2])) | bad
    o_d1 = outlier(d1, np.abs(g[:, 3])) | bad
    o_fl = outlier(epe, np.hypot(g[:, 0], g[:, 1])) | bad
    sf = o_d0 | o_d1 | o_fl
    e4 = np.sqrt((diff ** 2).sum(axis=1))
    e4[bad] = np.inf
    epe = np.where(bad, np.inf, epe)
    zero_epe = float(np.hypot(g[:, 0], g[:, 1]).mean())
    fl_epe = float(epe.mean())
    return {"D1": 100.0 * o_d0.mean(), "D2": 100.0 * o_d1.mean(), "Fl": 100.0 * o_fl.mean(),
            "SF": 100.0 * sf.mean(), "SF-EPE": float(e4.mean()), "Fl-EPE": fl_epe,
            "flow-ratio": fl_epe / zero_epe if zero_epe > 0 else float("nan")}


def mean_metrics(rows):
    """Average per-frame dicts (frames with no valid pixel are skipped)."""
    out = {}
    for k in NAMES:
        vals = [r[k] for r in rows if np.isfinite(r[k]) or r[k] == np.inf]
        out[k] = float(np.mean(vals)) if vals else float("nan")
    return out


def nearest_fill(sparse):
    """Dense map with each pixel set to the value of the nearest non-zero pixel of sparse
    (Euclidean distance, OpenCV's distance transform labels). All-zero input stays zero."""
    import cv2
    valid = sparse > 0
    if not valid.any():
        return np.zeros_like(sparse, dtype=np.float32)
    src = np.where(valid, 0, 255).astype(np.uint8)
    _, labels = cv2.distanceTransformWithLabels(src, cv2.DIST_L2, 5,
                                                labelType=cv2.DIST_LABEL_PIXEL)
    # Label k (1-based) names the k-th zero pixel of src in row-major order.
    ys, xs = np.nonzero(valid)
    lut = np.concatenate([[0.0], sparse[ys, xs]]).astype(np.float32)
    return lut[labels]


def zero_flow_baseline(lidar0):
    """Baseline (a) of the acceptance test: u = v = 0, d0 = d1 = nearest-filled LiDAR at t."""
    d = nearest_fill(lidar0)
    z = np.zeros_like(d)
    return np.stack([z, z, d, d], axis=2)


def validation_lidar(sample, n, seed, index):
    """Fixed LiDAR input of a validation / test frame: exactly n uniform points per frame, no
    noise, from a generator seeded by (seed, index, n) so every epoch sees the same points."""
    rng = np.random.default_rng([int(seed), int(index), int(n)])
    l0 = sampling.sample_exact(sample["lidar_src0"], n, rng)
    l1 = sampling.sample_exact(sample["lidar_src1"], n, rng)
    return l0, l1
