"""Host-side preprocessing and full-resolution prediction (reference-network.md 1.1-1.4,
FORMAT.md "Input-size rules"). Everything here is numpy except predict(), which runs the model.
"""

import math

import numpy as np
import torch

from . import ops
from .model import KITTI_PREPROCESSING


def normalize_frame(image, disp, prep=None):
    """Section 1.1: image uint8 [H, W, >=3] (R, G, B first), disp float [H, W] in pixels
    (NaN or <= 0 = missing). Returns float32 [H, W, 4] = (RGB/255 - mean, (d - mean)/std * mask),
    computed in float64. Missing LiDAR is exactly 0."""
    prep = prep or KITTI_PREPROCESSING
    image = np.asarray(image)
    disp = np.asarray(disp, dtype=np.float64)
    if image.ndim != 3 or image.shape[2] < 3:
        raise ValueError(f"image must be [H, W, 3], got shape {list(image.shape)}")
    if image.dtype != np.uint8:
        raise ValueError(f"image must be uint8, got {image.dtype}")
    if disp.shape != image.shape[:2]:
        raise ValueError(f"disparity shape {list(disp.shape)} does not match image"
                         f" {list(image.shape[:2])}")
    rgb = image[:, :, :3].astype(np.float64) / 255.0 - np.asarray(prep["rgb_mean"], np.float64)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(disp) & (disp > 0)
    d = np.where(valid, (np.where(valid, disp, 0.0) - prep["disp_mean"]) / prep["disp_std"], 0.0)
    return np.concatenate([rgb, d[:, :, None]], axis=2).astype(np.float32)


def network_size(h, w, rule):
    """Network input size (H', W') and crop offsets (oy, ox) for an input of h x w pixels.

    resize64: H' = 64 * round(H / 64) (halves round up), at least 64; offsets (0, 0).
    crop64:   H' = 64 * floor(H / 64), centre crop at floor((H - H') / 2).
    """
    if rule == "resize64":
        hh = max(64, 64 * int(math.floor(h / 64.0 + 0.5)))
        ww = max(64, 64 * int(math.floor(w / 64.0 + 0.5)))
        return (hh, ww), (0, 0)
    if rule == "crop64":
        hh, ww = 64 * (h // 64), 64 * (w // 64)
        if hh == 0 or ww == 0:
            raise ValueError(f"crop64 needs at least 64x64 pixels, got {h}x{w}")
        return (hh, ww), ((h - hh) // 2, (w - ww) // 2)
    raise ValueError(f"unknown input rule {rule!r} (expected resize64 or crop64)")


def legacy_nearest_resize_np(arr, size):
    """TF1 legacy nearest resize of an [H, W, ...] array to size (H', W')."""
    h_out, w_out = size
    if arr.shape[:2] == (h_out, w_out):
        return arr
    rows = ops.legacy_nearest_indices(arr.shape[0], h_out)
    cols = ops.legacy_nearest_indices(arr.shape[1], w_out)
    return arr[rows][:, cols]


def prepare_frame(image, disp, prep=None):
    """Normalise one frame and apply the input rule. Returns float32 [H', W', 4]."""
    prep = prep or KITTI_PREPROCESSING
    x = normalize_frame(image, disp, prep)
    (hh, ww), (oy, ox) = network_size(x.shape[0], x.shape[1], prep["input_rule"])
    if prep["input_rule"] == "resize64":
        return legacy_nearest_resize_np(x, (hh, ww))
    return np.ascontiguousarray(x[oy:oy + hh, ox:ox + ww])


def prepare_input(image0, image1, disp0, disp1, prep=None):
    """Network input [1, 2, H', W', 4] float32 for one pair."""
    if np.asarray(image0).shape != np.asarray(image1).shape:
        raise ValueError("image0 and image1 differ in shape")
    f0 = prepare_frame(image0, disp0, prep)
    f1 = prepare_frame(image1, disp1, prep)
    return np.stack([f0, f1])[None]


def flow_gain(h, w, prep=None):
    """(gain_u, gain_v) that turn the network's u, v at input resolution into input pixels
    (FORMAT.md, flow_units): (W / W', H / H') for a "network" model that resize64 resized,
    else (1, 1)."""
    prep = prep or KITTI_PREPROCESSING
    if prep.get("flow_units", "input") != "network" or prep["input_rule"] != "resize64":
        return 1.0, 1.0
    hh, ww = network_size(h, w, "resize64")[0]
    return float(np.float32(w) / np.float32(ww)), float(np.float32(h) / np.float32(hh))


def to_input_pixels(out, prep=None):
    """Scale the u, v channels of a network output [..., H, W, 4] at input resolution (numpy
    or torch) by flow_gain."""
    gu, gv = flow_gain(out.shape[-3], out.shape[-2], prep)
    if (gu, gv) == (1.0, 1.0):
        return out
    if torch.is_tensor(out):
        return out * torch.tensor([gu, gv, 1.0, 1.0], dtype=out.dtype, device=out.device)
    return out * np.asarray([gu, gv, 1.0, 1.0], dtype=out.dtype)


def predict(model, image0, image1, disp0, disp1, prep=None):
    """Full pipeline: scene flow float32 [H, W, 4] (u, v, d0, d1 in pixels) at input resolution.

    resize64: 20 * legacy bilinear resize of refined2 to (H, W), u, v then scaled by flow_gain.
    crop64: 20 * resize to (H', W') pasted at the crop offsets; pixels outside are NaN.
    prep: the preprocessing constants; by default the model's own (model.preprocessing: its
    file's dlf.preprocessing, or the trainer's), else the authors' KITTI constants.
    """
    prep = prep or getattr(model, "preprocessing", None) or KITTI_PREPROCESSING
    h, w = np.asarray(image0).shape[:2]
    (hh, ww), (oy, ox) = network_size(h, w, prep["input_rule"])
    x = torch.from_numpy(prepare_input(image0, image1, disp0, disp1, prep))
    dev = next(model.parameters()).device
    with torch.no_grad():
        if prep["input_rule"] == "resize64":
            out = model(x.to(dev), output_size=(h, w)).output[0].cpu().numpy()
            return to_input_pixels(out, prep)
        out = model(x.to(dev), output_size=(hh, ww)).output[0].cpu().numpy()
    full = np.full((h, w, 4), np.nan, dtype=np.float32)
    full[oy:oy + hh, ox:ox + ww] = out
    return full
