#!/usr/bin/python3
"""Writes a model card's real-frame section: the weights measured on real KITTI frames.

The model card of an exported model (export.py) reports synthetic splits only. This script
runs the C++ tools on the real validation set (the five KITTI 2012 frames of
../shared/data/kitti-2012-flow, never used for training) at each LiDAR density:

  dlf-kitti2012 --src SRC --out WORK/realN --points N      (LiDAR sampled from the ground truth)
  dlf-batch --root WORK/realN --methods network,network_refined --model MODEL

and writes, into the card's section "## Real frames (KITTI 2012)" (replaced when present,
appended otherwise), D1 / D2 / Fl / SF and SF-EPE of both methods, and the network's D1 at the
pixels of its own LiDAR input (does it honour its LiDAR: error > 3 px and > 5 % there).

  /usr/bin/python3 network/training/real_card.py --model models/deeplidarflow-default.safetensors \\
      --card models/MODEL_CARD.md [--src ../shared/data/kitti-2012-flow] [--build build]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from dlf_torch import data, metrics  # noqa: E402

SECTION = "## Real frames (KITTI 2012)"


def d1_at_lidar(estimate, lidar):
    """D1 % (error > 3 px and > 5 %) of `estimate` at the pixels where `lidar` > 0, and the
    number of those pixels. Both are disparity arrays of one shape, 0 or NaN = none."""
    if estimate.shape != lidar.shape:
        raise ValueError(f"estimate {estimate.shape} and LiDAR {lidar.shape} differ in shape")
    m = np.isfinite(lidar) & (lidar > 0)
    n = int(m.sum())
    if n == 0:
        return float("nan"), 0
    err = np.abs(np.nan_to_num(estimate[m], nan=0.0) - lidar[m])
    return 100.0 * float(metrics.outlier(err, lidar[m]).mean()), n


def replace_section(card, section_text):
    """`card` with its real-frame section replaced by `section_text` (which starts with the
    SECTION header), or with it appended when the card has none."""
    lines = card.split("\n")
    start = next((i for i, line in enumerate(lines) if line.strip() == SECTION), None)
    if start is None:
        return card.rstrip("\n") + "\n\n" + section_text.rstrip("\n") + "\n"
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")),
               len(lines))
    tail = "\n".join(lines[end:])
    out = "\n".join(lines[:start]) + "\n" + section_text.rstrip("\n") + "\n"
    return out + ("\n" + tail if tail else "")


def run(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(" ".join(cmd) + " failed:\n" + r.stderr[-2000:])
    return r.stdout


def measure(model, src, build, work, points):
    """Metrics of one density: {method: dense metrics}, plus the network's D1 at its LiDAR."""
    root = os.path.join(work, f"real{points}")
    out = os.path.join(work, f"out{points}")
    if not os.path.isdir(os.path.join(root, "lidar_0")):
        run([os.path.join(build, "bin", "dlf-kitti2012"), "--src", src, "--out", root,
             "--points", str(points)])
    run([os.path.join(build, "bin", "dlf-batch"), "--root", root, "--out", out, "--model", model,
         "--methods", "network,network_refined", "--progress=false", "--pictures=false",
         "--panel=false", "--calibration_check_frames=0"])
    with open(os.path.join(out, "metrics.json")) as f:
        table = json.load(f)
    ids = sorted(name[:-len("_10.png")] for name in os.listdir(os.path.join(root, "lidar_0"))
                 if name.endswith("_10.png"))
    bad = total = 0.0
    for i in ids:
        lidar = data.read_kitti_disparity(os.path.join(root, "lidar_0", f"{i}_10.png"))
        est = data.read_kitti_disparity(os.path.join(out, "network", "disp_0", f"{i}_10.png"))
        d1, n = d1_at_lidar(est, lidar)
        bad += d1 * n / 100.0
        total += n
    return table, (100.0 * bad / total if total else float("nan")), len(ids)


def section(model, rows, frames, src):
    text = [SECTION, "",
            f"The five real frames of `{os.path.basename(os.path.normpath(src))}` (grey images, "
            "LiDAR = N points sampled from the ground truth by dlf-kitti2012), never used for "
            f"training, {frames} frames; C++ pipeline (`dlf-batch --methods "
            "network,network_refined`), dense evaluation over all pixels with ground truth. "
            "\"D1 at LiDAR\": the network's d0 at the pixels of its own LiDAR input. Written by "
            f"`network/training/real_card.py` for `{os.path.basename(model)}`.", "",
            "| method | LiDAR points | D1 % | D2 % | Fl % | SF % | SF-EPE px | D1 at LiDAR % |",
            "|---|---|---|---|---|---|---|---|"]
    for points, table, lidar_d1 in rows:
        for method in ("network", "network_refined"):
            m = table[method]["dense"]
            extra = f"{lidar_d1:.2f}" if method == "network" else ""
            text.append(f"| {method.replace('_', ' + ')} | {points} | {m['D1']:.2f} | "
                        f"{m['D2']:.2f} | {m['Fl']:.2f} | {m['SF']:.2f} | {m['SF_EPE']:.3f} | "
                        f"{extra} |")
    return "\n".join(text) + "\n"


def main(argv=None):
    here = os.path.dirname(os.path.abspath(__file__))
    repo = os.path.normpath(os.path.join(here, "..", ".."))
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--model", required=True, help="weights file (.safetensors)")
    p.add_argument("--card", required=True, help="model card to update (Markdown)")
    p.add_argument("--src", default=os.path.join(repo, "..", "shared", "data", "kitti-2012-flow"),
                   help="KITTI 2012 flow folder (default ../shared/data/kitti-2012-flow)")
    p.add_argument("--build", default=os.path.join(repo, "build"), help="CMake build folder")
    p.add_argument("--points", default="5000,1000", help="LiDAR densities, comma-separated")
    p.add_argument("--work", default="", help="folder for the real sets and outputs (temporary)")
    a = p.parse_args(argv)
    for path, what in ((a.model, "--model"), (a.card, "--card")):
        if not os.path.isfile(path):
            sys.exit(f"real_card.py: error: {what} {path}: no such file")
    if not os.path.isdir(os.path.join(a.src, "image_0")):
        sys.exit(f"real_card.py: error: --src {a.src}: no image_0 folder (KITTI 2012 flow layout)")
    try:
        points = [int(x) for x in a.points.split(",") if x]
    except ValueError:
        sys.exit(f"real_card.py: error: --points {a.points}: need comma-separated integers")
    with tempfile.TemporaryDirectory() as tmp:
        work = a.work or tmp
        rows, frames = [], 0
        try:
            for n in points:
                table, lidar_d1, frames = measure(os.path.abspath(a.model), a.src, a.build,
                                                  work, n)
                rows.append((n, table, lidar_d1))
        except (RuntimeError, OSError, KeyError, ValueError) as e:
            sys.exit(f"real_card.py: error: {e}")
    with open(a.card) as f:
        card = f.read()
    text = section(a.model, rows, frames, a.src)
    with open(a.card, "w") as f:
        f.write(replace_section(card, text))
    sys.stdout.write(text)


if __name__ == "__main__":
    main()
