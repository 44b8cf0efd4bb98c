#!/usr/bin/python3
"""PyTorch peer of dlf-bench-network: times the same graph (network/training/dlf_torch) on CPU.

  network_torch_peer.py --threads N --runs R --height H --width W [--weights FILE]

Prints one line "RUN <seconds>" per timed forward pass (after one warm-up pass). The model and
its parameters are converted to channels_last; torch.set_num_threads(N). Run it with the
environment of shared/design/BENCHMARKING.md (dlf-bench-network sets it).
"""
import argparse
import os
import sys
import time

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "network", "training"))
from dlf_torch.model import DeepLiDARFlow  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--height", type=int, default=384)
    ap.add_argument("--width", type=int, default=1216)
    ap.add_argument("--weights", default="")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    if a.weights:
        model, _ = DeepLiDARFlow.from_safetensors(a.weights)
    else:
        model = DeepLiDARFlow()
    model = model.eval().to(memory_format=torch.channels_last)
    x = torch.rand(1, 2, a.height, a.width, 4) - 0.4
    mask = torch.rand(1, 2, a.height, a.width) < 0.05
    x[..., 3] = torch.where(mask, x[..., 3], torch.zeros_like(x[..., 3]))
    with torch.no_grad():
        model(x)
        for _ in range(a.runs):
            t0 = time.perf_counter()
            model(x)
            print(f"RUN {time.perf_counter() - t0:.6f}", flush=True)


if __name__ == "__main__":
    main()
