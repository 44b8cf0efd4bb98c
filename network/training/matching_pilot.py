#!/usr/bin/env python3
"""Matching pilot: does a loss make the guidance features match? Trains only the guidance
network of a fresh light-widths model (spec initialisation + LSUV) with the matching loss of
the UNWARPED cost volumes (trainer.pretrain_matching_step's loss: cosine, temperature T) and
prints, every 50 steps, the share of pixels whose cost volume peaks at the true displacement
(argmax = truth %, per decoder level 6..2) on the training batch and on 3 fixed validation
batches (192x384 crops, batch 2, LiDAR present), i.e. diagnose.argmax_accuracy without the
network's warps, so that it measures the features alone.

    matching_pilot.py overfit|train STEPS TEMPERATURE LR LIDAR_DROPOUT [TRAIN_ROOT VAL_ROOT]
    matching_pilot.py eval CHECKPOINT.pt ...     (the same measurement of trained weights)

overfit: the same batch every step (the signal exists at all); train: the training stream;
eval: prints the validation accuracy of each checkpoint (train.py's latest.pt, pretrained.pt).
Session 11: `train 250 10 1e-3 0.5` took the validation accuracy at levels 5 / 4 / 3 / 2 from
5.1 / 5.9 / 1.5 / 1.6 % to 40.7 / 38.2 / 29.7 / 15.6 % (network/training/README.md)."""

import os
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from dlf_torch import data, losses, ops, trainer  # noqa: E402
from dlf_torch.model import DECODER_LEVELS, DeepLiDARFlow  # noqa: E402
import diagnose  # noqa: E402

CACHE = os.environ.get("DLF_CACHE", "/work/cache")


def validation_batches(val_root):
    val = data.KittiLayoutDataset(val_root)
    vcfg = trainer.Config(widths="light", crop=(192, 384), batch=2, seed=99, lidar_dropout=0.0)
    return [trainer.make_batch(val, vcfg, s) for s in range(3)]


def accuracy(model, batch):
    """argmax = truth % of the unwarped cost volume per decoder level, mean over the batch."""
    x, gt, valid, _ = batch
    with torch.no_grad():
        f1s, f2s = model.features(x)
    g, m = gt[..., :2].permute(0, 3, 1, 2), valid[:, None].float()
    out = {}
    for p, lv in enumerate(DECODER_LEVELS):
        hits = [diagnose.argmax_accuracy(ops.correlation(f1s[p][b:b + 1], f2s[p][b:b + 1])[0],
                                         g[b:b + 1], m[b:b + 1], lv)[1]
                for b in range(x.shape[0])]
        out[lv] = round(float(np.nanmean(hits)), 1)
    return out


def mean_accuracy(model, batches):
    r = [accuracy(model, b) for b in batches]
    return {lv: round(float(np.nanmean([x[lv] for x in r])), 1) for lv in DECODER_LEVELS}


def main(argv):
    if argv and argv[0] == "eval":
        torch.set_num_threads(1)
        batches = validation_batches(os.path.join(CACHE, "dlf-synth", "validation"))
        for path in argv[1:]:
            model = trainer.model_from_checkpoint(trainer.load_checkpoint(path)).float().eval()
            print(path, mean_accuracy(model, batches), flush=True)
        return 0
    mode, steps, temp, lr, drop = argv[0], int(argv[1]), float(argv[2]), float(argv[3]), float(argv[4])
    train_root = argv[5] if len(argv) > 5 else os.path.join(CACHE, "dlf-synth", "train")
    val_root = argv[6] if len(argv) > 6 else os.path.join(CACHE, "dlf-synth", "validation")
    torch.set_num_threads(1)
    cfg = trainer.Config(widths="light", crop=(192, 384), batch=2, lidar_dropout=drop,
                         lidar_dropout_steps=10 ** 9)
    train = data.KittiLayoutDataset(train_root)
    model = DeepLiDARFlow(trainer.parse_widths("light"))
    model.init_weights_(torch.Generator().manual_seed(0))
    model.lsuv_(trainer.make_batch(train, cfg, 0)[0])
    opt = torch.optim.Adam(model.parameters(), lr=lr)

    val_batches = validation_batches(val_root)
    fixed = trainer.make_batch(train, cfg, 0)
    print("init  batch", accuracy(model, fixed), "val", mean_accuracy(model, val_batches), flush=True)
    t0 = time.time()
    for step in range(1, steps + 1):
        batch = fixed if mode == "overfit" else trainer.make_batch(train, cfg, step)
        loss = trainer.pretrain_matching_step(model, opt, batch, trainer.Config(
            widths="light", crop=(192, 384), match_cosine=True, match_temperature=temp),
            torch.device("cpu"))
        if step % 50 == 0:
            print(step, f"{time.time() - t0:.0f}s loss {loss:.3f}", "batch", accuracy(model, batch),
                  "val", mean_accuracy(model, val_batches), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
