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


def draw_camera_params(rng, n_samples, grey_probability):
    """Per sample and per frame: exposure, white balance, vignetting, blur, JPEG quality; per
    sample: grey. See camera()."""
    out = []
    for _ in range(n_samples):
        frames = []
        for _ in range(2):
            frames.append({
                "exposure": float(np.exp(rng.normal(0.0, 0.08))),
                "white_balance": np.exp(rng.normal(0.0, 0.03, size=3)).astype(np.float32),
                "vignetting": float(rng.uniform(0.0, 0.35)) if rng.random() < 0.5 else 0.0,
                "vignetting_centre": rng.uniform(-0.2, 0.2, size=2),
                "blur_sigma": float(rng.uniform(0.3, 1.2)) if rng.random() < 0.5 else 0.0,
                "jpeg_quality": int(rng.integers(50, 96)) if rng.random() < 0.3 else 0,
            })
        # The vignetting is the lens's: the same for both frames of a sample.
        frames[1]["vignetting"] = frames[0]["vignetting"]
        frames[1]["vignetting_centre"] = frames[0]["vignetting_centre"]
        out.append({"grey": bool(rng.random() < grey_probability), "frames": frames})
    return out


def _vignetting_gain(h, w, strength, centre):
    ys = (np.arange(h, dtype=np.float32) - (h - 1) / 2) / max(1, (h - 1) / 2)
    xs = (np.arange(w, dtype=np.float32) - (w - 1) / 2) / max(1, (w - 1) / 2)
    ys, xs = ys - np.float32(centre[0]), xs - np.float32(centre[1])
    r2 = (ys[:, None] ** 2 + xs[None, :] ** 2) / 2.0  # 1 at the crop's corners
    return (1.0 - np.float32(strength) * r2)[..., None].astype(np.float32)


def camera(rgb, rng, grey_probability=0.0, params=None):
    """What a real camera adds to a rendered pair (trainer option --aug camera, applied after
    photometric()): rgb float32 [B, 2, H, W, 3] in [0, 1]; returns the augmented copy and the
    parameters. Per frame of each sample (so the two frames differ, as an auto-exposure camera's
    do): an exposure factor (log-normal, sigma 0.08) and a white-balance gain per channel
    (log-normal, sigma 0.03); with probability 0.5 a Gaussian blur (sigma U[0.3, 1.2] px, defocus
    or motion); with probability 0.3 a JPEG round trip (quality U[50, 95]). Per sample: with
    probability 0.5 a radial vignetting falloff 1 - s r^2 (s U[0, 0.35], r = 1 at the crop's
    corners, centre shifted up to 0.2 half-sizes; the same for both frames); with probability
    grey_probability both frames become their luma (BT.601) in all three channels, as a grey
    camera's images are fed to the network."""
    import cv2
    b, _, h, w, _ = rgb.shape
    ps = params or draw_camera_params(rng, b, grey_probability)
    x = rgb.astype(np.float32, copy=True)
    for k in range(b):
        for f in range(2):
            p = ps[k]["frames"][f]
            img = x[k, f] * np.float32(p["exposure"]) * p["white_balance"]
            if p["vignetting"] > 0:
                img = img * _vignetting_gain(h, w, p["vignetting"], p["vignetting_centre"])
            if p["blur_sigma"] > 0:
                img = cv2.GaussianBlur(img, (0, 0), p["blur_sigma"])
            np.clip(img, 0.0, 1.0, out=img)
            if p["jpeg_quality"]:
                u8 = (img * 255.0 + 0.5).astype(np.uint8)
                ok, buf = cv2.imencode(".jpg", u8, [cv2.IMWRITE_JPEG_QUALITY, p["jpeg_quality"]])
                if ok:
                    img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED).astype(np.float32) / 255.0
            if ps[k]["grey"]:
                g = img @ np.asarray([0.299, 0.587, 0.114], np.float32)
                img = np.repeat(g[..., None], 3, axis=2)
            x[k, f] = img
    return x, ps
