"""On-the-fly LiDAR simulation for training (extends reference-network.md section 1.6).

The authors draw N in {100, 500, 1000, 5000, 10000} Bernoulli samples per frame without noise.
The trainer varies more widely: a density (fraction of all image pixels) drawn log-uniformly in
[0.2 %, 20 %], one of two patterns, and optional noise. Samples are taken at the original
resolution before any crop, independently per frame, with the same density and pattern.

Patterns
- uniform: an independent Bernoulli draw per pixel with p = density * H * W / (valid pixels),
  ANDed with the validity (disparity > 0), as the spec's dense_to_sparse.
- scan: a rotating multi-beam LiDAR at the camera centre. A beam of elevation theta crosses the
  image column of azimuth phi = atan((x - cx) / f) at row y = cy - f tan(theta) / cos(phi),
  which gives the curved scan lines of KITTI. Beams: `beams` elevations evenly spread over
  [-24.8, 2] degrees (HDL-64E) shifted by a random offset; along each beam the columns are
  evenly spaced (random phase) so that about density * H * W points fall in the image; when even
  one point per column and beam is not enough, the number of beams grows. f, cx, cy are
  KITTI's scaled to the image width / height.
Noise (training only): a depth error of relative sigma (disparity d -> d / (1 + sigma * n), n
standard normal), then a fraction of outliers with disparity uniform in [1, max disparity], then
the KITTI PNG quantisation to 1/256 px (truncation). Noise never makes a value <= 0.
"""

import math

import numpy as np

DENSITY_MIN, DENSITY_MAX = 0.002, 0.2
KITTI_FX, KITTI_CX, KITTI_CY, KITTI_W, KITTI_H = 721.5377, 609.5593, 172.854, 1242, 375
SCAN_ELEVATION_DEG = (-24.8, 2.0)


def draw_density(rng, lo=DENSITY_MIN, hi=DENSITY_MAX):
    """Log-uniform density in [lo, hi]."""
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def sample_uniform(disp, density, rng):
    """Bernoulli mask with expected count density * H * W (capped at the valid pixels)."""
    valid = disp > 0
    n_valid = int(valid.sum())
    if n_valid == 0:
        return np.zeros(disp.shape, bool)
    p = min(1.0, density * disp.size / n_valid)
    return (rng.random(disp.shape) < p) & valid


def scan_rows(h, w, elevations_deg):
    """Row (float) of each beam at each column: [L, W]."""
    f = KITTI_FX * w / KITTI_W
    cx, cy = KITTI_CX * w / KITTI_W, KITTI_CY * h / KITTI_H
    cos_phi = np.cos(np.arctan((np.arange(w) - cx) / f))
    tan_t = np.tan(np.radians(np.asarray(elevations_deg, np.float64)))
    return cy - f * tan_t[:, None] / cos_phi[None, :]


def sample_scan(disp, density, rng, beams=64):
    """Scan-line mask with about density * H * W points inside the image (fewer where the
    disparity is invalid)."""
    h, w = disp.shape
    target = max(1.0, density * h * w)
    lo, hi = SCAN_ELEVATION_DEG
    offset = rng.uniform(-0.5, 0.5) * (hi - lo) / beams
    for _ in range(2):
        elev = np.linspace(lo, hi, beams) + offset
        rows = np.rint(scan_rows(h, w, elev)).astype(np.int64)
        inside = (rows >= 0) & (rows < h)
        cand = int(inside.sum())
        if cand >= target or cand == 0:
            break
        beams = int(math.ceil(beams * target / cand * 1.05))
    mask = np.zeros((h, w), bool)
    if cand == 0:
        return mask
    step = cand / target  # candidates per kept point, >= 1 when possible
    step = max(step, 1.0)
    for k in range(rows.shape[0]):
        cols = np.nonzero(inside[k])[0]
        if cols.size == 0:
            continue
        pos = np.arange(rng.uniform(0, step), cols.size, step)
        sel = cols[np.minimum(pos.astype(np.int64), cols.size - 1)]
        mask[rows[k, sel], sel] = True
    return mask & (disp > 0)


def apply_noise(sparse, mask, rng, rel_sigma, outlier_fraction, max_disp=None):
    """Noisy copy of sparse disparities (only where mask). Returns float32 [H, W]."""
    out = np.zeros(sparse.shape, np.float32)
    d = sparse[mask].astype(np.float64)
    if d.size:
        if rel_sigma > 0:
            d = d / np.maximum(1.0 + rel_sigma * rng.standard_normal(d.size), 0.5)
        if outlier_fraction > 0:
            hi = float(max_disp if max_disp is not None else d.max())
            sel = rng.random(d.size) < outlier_fraction
            d[sel] = rng.uniform(1.0, max(hi, 1.0 + 1e-3), int(sel.sum()))
        d = np.floor(d * 256.0) / 256.0
        d = np.maximum(d, 1.0 / 256.0)
    out[mask] = d
    return out


class LidarSampler:
    """Training-time LiDAR simulation with random density, pattern and noise.

    density: None = log-uniform in [DENSITY_MIN, DENSITY_MAX] per pair, or a fixed fraction.
    scan_probability: chance of the scan pattern (else uniform). noise_sigma_max: the relative
    depth sigma is uniform in [0, this] per pair (0 = no noise). outlier_max: the outlier
    fraction is uniform in [0, this] per pair.
    """

    def __init__(self, density=None, scan_probability=0.5, noise_sigma_max=0.005,
                 outlier_max=0.005):
        self.density = density
        self.scan_probability = scan_probability
        self.noise_sigma_max = noise_sigma_max
        self.outlier_max = outlier_max

    def sample_pair(self, src0, src1, rng):
        """Sparse disparities (float32, 0 = none) for both frames and a dict describing the
        draw."""
        density = self.density if self.density is not None else draw_density(rng)
        scan = rng.random() < self.scan_probability
        sigma = rng.uniform(0, self.noise_sigma_max) if self.noise_sigma_max > 0 else 0.0
        outl = rng.uniform(0, self.outlier_max) if self.outlier_max > 0 else 0.0
        outs = []
        for src in (src0, src1):
            mask = sample_scan(src, density, rng) if scan else sample_uniform(src, density, rng)
            outs.append(apply_noise(src, mask, rng, sigma, outl))
        return outs[0], outs[1], {"density": density, "pattern": "scan" if scan else "uniform",
                                  "sigma": sigma, "outliers": outl}


def sample_exact(disp, n, rng):
    """Exactly min(n, valid) distinct valid pixels, uniformly (validation / test LiDAR, no
    noise). Returns float32 [H, W] with the source values there, 0 elsewhere."""
    flat = np.flatnonzero(disp.reshape(-1) > 0)
    out = np.zeros(disp.size, np.float32)
    if flat.size:
        pick = rng.choice(flat, size=min(int(n), flat.size), replace=False)
        out[pick] = disp.reshape(-1)[pick]
    return out.reshape(disp.shape)
