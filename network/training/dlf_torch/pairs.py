"""Self-made training pairs: frame t and a random affine warp of it as frame t+1.

In a driving scene the flow is predictable from context alone (image position, depth, the
ego-motion's usual pattern), so a network can lower its loss by regressing flow without
matching. A random affine warp of frame t (translation, rotation, scale about a random
centre) cannot be predicted from frame t; only matching finds it. Mixing such pairs into the
driving data makes matching pay from the first steps (the same idea as FlyingChairs-style data
for PWC-Net), while the graph and every checkpoint name stay those of the authors.

Ground truth of a warp A (2x3, pixels of the full frame): frame t's pixel p moves to A p,
so flow(p) = A p - p everywhere; the scale s = sqrt(det A[:, :2]) is read as looming, d1 = s d0
(a surface s times nearer has s times the disparity).
"""

import math

import cv2
import numpy as np


def random_affine(rng, h, w, shift_px, rot_deg, scale):
    """A 2x3 float64 affine map of a random centre inside the frame: rotation in +-rot_deg,
    scale in [1 - scale, 1 + scale], translation in +-shift_px per axis."""
    cx, cy = rng.uniform(0, w - 1), rng.uniform(0, h - 1)
    a = math.radians(rng.uniform(-rot_deg, rot_deg))
    s = rng.uniform(1.0 - scale, 1.0 + scale)
    tx, ty = rng.uniform(-shift_px, shift_px, size=2)
    c, sn = s * math.cos(a), s * math.sin(a)
    # p' = R s (p - centre) + centre + t
    return np.array([[c, -sn, cx - c * cx + sn * cy + tx],
                     [sn, c, cy - sn * cx - c * cy + ty]], np.float64)


def affine_pair(sample, rng, shift_px=12.0, rot_deg=3.0, scale=0.06):
    """A copy of a dataset sample whose frame t+1 is frame t warped by a random affine map
    (random_affine), with the ground truth, validity and t+1 LiDAR source of that warp.
    The sample's own frame t+1 is not used."""
    img0, d0 = sample["image0"], sample["gt"][..., 2]
    h, w = d0.shape
    m = random_affine(rng, h, w, shift_px, rot_deg, scale)
    s = math.sqrt(abs(np.linalg.det(m[:, :2])))
    # warpAffine samples dst(q) = src(A^-1 q): frame t's content at p appears at A p.
    image1 = cv2.warpAffine(img0, m, (w, h), flags=cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_REPLICATE)
    src1 = cv2.warpAffine(sample["lidar_src0"], m, (w, h), flags=cv2.INTER_NEAREST,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0.0) * np.float32(s)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    u = m[0, 0] * xs + m[0, 1] * ys + m[0, 2] - xs
    v = m[1, 0] * xs + m[1, 1] * ys + m[1, 2] - ys
    valid = d0 > 0
    gt = np.stack([u, v, d0, d0 * s], axis=2).astype(np.float32)
    gt[~valid] = 0.0
    out = dict(sample)
    out.update(image1=image1, lidar_src1=src1.astype(np.float32), gt=gt, valid=valid,
               name=sample.get("name", "") + " (affine pair)")
    return out
