"""Self-supervised adaptation of a trained DeepLiDARFlow to a user's own frames (no ground truth).

Each step takes one frame pair (images and the sparse LiDAR disparities of t and t+1, exactly
the network's inputs) and runs the network twice: forward (t -> t+1) and backward (t+1 -> t).
The loss, on the full-resolution outputs (u, v, d0, d1 in pixels):

  lidar      |d0 - LiDAR_t| at frame t's points and |d0_bw - LiDAR_t+1| at frame t+1's
             (mean over the points, Charbonnier); the LiDAR is the network's own input;
  photo      ternary census distance (7x7, robust to brightness and gain changes between the
             frames) of I0 against I1 warped by the forward flow, and the reverse, over the
             pixels that are visible in both frames (forward-backward check, target inside);
  smooth     edge-aware second-order smoothness of the flow and first-order of d0 and d1
             (weights exp(-smooth_edge * |grad I|), I in [0, 1]);
  fb         forward-backward flow consistency |f(x) + f_bw(x + f(x))| on the visible pixels;
  disp       d1(x) against d0_bw(x + f(x)) on the visible pixels (d1 is frame t+1's disparity
             of the point seen at x; the backward pass measures it on t+1's own grid).

Every array here is NCHW torch (float32); images are grey in [0, 1].
"""

import dataclasses
import math

import torch
import torch.nn.functional as F

from . import preprocess


@dataclasses.dataclass
class AdaptLossWeights:
    lidar: float = 1.0
    photo: float = 1.0
    smooth: float = 0.1
    fb: float = 0.02
    disp: float = 0.1
    smooth_edge: float = 10.0


def grey_tensor(image):
    """uint8 [H, W, 3] (any channel order) -> float32 [1, 1, H, W] grey in [0, 1]."""
    t = torch.from_numpy(image.astype("float32") / 255.0)
    return t.mean(dim=2)[None, None]


def lidar_tensor(disp):
    """Sparse disparity [H, W] (NaN or <= 0 = none) -> [1, 1, H, W] with 0 where missing."""
    t = torch.from_numpy(disp.astype("float32"))
    t = torch.where(torch.isfinite(t) & (t > 0), t, torch.zeros_like(t))
    return t[None, None]


def charbonnier(x, eps=0.01):
    return torch.sqrt(x * x + eps * eps)


def census(img, radius=3):
    """Ternary census descriptor [B, (2r+1)^2, H, W] of a grey image in [0, 1]."""
    side = 2 * radius + 1
    patches = F.unfold(F.pad(img * 255.0, [radius] * 4, mode="replicate"), side)
    patches = patches.view(img.shape[0], side * side, img.shape[2], img.shape[3])
    d = patches - img * 255.0
    return d / torch.sqrt(0.81 + d * d)


def census_distance(c0, c1):
    d = (c0 - c1) ** 2
    return (d / (0.1 + d)).mean(dim=1, keepdim=True)


def pixel_grid(h, w, device):
    ys, xs = torch.meshgrid(torch.arange(h, device=device, dtype=torch.float32),
                            torch.arange(w, device=device, dtype=torch.float32), indexing="ij")
    return xs[None, None], ys[None, None]


def warp(x, flow):
    """x [B, C, H, W] sampled bilinearly at p + flow(p) (flow [B, 2, H, W] in pixels), and the
    mask [B, 1, H, W] of targets inside the image."""
    b, _, h, w = x.shape
    gx, gy = pixel_grid(h, w, x.device)
    tx, ty = gx + flow[:, 0:1], gy + flow[:, 1:2]
    inside = ((tx >= 0) & (tx <= w - 1) & (ty >= 0) & (ty <= h - 1)).float()
    grid = torch.cat([2.0 * tx / max(w - 1, 1) - 1.0, 2.0 * ty / max(h - 1, 1) - 1.0], dim=1)
    out = F.grid_sample(x, grid.permute(0, 2, 3, 1), mode="bilinear", padding_mode="border",
                        align_corners=True)
    return out, inside


def visible_mask(flow, flow_bw_warped, inside):
    """Forward-backward check (UnFlow's constants): visible where |f + f_bw(x+f)|^2 <
    0.01 (|f|^2 + |f_bw(x+f)|^2) + 0.5 and the target is inside the image."""
    diff = ((flow + flow_bw_warped) ** 2).sum(dim=1, keepdim=True)
    mag = (flow ** 2).sum(dim=1, keepdim=True) + (flow_bw_warped ** 2).sum(dim=1, keepdim=True)
    return ((diff < 0.01 * mag + 0.5).float() * inside).detach()


def masked_mean(x, m):
    return (x * m).sum() / m.sum().clamp(min=1.0)


def edge_weights(img, scale):
    wx = torch.exp(-scale * (img[..., :, 1:] - img[..., :, :-1]).abs())
    wy = torch.exp(-scale * (img[..., 1:, :] - img[..., :-1, :]).abs())
    return wx, wy


def smoothness(field, img, scale, order):
    """Edge-aware smoothness of field [B, C, H, W]: mean |d^order field| weighted by the image's
    edge weights (first or second order, along x and y)."""
    wx, wy = edge_weights(img, scale)
    if order == 1:
        dx = (field[..., :, 1:] - field[..., :, :-1]).abs()
        dy = (field[..., 1:, :] - field[..., :-1, :]).abs()
        return (dx * wx).mean() + (dy * wy).mean()
    dx = (field[..., :, 2:] - 2 * field[..., :, 1:-1] + field[..., :, :-2]).abs()
    dy = (field[..., 2:, :] - 2 * field[..., 1:-1, :] + field[..., :-2, :]).abs()
    return (dx * wx[..., :, 1:]).mean() + (dy * wy[..., 1:, :]).mean()


def lidar_term(disp, lidar):
    m = (lidar > 0).float()
    return masked_mean(charbonnier(disp - lidar), m), m.sum()


def pair_losses(out_fw, out_bw, grey0, grey1, lidar0, lidar1, w):
    """The loss terms of one frame pair. out_fw, out_bw: network outputs NCHW [B, 4, H, W]
    (u, v, d0, d1 in pixels) of (t, t+1) and (t+1, t); grey0, grey1 [B, 1, H, W] in [0, 1];
    lidar0, lidar1 [B, 1, H, W] sparse disparities (0 = none). Returns a dict of scalars
    (each term unweighted) and 'total' (weighted sum)."""
    f, fb = out_fw[:, 0:2], out_bw[:, 0:2]
    terms = {}
    l0, _ = lidar_term(out_fw[:, 2:3], lidar0)
    l1, _ = lidar_term(out_bw[:, 2:3], lidar1)
    terms["lidar"] = 0.5 * (l0 + l1)

    c0, c1 = census(grey0), census(grey1)
    fb_at_fw, inside_fw = warp(fb, f)
    f_at_bw, inside_bw = warp(f, fb)
    vis_fw = visible_mask(f, fb_at_fw, inside_fw)
    vis_bw = visible_mask(fb, f_at_bw, inside_bw)
    c1w, _ = warp(c1, f)
    c0w, _ = warp(c0, fb)
    terms["photo"] = 0.5 * (masked_mean(census_distance(c0, c1w), vis_fw)
                            + masked_mean(census_distance(c1, c0w), vis_bw))
    terms["fb"] = 0.5 * (masked_mean(charbonnier(f + fb_at_fw).sum(1, keepdim=True), vis_fw)
                         + masked_mean(charbonnier(fb + f_at_bw).sum(1, keepdim=True), vis_bw))
    d0_bw_at_fw, _ = warp(out_bw[:, 2:3], f)
    d0_fw_at_bw, _ = warp(out_fw[:, 2:3], fb)
    terms["disp"] = 0.5 * (masked_mean(charbonnier(out_fw[:, 3:4] - d0_bw_at_fw), vis_fw)
                           + masked_mean(charbonnier(out_bw[:, 3:4] - d0_fw_at_bw), vis_bw))
    terms["smooth"] = 0.5 * (
        smoothness(f, grey0, w.smooth_edge, 2) + smoothness(fb, grey1, w.smooth_edge, 2)
        + smoothness(out_fw[:, 2:4], grey0, w.smooth_edge, 1)
        + smoothness(out_bw[:, 2:4], grey1, w.smooth_edge, 1))
    terms["visible"] = 0.5 * (vis_fw.mean() + vis_bw.mean())
    total = (w.lidar * terms["lidar"] + w.photo * terms["photo"] + w.smooth * terms["smooth"]
             + w.fb * terms["fb"] + w.disp * terms["disp"])
    terms["total"] = total
    return terms


def network_pair(model, image0, image1, lidar0, lidar1):
    """Forward and backward outputs (NCHW [1, 4, H, W], pixels, input resolution) of one pair:
    images uint8 [H, W, 3] RGB, LiDAR [H, W] sparse disparity (NaN or <= 0 = none)."""
    h, w = image0.shape[:2]
    dev = next(model.parameters()).device
    x_fw = torch.from_numpy(preprocess.prepare_input(image0, image1, lidar0, lidar1)).to(dev)
    x_bw = torch.from_numpy(preprocess.prepare_input(image1, image0, lidar1, lidar0)).to(dev)
    # In input pixels whatever the model's flow_units (preprocess.flow_gain), so the losses
    # below keep the model in the units its file declares.
    prep = model.preprocessing
    out_fw = preprocess.to_input_pixels(model(x_fw, output_size=(h, w)).output, prep)
    out_bw = preprocess.to_input_pixels(model(x_bw, output_size=(h, w)).output, prep)
    out_fw, out_bw = out_fw.permute(0, 3, 1, 2), out_bw.permute(0, 3, 1, 2)
    # The network's channel order is (u, v, d0, d1).
    return out_fw, out_bw


def frame_tensors(frame, device="cpu"):
    return {"grey0": grey_tensor(frame["image0"]).to(device),
            "grey1": grey_tensor(frame["image1"]).to(device),
            "lidar0": lidar_tensor(frame["lidar0"]).to(device),
            "lidar1": lidar_tensor(frame["lidar1"]).to(device)}


def step_loss(model, frame, tensors, weights):
    out_fw, out_bw = network_pair(model, frame["image0"], frame["image1"], frame["lidar0"],
                                  frame["lidar1"])
    return pair_losses(out_fw, out_bw, tensors["grey0"], tensors["grey1"], tensors["lidar0"],
                       tensors["lidar1"], weights)


def is_finite(x):
    return bool(torch.isfinite(x).all()) if torch.is_tensor(x) else math.isfinite(x)
