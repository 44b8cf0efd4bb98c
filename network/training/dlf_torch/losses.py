"""Training losses of reference-network.md section 5.

Both take the network's multiscale outputs [w6, w5, w4, w3, refined2] (NHWC [B, h, w, 4], in
units of pixels / 20) and the ground truth gt NHWC [B, H, W, 4] in pixels, with an optional
validity mask [B, H, W] (bool) and optional per-sample channel weights channels [B, 4]
(u, v, d0, d1; 0 leaves a channel out of that sample's error, trainer --image_dropout).
"""

import torch

from . import ops
from .model import DECODER_LEVELS

MULTISCALE_WEIGHTS = (0.32, 0.08, 0.02, 0.01, 0.005)
ROBUST_WEIGHTS = (1.0, 1.0, 1.0, 2.0, 4.0)
FLOW_SCALE = 20.0


def _nchw(t):
    return t.permute(0, 3, 1, 2)


def _weighted(diff, channels):
    """diff [B, C, h, w] times channels [B, C] (None: unchanged)."""
    return diff if channels is None else diff * channels[:, :, None, None]


def multiscale_loss(outputs, gt, valid=None, weights=MULTISCALE_WEIGHTS, channels=None):
    """Section 5.1: sum_l weight_l * mean_b sum_pixels ||o_l - resize(gt / 20)||_2.

    The GT is brought to each output size with the legacy bilinear resize (point subsampling at
    the integer scales used). No epsilon in the norm (torch's norm has a zero subgradient at 0).
    valid: pixels outside it contribute nothing (FT3D: every pixel valid, as in the spec; the
    synthetic data masks the few pixels without ground truth).
    """
    gt_rel = _nchw(gt) / FLOW_SCALE
    mask = None if valid is None else valid[:, None].to(gt.dtype)
    total = gt.new_zeros(())
    for w, o in zip(weights, outputs):
        size = (o.shape[1], o.shape[2])
        g = ops.legacy_bilinear_resize(gt_rel, size)
        e = torch.linalg.vector_norm(_weighted(_nchw(o) - g, channels), dim=1)  # [B, h, w]
        if mask is not None:
            e = e * ops.legacy_nearest_resize(mask, size)[:, 0]
        total = total + w * e.sum(dim=(1, 2)).mean()
    return total


def robust_loss(outputs, gt, valid=None, weights=ROBUST_WEIGHTS, channels=None):
    """Section 5.2: sum_l weight_l * mean over the valid pixels of the whole batch of
    (sum_c |up(o_l) - gt / 20| + 0.01)^0.4, up = legacy bilinear resize to the GT size.
    valid defaults to gt d0 > 0. Returns 0 when no pixel is valid."""
    if valid is None:
        valid = gt[..., 2] > 0
    gt_rel = _nchw(gt) / FLOW_SCALE
    size = (gt.shape[1], gt.shape[2])
    m = valid.to(gt.dtype)
    n = m.sum()
    total = gt.new_zeros(())
    if n == 0:
        return total
    for w, o in zip(weights, outputs):
        up = ops.legacy_bilinear_resize(_nchw(o), size)
        l1 = _weighted((up - gt_rel).abs(), channels).sum(dim=1)
        rho = torch.pow(l1 + 0.01, 0.4)
        total = total + w * (rho * m).sum() / n
    return total


def disparity_loss(refined2, gt, valid=None, channels=None):
    """Mean over the valid pixels of |d0 - gt d0| + |d1 - gt d1| in pixels, with d0, d1 the
    network's final disparities at full resolution: refined2 (NHWC [B, h, w, 4], pixels / 20)
    bilinearly upsampled to the GT size as inference does (trainer option --disp_loss_weight).
    Why: in the section 5.1 loss the disparities share one Euclidean norm with the flow, whose
    errors are several times larger, and it is taken on the quarter-resolution grid, so a
    disparity 1-2 px off the LiDAR the network was given costs almost nothing. valid defaults
    to gt d0 > 0; returns 0 when no pixel is valid."""
    if valid is None:
        valid = gt[..., 2] > 0
    m = valid.to(gt.dtype)
    n = m.sum()
    if n == 0:
        return gt.new_zeros(())
    up = FLOW_SCALE * ops.legacy_bilinear_resize(_nchw(refined2[..., 2:4]),
                                                 (gt.shape[1], gt.shape[2]))
    err = _weighted((up - _nchw(gt[..., 2:4])).abs(),
                    None if channels is None else channels[:, 2:4]).sum(dim=1)
    return (err * m).sum() / n


def lidar_pixel_loss(refined2, gt, lidar_mask):
    """Mean over the pixels of frame t's LiDAR input (lidar_mask [B, H, W] bool, with ground
    truth) of |d0 - gt d0| in pixels, d0 the network's final disparity at full resolution
    (refined2 bilinearly upsampled as inference does; trainer option --lidar_loss_weight). Why:
    the network's d0 is no better at the pixels where it was given the LiDAR than elsewhere
    (docs/results.md), so nothing in the loss asks it to pass its input through. Returns 0 when
    no pixel counts."""
    m = (lidar_mask & (gt[..., 2] > 0)).to(gt.dtype)
    n = m.sum()
    if n == 0:
        return gt.new_zeros(())
    up = FLOW_SCALE * ops.legacy_bilinear_resize(_nchw(refined2[..., 2:3]),
                                                 (gt.shape[1], gt.shape[2]))
    err = (up[:, 0] - gt[..., 2]).abs()
    return (err * m).sum() / n


def level_residual(flow, mask, lv, size, disp=None):
    """The displacement the cost volume of decoder level lv should find, and where it is known.

    flow [B, 2, H, W] (pixels of the network grid), mask [B, 1, H, W] float or None, size (h, w)
    of the level, disp [B, 2, h, w] the warp applied there in level pixels (None: no warp).
    Returns res [B, 2, h, w] = legacy bilinear resize of flow / 2^lv - disp (disp treated as a
    constant) and valid [B, h, w] bool (nearest-resized mask; all True without a mask)."""
    res = ops.legacy_bilinear_resize(flow, size) / 2 ** lv
    if disp is not None:
        res = res - disp.detach()
    if mask is None:
        valid = torch.ones_like(res[:, 0], dtype=torch.bool)
    else:
        valid = ops.legacy_nearest_resize(mask, size)[:, 0] > 0
    return res, valid


def centred_unit(f, eps=1e-6):
    """Features with their per-channel mean over each image's pixels removed and every pixel's
    vector scaled to unit length: the correlation of two such maps is a cosine in [-1, 1] that a
    common (position-independent) component or an overall scale cannot raise."""
    c = f - f.mean(dim=(2, 3), keepdim=True)
    return c / (c.norm(dim=1, keepdim=True) + eps)


def matching_loss(matching, gt, valid=None, temperature=1.0, cosine=False):
    """Auxiliary loss on the cost volume's own inputs (not in the paper; the trainer's matching
    pre-training and --match_unwarped_weight use it without warps): per decoder level, the
    cross-entropy between softmax over the 81 search offsets of temperature *
    mean_c(F1 * F2w[y+dy, x+dx]) (the cost volume before its /81 and lrelu) and the true
    residual displacement, spread bilinearly over its 4 neighbouring offsets. The residual is
    the GT flow at that level's grid (legacy bilinear resize, / 2^l) minus the warp the network
    applied (treated as a constant; none where disp is None). Pixels whose residual is not
    strictly inside the +-4 window, or not valid, are left out. Returns the mean over levels
    of the mean over the counted pixels (0 for a level without any).

    cosine=True: the logits are temperature * cos(F1', F2w') of centred_unit features instead
    (shrinking the features, or growing a component shared by all pixels, no longer flattens
    the softmax; trainer option --match_cosine).

    matching: per level (F1, F2w, disp), e.g. NetworkOutputs.matching or the unwarped pairs of
    model.features() with disp None; gt NHWC [B, H, W, 4] in pixels of the network grid."""
    r = ops.COST_VOLUME_RANGE
    side = 2 * r + 1
    flow = _nchw(gt[..., :2])
    mask = None if valid is None else valid[:, None].to(gt.dtype)
    total = gt.new_zeros(())
    for (f1, f2w, disp), lv in zip(matching, DECODER_LEVELS):
        if cosine:
            f1, f2w = centred_unit(f1), centred_unit(f2w)
            logits = temperature * ops.correlation(f1, f2w) * side ** 2 * f1.shape[1]
        else:
            logits = temperature * ops.correlation(f1, f2w) * side ** 2
        logp = torch.log_softmax(logits, dim=1)
        res, ok = level_residual(flow, mask, lv, (f1.shape[2], f1.shape[3]), disp)
        ok &= (res.abs() < r).all(dim=1)
        n = ok.sum()
        if n == 0:
            continue
        res = torch.where(ok[:, None], res, torch.zeros_like(res))
        x0, y0 = torch.floor(res[:, 0]), torch.floor(res[:, 1])
        ax, ay = res[:, 0] - x0, res[:, 1] - y0
        ce = torch.zeros_like(ax)
        for oy, wy in ((0, 1 - ay), (1, ay)):
            for ox, wx in ((0, 1 - ax), (1, ax)):
                k = ((y0 + oy + r).clamp(0, side - 1) * side
                     + (x0 + ox + r).clamp(0, side - 1)).long()
                ce = ce - wy * wx * logp.gather(1, k[:, None])[:, 0]
        total = total + (ce * ok).sum() / n
    return total / len(matching)


LOSSES = {"multiscale": multiscale_loss, "robust": robust_loss}
