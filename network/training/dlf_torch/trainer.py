"""Training loop pieces: options, batches, optimiser, checkpoints, validation, CSV log.

Reproducibility and resuming: every random draw of training step s (frame choice, LiDAR draw,
crop, augmentation) comes from numpy generators seeded by (seed, s) and (seed, data epoch), so
a run resumed from a checkpoint (model, optimiser, torch RNG, step, elapsed time, running
epoch loss) continues exactly as an uninterrupted run would.
"""

import csv
import dataclasses
import io
import json
import math
import os
import platform
import signal
import sys
import tempfile
import time
from typing import Tuple

import numpy as np
import torch
from torch.optim.swa_utils import AveragedModel

from . import augment, losses, metrics, preprocess, sampling
from .model import KITTI_PREPROCESSING, TRAINED_PREPROCESSING, DeepLiDARFlow, Widths

WIDTH_PRESETS = {
    # The authors' widths (reference-network.md section 3).
    "authors": Widths(),
    # About half the channels (pyramid top 128, features 32, estimators 64..16).
    "light": Widths(pyramid=(16, 32, 48, 64, 96, 128), fusion_depth=16, fusion_out=32,
                    estimator=(64, 64, 48, 32, 16), context=(64, 64, 64, 48, 32, 16)),
    # Tiny graph for tests.
    "tiny": Widths(pyramid=(4, 4, 4, 4, 4, 4), fusion_depth=2, fusion_out=4,
                   estimator=(4, 4, 4, 4, 4), context=(4, 4, 4, 4, 4, 4)),
}

# LiDAR points per frame of the validation after every epoch (the CSV columns, best.pt at 5000).
VAL_POINTS = (1000, 5000)

CSV_FIELDS = ["step", "epoch", "wall_time_s", "train_loss"] + [
    f"val_{k}_{n}" for n in VAL_POINTS for k in metrics.NAMES]


# Initialisations of a run from scratch: "spec" (the authors', reference-network.md section
# 2.1) or "spec" followed by DeepLiDARFlow.lsuv_ on the run's first training batch.
INIT_SCHEMES = ("spec", "lsuv")
# Flow outputs and flow upsampling of a run from scratch: the spec's random kernels, or
# "identity" (DeepLiDARFlow.init_flow_heads_identity_: zero flow, bilinear up_flow).
FLOW_HEAD_INITS = ("spec", "identity")
# Photometric augmentation (augment.py) of the [0, 1] RGB before the mean subtraction, or none.
AUG_MODES = ("camera", "image", "none")


def parse_widths(text):
    if text in WIDTH_PRESETS:
        return WIDTH_PRESETS[text]
    try:
        return Widths.from_json(text)
    except (ValueError, TypeError) as e:
        raise ValueError(f"--widths: not a preset ({', '.join(WIDTH_PRESETS)}) or a widths"
                         f" JSON object: {e}") from e


def check_crop(h, w):
    if h <= 0 or w <= 0 or h % 64 or w % 64:
        raise ValueError(f"--crop sides must be positive multiples of 64, got {h}x{w}")
    return int(h), int(w)


def parse_crop(text):
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--crop must be HxW, got {text!r}") from None
    return check_crop(h, w)


def pick_device(name):
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


# ---------------------------------------------------------------------------------------------
# Options
# ---------------------------------------------------------------------------------------------

# The argument groups of train.py --help, in this order.
OPTION_GROUPS = ("model and initialisation", "batches and LiDAR input", "optimisation",
                 "matching pre-training", "validation and checkpoints")


def _option(default, help, group, choices=None, parse=None):
    """A Config field: its default, and what train.build_parser makes of it: the flag's help
    text, argument group, allowed values and the parser of its command-line text (default: the
    field's type; a bool field is an on/off flag)."""
    assert group in OPTION_GROUPS, group
    return dataclasses.field(default=default, metadata={
        "help": help, "group": group, "choices": choices, "parse": parse})


FRAME_INPUTS = ("crop", "resize")


@dataclasses.dataclass
class Config:
    """Training options: the single source of train.py's flags (one per field, same name,
    default and help), stored in every checkpoint (to_dict) and rebuilt from it on resume
    (from_dict). Checked when created (validate)."""

    widths: str = _option(
        "light", "width preset (authors, light, tiny) or a dlf.widths JSON object",
        "model and initialisation")
    init_scheme: str = _option(
        "spec", "from scratch: the authors' initialisation (spec), or it followed by a"
        " layer-sequential unit-variance rescaling on the first batch (lsuv)",
        "model and initialisation", choices=INIT_SCHEMES)
    flow_head_init: str = _option(
        "spec", "from scratch: the spec's random flow outputs, or zero flow at every level with"
        " bilinear flow upsampling (identity: every warp starts at the identity)",
        "model and initialisation", choices=FLOW_HEAD_INITS)
    cv_init_scale: float = _option(
        1.0, "multiply the estimators' cost-volume kernel slices by this once, when a run"
        " starts (not on resume)", "model and initialisation")
    seed: int = _option(0, "seed of the initialisation and of every training draw",
                        "model and initialisation")
    crop: Tuple[int, int] = _option((256, 512), "training crop HxW, multiples of 64",
                                    "batches and LiDAR input", parse=parse_crop)
    batch: int = _option(2, "samples per step", "batches and LiDAR input")
    frame_input: str = _option(
        "crop", "crop: a random --crop window of each frame, unresized; resize: the whole"
        " frame nearest-resized to --crop (the legacy rule of the resize64 inference input,"
        " e.g. 375x1242 -> 384x1216), its flow ground truth scaled to the resized grid",
        "batches and LiDAR input", choices=FRAME_INPUTS)
    aug: str = _option(
        "image", "photometric augmentation of the [0, 1] RGB before the mean subtraction"
        " (image); camera: image followed by per-frame exposure and white balance, blur,"
        " vignetting, JPEG and grey (augment.camera); or none", "batches and LiDAR input",
        choices=AUG_MODES)
    grey_probability: float = _option(
        0.0, "with --aug camera: probability that a sample's two frames become grey (luma in"
        " all three channels)", "batches and LiDAR input")
    scan_probability: float = _option(
        0.5, "probability of the scan-line LiDAR pattern (else uniform)",
        "batches and LiDAR input")
    noise_sigma_max: float = _option(
        0.005, "relative depth noise sigma drawn in [0, this]", "batches and LiDAR input")
    outlier_max: float = _option(0.005, "largest share of outlier LiDAR points",
                                 "batches and LiDAR input")
    density_min: float = _option(sampling.DENSITY_MIN,
                                 "lowest LiDAR density (share of the pixels, log-uniform draw)",
                                 "batches and LiDAR input")
    density_max: float = _option(sampling.DENSITY_MAX, "highest LiDAR density",
                                 "batches and LiDAR input")
    lidar_dropout: float = _option(
        0.0, "probability that a training sample's LiDAR input (both frames) is zeroed, so"
        " that the matched features must come from the images", "batches and LiDAR input")
    image_dropout: float = _option(
        0.0, "probability that a training sample's two images are replaced by the mean colour"
        " (zero network input), so that its d0 must come from the LiDAR path alone; such a"
        " sample's loss keeps only d0 (its flow and d1 cannot be known without images)",
        "batches and LiDAR input")
    loss: str = _option(
        "multiscale", "multiscale (section 5.1) or robust (5.2); with --data kitti2015 the"
        " default is robust", "optimisation", choices=tuple(sorted(losses.LOSSES)))
    lr: float = _option(1e-4, "Adam learning rate (after the matching pre-training)",
                        "optimisation")
    disp_loss_weight: float = _option(
        0.0, "add this times the mean absolute error (pixels) of d0 and d1 of the"
        " full-resolution output (refined2 bilinearly upsampled, as at inference) over the"
        " valid pixels (0 = off; losses.disparity_loss)", "optimisation")
    lidar_loss_weight: float = _option(
        0.0, "add this times the mean absolute error (pixels) of the full-resolution d0 at the"
        " pixels of frame t's LiDAR input (0 = off; losses.lidar_pixel_loss)", "optimisation")
    weight_decay: float = _option(1e-4, "coupled L2 weight decay, kernels only", "optimisation")
    cv_step_gain: float = _option(
        1.0, "multiply the Adam step of the estimators' cost-volume kernel slices by this"
        " (81 = train as if the cost volume had PWC-Net's scale; see GainedAdam)",
        "optimisation")
    pretrain_matching_steps: int = _option(
        0, "first N steps: train only the guidance features, with the matching loss of the"
        " unwarped cost volumes", "matching pre-training")
    pretrain_lr: float = _option(1e-3, "learning rate of the pre-training steps",
                                 "matching pre-training")
    match_cosine: bool = _option(
        False, "matching loss on the cosine of centred, unit-length features"
        " (losses.centred_unit) instead of mean_c(F1 * F2)", "matching pre-training")
    match_temperature: float = _option(
        1.0, "softmax temperature of the matching loss", "matching pre-training")
    match_unwarped_weight: float = _option(
        0.0, "weight of the pre-training's matching loss kept beside the flow loss after the"
        " pre-training (0 = off)", "matching pre-training")
    epoch_steps: int = _option(200, "steps per epoch (validation, CSV row, checkpoint)",
                               "validation and checkpoints")
    val_count: int = _option(20, "validation frames (the first N of the validation set)",
                             "validation and checkpoints")
    val_seed: int = _option(7, "seed of the validation LiDAR draw", "validation and checkpoints")
    ckpt_minutes: float = _option(10.0, "minutes between checkpoints within an epoch",
                                  "validation and checkpoints")
    ema_decay: float = _option(
        0.0, "keep an exponential moving average of the weights, w_ema <- d w_ema + (1 - d) w"
        " after every step (0 = off; 0.999 averages about the last 1000 steps); validation,"
        " best.pt and export.py use the average", "optimisation")
    snapshot_epochs: int = _option(
        0, "also keep the checkpoint of every Nth epoch end as step-NNNNNNN.pt (0 = only"
        " latest.pt and best.pt), to choose among them on other data later",
        "validation and checkpoints")

    def __post_init__(self):
        self.validate()

    def validate(self):
        """Raise ValueError naming the first option that is out of range."""
        parse_widths(self.widths)
        if len(self.crop) != 2:
            raise ValueError(f"crop must be (height, width), got {self.crop!r}")
        self.crop = check_crop(*self.crop)
        if self.batch < 1:
            raise ValueError("batch must be >= 1")
        for name, allowed in (("loss", losses.LOSSES), ("aug", AUG_MODES),
                              ("init_scheme", INIT_SCHEMES), ("flow_head_init", FLOW_HEAD_INITS)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} must be one of {', '.join(sorted(allowed))},"
                                 f" got {getattr(self, name)!r}")
        if not 0 < self.density_min <= self.density_max <= 1:
            raise ValueError("need 0 < density_min <= density_max <= 1")
        if not (math.isfinite(self.ema_decay) and 0.0 <= self.ema_decay < 1.0):
            raise ValueError(f"ema_decay must be in [0, 1), got {self.ema_decay}")
        if self.snapshot_epochs < 0:
            raise ValueError(f"snapshot_epochs must be >= 0, got {self.snapshot_epochs}")
        if self.epoch_steps < 1 or self.val_count < 0 or self.ckpt_minutes <= 0:
            raise ValueError("epoch_steps >= 1, val_count >= 0, ckpt_minutes > 0 required")
        for k in ("cv_step_gain", "cv_init_scale", "match_temperature", "pretrain_lr"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{k} must be finite and > 0, got {v}")
        if not (math.isfinite(self.match_unwarped_weight) and self.match_unwarped_weight >= 0):
            raise ValueError("match_unwarped_weight must be finite and >= 0, got"
                             f" {self.match_unwarped_weight}")
        if not 0.0 <= self.grey_probability <= 1.0:
            raise ValueError(f"grey_probability must be in [0, 1], got {self.grey_probability}")
        if not (math.isfinite(self.lidar_loss_weight) and self.lidar_loss_weight >= 0):
            raise ValueError(f"lidar_loss_weight must be finite and >= 0, got"
                             f" {self.lidar_loss_weight}")
        if not (math.isfinite(self.disp_loss_weight) and self.disp_loss_weight >= 0):
            raise ValueError(f"disp_loss_weight must be finite and >= 0, got"
                             f" {self.disp_loss_weight}")
        if not 0.0 <= self.lidar_dropout <= 1.0:
            raise ValueError(f"lidar_dropout must be in [0, 1], got {self.lidar_dropout}")
        if not 0.0 <= self.image_dropout <= 1.0:
            raise ValueError(f"image_dropout must be in [0, 1], got {self.image_dropout}")
        if self.pretrain_matching_steps < 0:
            raise ValueError("pretrain_matching_steps must be >= 0, got"
                             f" {self.pretrain_matching_steps}")

    def to_dict(self):
        """The stored form (checkpoint "config", state["config_history"]):
        dataclasses.asdict with the crop as a list."""
        d = dataclasses.asdict(self)
        d["crop"] = list(self.crop)
        return d

    @classmethod
    def from_dict(cls, stored, source="stored training options"):
        """The Config of a stored dict (to_dict's form). Options missing from it take their
        defaults; an option this trainer does not have is an error naming it (a checkpoint of
        an older trainer whose options were since removed cannot be continued or described
        faithfully by this one)."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(k for k in stored if k not in names)
        if unknown:
            raise ValueError(
                f"{source}: unknown training option(s) {', '.join(repr(k) for k in unknown)}:"
                " written by a trainer that had them; this trainer does not (see"
                " docs/history.md, 'Training history'), so it cannot resume or export that run")
        kw = dict(stored)
        if "crop" in kw:
            kw["crop"] = tuple(kw["crop"])
        return cls(**kw)


# ---------------------------------------------------------------------------------------------
# Batches
# ---------------------------------------------------------------------------------------------

class LidarDraw(sampling.LidarSampler):
    def __init__(self, cfg):
        super().__init__(None, cfg.scan_probability, cfg.noise_sigma_max, cfg.outlier_max)
        self.lo, self.hi = cfg.density_min, cfg.density_max

    def sample_pair(self, src0, src1, rng):
        self.density = sampling.draw_density(rng, self.lo, self.hi)
        return super().sample_pair(src0, src1, rng)


def _norm_disp(sparse, prep):
    return np.where(sparse > 0, (sparse - prep["disp_mean"]) / prep["disp_std"],
                    0.0).astype(np.float32)


def frame_index(cfg, n_frames, step, k):
    """Dataset index of batch element k at training step `step`: a fresh permutation of the
    training frames per pass over them (seeded by the pass number)."""
    g = step * cfg.batch + k
    perm = np.random.default_rng([cfg.seed, 1000003, g // n_frames]).permutation(n_frames)
    return int(perm[g % n_frames])


def lidar_dropped(cfg, step, k):
    """Whether batch element k of training step `step` gets no LiDAR input (probability
    cfg.lidar_dropout). Its own random stream, so crops and augmentation are those of the same
    step without dropout."""
    return (cfg.lidar_dropout > 0 and
            np.random.default_rng([cfg.seed, int(step), k, 0x11D]).random() < cfg.lidar_dropout)


def image_dropped(cfg, step, k):
    """Whether batch element k of training step `step` gets no images (probability
    cfg.image_dropout); its own random stream, like lidar_dropped."""
    return (cfg.image_dropout > 0 and
            np.random.default_rng([cfg.seed, int(step), k, 0x1A6]).random() < cfg.image_dropout)


def loss_channels(infos, dtype=torch.float32):
    """Per-sample weights [B, 4] of the loss channels (u, v, d0, d1): 1 everywhere, but only d0
    for a sample whose images were dropped (info "image_dropped")."""
    keep = [(0.0, 0.0, 1.0, 0.0) if i.get("image_dropped") else (1.0,) * 4 for i in infos]
    return torch.tensor(keep, dtype=dtype)


def make_batch(dataset, cfg, step, prep=KITTI_PREPROCESSING):
    """Network input x [B, 2, h, w, 4], gt [B, h, w, 4] (pixels), valid [B, h, w] (torch, CPU)
    and a list of per-sample info dicts, for training step `step`."""
    rng = np.random.default_rng([cfg.seed, int(step)])
    sampler = LidarDraw(cfg)
    ch, cw = cfg.crop
    rgbs, disps, gts, valids, infos = [], [], [], [], []
    for k in range(cfg.batch):
        idx = frame_index(cfg, len(dataset), step, k)
        s = dataset[idx]
        h, w = s["gt"].shape[:2]
        if cfg.frame_input == "crop" and (h < ch or w < cw):
            raise ValueError(f"{s['name']}: frame {h}x{w} is smaller than the crop {ch}x{cw}")
        l0, l1, info = sampler.sample_pair(s["lidar_src0"], s["lidar_src1"], rng)
        # LiDAR dropout: both frames' LiDAR input zeroed, so the features the cost volume
        # correlates come from the images alone for that sample.
        drop = lidar_dropped(cfg, step, k)
        if drop:
            l0, l1 = np.zeros_like(l0), np.zeros_like(l1)
        info["lidar_dropped"] = bool(drop)
        if cfg.frame_input == "resize":
            # The inference input: every array nearest-resized to (ch, cw) by the legacy
            # rule; the flow in pixels of that grid (flow_units "network").
            def win_of(a):
                return preprocess.legacy_nearest_resize_np(a, (ch, cw))
            gt = win_of(s["gt"]).astype(np.float32)
            gt[..., 0] *= np.float32(cw / w)
            gt[..., 1] *= np.float32(ch / h)
            y0 = x0 = None
        else:
            y0 = int(rng.integers(0, h - ch + 1))
            x0 = int(rng.integers(0, w - cw + 1))

            def win_of(a, win=(slice(y0, y0 + ch), slice(x0, x0 + cw))):
                return a[win]
            gt = win_of(s["gt"])
        rgbs.append(np.stack([win_of(s["image0"]), win_of(s["image1"])]).astype(np.float32)
                    / 255.0)
        disps.append(np.stack([_norm_disp(win_of(l0), prep), _norm_disp(win_of(l1), prep)]))
        gts.append(gt)
        valids.append(win_of(s["valid"]))
        info.update(index=idx, crop=(y0, x0), points=(int((l0 > 0).sum()), int((l1 > 0).sum())))
        infos.append(info)
    rgb = np.stack(rgbs)  # [B, 2, h, w, 3] in [0, 1]
    if cfg.aug in ("image", "camera"):
        rgb, _ = augment.photometric(rgb, rng)
    if cfg.aug == "camera":
        # Its own stream, so the crops, LiDAR and photometric draws are those of --aug image.
        rgb, _ = augment.camera(rgb, np.random.default_rng([cfg.seed, int(step), 0xCA3]),
                                cfg.grey_probability)
    rgb = rgb - np.asarray(prep["rgb_mean"], np.float32)
    for k, info in enumerate(infos):
        # Image dropout (after the augmentation, so the other draws are unchanged): the mean
        # colour, i.e. zero network input, in both frames.
        info["image_dropped"] = image_dropped(cfg, step, k)
        if info["image_dropped"]:
            rgb[k] = 0.0
    x = np.concatenate([rgb, np.stack(disps)[..., None]], axis=4).astype(np.float32)
    return (torch.from_numpy(x), torch.from_numpy(np.stack(gts).astype(np.float32)),
            torch.from_numpy(np.stack(valids)), infos)


# ---------------------------------------------------------------------------------------------
# Optimiser and steps
# ---------------------------------------------------------------------------------------------

class GainedAdam(torch.optim.Adam):
    """torch.optim.Adam in which the step of some kernel slices is multiplied by a gain:
    step_gains lists (kernel parameter [Cout, Cin, kh, kw], slice of its input channels, gain).

    Why (train.py --cv_step_gain): the authors' cost volume is divided by 81 on top of the
    channel mean (reference-network.md section 2.7, oddity 3), so its values are ~100x smaller
    than the feature channels beside it in each estimator's conv1, and at a normal learning
    rate the estimators learn to regress flow from the features while the matching signal
    stays negligible. Adam's step does not depend on the gradient's scale, so multiplying the
    step of conv1's cost-volume slices by g is the same as training the kernel as g * V with V
    the parameter, i.e. training a network whose cost volume is g times larger (g = 81: the
    usual PWC-Net normalisation), while the graph and the stored kernel keep the authors' form
    (except for the weight decay, whose step is multiplied by g too). Inference is unchanged.
    The state dict is plain Adam's."""

    def __init__(self, params, step_gains=(), **kwargs):
        super().__init__(params, **kwargs)
        self.step_gains = [(w, sl, float(g)) for w, sl, g in step_gains if g != 1.0]

    @torch.no_grad()
    def step(self, closure=None):
        before = [(w, sl, g, w[:, sl].clone()) for w, sl, g in self.step_gains
                  if w.grad is not None]
        loss = super().step(closure)
        for w, sl, g, old in before:
            w[:, sl] = old + g * (w[:, sl] - old)
        return loss


def make_optimizer(model, cfg):
    """Adam (0.9, 0.999, 1e-8), lr cfg.lr, coupled L2 weight decay on the kernels only, the
    cost-volume slices' step times cfg.cv_step_gain (GainedAdam)."""
    return GainedAdam([
        {"params": model.kernel_parameters(), "weight_decay": cfg.weight_decay},
        {"params": model.bias_parameters(), "weight_decay": 0.0}],
        step_gains=[(w, sl, cfg.cv_step_gain) for w, sl in model.cost_volume_kernels()],
        lr=cfg.lr, betas=(0.9, 0.999), eps=1e-8)


def unwarped_matching_loss(features, gt, valid, cfg):
    """losses.matching_loss of the cost volumes between frame t's guidance features and frame
    t+1's unwarped ones (features: model.features()' pair of lists), at cfg's temperature and
    cosine mode: each level's target is the true displacement itself."""
    f1s, f2s = features
    return losses.matching_loss([(a, b, None) for a, b in zip(f1s, f2s)], gt, valid,
                                cfg.match_temperature, cosine=cfg.match_cosine)


def _adam_step(opt, loss):
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return float(loss.detach())


def pretrain_matching_step(model, opt, batch, cfg, device):
    """One Adam step of the guidance pre-training (--pretrain_matching_steps): only the two
    frames' guidance features are computed (model.features), and the loss is
    unwarped_matching_loss of them (pixels whose displacement is outside the +-4 window left
    out). The estimators get no gradient. Why: a matching loss on the full network's warped
    cost volumes needs a flow estimate to warp by, which an untrained network does not have,
    so its residuals fall outside the window and its features never learn to match; without
    the warp every level's target is the true displacement, and the features learn to match in
    a few hundred steps (docs/history.md, "Training history")."""
    x, gt, valid, _ = batch
    x, gt, valid = x.to(device), gt.to(device), valid.to(device)
    return _adam_step(opt, unwarped_matching_loss(model.features(x), gt, valid, cfg))


def train_step(model, opt, batch, cfg, device):
    """One Adam step on the loss cfg.loss names, plus cfg.match_unwarped_weight times the
    pre-training's matching loss (kept on so that the flow steps do not undo the matching the
    pre-training gave). Returns the loss."""
    x, gt, valid, infos = batch
    x, gt, valid = x.to(device), gt.to(device), valid.to(device)
    keep = cfg.match_unwarped_weight > 0
    out = model(x, keep_matching=keep)
    channels = None
    if any(i.get("image_dropped") for i in infos):
        channels = loss_channels(infos, gt.dtype).to(device)
    loss = losses.LOSSES[cfg.loss](out.multiscale, gt, valid, channels=channels)
    if cfg.disp_loss_weight > 0:
        loss = loss + cfg.disp_loss_weight * losses.disparity_loss(out.multiscale[-1], gt, valid,
                                                                   channels=channels)
    if cfg.lidar_loss_weight > 0:
        lidar_t = x[:, 0, :, :, 3] != 0  # the normalised LiDAR channel of frame t (0 = none)
        loss = loss + cfg.lidar_loss_weight * losses.lidar_pixel_loss(out.multiscale[-1], gt,
                                                                      lidar_t)
    if keep:
        # Blank images have no features to match: those samples are left out.
        match_valid = valid if channels is None else valid & (channels[:, 0] > 0)[:, None, None]
        loss = loss + cfg.match_unwarped_weight * unwarped_matching_loss(out.features, gt,
                                                                         match_valid, cfg)
    return _adam_step(opt, loss)


def validate(model, dataset, cfg, count=None):
    """Mean metrics over the first `count` frames for each LiDAR count of VAL_POINTS, at
    full resolution through the resize64 rule (flow in network pixels, rescaled). Returns {n: {metric: value}}."""
    count = min(len(dataset), cfg.val_count if count is None else count)
    rows = {n: [] for n in VAL_POINTS}
    for i in range(count):
        s = dataset[i]
        for n in VAL_POINTS:
            l0, l1 = metrics.validation_lidar(s, n, cfg.val_seed, i)
            pred = preprocess.predict(model, s["image0"], s["image1"], l0, l1,
                                      TRAINED_PREPROCESSING)
            rows[n].append(metrics.frame_metrics(pred, s["gt"], s["valid"]))
    return {n: metrics.mean_metrics(r) for n, r in rows.items()}


# ---------------------------------------------------------------------------------------------
# Checkpoints and logs
# ---------------------------------------------------------------------------------------------

def model_from_checkpoint(ck, device="cpu", average=True):
    """The DeepLiDARFlow of a loaded checkpoint (its widths and weights) on `device`: the
    moving average of the weights when the run kept one (--ema_decay) and `average`, else the
    weights of its last step."""
    model = DeepLiDARFlow(Widths.from_json(ck["widths"]))
    model.load_state_dict(ck["ema"] if average and ck.get("ema") is not None else ck["model"])
    model.preprocessing = dict(TRAINED_PREPROCESSING)
    return model.to(device)


def make_weight_average(model, decay):
    """The exponential moving average of `model`'s parameters (torch's AveragedModel, whose
    first update copies the weights, then w_ema <- decay w_ema + (1 - decay) w), or None when
    decay is 0."""
    if decay <= 0:
        return None

    def ema(avg, cur, _n):
        return decay * avg + (1.0 - decay) * cur

    return AveragedModel(model, avg_fn=ema)


def save_checkpoint(path, model, opt, cfg, state, average=None):
    """Atomically write model, optimiser, torch RNG and the loop state (step, elapsed, ...),
    and the weight average (make_weight_average) when there is one."""
    payload = {"model": model.state_dict(), "optimizer": opt.state_dict(),
               "torch_rng": torch.get_rng_state(), "config": cfg.to_dict(),
               "widths": model.widths.to_json(), "state": dict(state)}
    if average is not None:
        payload["ema"] = average.module.state_dict()
        payload["ema_updates"] = int(average.n_averaged)
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".ckpt-", dir=d)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(payload, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def load_checkpoint(path, device="cpu"):
    try:
        ck = torch.load(path, map_location=device)
    except Exception as e:  # corrupt / truncated files raise various errors
        raise ValueError(f"{path}: not a readable checkpoint ({e})") from e
    for key in ("model", "optimizer", "widths", "state", "config"):
        if key not in ck:
            raise ValueError(f"{path}: checkpoint lacks '{key}'")
    return ck


def write_atomic_text(path, text):
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=d)
    with os.fdopen(fd, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def read_csv_rows(path):
    if not os.path.exists(path):
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def append_csv_row(path, row, max_step=None):
    """Rewrite the log atomically with `row` appended; rows with step > max_step (left by a
    run that died after logging but before checkpointing) are dropped first."""
    rows = read_csv_rows(path)
    if max_step is not None:
        rows = [r for r in rows if int(r["step"]) <= max_step]
    rows.append({k: row.get(k, "") for k in CSV_FIELDS})
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_FIELDS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: r.get(k, "") for k in CSV_FIELDS})
    write_atomic_text(path, buf.getvalue())


def hardware_string(device):
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"CPU {cpu}, {os.cpu_count()} cores visible, torch threads {torch.get_num_threads()}"


class Progress:
    """tqdm when writing to a terminal and tqdm is installed, else a plain line every
    `every` steps (suitable for nohup logs)."""

    def __init__(self, total, initial, every=10, stream=sys.stderr):
        self.every, self.stream, self.bar = every, stream, None
        self.total, self.t0, self.n0 = total, time.time(), initial
        if stream.isatty():
            try:
                from tqdm import tqdm
                self.bar = tqdm(total=total, initial=initial, unit="it", file=stream)
            except ImportError:
                pass

    def update(self, step, loss, extra=""):
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix_str(f"loss {loss:.4g} {extra}")
            return
        if step % self.every == 0:
            dt = time.time() - self.t0
            rate = dt / max(1, step - self.n0)
            left = "" if self.total is None else f" eta {rate * (self.total - step) / 60:.1f} min"
            print(f"step {step}: loss {loss:.5g}, {rate:.2f} s/it{left} {extra}",
                  file=self.stream, flush=True)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _resume(latest, cfg, device, log):
    """Model, optimiser and loop state of the run in latest.pt (torch RNG restored)."""
    ck = load_checkpoint(latest, device)
    Config.from_dict(ck["config"], source=latest)  # refuses options this trainer lacks
    model = model_from_checkpoint(ck, device, average=False)  # the weights being trained
    opt = make_optimizer(model, cfg)
    opt.load_state_dict(ck["optimizer"])
    # The run's configuration wins over the learning rate and decay stored with the
    # optimiser state (they differ only when train.py --override_config changed them).
    for group, decay in zip(opt.param_groups, (cfg.weight_decay, 0.0)):
        group["lr"], group["weight_decay"] = cfg.lr, decay
    torch.set_rng_state(ck["torch_rng"])
    state = dict(ck["state"])
    average = make_weight_average(model, cfg.ema_decay)
    if average is not None and ck.get("ema") is not None:
        average.module.load_state_dict(ck["ema"])
        average.n_averaged.fill_(int(ck.get("ema_updates", 1)))
    elif average is not None:
        log(f"{latest} has no weight average: it starts from the weights of step"
            f" {state['step']}")
    log(f"resumed {latest}: step {state['step']}, {state['elapsed_s'] / 60:.1f} min so far")
    return model, opt, state, average


def _start(cfg, train_set, device, init_weights, state, log):
    """Model and optimiser of a new run: init_weights (recorded in state["init"]) or the
    initialisation cfg names (init_scheme, flow_head_init, cv_init_scale)."""
    gen = torch.Generator().manual_seed(cfg.seed)
    model = DeepLiDARFlow(parse_widths(cfg.widths))
    if init_weights:
        model, meta = DeepLiDARFlow.from_safetensors(init_weights)
        # The earlier training of those weights, for the model card's history.
        try:
            prior = json.loads(meta.get("dlf.provenance", "{}"))
        except ValueError:
            prior = {}
        state["init"] = {"path": os.path.basename(str(init_weights)), "provenance": prior}
        log(f"initialised from {init_weights}"
            f" ({prior.get('iterations', '?')} earlier iterations)")
    else:
        model.init_weights_(gen)
        if cfg.init_scheme == "lsuv":
            x0 = make_batch(train_set, cfg, 0)[0]
            rms = model.lsuv_(x0)
            log(f"lsuv: {len(rms)} kernels rescaled to unit pre-activation RMS on step 0's"
                f" batch (RMS before: {min(rms.values()):.3g} .. {max(rms.values()):.3g})")
        if cfg.flow_head_init == "identity":
            model.init_flow_heads_identity_()
            log("flow heads: zero flow at every level, bilinear up_flow")
    if cfg.cv_init_scale != 1.0:
        # Once, at the start of a run: amplify what the estimators take from the cost
        # volume (see GainedAdam); resumed runs keep the kernels they have.
        model.scale_cost_volume_kernels_(cfg.cv_init_scale)
        log(f"cost-volume kernel slices scaled by {cfg.cv_init_scale}")
    # Trained on unresized crops, its flow is in network pixels whatever it started from.
    model.preprocessing = dict(TRAINED_PREPROCESSING)
    model = model.to(device)
    opt = make_optimizer(model, cfg)
    torch.manual_seed(cfg.seed)
    return model, opt


# Options that do not change what is learnt: left out of state["config_history"].
RUNTIME_OPTIONS = ("ckpt_minutes", "snapshot_epochs")


def options_in_force(config_history, step=None):
    """The options in force at `step` (default: after the last entry) of a
    state["config_history"] list of [first step, {option: value that changed}] entries."""
    conf = {}
    for first, changed in config_history:
        if step is None or first <= step:
            conf.update(changed)
    return conf


def changed_options(in_force, options):
    """The entries of `options` that are absent from, or differ in, `in_force`."""
    return {k: v for k, v in options.items() if k not in in_force or in_force[k] != v}


def _record_invocation(state, cfg, train_set, device):
    """What the model card needs from each invocation: the learning rate and the options in
    force from its first step on (train.py --override_config changes them), the training data
    and the hardware."""
    state["runs"] += 1
    options = state.setdefault("config_history", [])
    conf = {k: v for k, v in cfg.to_dict().items() if k not in RUNTIME_OPTIONS}
    changed = changed_options(options_in_force(options), conf)
    if changed:
        options.append([state["step"], changed])
    history = state.setdefault("lr_history", [])
    if state["step"] < cfg.pretrain_matching_steps:
        if not history or history[-1][1] != cfg.pretrain_lr:
            history.append([state["step"], cfg.pretrain_lr])
        history.append([cfg.pretrain_matching_steps, cfg.lr])
    elif not history or history[-1][1] != cfg.lr:
        history.append([state["step"], cfg.lr])
    # The training set may grow between runs.
    state["train_frames"] = max(state.get("train_frames", 0), len(train_set))
    state["train_root"] = str(getattr(train_set, "root", ""))
    hw = hardware_string(device)
    state["hardware"] = [h for h in state.get("hardware", []) if h != hw] + [hw]


def _end_pretraining(model, opt, cfg, state, batch, run_dir, device, log):
    """End of the guidance pre-training: its features are no longer on the scale the
    estimators were initialised for (the cosine matching loss leaves their norm free), and the
    first flow losses reach ~5e5 (network/training/README.md). Rescale every activated
    kernel to unit pre-activation RMS on this step's batch again (lrelu is positively
    homogeneous, so the features still match), and keep a copy of the pre-trained weights."""
    save_checkpoint(os.path.join(run_dir, "pretrained.pt"), model, opt, cfg, state)
    rms = model.lsuv_(batch[0].to(device))
    log(f"matching pre-training done at step {state['step']}: {len(rms)} kernels"
        f" rescaled to unit pre-activation RMS (RMS before: {min(rms.values()):.3g}"
        f" .. {max(rms.values()):.3g}); weights in pretrained.pt")


def _epoch_row(model, opt, cfg, state, val_set, run_dir, elapsed, log, average=None):
    """The CSV row of the epoch that ends at state["step"]: mean train loss and, with a
    validation set, its metrics (of the weight average when there is one; best.pt saved when
    SF at 5000 points improved)."""
    row = {"step": state["step"], "epoch": state["step"] // cfg.epoch_steps,
           "train_loss": state["epoch_loss_sum"] / max(1, state["epoch_loss_n"])}
    if val_set is not None and cfg.val_count > 0:
        judged = model if average is None else average.module
        judged.eval()
        res = validate(judged, val_set, cfg)
        for n, m in res.items():
            for k, v in m.items():
                row[f"val_{k}_{n}"] = f"{v:.4f}"
        log(f"epoch {row['epoch']} (step {state['step']}): train loss"
            f" {row['train_loss']:.5g}, val " + "; ".join(
                f"{n} pts SF {m['SF']:.2f} % SF-EPE {m['SF-EPE']:.3f}"
                f" flow/zero {m['flow-ratio']:.3f}"
                for n, m in res.items()))
        sf = res.get(5000, {}).get("SF")
        if sf is not None and (state["best_sf5000"] is None or sf < state["best_sf5000"]):
            state["best_sf5000"] = sf
            state["elapsed_s"] = elapsed()
            save_checkpoint(os.path.join(run_dir, "best.pt"), model, opt, cfg, state, average)
    row["wall_time_s"] = f"{elapsed():.1f}"
    row["train_loss"] = f"{row['train_loss']:.6g}"
    state["epoch_loss_sum"], state["epoch_loss_n"] = 0.0, 0
    return row


def run(cfg, train_set, val_set, run_dir, device, max_minutes=None, max_steps=None,
        init_weights=None, log=print):
    """Train until max_steps (total) or max_minutes (this invocation) is reached or SIGTERM /
    SIGINT arrives; resume from run_dir/latest.pt when it exists. Checkpoints every
    cfg.ckpt_minutes and at exit; validates and logs a CSV row every cfg.epoch_steps steps.
    Returns the final loop state dict."""
    os.makedirs(run_dir, exist_ok=True)
    latest = os.path.join(run_dir, "latest.pt")
    csv_path = os.path.join(run_dir, "log.csv")
    state = {"step": 0, "elapsed_s": 0.0, "epoch_loss_sum": 0.0, "epoch_loss_n": 0,
             "best_sf5000": None, "runs": 0, "hardware": []}
    if os.path.exists(latest):
        model, opt, resumed, average = _resume(latest, cfg, device, log)
        state.update(resumed)
    else:
        model, opt = _start(cfg, train_set, device, init_weights, state, log)
        average = make_weight_average(model, cfg.ema_decay)
    _record_invocation(state, cfg, train_set, device)

    stop = {"flag": False}

    def on_signal(signum, _frame):
        stop["flag"] = True
        log(f"signal {signum}: stopping after this step")

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    t_start = time.time()
    t_base = state["elapsed_s"]
    last_ckpt = time.time()
    bar = Progress(max_steps, state["step"])

    def elapsed():
        return t_base + (time.time() - t_start)

    def checkpoint(path=latest):
        state["elapsed_s"] = elapsed()
        save_checkpoint(path, model, opt, cfg, state, average)

    try:
        while not stop["flag"]:
            if max_steps is not None and state["step"] >= max_steps:
                break
            if max_minutes is not None and (time.time() - t_start) / 60.0 >= max_minutes:
                log(f"--max_minutes {max_minutes} reached")
                break
            model.train()
            batch = make_batch(train_set, cfg, state["step"])
            if cfg.pretrain_matching_steps > 0 and state["step"] == cfg.pretrain_matching_steps:
                _end_pretraining(model, opt, cfg, state, batch, run_dir, device, log)
                if average is not None:  # rescaled weights: the average restarts from them
                    average.n_averaged.zero_()
            pretraining = state["step"] < cfg.pretrain_matching_steps
            for group in opt.param_groups:
                group["lr"] = cfg.pretrain_lr if pretraining else cfg.lr
            step = pretrain_matching_step if pretraining else train_step
            loss = step(model, opt, batch, cfg, device)
            if not math.isfinite(loss):
                raise FloatingPointError(f"step {state['step']}: loss is {loss}")
            if average is not None:
                average.update_parameters(model)
            state["step"] += 1
            state["epoch_loss_sum"] += loss
            state["epoch_loss_n"] += 1
            bar.update(state["step"], loss)
            if state["step"] % cfg.epoch_steps == 0:
                row = _epoch_row(model, opt, cfg, state, val_set, run_dir, elapsed, log, average)
                checkpoint()
                epoch = state["step"] // cfg.epoch_steps
                if cfg.snapshot_epochs and epoch % cfg.snapshot_epochs == 0:
                    checkpoint(os.path.join(run_dir, f"step-{state['step']:07d}.pt"))
                last_ckpt = time.time()
                append_csv_row(csv_path, row, max_step=state["step"])
            elif time.time() - last_ckpt >= 60.0 * cfg.ckpt_minutes:
                checkpoint()
                last_ckpt = time.time()
    finally:
        bar.close()
        checkpoint()
        for s, h in old.items():
            signal.signal(s, h)
        log(f"checkpoint {latest}: step {state['step']}, {state['elapsed_s'] / 60:.1f} min")
    return state


def describe(state, cfg, device):
    return json.dumps({"step": state["step"], "elapsed_s": round(state["elapsed_s"], 1),
                       "device": str(device), "config": cfg.to_dict()})
