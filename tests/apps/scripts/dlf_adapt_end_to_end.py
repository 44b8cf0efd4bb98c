#!/usr/bin/python3
"""dlf-adapt end to end through the build tree's launcher: generated frames (dlf-synth, small),
the shipped model adapted for one step per pair, the adapted file run by dlf-batch (the C++
network reads it), its card written, and the input model never touched (--out naming it is
refused). Prints SKIPPED when /usr/bin/python3 lacks torch.

  dlf_adapt_end_to_end.py BIN_DIR MODEL
"""
import hashlib
import os
import subprocess
import sys
import tempfile


def sha(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def run(cmd, expect=0):
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    if r.returncode != expect:
        print(f"FAILED: {' '.join(cmd)} exited {r.returncode} (expected {expect})\n{r.stdout}"
              f"\n{r.stderr}")
        sys.exit(1)
    return r


def main():
    bindir, model = sys.argv[1], sys.argv[2]
    if subprocess.run(["/usr/bin/python3", "-c", "import torch, cv2"]).returncode != 0:
        print("SKIPPED: /usr/bin/python3 lacks torch or cv2")
        return 0
    before = sha(model)
    with tempfile.TemporaryDirectory() as d:
        root, out = os.path.join(d, "frames"), os.path.join(d, "adapted.safetensors")
        run([f"{bindir}/dlf-synth", "--out", root, "--count", "2", "--width", "320",
             "--height", "128"])
        r = run([f"{bindir}/dlf-adapt", "--root", root, "--model", model, "--out", out,
                 "--steps_per_frame", "1", "--progress", "off"])
        card = os.path.join(d, "adapted.md")
        if not (os.path.isfile(out) and os.path.isfile(card)):
            print(f"FAILED: dlf-adapt wrote no weights or card\n{r.stderr}")
            return 1
        text = open(card, encoding="utf-8").read()
        if "Frames: 000000, 000001." not in text or "Steps: 2 (1 per frame pair" not in text:
            print(f"FAILED: the card does not name the frames and steps:\n{text}")
            return 1
        r = run([f"{bindir}/dlf-batch", "--root", root, "--model", out, "--methods", "network",
                 "--out", os.path.join(d, "batch"), "--progress=false", "--pictures=false",
                 "--panel=false"])
        if not os.path.isfile(os.path.join(d, "batch", "metrics.json")):
            print(f"FAILED: dlf-batch wrote no metrics with the adapted model\n{r.stderr}")
            return 1
        r = run([f"{bindir}/dlf-adapt", "--root", root, "--model", model, "--out", model],
                expect=1)
        if "never overwritten" not in r.stderr:
            print(f"FAILED: --out naming the input model was not refused clearly:\n{r.stderr}")
            return 1
    if sha(model) != before:
        print("FAILED: the input model changed")
        return 1
    print("dlf_adapt_end_to_end: passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
