#!/usr/bin/python3
"""Train DeepLiDARFlow (PyTorch; CPU by default, CUDA when present with --device auto).

Examples (run from the repository root with Debian's /usr/bin/python3):
  network/training/prepare_data.sh            # synthetic train/validation sets in /work/cache
  /usr/bin/python3 network/training/train.py --run_dir /work/cache/dlf-train/light \\
      --widths light --crop 256x512 --max_minutes 60 --threads 1
Running the same command again resumes from RUN_DIR/latest.pt (the stored training options
are used; pass --override_config to replace them with the command line's).

Data (--data):
  kitti-layout  every frame of a KITTI-2015-layout folder (the synthetic generator's output);
                --train_root / --val_root (defaults: /work/cache/dlf-synth/train, .../validation)
  kitti2015     the KITTI 2015 'training' folder with the authors' split: 180 training frames,
                the 20 test frames for validation (both roots point at the same folder); the
                frame-t+1 input needs the authors' disp_occ_1_transformedOnSecFrame/ folder
  ft3d          FlyingThings3D original layout (dlf_torch/data.py, Ft3dDataset), TRAIN minus
                the last 50 scenes per letter for training, those 50 for validation
Outputs in RUN_DIR: latest.pt (every --ckpt_minutes and at exit, atomic), best.pt (lowest
validation SF at 5000 points), log.csv (one row per epoch of --epoch_steps steps).
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import torch  # noqa: E402

from dlf_torch import data, trainer  # noqa: E402

CACHE = os.environ.get("DLF_CACHE", "/work/cache")


def build_parser():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", default="kitti-layout", choices=["kitti-layout", "kitti2015", "ft3d"])
    p.add_argument("--train_root", default=os.path.join(CACHE, "dlf-synth", "train"))
    p.add_argument("--val_root", default=os.path.join(CACHE, "dlf-synth", "validation"))
    p.add_argument("--run_dir", default=os.path.join(CACHE, "dlf-train", "default"))
    p.add_argument("--widths", default="light",
                   help="preset (authors, light, tiny) or a dlf.widths JSON object")
    p.add_argument("--crop", default="256x512", help="training crop HxW, multiples of 64")
    p.add_argument("--batch", type=int, default=2)
    p.add_argument("--loss", default=None, choices=["multiscale", "robust"],
                   help="default: multiscale (5.1) for kitti-layout/ft3d, robust (5.2) for"
                        " kitti2015")
    p.add_argument("--lr", type=float, default=1e-4)
    p.add_argument("--weight_decay", type=float, default=1e-4, help="kernels only (coupled)")
    p.add_argument("--aug", default="image", choices=["image", "faithful", "none"],
                   help="photometric augmentation before mean subtraction (image), after it"
                        " as the authors (faithful), or off")
    p.add_argument("--scan_probability", type=float, default=0.5)
    p.add_argument("--noise_sigma_max", type=float, default=0.005,
                   help="relative depth noise sigma drawn in [0, this]")
    p.add_argument("--outlier_max", type=float, default=0.005)
    p.add_argument("--density_min", type=float, default=0.002)
    p.add_argument("--density_max", type=float, default=0.2)
    p.add_argument("--epoch_steps", type=int, default=200, help="steps per epoch (CSV row)")
    p.add_argument("--val_count", type=int, default=20, help="validation frames (first N)")
    p.add_argument("--val_seed", type=int, default=7)
    p.add_argument("--ckpt_minutes", type=float, default=10.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--cv_step_gain", type=float, default=1.0,
                   help="multiply the Adam step of the estimators' cost-volume kernel slices"
                        " by this (81 = train as if the cost volume had PWC-Net's scale;"
                        " dlf_torch/trainer.py train_step)")
    p.add_argument("--cv_init_scale", type=float, default=1.0,
                   help="multiply the estimators' cost-volume kernel slices by this once, when"
                        " a run starts (not on resume)")
    p.add_argument("--match_weight", type=float, default=0.0,
                   help="weight of the auxiliary matching loss on the cost volume's inputs"
                        " (dlf_torch/losses.py matching_loss; 0 = off, the paper's losses only)")
    p.add_argument("--match_temperature", type=float, default=1.0,
                   help="softmax temperature of the matching loss (scales mean_c(F1 * F2w))")
    p.add_argument("--lidar_dropout", type=float, default=0.0,
                   help="probability that a training sample's LiDAR input (both frames) is"
                        " zeroed, during the first --lidar_dropout_steps steps (a warm-up in"
                        " which the matched features come from the images)")
    p.add_argument("--lidar_dropout_steps", type=int, default=0,
                   help="total step up to which --lidar_dropout applies")
    p.add_argument("--match_cosine", action="store_true",
                   help="matching loss on the cosine of centred, unit-length features"
                        " (losses.centred_unit) instead of mean_c(F1 * F2w)")
    p.add_argument("--match_norm_weight", type=float, default=0.0,
                   help="weight of losses.feature_norm_loss: holds mean_c(F^2) of the cost"
                        " volume's inputs at 1 (0 = off)")
    p.add_argument("--val_no_lidar", action="store_true",
                   help="validate with the LiDAR input zeroed (what the images alone give)")
    p.add_argument("--max_minutes", type=float, default=None, help="stop this run after")
    p.add_argument("--max_steps", type=int, default=None, help="stop at this total step")
    p.add_argument("--device", default="auto", help="auto (CUDA when present), cpu, cuda[:k]")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    p.add_argument("--init_scheme", default="spec", choices=["spec", "lsuv"],
                   help="from scratch: the authors' initialisation, or it followed by a"
                        " layer-sequential unit-variance rescaling on the first batch")
    p.add_argument("--flow_head_init", default="spec", choices=["spec", "identity"],
                   help="from scratch: the spec's random flow outputs, or zero flow at every"
                        " level with bilinear flow upsampling (every warp starts at identity)")
    p.add_argument("--freeze_up_flow", action="store_true",
                   help="keep every deconv_up_flow as it starts (with --flow_head_init identity:"
                        " bilinear upsampling, so each warp follows the coarser flow exactly)")
    p.add_argument("--affine_pairs", type=float, default=0.0,
                   help="share of training samples whose frame t+1 is a random affine warp of"
                        " frame t (dlf_torch/pairs.py): flow that context cannot predict")
    p.add_argument("--affine_shift_px", type=float, default=12.0,
                   help="largest translation per axis of an affine pair (pixels)")
    p.add_argument("--pretrain_matching_steps", type=int, default=0,
                   help="first N steps: train only the guidance features, with the matching"
                        " loss of the unwarped cost volumes (--match_temperature, --match_cosine)")
    p.add_argument("--match_unwarped_weight", type=float, default=0.0,
                   help="weight of the pre-training's matching loss (unwarped cost volumes) kept"
                        " beside the flow loss after --pretrain_matching_steps")
    p.add_argument("--pretrain_lr", type=float, default=1e-3,
                   help="learning rate of the --pretrain_matching_steps steps")
    p.add_argument("--init", default=None, help="start from a weights .safetensors")
    p.add_argument("--override_config", action="store_true",
                   help="on resume, use the command line's options instead of the stored ones")
    return p


CONFIG_KEYS = ("widths", "crop", "batch", "loss", "lr", "weight_decay", "seed", "aug",
               "scan_probability", "noise_sigma_max", "outlier_max", "density_min",
               "density_max", "epoch_steps", "val_count", "val_seed", "ckpt_minutes",
               "cv_step_gain", "cv_init_scale", "match_weight", "match_temperature",
               "lidar_dropout", "lidar_dropout_steps", "val_no_lidar", "match_cosine",
               "match_norm_weight", "init_scheme", "affine_pairs", "affine_shift_px",
               "pretrain_matching_steps", "pretrain_lr", "match_unwarped_weight",
               "flow_head_init", "freeze_up_flow")


def main(argv=None):
    args = build_parser().parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    device = trainer.pick_device(args.device)
    loss = args.loss or ("robust" if args.data == "kitti2015" else "multiscale")
    try:
        opts = {k: getattr(args, k) for k in CONFIG_KEYS if k != "loss"}
        opts["crop"] = trainer.parse_crop(args.crop)
        trainer.parse_widths(args.widths)
        cfg = trainer.Config(loss=loss, **opts)
        latest = os.path.join(args.run_dir, "latest.pt")
        if os.path.exists(latest) and not args.override_config:
            stored = trainer.load_checkpoint(latest)["config"]
            stored["crop"] = tuple(stored["crop"])
            stored["val_points"] = tuple(stored["val_points"])
            cfg = trainer.Config(**stored)
        if args.data == "kitti-layout":
            train_set = data.KittiLayoutDataset(args.train_root)
            val_set = data.KittiLayoutDataset(args.val_root) if cfg.val_count else None
        elif args.data == "kitti2015":
            train_set = data.open_dataset("kitti2015", args.train_root, "train")
            val_set = data.open_dataset("kitti2015", args.val_root, "test")
        else:
            train_set = data.open_dataset("ft3d", args.train_root, "train")
            val_set = data.open_dataset("ft3d", args.val_root, "val")
    except (ValueError, OSError) as e:
        print(f"train.py: {e}", file=sys.stderr)
        return 2
    print(f"train.py: {len(train_set)} training frames ({args.train_root}),"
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
