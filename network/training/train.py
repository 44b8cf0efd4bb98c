#!/usr/bin/python3
"""Train DeepLiDARFlow (PyTorch; CPU by default, CUDA when present with --device auto).

Example (from the repository root, with Debian's /usr/bin/python3; network/training/README.md
gives the command that trained the shipped model):
  network/training/prepare_data.sh --train 200    # synthetic splits in $DLF_CACHE/dlf-synth
  /usr/bin/python3 network/training/train.py \\
      --run_dir ${DLF_CACHE:-/work/cache}/dlf-train/light --crop 192x384 --max_minutes 60
Running the same command again resumes from RUN_DIR/latest.pt (the stored training options
are used; pass --override_config to replace them with the command line's).

Data (--data):
  kitti-layout  every frame of a KITTI-2015-layout folder (the synthetic generator's output);
                --train_root / --val_root (defaults: $DLF_CACHE/dlf-synth/train, .../validation;
                $DLF_CACHE defaults to /work/cache)
  kitti2015     the KITTI 2015 'training' folder with the authors' split: 180 training frames,
                the 20 test frames for validation (both roots point at the same folder); the
                frame-t+1 input needs the authors' disp_occ_1_transformedOnSecFrame/ folder
  ft3d          FlyingThings3D original layout (dlf_torch/data.py, Ft3dDataset), TRAIN minus
                the last 50 scenes per letter for training, those 50 for validation
Outputs in RUN_DIR: latest.pt (every --ckpt_minutes and at exit, atomic), best.pt (lowest
validation SF at 5000 points), pretrained.pt (at the end of the matching pre-training),
log.csv (one row per epoch of --epoch_steps steps).

The training options (every group but the first) are the fields of dlf_torch.trainer.Config;
their flags, defaults and help are generated from it.
"""

import argparse
import dataclasses
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import torch  # noqa: E402

from dlf_torch import data, trainer  # noqa: E402
from dlf_torch.paths import cache_path  # noqa: E402


def _add_run_options(p):
    """Options of this invocation only (not stored in the checkpoint)."""
    g = p.add_argument_group("data and run (not stored in the checkpoint)")
    g.add_argument("--data", default="kitti-layout", choices=["kitti-layout", "kitti2015", "ft3d"])
    g.add_argument("--train_root", action="append", default=None,
                   help="training set folder; give it more than once to train on the frames of"
                        " all of them (default: $DLF_CACHE/dlf-synth/train)")
    g.add_argument("--val_root", default=cache_path("dlf-synth", "validation"))
    g.add_argument("--run_dir", default=cache_path("dlf-train", "default"))
    g.add_argument("--init", default=None, help="start a new run from a weights .safetensors")
    g.add_argument("--override_config", action="store_true",
                   help="on resume, use the command line's training options instead of the"
                        " stored ones (give all of them: unlisted ones take their defaults)")
    g.add_argument("--max_minutes", type=float, default=None, help="stop this invocation after")
    g.add_argument("--max_steps", type=int, default=None, help="stop at this total step")
    g.add_argument("--device", default="auto", help="auto (CUDA when present), cpu, cuda[:k]")
    g.add_argument("--threads", type=int, default=None, help="torch CPU threads")


def _default_text(value):
    if isinstance(value, tuple):
        return "x".join(str(v) for v in value)
    return str(value)


def _add_config_options(p):
    """One flag per trainer.Config field: same name, default, help and allowed values."""
    groups = {name: p.add_argument_group(name) for name in trainer.OPTION_GROUPS}
    for f in dataclasses.fields(trainer.Config):
        meta, flag = f.metadata, "--" + f.name
        g = groups[meta["group"]]
        if f.type is bool:
            if f.default:
                raise AssertionError(f"{f.name}: an on/off flag must default to off")
            g.add_argument(flag, action="store_true", default=False, help=meta["help"])
            continue
        g.add_argument(flag, type=meta["parse"] or f.type, default=f.default,
                       choices=meta["choices"],
                       help=f"{meta['help']} (default: {_default_text(f.default)})")


def build_parser():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_run_options(p)
    _add_config_options(p)
    return p


def parse_args(argv=None):
    """Parsed command line; with --data kitti2015 the default loss is robust (section 5.2)."""
    p = build_parser()
    known, _ = p.parse_known_args(argv)
    if known.data == "kitti2015":
        p.set_defaults(loss="robust")
    return p.parse_args(argv)


def config_from_args(args):
    """The trainer.Config of the command line's training options."""
    return trainer.Config(**{f.name: getattr(args, f.name)
                             for f in dataclasses.fields(trainer.Config)})


def run_config(args):
    """The options the run trains with: those stored in RUN_DIR/latest.pt when it exists
    (unless --override_config), else the command line's."""
    latest = os.path.join(args.run_dir, "latest.pt")
    if os.path.exists(latest) and not args.override_config:
        return trainer.Config.from_dict(trainer.load_checkpoint(latest)["config"], source=latest)
    return config_from_args(args)


def _one_root(roots):
    if len(roots) != 1:
        raise ValueError("--train_root more than once is only for --data kitti-layout")
    return roots[0]


def open_data(args, cfg):
    """(training set, validation set or None) of --data."""
    roots = args.train_root or [cache_path("dlf-synth", "train")]
    if args.data == "kitti-layout":
        parts = [data.KittiLayoutDataset(r) for r in roots]
        train_set = parts[0] if len(parts) == 1 else data.ConcatFrames(parts)
        val_set = data.KittiLayoutDataset(args.val_root) if cfg.val_count else None
    elif args.data == "kitti2015":
        train_set = data.open_dataset("kitti2015", _one_root(roots), "train")
        val_set = data.open_dataset("kitti2015", args.val_root, "test")
    else:
        train_set = data.open_dataset("ft3d", _one_root(roots), "train")
        val_set = data.open_dataset("ft3d", args.val_root, "val")
    return train_set, val_set


def main(argv=None):
    args = parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    device = trainer.pick_device(args.device)
    try:
        cfg = run_config(args)
        train_set, val_set = open_data(args, cfg)
    except (ValueError, OSError) as e:
        print(f"train.py: {e}", file=sys.stderr)
        return 2
    print(f"train.py: {len(train_set)} training frames ({getattr(train_set, 'root', '?')}),"
          f" {0 if val_set is None else min(len(val_set), cfg.val_count)} validation frames,"
          f" device {device}, {torch.get_num_threads()} thread(s), widths {cfg.widths},"
          f" crop {cfg.crop[0]}x{cfg.crop[1]}, batch {cfg.batch}, loss {cfg.loss},"
          f" aug {cfg.aug}", flush=True)
    state = trainer.run(cfg, train_set, val_set, args.run_dir, device,
                        max_minutes=args.max_minutes, max_steps=args.max_steps,
                        init_weights=args.init, log=lambda m: print(m, flush=True))
    print(trainer.describe(state, cfg, device), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
