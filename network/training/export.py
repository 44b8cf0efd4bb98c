#!/usr/bin/python3
"""Export a training checkpoint to a float16 safetensors weights file (network/FORMAT.md) and
write the model card with the metrics measured on the exported (fp16-rounded) weights.

  /usr/bin/python3 network/training/export.py \\
      --checkpoint ${DLF_CACHE:-/work/cache}/dlf-train/default/latest.pt \\
      --out models/deeplidarflow-default.safetensors --card models/MODEL_CARD.md

($DLF_CACHE defaults to /work/cache: dlf_torch/paths.py.)

Metrics: per-frame averages (reference-network.md section 7) on the first --eval_count frames
of the synthetic validation split and (when --test_root holds frames) the test split, at 1000 and 5000
uniformly sampled LiDAR points per frame (fixed seed, no noise), full resolution through the
resize64 rule; on the test split also baseline (a): zero flow with d0 = d1 = the
nearest-neighbour-filled LiDAR at t.
"""

import argparse
import collections
import csv
import datetime
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from dlf_torch import data, metrics, model as model_lib, safetensors_io, trainer  # noqa: E402
from dlf_torch.model import DeepLiDARFlow, Widths  # noqa: E402
from dlf_torch.paths import cache_path  # noqa: E402

# The columns of a stored validation curve (provenance "validation_curve": one list per row).
CURVE_KEYS = ("step", "wall_time_s", "val_SF-EPE_1000", "val_SF-EPE_5000", "val_SF_5000",
              "val_D1_5000", "val_Fl_5000", "val_flow-ratio_5000")


def training_stages(provenance):
    """The training stages, oldest first, from a provenance record whose `earlier_training`
    holds the provenance of the weights it was initialised from (recursively)."""
    stages, p = [], provenance
    while p:
        stages.append({"iterations": int(p.get("iterations", 0)),
                       "wall_time_s": float(p.get("wall_time_s", 0.0)),
                       "loss": p.get("loss"), "batch": p.get("batch"), "crop": p.get("crop", []),
                       "hardware": p.get("hardware", []),
                       "generator_commit": p.get("generator_commit", "unknown"),
                       "train_frames": p.get("train_frames", "?"),
                       "profile": p.get("profile"),
                       "curve": p.get("validation_curve"), "record": p})
        p = p.get("earlier_training")
    return stages[::-1]


def compact_curve(rows):
    """Validation rows (dicts) -> lists in CURVE_KEYS order (None where a value is missing), the
    form stored in the provenance so that the curve travels with the weights."""
    return [[r.get(k) for k in CURVE_KEYS] for r in rows]


def stage_starts_s(stages):
    """Training wall time (s) at which each stage starts, counted from the first one's start."""
    starts, t = [], 0.0
    for s in stages:
        starts.append(t)
        t += s["wall_time_s"]
    return starts


def combined_curve(stages):
    """One validation curve over all stages: points with the stage, the step within it, the
    iteration count and the training wall time in hours counted from the first stage's start
    (a stage without a stored curve adds no points)."""
    points, it0 = [], 0
    for k, (s, t0) in enumerate(zip(stages, stage_starts_s(stages)), start=1):
        for vals in s["curve"] or []:
            r = dict(zip(CURVE_KEYS, vals))
            points.append({**r, "stage": k, "iteration": it0 + int(r["step"]),
                           "t_h": (t0 + (r["wall_time_s"] or 0.0)) / 3600.0})
        it0 += s["iterations"]
    return points


def export_fp16(ck, out_path, provenance):
    """Write the checkpoint's weights as F16 in the FORMAT.md layout. Returns the model."""
    net = trainer.model_from_checkpoint(ck)
    state = collections.OrderedDict()
    for name, t in net.tf_state().items():
        a = t.numpy()
        if np.abs(a).max(initial=0.0) > 65504.0:
            raise ValueError(f"tensor {name} exceeds the float16 range")
        state[name] = a.astype(np.float16)
    metadata = {
        "dlf.format": model_lib.FORMAT_NAME,
        "dlf.format_version": model_lib.FORMAT_VERSION,
        "dlf.widths": net.widths.to_json(),
        "dlf.preprocessing": json.dumps(net.preprocessing, separators=(",", ":")),
        "dlf.provenance": json.dumps(provenance, separators=(",", ":")),
    }
    safetensors_io.save(out_path, state, metadata)
    return net


def evaluate(net, dataset, count, points, seed, baseline=False):
    count = min(count, len(dataset))
    rows = {n: [] for n in points}
    base = {n: [] for n in points}
    for i in range(count):
        s = dataset[i]
        for n in points:
            l0, l1 = metrics.validation_lidar(s, n, seed, i)
            pred = trainer.preprocess.predict(net, s["image0"], s["image1"], l0, l1)
            rows[n].append(metrics.frame_metrics(pred, s["gt"], s["valid"]))
            if baseline:
                base[n].append(metrics.frame_metrics(metrics.zero_flow_baseline(l0), s["gt"],
                                                     s["valid"]))
    res = {n: metrics.mean_metrics(r) for n, r in rows.items()}
    bres = {n: metrics.mean_metrics(r) for n, r in base.items()} if baseline else None
    return count, res, bres


UNITS = {"SF-EPE": "px", "Fl-EPE": "px", "flow-ratio": "(Fl-EPE / zero flow's)"}


def table(title_rows):
    """Markdown table of metrics.NAMES per (label, LiDAR points, metrics) row."""
    heads = [f"{k} {UNITS.get(k, '%')}" for k in metrics.NAMES]
    lines = ["| set | LiDAR points | " + " | ".join(heads) + " |",
             "|---|---|" + "---|" * len(heads)]
    for label, n, m in title_rows:
        lines.append(f"| {label} | {n} | " + " | ".join(
            f"{m[k]:.2f}" if UNITS.get(k, "%") == "%" else f"{m[k]:.3f}"
            for k in metrics.NAMES) + " |")
    return "\n".join(lines)


def non_default_options(cfg, defaults=True):
    """train.py options of a checkpoint's config (Config.to_dict form) that differ from
    trainer.Config's defaults (defaults=False: all of cfg), as a command-line fragment (the
    recipe the card names)."""
    base = trainer.Config().to_dict() if defaults else {}
    out = []
    for k in sorted(cfg):
        v, d = cfg[k], base.get(k, object())
        v, d = (list(x) if isinstance(x, tuple) else x for x in (v, d))
        if v == d:
            continue
        if isinstance(v, bool):
            out.append(f"--{k}" if v else f"--no{k}")
        elif isinstance(v, (list, tuple)):
            out.append(f"--{k} {'x'.join(str(x) for x in v)}")
        else:
            out.append(f"--{k} {v:g}" if isinstance(v, float) else f"--{k} {v}")
    return " ".join(out)


def option_history(state):
    """[[first step, {changed options}], ...] of a checkpoint's state (trainer
    config_history), each entry reduced to what changed against the options in force before
    it."""
    out, in_force = [], {}
    for step, opts in state.get("config_history", []):
        changed = trainer.changed_options(in_force, opts)
        in_force.update(opts)
        if changed:
            out.append([step, changed])
    return out


def option_history_text(history):
    """Card text of an option_history list: the first entry's non-default options, then the
    changes by step (the learning rate left out: the card gives its schedule)."""
    parts = []
    for i, (step, changed) in enumerate(history):
        changed = {k: v for k, v in changed.items() if k != "lr"}  # the card's lr schedule
        if i > 0 and not changed:
            continue
        frag = non_default_options(changed, defaults=(i == 0))
        parts.append(f"from step {step}: `{frag or '(defaults)'}`")
    return "; ".join(parts)


def shapes_text(options, batch, crop):
    """"batch B, random crops HxW from step S, then ..." of an option_history list (the
    batch and crop given: those of a record without one)."""
    shapes, last = [], (batch, list(crop), "crop")
    for step, changed in options:
        last = (changed.get("batch", last[0]), list(changed.get("crop", last[1])),
                changed.get("frame_input", last[2]))
        if not shapes or shapes[-1][1:] != last:
            shapes.append((step, *last))

    def text(b, c, mode):
        what = "whole frames resized to" if mode == "resize" else "random crops"
        return f"batch {b}, {what} {c[0]}x{c[1]}"
    if len(shapes) <= 1:
        return text(*(shapes[0][1:] if shapes else last))
    return ", then ".join(f"{text(b, c, m)} from step {step}" for step, b, c, m in shapes)


def read_log(path):
    """Validation rows of a run's log.csv (trainer.CSV_FIELDS) as a list of dicts of floats."""
    if not path or not os.path.exists(path):
        return []
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in row.items() if v not in ("", None)}
                for row in csv.DictReader(f)]


def _fmt(v, digits=2):
    return "-" if v is None else f"{v:.{digits}f}"


def curve_table(points):
    lines = ["| stage | step | iterations (all stages) | training wall time h (all stages) |"
             " SF-EPE px @1000 | SF-EPE px @5000 | SF % @5000 | D1 % @5000 | Fl % @5000 |"
             " flow-ratio @5000 |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in points:
        lines.append(f"| {r['stage']} | {int(r['step'])} | {r['iteration']} | {_fmt(r['t_h'])} |"
                     f" {_fmt(r['val_SF-EPE_1000'])} | {_fmt(r['val_SF-EPE_5000'])} |"
                     f" {_fmt(r['val_SF_5000'])} | {_fmt(r['val_D1_5000'])} |"
                     f" {_fmt(r['val_Fl_5000'])} | {_fmt(r['val_flow-ratio_5000'], 3)} |")
    return "\n".join(lines)


def write_curve(points, path, stage_starts_h=(), val_frames=20):
    """Line chart of validation SF-EPE (1000 and 5000 points) over training wall time (PNG),
    with a vertical line where each later stage starts."""
    import cv2
    img = np.full((360, 640, 3), 255, np.uint8)
    left, right, top, bottom = 70, 620, 30, 300
    series = [("SF-EPE @5000", "val_SF-EPE_5000", (200, 80, 0)),
              ("SF-EPE @1000", "val_SF-EPE_1000", (0, 140, 255))]
    xs = [r["t_h"] for r in points]
    ys = [r[key] for _, key, _ in series for r in points if r[key] is not None]
    x0, x1 = min(xs + [0.0]), max(xs) + 1e-6
    y0, y1 = min(ys) * 0.95, max(ys) * 1.05
    px = lambda x: int(left + (x - x0) / (x1 - x0) * (right - left))
    py = lambda y: int(bottom - (y - y0) / (y1 - y0) * (bottom - top))
    font = cv2.FONT_HERSHEY_SIMPLEX
    for k in range(6):
        y = y0 + (y1 - y0) * k / 5
        cv2.line(img, (left, py(y)), (right, py(y)), (220, 220, 220), 1)
        cv2.putText(img, f"{y:.1f}", (8, py(y) + 4), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    for k in range(6):
        x = x0 + (x1 - x0) * k / 5
        cv2.putText(img, f"{x:.2f}", (px(x) - 14, bottom + 18), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    for x in stage_starts_h:
        cv2.line(img, (px(x), top), (px(x), bottom), (160, 160, 160), 1)
    cv2.rectangle(img, (left, top), (right, bottom), (0, 0, 0), 1)
    cv2.putText(img, "training wall time, hours (all stages)", (left + 140, bottom + 42), font, 0.45,
                (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, f"validation SF-EPE px ({val_frames} frames)", (left, 20), font, 0.45, (0, 0, 0), 1,
                cv2.LINE_AA)
    for i, (name, key, colour) in enumerate(series):
        pts = np.array([[px(r["t_h"]), py(r[key])] for r in points if r[key] is not None],
                       np.int32)
        if len(pts):
            cv2.polylines(img, [pts], False, colour, 2, cv2.LINE_AA)
        for p in pts:
            cv2.circle(img, (int(p[0]), int(p[1])), 3, colour, -1, cv2.LINE_AA)
        cv2.putText(img, name, (right - 150, top + 20 + 18 * i), font, 0.45, colour, 1, cv2.LINE_AA)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    if not cv2.imwrite(path, img):
        raise OSError(f"{path}: cannot write the curve")


def read_generator_info(path):
    info = {}
    if path and os.path.exists(path):
        with open(path) as f:
            for line in f:
                if "=" in line:
                    k, v = line.rstrip("\n").split("=", 1)
                    info[k] = v
    return info


def build_parser():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", default=cache_path("dlf-train", "default", "latest.pt"))
    p.add_argument("--out", default="models/deeplidarflow-default.safetensors")
    p.add_argument("--card", default=SHIPPED_CARD)
    p.add_argument("--val_root", default=cache_path("dlf-synth", "validation"))
    p.add_argument("--test_root", default=cache_path("dlf-synth", "test"))
    p.add_argument("--generator_info", default=cache_path("dlf-synth", "GENERATOR.txt"))
    p.add_argument("--eval_count", type=int, default=20)
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--notes", default="", help="extra text for the model card")
    p.add_argument("--log_csv", default=None,
                   help="the last stage's log.csv (default: beside the checkpoint)")
    p.add_argument("--curve", default=None,
                   help="PNG of validation SF-EPE over training time ('' = none; default: "
                        f"{SHIPPED_CURVE} for the shipped card {SHIPPED_CARD}, else"
                        " training-curve.png beside --card)")
    return p


SHIPPED_CARD = "models/MODEL_CARD.md"
SHIPPED_CURVE = "benchmarks/results/training-curve.png"


def curve_path(args):
    """Where the curve goes: --curve when given, the repository's plot for the shipped card,
    else beside the card (exporting a candidate elsewhere leaves the repository alone)."""
    if args.curve is not None:
        return args.curve
    if os.path.normpath(args.card) == os.path.normpath(SHIPPED_CARD):
        return SHIPPED_CURVE
    return os.path.join(os.path.dirname(args.card), "training-curve.png")


def load_run(path):
    """(checkpoint, its training options as a Config.to_dict dict). Raises ValueError for a
    checkpoint whose options this trainer does not have (Config.from_dict)."""
    ck = trainer.load_checkpoint(path)
    return ck, trainer.Config.from_dict(ck["config"], source=path).to_dict()


def make_provenance(ck, cfg, gen, log_csv):
    """The dlf.provenance record of the exported weights: this stage's training (options,
    option history, data, hardware, validation curve up to the exported step), the record of
    the weights it started from (earlier_training) and the totals over all stages."""
    st = ck["state"]
    init = st.get("init")
    provenance = {
        "trainer": "network/training/train.py (PyTorch, "
                   + (f"initialised from {init['path']})" if init else "from scratch)"),
        "data": "synthetic KITTI-layout frames from dlf-synth (synth/), train split seeds"
                " 1000000+i, validation 2000000+i",
        "generator_commit": gen.get("generator_commit", "unknown"),
        "train_frames": st.get("train_frames", "unknown"),
        "iterations": st["step"], "batch": cfg["batch"], "crop": cfg["crop"],
        "loss": cfg["loss"], "wall_time_s": round(st["elapsed_s"], 1),
        "profile": gen.get("profile", "unknown"), "options": non_default_options(cfg),
        "hardware": st.get("hardware", []), "seed": cfg["seed"],
        "option_history": option_history(st),
        "exported": datetime.datetime.utcnow().strftime("%Y-%m-%dT%H:%M:%SZ"),
    }
    if init:
        provenance["earlier_training"] = init["provenance"]
    # This stage's validation curve up to the exported step (later rows are not part of it).
    provenance["validation_curve"] = compact_curve(
        [r for r in read_log(log_csv) if r["step"] <= st["step"]])
    stages = training_stages(provenance)
    provenance["total_iterations"] = sum(x["iterations"] for x in stages)
    provenance["total_wall_time_s"] = round(sum(x["wall_time_s"] for x in stages), 1)
    return provenance, stages


def evaluate_splits(net, args, cfg):
    """Metric rows (label, LiDAR points, metrics) of the network on the validation and test
    splits, and of baseline (a) on the test split. A split folder without frames
    (prepare_data.sh --test 0 creates an empty one) is skipped."""
    rows, base_rows, pts = [], [], (1000, 5000)

    def has_frames(root):
        return os.path.isdir(os.path.join(root, "image_2"))

    if has_frames(args.val_root):
        n, res, _ = evaluate(net, data.KittiLayoutDataset(args.val_root), args.eval_count, pts,
                             cfg["val_seed"])
        rows += [(f"validation ({n} frames)", k, res[k]) for k in pts]
    if has_frames(args.test_root):
        n, res, bres = evaluate(net, data.KittiLayoutDataset(args.test_root), args.eval_count,
                                pts, 11, baseline=True)
        rows += [(f"test ({n} frames)", k, res[k]) for k in pts]
        base_rows += [(f"test ({n} frames), baseline (a)", k, bres[k]) for k in pts]
    return rows + base_rows


def stage_lines(stages):
    """The card's numbered list of training stages."""
    return "\n".join(
        f"  {i + 1}. {x['iterations']} iterations, loss `{x.get('loss', '?')}`, "
        + shapes_text(x["record"].get("option_history", []), x.get("batch", "?"),
                      x.get("crop") or ["?", "?"]) + ","
        f" {x['wall_time_s']:.0f} s ({x['wall_time_s'] / 3600:.2f} h) wall;"
        f" {'; '.join(x.get('hardware', [])) or 'hardware unknown'}; data: {x['train_frames']}"
        f" train frames of dlf-synth {x['generator_commit']}"
        + (f", profile {x['profile']}" if x.get("profile") else "")
        for i, x in enumerate(stages))


def training_state_text(ck, cfg, provenance, net):
    """The card's "Training state" list."""
    st = ck["state"]
    init = st.get("init")
    options = provenance["option_history"]
    lr_schedule = ", then ".join(f"{lr:g} from step {step}"
                                 for step, lr in st.get("lr_history", [])) or f"{cfg['lr']:g}"
    widths = Widths.from_json(ck["widths"])
    preset = next((k for k, v in trainer.WIDTH_PRESETS.items() if v == widths), "custom")
    pretrain_text = ""
    if cfg["pretrain_matching_steps"]:
        pretrain_text = (f"; the first {cfg['pretrain_matching_steps']} iterations are the"
                         f" matching pre-training (network/training/README.md) at lr"
                         f" {cfg['pretrain_lr']:g}, the rest flow training")
    option_text = ""
    if options:
        option_text = ("\n- Options by step (train.py flags; later entries list what a resumed"
                       " run changed): " + option_history_text(options) + ".")
    average_text = ""
    if ck.get("ema") is not None:
        average_text = (f"- Weights: the exponential moving average of the training weights"
                        f" (`--ema_decay {cfg['ema_decay']:g}`, {ck.get('ema_updates', '?')}"
                        f" updates), not those of the last step.\n")
    return f"""- Widths: `{preset}` = `{widths.to_json()}` ({model_lib.count_parameters(net)} parameters).
- Last stage{' (from ' + init['path'] + ')' if init else ''}: iterations {st['step']} ({shapes_text(options, cfg['batch'], cfg['crop'])}),
  loss `{cfg['loss']}` (section {'5.1' if cfg['loss'] == 'multiscale' else '5.2'}), Adam lr {lr_schedule}, coupled weight decay
  {cfg['weight_decay']} on kernels, seed {cfg['seed']}.
- Options of the last run (train.py flags that differ from its defaults):
  `{provenance['options'] or '(none)'}`{pretrain_text}{option_text}
{average_text}- Wall time of the last stage: {st['elapsed_s']:.0f} s ({st['elapsed_s'] / 3600.0:.2f} h) over {st.get('runs', 1)} run(s).
- Hardware: {'; '.join(st.get('hardware', [])) or 'unknown'}.
- LiDAR during training: density log-uniform in [{cfg['density_min'] * 100:.1f} %,
  {cfg['density_max'] * 100:.0f} %] of the pixels, uniform or scan-line pattern (p =
  {cfg['scan_probability']}), relative depth noise up to {cfg['noise_sigma_max']}, outliers up to
  {cfg['outlier_max']}; photometric augmentation mode `{cfg['aug']}`."""


def card_text(args, ck, cfg, provenance, stages, net, metric_rows, points, curve_note, gen):
    """The model card (markdown)."""
    st = ck["state"]
    total_wall_s = provenance["total_wall_time_s"]
    curve_md = curve_table(points) if points else "(no validation curve recorded)"
    return f"""# Model card: {os.path.basename(args.out)}

DeepLiDARFlow (reference-network.md) trained from scratch with `network/training/train.py` on
synthetic data only, in {len(stages)} stage(s) ({provenance['total_iterations']} iterations,
{total_wall_s:.0f} s = {total_wall_s / 3600:.2f} h of training wall time in all):
{stage_lines(stages)}

Exported by `network/training/export.py` on {provenance['exported']} as
float16 safetensors (network/FORMAT.md; readers convert to float32), KITTI preprocessing
constants, input rule resize64.

## Training state
{training_state_text(ck, cfg, provenance, net)}

## Data
- Generator: `dlf-synth` (synth/), profile {gen.get('profile', 'unknown')}, commit
  {gen.get('generator_commit', 'unknown')}{' (' + gen['generator_commit_source'] + ')' if gen.get('generator_commit_source') else ''}, default
  options (1242x375, KITTI intrinsics). Splits by seed: train 1000000 + i
  (i < {st.get('train_frames', 'unknown')} used so far), validation 2000000 + i, test
  3000000 + i.
- Frame-t+1 LiDAR input sampled from disp_dense_1 (dense t+1 disparity in its own view).

## Metrics (exported fp16 weights)
Per-frame averages of section 7 over the first frames of each split, full resolution, LiDAR =
exactly N uniform points per frame (fixed seeds, no noise). Baseline (a): u = v = 0, d0 = d1 =
the nearest-neighbour-filled LiDAR at t. The conventional baseline (b) runs in the C++
pipeline (`dlf-eval-tables`), not in this script.

{table(metric_rows)}

## Validation curve (all stages)
Validation during training (trainer: first {cfg['val_count']} validation frames of the last stage, exactly N uniform points,
seed {cfg['val_seed']}), up to each stage's exported step; wall time counted from the
first stage's start{curve_note}.

{curve_md}

{args.notes}
"""


def main(argv=None):
    args = build_parser().parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    try:
        ck, cfg = load_run(args.checkpoint)
    except (ValueError, OSError) as e:
        print(f"export.py: {e}", file=sys.stderr)
        return 2
    gen = read_generator_info(args.generator_info)
    log_csv = args.log_csv or os.path.join(os.path.dirname(os.path.abspath(args.checkpoint)),
                                           "log.csv")
    provenance, stages = make_provenance(ck, cfg, gen, log_csv)
    points = combined_curve(stages)

    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    export_fp16(ck, args.out, provenance)
    net, _ = DeepLiDARFlow.from_safetensors(args.out)  # evaluate what ships (fp16-rounded)
    net.eval()
    print(f"export.py: wrote {args.out} ({os.path.getsize(args.out) / 1e6:.2f} MB,"
          f" {model_lib.count_parameters(net)} parameters)", flush=True)

    t0 = time.time()
    metric_rows = evaluate_splits(net, args, cfg)
    print(f"export.py: evaluation took {time.time() - t0:.0f} s", flush=True)
    print(table(metric_rows), flush=True)

    curve_note = ""
    curve = curve_path(args)
    if points and curve:
        write_curve(points, curve, [t / 3600.0 for t in stage_starts_s(stages)[1:]],
                    cfg["val_count"])
        curve_note = f" (plot: `{curve}`, grey lines = stage starts)"
    missing = [str(k) for k, s in enumerate(stages, start=1) if not s["record"].get("validation_curve")]
    if missing:
        curve_note += f"; no curve recorded for stage(s) {', '.join(missing)}"
    trainer.write_atomic_text(args.card, card_text(args, ck, cfg, provenance, stages, net,
                                                   metric_rows, points, curve_note, gen))
    print(f"export.py: wrote {args.card}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
