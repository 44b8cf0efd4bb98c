#!/usr/bin/env python3
"""Warp probe: does each decoder level's warp bring frame t+1's features closer to frame t's?
For weights given as a checkpoint (train.py's latest.pt / pretrained.pt) or as `init` /
`init_identity` (a fresh light-widths model: spec initialisation + LSUV on one training batch,
then, for init_identity, DeepLiDARFlow.init_flow_heads_identity_), prints per decoder level on
3 fixed validation batches (192x384 crops, batch 2, LiDAR present; matching_pilot.py's):

  in-window %   share of valid pixels whose residual displacement (true flow at the level's
                scale minus the network's warp) lies inside the cost volume's +-4 window
  argmax %      share of those whose cost volume (with the network's own warp) peaks at it
  |gt|          mean true displacement at the level's scale (level pixels): zero flow's error
  |gt - warp|   mean residual after the network's warp (level pixels); a warp that helps is
                below |gt|

    warp_probe.py init init_identity /work/cache/dlf-train/pilotK/latest.pt

Session 12 (network/training/README.md, "Warps that start at the identity")."""

import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from dlf_torch import data, losses, ops, trainer  # noqa: E402
from dlf_torch.model import DECODER_LEVELS, DeepLiDARFlow  # noqa: E402
import diagnose  # noqa: E402
import matching_pilot  # noqa: E402

CACHE = os.environ.get("DLF_CACHE", "/work/cache")


def fresh_model(identity):
    cfg = trainer.Config(widths="light", crop=(192, 384), batch=2, lidar_dropout=0.5,
                         lidar_dropout_steps=10 ** 9)
    train = data.KittiLayoutDataset(os.path.join(CACHE, "dlf-synth", "train"))
    model = DeepLiDARFlow(trainer.parse_widths("light"))
    model.init_weights_(torch.Generator().manual_seed(0))
    model.lsuv_(trainer.make_batch(train, cfg, 0)[0])
    return model.init_flow_heads_identity_() if identity else model


def probe(model, batches):
    """{level: (in-window %, argmax %, |gt|, |gt - warp|)}, means over the batches' samples."""
    rows = {lv: [] for lv in DECODER_LEVELS}
    for x, gt, valid, _ in batches:
        with torch.no_grad():
            out = model(x, keep_matching=True)
        g, m = gt[..., :2].permute(0, 3, 1, 2), valid[:, None].float()
        for p, lv in enumerate(DECODER_LEVELS):
            f1, f2w, disp = out.matching[p]
            for b in range(x.shape[0]):
                cv = ops.correlation(f1[b:b + 1], f2w[b:b + 1])[0]
                warp = None if disp is None else disp[b]
                inwin, acc = diagnose.argmax_accuracy(cv, g[b:b + 1], m[b:b + 1], lv, warp)
                size = (cv.shape[1], cv.shape[2])
                res0, ok = losses.level_residual(g[b:b + 1], m[b:b + 1], lv, size, None)
                resw = res0 if warp is None else losses.level_residual(
                    g[b:b + 1], m[b:b + 1], lv, size, warp[None])[0]
                ok = ok[0]
                rows[lv].append((inwin, acc, res0[0].norm(dim=0)[ok].mean().item(),
                                 resw[0].norm(dim=0)[ok].mean().item()))
    return {lv: tuple(round(float(np.nanmean([r[i] for r in rows[lv]])), 2) for i in range(4))
            for lv in DECODER_LEVELS}


def main(argv):
    torch.set_num_threads(int(os.environ.get("DLF_THREADS", "2")))
    batches = matching_pilot.validation_batches(os.path.join(CACHE, "dlf-synth", "validation"))
    for arg in argv:
        if arg in ("init", "init_identity"):
            model = fresh_model(arg == "init_identity")
        else:
            model = trainer.model_from_checkpoint(trainer.load_checkpoint(arg)).float()
        print(arg, "level: (in-window %, argmax %, |gt| px, |gt - warp| px)")
        for lv, r in probe(model.eval(), batches).items():
            print(f"  {lv}: {r}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
