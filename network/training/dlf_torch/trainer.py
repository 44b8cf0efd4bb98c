"""Training loop pieces: batches, optimiser, checkpoints, validation, CSV log.

Reproducibility and resuming: every random draw of training step s (frame choice, LiDAR draw,
crop, augmentation) comes from numpy generators seeded by (seed, s) and (seed, data epoch), so
a run resumed from a checkpoint (model, optimiser, torch RNG, step, elapsed time, running
epoch loss) continues exactly as an uninterrupted run would.
"""

import csv
import io
import json
import math
import os
import platform
import signal
import sys
import tempfile
import time

import numpy as np
import torch

from . import augment, losses, metrics, ops, pairs, preprocess, sampling
from .model import KITTI_PREPROCESSING, DeepLiDARFlow, Widths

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

CSV_FIELDS = ["step", "epoch", "wall_time_s", "train_loss"] + [
    f"val_{k}_{n}" for n in (1000, 5000) for k in metrics.NAMES]


# Initialisations of a run from scratch: "spec" (the authors', reference-network.md section
# 2.1) or "spec" followed by DeepLiDARFlow.lsuv_ on the run's first training batch.
INIT_SCHEMES = ("spec", "lsuv")
# Flow outputs and flow upsampling of a run from scratch: the spec's random kernels, or
# "identity" (DeepLiDARFlow.init_flow_heads_identity_: zero flow, bilinear up_flow).
FLOW_HEAD_INITS = ("spec", "identity")


def parse_widths(text):
    if text in WIDTH_PRESETS:
        return WIDTH_PRESETS[text]
    try:
        return Widths.from_json(text)
    except (ValueError, TypeError) as e:
        raise ValueError(f"--widths: not a preset ({', '.join(WIDTH_PRESETS)}) or a widths"
                         f" JSON object: {e}") from e


def parse_crop(text):
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--crop must be HxW, got {text!r}") from None
    if h <= 0 or w <= 0 or h % 64 or w % 64:
        raise ValueError(f"--crop sides must be positive multiples of 64, got {h}x{w}")
    return h, w


def pick_device(name):
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


class Config:
    """Training options (the CLI flags of train.py; see there for meaning and defaults)."""

    def __init__(self, **kw):
        self.widths = "light"
        self.crop = (256, 512)
        self.batch = 2
        self.loss = "multiscale"
        self.lr = 1e-4
        self.weight_decay = 1e-4
        self.seed = 0
        self.aug = "image"
        self.scan_probability = 0.5
        self.noise_sigma_max = 0.005
        self.outlier_max = 0.005
        self.density_min = sampling.DENSITY_MIN
        self.density_max = sampling.DENSITY_MAX
        self.epoch_steps = 200
        self.val_count = 20
        self.val_points = (1000, 5000)
        self.val_seed = 7
        self.ckpt_minutes = 10.0
        self.cv_step_gain = 1.0
        self.cv_init_scale = 1.0
        self.match_weight = 0.0
        self.match_temperature = 1.0
        self.match_cosine = False
        self.match_norm_weight = 0.0
        self.lidar_dropout = 0.0
        self.lidar_dropout_steps = 0
        self.val_no_lidar = False
        self.init_scheme = "spec"
        self.flow_head_init = "spec"
        self.freeze_up_flow = False
        self.affine_pairs = 0.0
        self.affine_shift_px = 12.0
        self.pretrain_matching_steps = 0
        self.match_unwarped_weight = 0.0
        self.pretrain_lr = 1e-3
        for k, v in kw.items():
            if not hasattr(self, k):
                raise ValueError(f"unknown training option {k!r}")
            setattr(self, k, v)
        self.validate()

    def validate(self):
        parse_widths(self.widths) if isinstance(self.widths, str) else None
        if self.batch < 1:
            raise ValueError("batch must be >= 1")
        if self.loss not in losses.LOSSES:
            raise ValueError(f"loss must be one of {sorted(losses.LOSSES)}")
        if self.aug not in ("image", "faithful", "none"):
            raise ValueError("aug must be image, faithful or none")
        if not 0 < self.density_min <= self.density_max <= 1:
            raise ValueError("need 0 < density_min <= density_max <= 1")
        if self.epoch_steps < 1 or self.val_count < 0 or self.ckpt_minutes <= 0:
            raise ValueError("epoch_steps >= 1, val_count >= 0, ckpt_minutes > 0 required")
        for k in ("cv_step_gain", "cv_init_scale", "match_temperature"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{k} must be finite and > 0, got {v}")
        if not (math.isfinite(self.match_weight) and self.match_weight >= 0):
            raise ValueError(f"match_weight must be finite and >= 0, got {self.match_weight}")
        if not (math.isfinite(self.match_norm_weight) and self.match_norm_weight >= 0):
            raise ValueError(f"match_norm_weight must be finite and >= 0, got {self.match_norm_weight}")
        if not 0.0 <= self.lidar_dropout <= 1.0:
            raise ValueError(f"lidar_dropout must be in [0, 1], got {self.lidar_dropout}")
        if self.init_scheme not in INIT_SCHEMES:
            raise ValueError(f"init_scheme must be one of {', '.join(INIT_SCHEMES)},"
                             f" got {self.init_scheme!r}")
        if not 0.0 <= self.affine_pairs <= 1.0:
            raise ValueError(f"affine_pairs must be in [0, 1], got {self.affine_pairs}")
        if not (math.isfinite(self.affine_shift_px) and self.affine_shift_px >= 0):
            raise ValueError(f"affine_shift_px must be finite and >= 0, got {self.affine_shift_px}")
        if self.lidar_dropout_steps < 0:
            raise ValueError(f"lidar_dropout_steps must be >= 0, got {self.lidar_dropout_steps}")
        if not (math.isfinite(self.match_unwarped_weight) and self.match_unwarped_weight >= 0):
            raise ValueError(f"match_unwarped_weight must be finite and >= 0, got {self.match_unwarped_weight}")
        if self.flow_head_init not in FLOW_HEAD_INITS:
            raise ValueError(f"flow_head_init must be one of {', '.join(FLOW_HEAD_INITS)},"
                             f" got {self.flow_head_init!r}")
        if self.pretrain_matching_steps < 0:
            raise ValueError(f"pretrain_matching_steps must be >= 0, got {self.pretrain_matching_steps}")
        if not (math.isfinite(self.pretrain_lr) and self.pretrain_lr > 0):
            raise ValueError(f"pretrain_lr must be finite and > 0, got {self.pretrain_lr}")

    def to_dict(self):
        d = dict(vars(self))
        d["crop"] = list(self.crop)
        d["val_points"] = list(self.val_points)
        return d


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
        # Affine pair (pairs.py): frame t+1 replaced by a random warp of frame t, drawn from
        # its own stream so the rest of the step's draws stay those of a run without it.
        prng = np.random.default_rng([cfg.seed, int(step), k, 0xAFF])
        affine = cfg.affine_pairs > 0 and prng.random() < cfg.affine_pairs
        if affine:
            s = pairs.affine_pair(s, prng, shift_px=cfg.affine_shift_px)
        h, w = s["gt"].shape[:2]
        if h < ch or w < cw:
            raise ValueError(f"{s['name']}: frame {h}x{w} is smaller than the crop {ch}x{cw}")
        l0, l1, info = sampler.sample_pair(s["lidar_src0"], s["lidar_src1"], rng)
        # LiDAR dropout (warm-up): both frames' LiDAR input zeroed, so the features the cost
        # volume correlates come from the images alone for that sample. Its own random stream,
        # so crops and augmentation are those of the same step without dropout.
        drop = (step < cfg.lidar_dropout_steps and
                np.random.default_rng([cfg.seed, int(step), k, 0x11D]).random() < cfg.lidar_dropout)
        if drop:
            l0, l1 = np.zeros_like(l0), np.zeros_like(l1)
        info["lidar_dropped"] = bool(drop)
        info["affine_pair"] = bool(affine)
        y0 = int(rng.integers(0, h - ch + 1))
        x0 = int(rng.integers(0, w - cw + 1))
        win = (slice(y0, y0 + ch), slice(x0, x0 + cw))
        rgbs.append(np.stack([s["image0"][win], s["image1"][win]]).astype(np.float32) / 255.0)
        disps.append(np.stack([_norm_disp(l0[win], prep), _norm_disp(l1[win], prep)]))
        gts.append(s["gt"][win])
        valids.append(s["valid"][win])
        info.update(index=idx, crop=(y0, x0), points=(int((l0 > 0).sum()), int((l1 > 0).sum())))
        infos.append(info)
    rgb = np.stack(rgbs)  # [B, 2, h, w, 3] in [0, 1]
    mean = np.asarray(prep["rgb_mean"], np.float32)
    if cfg.aug == "image":
        rgb, _ = augment.photometric(rgb, rng)
        rgb = rgb - mean
    elif cfg.aug == "faithful":
        rgb, _ = augment.photometric(rgb - mean, rng)
    else:
        rgb = rgb - mean
    x = np.concatenate([rgb, np.stack(disps)[..., None]], axis=4).astype(np.float32)
    return (torch.from_numpy(x), torch.from_numpy(np.stack(gts).astype(np.float32)),
            torch.from_numpy(np.stack(valids)), infos)


def make_optimizer(model, cfg):
    """Adam (0.9, 0.999, 1e-8), lr cfg.lr, coupled L2 weight decay on the kernels only."""
    return torch.optim.Adam([
        {"params": model.kernel_parameters(), "weight_decay": cfg.weight_decay},
        {"params": model.bias_parameters(), "weight_decay": 0.0}],
        lr=cfg.lr, betas=(0.9, 0.999), eps=1e-8)


def up_flow_parameters(model):
    """Kernel and bias of every level's deconv_up_flow (the 2x upsampling of the flow that
    drives the next level's warp)."""
    return [p for est in model.estimators if "deconv_up_flow" in est
            for p in est["deconv_up_flow"].parameters()]


def cost_volume_kernels(model):
    """The cost-volume input slices of every estimator's conv1 kernel: a list of (weight
    parameter [Cout, Cin, 3, 3], slice of its first 81 input channels, section 3.6)."""
    n_cv = (2 * ops.COST_VOLUME_RANGE + 1) ** 2
    return [(est["conv1"].weight, slice(0, n_cv)) for est in model.estimators]


def pretrain_matching_step(model, opt, batch, cfg, device):
    """One Adam step of the guidance pre-training (--pretrain_matching_steps): only the two
    frames' guidance features are computed (model.features), and the loss is
    losses.matching_loss of them without any warp, i.e. the cost volume of each decoder level
    between F1 and the unwarped F2 against the ground-truth flow at that level (pixels whose
    displacement is outside the +-4 window left out). The estimators get no gradient. Why: the
    warped matching loss of the full network needs a flow estimate to warp by, which an
    untrained network does not have, so its residuals fall outside the window and its features
    never learn to match (network/training/README.md, "Matching pre-training"); without the
    warp every level's target is the true displacement, and the features learn to match in a
    few hundred steps."""
    x, gt, valid, _ = batch
    x, gt, valid = x.to(device), gt.to(device), valid.to(device)
    f1s, f2s = model.features(x)
    loss = losses.matching_loss([(a, b, None) for a, b in zip(f1s, f2s)], gt, valid,
                                cfg.match_temperature, cosine=cfg.match_cosine)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return float(loss.detach())


def train_step(model, opt, batch, cfg, device):
    """One Adam step. With cfg.cv_step_gain = g != 1 the step taken by the cost-volume slices
    of the estimators' conv1 kernels is multiplied by g after Adam's update.

    Why: the authors' cost volume is divided by 81 on top of the channel mean (section 2.7,
    oddity 3), so its values are ~100x smaller than the 64 feature channels beside it and, at
    a normal learning rate, the estimators learn to regress flow from the features while the
    matching signal stays negligible. Adam's step does not depend on the gradient's scale, so
    scaling the slice's step by g is the same as training the kernel as g * V with V the
    parameter, i.e. training a network whose cost volume is g times larger (g = 81: the usual
    PWC-Net normalisation), while the graph and the stored kernel keep the authors' form
    (weight decay aside, which this leaves at its step size). Inference is unchanged."""
    x, gt, valid, _ = batch
    x, gt, valid = x.to(device), gt.to(device), valid.to(device)
    out = model(x, keep_matching=(cfg.match_weight > 0 or cfg.match_norm_weight > 0
                                  or cfg.match_unwarped_weight > 0))
    loss = losses.LOSSES[cfg.loss](out.multiscale, gt, valid)
    if cfg.match_unwarped_weight > 0:
        # The pre-training's loss (pretrain_matching_step) kept on beside the flow loss, so
        # that the flow steps do not undo the matching (without it the features are back at
        # chance within ~1000 flow steps; network/training/README.md).
        f1s, f2s = out.features
        loss = loss + cfg.match_unwarped_weight * losses.matching_loss(
            [(a, b, None) for a, b in zip(f1s, f2s)], gt, valid, cfg.match_temperature,
            cosine=cfg.match_cosine)
    if cfg.match_weight > 0:
        loss = loss + cfg.match_weight * losses.matching_loss(out.matching, gt, valid,
                                                              cfg.match_temperature,
                                                              cosine=cfg.match_cosine)
    if cfg.match_norm_weight > 0:
        loss = loss + cfg.match_norm_weight * losses.feature_norm_loss(out.matching)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    if cfg.freeze_up_flow:
        # No gradient, so Adam (weight decay included) leaves them as they are.
        for p in up_flow_parameters(model):
            p.grad = None
    gain = cfg.cv_step_gain
    before = []
    if gain != 1.0:
        before = [(w, sl, w.detach()[:, sl].clone()) for w, sl in cost_volume_kernels(model)]
    opt.step()
    with torch.no_grad():
        for w, sl, old in before:
            w[:, sl] = old + gain * (w[:, sl] - old)
    return float(loss.detach())


def validate(model, dataset, cfg, count=None):
    """Mean metrics over the first `count` frames for each LiDAR count of cfg.val_points, at
    full resolution through the resize64 rule. Returns {n: {metric: value}}."""
    count = min(len(dataset), cfg.val_count if count is None else count)
    rows = {n: [] for n in cfg.val_points}
    for i in range(count):
        s = dataset[i]
        for n in cfg.val_points:
            l0, l1 = metrics.validation_lidar(s, n, cfg.val_seed, i)
            if cfg.val_no_lidar:  # what the images alone give (a LiDAR-dropout pilot)
                l0, l1 = np.zeros_like(l0), np.zeros_like(l1)
            pred = preprocess.predict(model, s["image0"], s["image1"], l0, l1)
            rows[n].append(metrics.frame_metrics(pred, s["gt"], s["valid"]))
    return {n: metrics.mean_metrics(r) for n, r in rows.items()}


# ---------------------------------------------------------------------------------------------
# Checkpoints and logs
# ---------------------------------------------------------------------------------------------

def model_from_checkpoint(ck, device="cpu"):
    """The DeepLiDARFlow of a loaded checkpoint (its widths and weights) on `device`."""
    model = DeepLiDARFlow(Widths.from_json(ck["widths"]))
    model.load_state_dict(ck["model"])
    return model.to(device)


def save_checkpoint(path, model, opt, cfg, state):
    """Atomically write model, optimiser, torch RNG and the loop state (step, elapsed, ...)."""
    payload = {"model": model.state_dict(), "optimizer": opt.state_dict(),
               "torch_rng": torch.get_rng_state(), "config": cfg.to_dict(),
               "widths": model.widths.to_json(), "state": dict(state)}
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
    model = model_from_checkpoint(ck, device)
    opt = make_optimizer(model, cfg)
    opt.load_state_dict(ck["optimizer"])
    # The run's configuration wins over the learning rate and decay stored with the
    # optimiser state (they differ only when train.py --override_config changed them).
    for group, decay in zip(opt.param_groups, (cfg.weight_decay, 0.0)):
        group["lr"], group["weight_decay"] = cfg.lr, decay
    torch.set_rng_state(ck["torch_rng"])
    state = dict(ck["state"])
    if "lr_history" not in state:  # checkpoints written before the history was kept
        state["lr_history"] = [[0, ck.get("config", {}).get("lr", cfg.lr)]]
    if "config_history" not in state:  # written before the option history was kept
        state["config_history"] = []
        state["config_history_from"] = state["step"]
    log(f"resumed {latest}: step {state['step']}, {state['elapsed_s'] / 60:.1f} min so far")
    return model, opt, state


def _start(cfg, train_set, device, init_weights, state, log):
    """Model and optimiser of a new run: init_weights (recorded in state["init"]) or the
    initialisation cfg names (init_scheme, flow_head_init, cv_init_scale)."""
    gen = torch.Generator().manual_seed(cfg.seed)
    widths = parse_widths(cfg.widths) if isinstance(cfg.widths, str) else cfg.widths
    model = DeepLiDARFlow(widths)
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
        # volume (see train_step); resumed runs keep the kernels they have.
        with torch.no_grad():
            for w, sl in cost_volume_kernels(model):
                w[:, sl] *= cfg.cv_init_scale
        log(f"cost-volume kernel slices scaled by {cfg.cv_init_scale}")
    model = model.to(device)
    opt = make_optimizer(model, cfg)
    torch.manual_seed(cfg.seed)
    return model, opt


# Options that do not change what is learnt: left out of state["config_history"].
RUNTIME_OPTIONS = ("ckpt_minutes",)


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


def _epoch_row(model, opt, cfg, state, val_set, run_dir, elapsed, log):
    """The CSV row of the epoch that ends at state["step"]: mean train loss and, with a
    validation set, its metrics (best.pt saved when SF at 5000 points improved)."""
    row = {"step": state["step"], "epoch": state["step"] // cfg.epoch_steps,
           "train_loss": state["epoch_loss_sum"] / max(1, state["epoch_loss_n"])}
    if val_set is not None and cfg.val_count > 0:
        model.eval()
        res = validate(model, val_set, cfg)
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
            save_checkpoint(os.path.join(run_dir, "best.pt"), model, opt, cfg, state)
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
        model, opt, resumed = _resume(latest, cfg, device, log)
        state.update(resumed)
    else:
        model, opt = _start(cfg, train_set, device, init_weights, state, log)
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

    def checkpoint():
        state["elapsed_s"] = elapsed()
        save_checkpoint(latest, model, opt, cfg, state)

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
            pretraining = state["step"] < cfg.pretrain_matching_steps
            for group in opt.param_groups:
                group["lr"] = cfg.pretrain_lr if pretraining else cfg.lr
            step = pretrain_matching_step if pretraining else train_step
            loss = step(model, opt, batch, cfg, device)
            if not math.isfinite(loss):
                raise FloatingPointError(f"step {state['step']}: loss is {loss}")
            state["step"] += 1
            state["epoch_loss_sum"] += loss
            state["epoch_loss_n"] += 1
            bar.update(state["step"], loss)
            if state["step"] % cfg.epoch_steps == 0:
                row = _epoch_row(model, opt, cfg, state, val_set, run_dir, elapsed, log)
                checkpoint()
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
