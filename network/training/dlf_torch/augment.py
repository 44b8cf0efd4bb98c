"""Photometric augmentation of reference-network.md section 1.7 (training only).

rgb: float32 array [B, 2, H, W, 3]. All random scalars are shared by the whole batch and both
frames; the Gaussian noise is per element. Steps: noise (sigma ~ U[0, 0.04]), contrast
(f ~ U[0.2, 1.4] about the per-image, per-channel mean), per-channel gain (U[0.5, 2]), clip to
[0, 1], gamma (U[0.7, 1.5]), brightness (truncated normal, sigma 0.2, |delta| <= 0.4), clip.

The trainer (--aug image, its default) applies it to the RGB values in [0, 1] *before* the
mean subtraction, so the clip keeps the image's range. The authors apply it to the
mean-subtracted values, whose first clip zeroes every below-mean value (section 9, item 2);
inference never sees such images, so the trainer does not follow them there.
"""

import numpy as np


def draw_params(rng):
    delta = rng.normal(0.0, 0.2)
    while abs(delta) > 0.4:
        delta = rng.normal(0.0, 0.2)
    return {"sigma": rng.uniform(0.0, 0.04), "contrast": rng.uniform(0.2, 1.4),
            "gain": rng.uniform(0.5, 2.0, size=3), "gamma": rng.uniform(0.7, 1.5),
            "brightness": delta}


def photometric(rgb, rng, params=None):
    """Returns the augmented float32 copy of rgb [B, 2, H, W, 3] and the parameters used."""
    p = params or draw_params(rng)
    x = rgb.astype(np.float32, copy=True)
    if p["sigma"] > 0:
        x += (p["sigma"] * rng.standard_normal(x.shape)).astype(np.float32)
    mean = x.mean(axis=(2, 3), keepdims=True)
    x = (x - mean) * np.float32(p["contrast"]) + mean
    x *= np.asarray(p["gain"], np.float32)
    np.clip(x, 0.0, 1.0, out=x)
    x = np.power(x, np.float32(p["gamma"]))
    x += np.float32(p["brightness"])
    np.clip(x, 0.0, 1.0, out=x)
    return x, p
