#!/usr/bin/python3
"""dlf-adapt: adapt a DeepLiDARFlow model to your own frames, without ground truth.

Self-supervised fine-tuning on the frames you will process: each step runs the network on one
frame pair forwards and backwards and lowers a loss made of the LiDAR points of both frames
(the network's own inputs), the census photometric error of the warped images, edge-aware
smoothness and forward-backward consistency (dlf_torch/adapt.py). It writes a weights file
that every tool (--model) and the Python module (model=) accept, with a model card beside it.

  dlf-adapt --root DATA --out adapted.safetensors                 # a dataset root
  dlf-adapt --kitti_raw 2011_09_26/2011_09_26_drive_0005_sync --frames 0-20 --out a.safetensors
  dlf-batch --root DATA --model adapted.safetensors --out results # then use it

Frames come through the library's FrameSource (the same inputs dlf-batch gives the network):
a dataset root, a KITTI raw drive, or a rig folder (--rig, --images, --scans).
Progress and an ETA go to stderr. Interrupted runs resume from WORK_DIR/checkpoint.pt
(default OUT.adapt/) when run again with the same options. The input model is never written.
Cost on a 2-core CPU: about 10 s per step at 1242x375 (two forward and backward passes).
"""

import argparse
import dataclasses
import datetime
import json
import os
import platform
import signal
import sys
import tempfile
import time
import warnings

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

try:
    import numpy as np
    import torch

    from dlf_torch import adapt, safetensors_io
    from dlf_torch.model import DeepLiDARFlow
except ImportError as _e:  # a clear message instead of a traceback
    sys.stderr.write(f"dlf-adapt: error: {_e}: dlf-adapt needs Debian's python3-torch,"
                     " python3-numpy and python3-opencv (scripts/install-deps.sh)\n")
    sys.exit(1)

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DEFAULT_MODEL = os.environ.get("DLF_MODEL") or os.path.join(REPO, "models",
                                                             "deeplidarflow-default.safetensors")
MIN_LIDAR_POINTS = 100
MAX_BAD_STEPS = 3


class AdaptError(Exception):
    pass


@dataclasses.dataclass
class Options:
    """What the adapted weights depend on (stored in the checkpoint and the model card)."""
    steps_per_frame: int = 4
    lr: float = 2e-6
    seed: int = 0
    # The loss weights: defaults from dlf_torch.adapt.AdaptLossWeights.
    lidar: float = adapt.AdaptLossWeights.lidar
    photo: float = adapt.AdaptLossWeights.photo
    smooth: float = adapt.AdaptLossWeights.smooth
    fb: float = adapt.AdaptLossWeights.fb
    disp: float = adapt.AdaptLossWeights.disp


def parse_args(argv):
    p = argparse.ArgumentParser(
        prog="dlf-adapt", description=__doc__.split("\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="\n".join(__doc__.split("\n")[2:]))
    src = p.add_argument_group("frames (give one source)")
    src.add_argument("--root", default="", help="dataset root (KITTI layout)")
    src.add_argument("--kitti_raw", default="", help="KITTI raw drive folder")
    src.add_argument("--rig", default="", help="rig calibration JSON (with --images, --scans)")
    src.add_argument("--images", default="", help="image folder of a rig")
    src.add_argument("--scans", default="", help="scan folder of a rig")
    src.add_argument("--frames", default="",
                     help="frame ids or index ranges, comma-separated (e.g. 000010,000011 or"
                          " 0-20); default: every frame pair of the source")
    io = p.add_argument_group("model")
    io.add_argument("--model", default=DEFAULT_MODEL, help="weights to start from (read only)")
    io.add_argument("--out", required=False, default="",
                    help="adapted weights (.safetensors; its card is OUT without the suffix +"
                         " .md)")
    io.add_argument("--work_dir", default="", help="checkpoint folder (default: OUT.adapt)")
    io.add_argument("--fresh", action="store_true",
                    help="ignore an existing checkpoint and start again")
    run = p.add_argument_group("run")
    run.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    run.add_argument("--ckpt_minutes", type=float, default=5.0,
                     help="checkpoint interval (also at the end and on SIGINT / SIGTERM)")
    run.add_argument("--progress", default="auto", choices=["auto", "on", "off"])
    run.add_argument("--stop_at_step", type=int, default=0,
                     help="checkpoint and stop this invocation at this step (0: run to the end;"
                          " run again to resume)")
    opt = p.add_argument_group("adaptation (recorded in the card; a resume needs the same)")
    for f in dataclasses.fields(Options):
        opt.add_argument("--" + f.name, type=f.type, default=f.default,
                         help=OPTION_HELP[f.name] + f" (default: {f.default})")
    if not argv:
        p.print_usage(sys.stderr)
        sys.exit(2)
    a = p.parse_args(argv)
    if not a.out:
        p.error("--out is required (the adapted weights file)")
    return a


OPTION_HELP = {
    "steps_per_frame": "optimisation steps per frame pair (steps = this x frames)",
    "lr": "Adam learning rate",
    "seed": "seed of the frame order",
    "lidar": "weight of the LiDAR term (d0 against the points of t, backward d0 against t+1's)",
    "photo": "weight of the census photometric term",
    "smooth": "weight of the edge-aware smoothness",
    "fb": "weight of the forward-backward flow consistency",
    "disp": "weight of the d1 against backward-d0 consistency",
}


def validate(o):
    if o.steps_per_frame < 1:
        raise AdaptError(f"--steps_per_frame must be >= 1, got {o.steps_per_frame}")
    if not (o.lr > 0 and np.isfinite(o.lr)):
        raise AdaptError(f"--lr must be a positive number, got {o.lr}")
    for name in ("lidar", "photo", "smooth", "fb", "disp"):
        v = getattr(o, name)
        if not (v >= 0 and np.isfinite(v)):
            raise AdaptError(f"--{name} must be >= 0, got {v}")
    if o.lidar == 0 and o.photo == 0:
        raise AdaptError("--lidar and --photo are both 0: nothing would anchor the adaptation")


def select_ids(all_ids, spec):
    if not spec:
        return list(all_ids)
    out = []
    for part in spec.split(","):
        part = part.strip()
        if part in all_ids:
            out.append(part)
        elif "-" in part and all(s.isdigit() for s in part.split("-", 1)):
            lo, hi = (int(s) for s in part.split("-", 1))
            if hi < lo:
                raise AdaptError(f"--frames: empty range {part}")
            if lo >= len(all_ids):
                raise AdaptError(f"--frames: range {part} starts past the source's"
                                 f" {len(all_ids)} frame pairs")
            if hi >= len(all_ids):
                print(f"dlf-adapt: warning: --frames {part} ends past the source's"
                      f" {len(all_ids)} frame pairs; using {lo}-{len(all_ids) - 1}",
                      file=sys.stderr)
            out.extend(all_ids[lo:hi + 1])
        elif part.isdigit() and int(part) < len(all_ids):
            out.append(all_ids[int(part)])
        else:
            raise AdaptError(f"--frames: '{part}' is neither a frame id of the source nor an"
                             f" index below {len(all_ids)}")
    return list(dict.fromkeys(out))


def open_source(a):
    try:
        import deeplidarflow as dlf
    except ImportError as e:
        raise AdaptError("the deeplidarflow Python module is not importable (" + str(e) + "):"
                         " run dlf-adapt from the build tree (build/bin/dlf-adapt) or put"
                         " <build>/python on PYTHONPATH") from e
    try:
        return dlf.FrameSource(root=a.root, kitti_raw=a.kitti_raw, rig=a.rig, images=a.images,
                               scans=a.scans)
    except (OSError, ValueError, RuntimeError) as e:
        raise AdaptError(str(e)) from e


def lidar_points(d):
    with np.errstate(invalid="ignore"):
        return int((np.isfinite(d) & (d > 0)).sum())


_SHOWN_WARNINGS = set()


def load_frame(source, fid):
    """One frame pair of the source; each distinct warning of the reader is shown once."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        f = source.load(fid)
    for w in caught:
        text = str(w.message)
        if text not in _SHOWN_WARNINGS:
            _SHOWN_WARNINGS.add(text)
            print(f"dlf-adapt: warning: {text}", file=sys.stderr)
    return {"image0": f["image0"], "image1": f["image1"], "lidar0": f["lidar0"],
            "lidar1": f["lidar1"]}


def usable_frames(source, ids):
    """The ids whose two frames both have >= MIN_LIDAR_POINTS LiDAR points (the others are
    skipped with a warning). Raises when fewer than 2 remain."""
    keep, skipped = [], []
    for fid in ids:
        f = load_frame(source, fid)
        n0, n1 = lidar_points(f["lidar0"]), lidar_points(f["lidar1"])
        if min(n0, n1) < MIN_LIDAR_POINTS:
            skipped.append(f"{fid} ({n0} / {n1} points at t / t+1)")
        else:
            keep.append(fid)
    if skipped:
        print(f"dlf-adapt: warning: skipping {len(skipped)} frame pair(s) with fewer than"
              f" {MIN_LIDAR_POINTS} LiDAR points in a frame: " + ", ".join(skipped),
              file=sys.stderr)
    if len(keep) < 2:
        raise AdaptError(f"adaptation needs at least 2 frame pairs with LiDAR, got {len(keep)}"
                         f" (of {len(ids)} selected)")
    return keep


def frame_order(ids, steps, seed):
    """The frame of every step: a fresh permutation of the ids per pass (seeded)."""
    rng = np.random.default_rng(seed)
    order = []
    while len(order) < steps:
        order.extend(ids[i] for i in rng.permutation(len(ids)))
    return order[:steps]


def same_file(a, b):
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.abspath(a) == os.path.abspath(b)


def atomic_torch_save(obj, path):
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="ckpt-", suffix=".pt.tmp", dir=d)
    os.close(fd)
    try:
        torch.save(obj, tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def load_checkpoint(path, opts, ids, model_path, widths_json):
    ck = torch.load(path, map_location="cpu")
    stored = ck.get("options", {})
    diffs = [f"--{k} {stored.get(k)} -> {v}" for k, v in dataclasses.asdict(opts).items()
             if stored.get(k) != v]
    if ck.get("frames") != ids:
        diffs.append(f"frames ({len(ck.get('frames') or [])} -> {len(ids)} pairs)")
    if ck.get("widths") != widths_json:
        diffs.append("model widths")
    if ck.get("model_path") != os.path.abspath(model_path):
        diffs.append(f"--model {ck.get('model_path')} -> {os.path.abspath(model_path)}")
    if diffs:
        raise AdaptError(f"{path}: the checkpoint was made with other settings ("
                         + "; ".join(diffs) + "): run with --fresh to start again, or with"
                         " the same settings to resume")
    return ck


class Progress:
    def __init__(self, mode, total):
        self.tty = sys.stderr.isatty() if mode == "auto" else mode == "on"
        self.enabled = mode != "off"
        self.total = total

    def line(self, step, fid, terms, sec_per_step, done):
        if not self.enabled:
            return
        eta = sec_per_step * (self.total - step)
        text = (f"dlf-adapt: step {step}/{self.total} (frame {fid}) loss {terms['total']:.4f}"
                f" [lidar {terms['lidar']:.3f} px, photo {terms['photo']:.4f}]"
                f" {sec_per_step:.1f} s/step, ETA {eta / 60:.1f} min")
        if self.tty and not done:
            sys.stderr.write("\r" + text + "\033[K")
        else:
            sys.stderr.write(("\r" if self.tty else "") + text + "\n")
        sys.stderr.flush()


def write_weights(model, metadata, template_dtype, path, provenance):
    """The adapted weights in the input's dtype (F16 or F32) and its metadata."""
    state = {}
    for name, t in model.tf_state().items():
        a = t.detach().cpu().numpy()
        if template_dtype == np.float16:
            if np.abs(a).max(initial=0.0) > 65504.0:
                raise AdaptError(f"tensor {name} exceeds the float16 range after adaptation")
            a = a.astype(np.float16)
        state[name] = a
    meta = dict(metadata)
    meta["dlf.provenance"] = json.dumps(provenance, separators=(",", ":"))
    safetensors_io.save(path, state, meta)


def cpu_name():
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return f"{line.split(':', 1)[1].strip()} ({os.cpu_count()} cores)"
    except OSError:
        pass
    return f"{platform.machine()} ({os.cpu_count()} cores)"


def card_path(out):
    return (out[:-len(".safetensors")] if out.endswith(".safetensors") else out) + ".md"


def card_text(out, prov):
    o = prov["adaptation"]
    rows = "\n".join(f"| {k} | {v['first']:.4f} | {v['last']:.4f} |"
                     for k, v in prov["loss_first_last_pass"].items())
    return f"""# Model card: {os.path.basename(out)}

`{os.path.basename(prov['input_model'])}` adapted by dlf-adapt (network/training/adapt.py) to
{len(prov['frames'])} frame pair(s) of `{prov['source']}`, without ground truth.

- Input model: `{prov['input_model']}` (not modified; its own card describes its training).
- Frames: {', '.join(prov['frames'])}.
- Steps: {prov['steps']} ({o['steps_per_frame']} per frame pair; Adam, learning rate {o['lr']};
  frame order seed {o['seed']}); {prov['skipped_steps']} skipped (non-finite loss or gradient).
- Loss weights (dlf_torch/adapt.py): LiDAR {o['lidar']}, census photometric {o['photo']},
  smoothness {o['smooth']}, forward-backward {o['fb']}, d1 consistency {o['disp']}.
- Time: {prov['wall_time_s']:.0f} s, {prov['wall_time_s'] / max(prov['steps'], 1):.1f} s per step,
  on {prov['machine']} with {prov['threads']} torch thread(s); finished {prov['finished']}.

Mean of each loss term over the first and the last pass over the frames (LiDAR: pixels of
disparity; photometric: census distance in [0, 1]; visible: share of pixels that pass the
forward-backward check):

| term | first pass | last pass |
|---|---|---|
{rows}

The adapted weights fit these frames; judge them on your own data before using them on others.
"""


def install_signal_handlers(flag):
    """SIGINT and SIGTERM set flag['stop'] (the loop checkpoints and stops). Returns the
    previous handlers for restore_signal_handlers."""
    def handler(signum, _frame):
        flag["stop"] = signum
    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        old[sig] = signal.signal(sig, handler)
    return old


def restore_signal_handlers(old):
    for sig, h in old.items():
        signal.signal(sig, h)


def check_paths(a):
    if a.threads < 1:
        raise AdaptError(f"--threads must be >= 1, got {a.threads}")
    if not os.path.isfile(a.model):
        raise AdaptError(f"{a.model}: model file not found")
    if os.path.exists(a.out) and same_file(a.out, a.model):
        raise AdaptError(f"--out {a.out} is the input model: the input model is never"
                         " overwritten; name another file")
    if not a.out.endswith(".safetensors"):
        raise AdaptError(f"--out {a.out}: the weights file must end in .safetensors")


def load_model(path):
    """(model, metadata, dtype of the stored tensors: float16 or float32)."""
    try:
        model, metadata = DeepLiDARFlow.from_safetensors(path)
        tensors, _ = safetensors_io.load(path)
    except (OSError, ValueError) as e:
        raise AdaptError(str(e)) from e
    half = any(t.dtype == np.float16 for t in tensors.values())
    return model, metadata, np.float16 if half else np.float32


class Adaptation:
    """One dlf-adapt run: the model, its optimiser, the frame order and the loop state, with
    checkpoint / resume."""

    def __init__(self, a, opts, source):
        self.a, self.opts, self.source = a, opts, source
        self.model, self.metadata, self.dtype = load_model(a.model)
        self.widths_json = self.model.widths.to_json()
        self.ids = usable_frames(source, select_ids(source.ids, a.frames))
        self.steps = opts.steps_per_frame * len(self.ids)
        self.order = frame_order(self.ids, self.steps, opts.seed)
        self.ckpt = os.path.join(a.work_dir or a.out + ".adapt", "checkpoint.pt")
        self.opt = torch.optim.Adam(self.model.parameters(), lr=opts.lr)
        self.weights = adapt.AdaptLossWeights(
            **{k: getattr(opts, k) for k in ("lidar", "photo", "smooth", "fb", "disp")})
        self.state = {"step": 0, "elapsed_s": 0.0, "skipped": 0, "history": []}
        self.bad_in_row = 0
        if os.path.isfile(self.ckpt) and not a.fresh:
            ck = load_checkpoint(self.ckpt, opts, self.ids, a.model, self.widths_json)
            self.model.load_state_dict(ck["model"])
            self.opt.load_state_dict(ck["optimizer"])
            self.state = ck["state"]
            print(f"dlf-adapt: resuming {self.ckpt} at step {self.state['step']}/{self.steps}",
                  file=sys.stderr)

    def save(self):
        atomic_torch_save({"model": self.model.state_dict(), "optimizer": self.opt.state_dict(),
                           "options": dataclasses.asdict(self.opts), "frames": self.ids,
                           "widths": self.widths_json,
                           "model_path": os.path.abspath(self.a.model), "state": self.state},
                          self.ckpt)

    def step(self):
        """One optimisation step on the next frame of the order; a step whose loss or gradient
        is not finite changes nothing (MAX_BAD_STEPS in a row stop the run)."""
        fid = self.order[self.state["step"]]
        frame = load_frame(self.source, fid)
        terms = adapt.step_loss(self.model, frame, adapt.frame_tensors(frame), self.weights)
        self.opt.zero_grad(set_to_none=True)
        ok = adapt.is_finite(terms["total"])
        if ok:
            terms["total"].backward()
            ok = all(p.grad is None or adapt.is_finite(p.grad) for p in self.model.parameters())
        if ok:
            self.opt.step()
            self.bad_in_row = 0
        else:
            self.state["skipped"] += 1
            self.bad_in_row += 1
            print(f"\ndlf-adapt: warning: step {self.state['step']} (frame {fid}): non-finite"
                  " loss or gradient; step skipped", file=sys.stderr)
            if self.bad_in_row >= MAX_BAD_STEPS:
                self.save()
                raise AdaptError(f"{MAX_BAD_STEPS} steps in a row had a non-finite loss or"
                                 f" gradient (last at frame {fid}); nothing was written to"
                                 f" {self.a.out}; try a lower --lr")
        values = {k: float(v) for k, v in terms.items()}
        self.state["history"].append({"step": self.state["step"], "frame": fid, **values})
        self.state["step"] += 1
        return fid, values

    def loop(self):
        """Steps until the end, --stop_at_step or a signal. Returns the exit status."""
        flag = {"stop": None}
        old_handlers = install_signal_handlers(flag)
        progress = Progress(self.a.progress, self.steps)
        last_save, times = time.time(), []
        self.model.train()
        try:
            while self.state["step"] < self.steps:
                if self.a.stop_at_step and self.state["step"] >= self.a.stop_at_step:
                    self.save()
                    print(f"dlf-adapt: stopped at step {self.state['step']} (--stop_at_step);"
                          f" run again without it to resume ({self.ckpt})", file=sys.stderr)
                    return 0
                if flag["stop"] is not None:
                    self.save()
                    print(f"\ndlf-adapt: stopped by signal {flag['stop']} at step"
                          f" {self.state['step']}; run the same command to resume"
                          f" ({self.ckpt})", file=sys.stderr)
                    return 130
                t0 = time.time()
                fid, values = self.step()
                times.append(time.time() - t0)
                self.state["elapsed_s"] += times[-1]
                progress.line(self.state["step"], fid, values, float(np.median(times[-10:])),
                              self.state["step"] == self.steps)
                if time.time() - last_save > 60 * self.a.ckpt_minutes:
                    self.save()
                    last_save = time.time()
            self.save()
            return None
        finally:
            restore_signal_handlers(old_handlers)

    def provenance(self):
        hist, n = self.state["history"], len(self.ids)

        def mean(rows, k):
            vals = [h[k] for h in rows if np.isfinite(h[k])]
            return float(np.mean(vals)) if vals else float("nan")

        return {
            "tool": "dlf-adapt",
            "input_model": os.path.abspath(self.a.model),
            "input_provenance": self.metadata.get("dlf.provenance", ""),
            "source": self.a.root or self.a.kitti_raw or self.a.rig,
            "frames": self.ids,
            "steps": self.steps,
            "skipped_steps": self.state["skipped"],
            "adaptation": dataclasses.asdict(self.opts),
            "wall_time_s": self.state["elapsed_s"],
            "threads": self.a.threads,
            "machine": cpu_name(),
            "finished": datetime.datetime.now(datetime.timezone.utc).strftime(
                "%Y-%m-%d %H:%M UTC"),
            "loss_first_last_pass": {k: {"first": mean(hist[:n], k), "last": mean(hist[-n:], k)}
                                     for k in LOSS_TERMS},
        }

    def finish(self):
        prov = self.provenance()
        self.model.eval()
        write_weights(self.model, self.metadata, self.dtype, self.a.out, prov)
        with open(card_path(self.a.out), "w", encoding="utf-8") as f:
            f.write(card_text(self.a.out, prov))


LOSS_TERMS = ("total", "lidar", "photo", "smooth", "fb", "disp", "visible")


def run(a, source=None):
    """source: a FrameSource-like object (ids, load(id)); default: opened from a's flags."""
    opts = Options(**{f.name: getattr(a, f.name) for f in dataclasses.fields(Options)})
    validate(opts)
    check_paths(a)
    torch.set_num_threads(a.threads)
    t0 = time.time()
    job = Adaptation(a, opts, source if source is not None else open_source(a))
    status = job.loop()
    if status is not None:
        return status
    job.finish()
    print(f"dlf-adapt: wrote {a.out} and {card_path(a.out)} ({job.steps} steps,"
          f" {(time.time() - t0) / 60:.1f} min this run)", file=sys.stderr)
    return 0


def main(argv=None):
    a = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        return run(a)
    except AdaptError as e:
        print(f"dlf-adapt: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
