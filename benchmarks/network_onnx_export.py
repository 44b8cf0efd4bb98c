#!/usr/bin/python3
"""Exports the DeepLiDARFlow graph (network/training/dlf_torch) to ONNX for the ONNX Runtime peer
of dlf-bench-network (benchmarks/network_onnxruntime_peer.js, docs/benchmarking-onnxruntime.md).

  network_onnx_export.py --out DIR/dlf.onnx --height H --width W [--weights FILE] [--plain]

Writes, next to OUT (stem = OUT without ".onnx"):
  OUT             the graph at a fixed input [1, 2, H, W, 4], opset 17, weights inside;
  stem.input.f32  one input (raw little-endian float32, built as network_torch_peer.py does);
  stem.ref.f32    the plain PyTorch model's outputs for it, concatenated in output order;
  stem.json       input and output names and shapes, for the peer's parity check (--check).
Without --weights the parameters are uniform in [-0.05, 0.05] (seed 1), the authors' widths, as
in network_torch_peer.py. The reference output always comes from the untouched model.

Two operators of dlf_torch.ops do not export and are swapped here (by monkeypatching, in this
process only; the model file and dlf_torch's defaults are not touched): the correlation
autograd.Function becomes its pad + 81 slices + mean formulation (ops.cost_volume_planes
stacked), and repeat_interleave upsampling becomes nearest F.interpolate. Unless --plain, the
graph rewrites of the PyTorch peer are swapped in too (symmetric-padding convolutions, the
deconvolutions as one 3x3 convolution + pixel_shuffle, the batched confidence convolution, the
argmax max-pool, the row-gather warp): they made ONNX Runtime faster as well (0.46 s vs 0.70 s at
2 threads, 384x1216). On top of them (unless --torch_rewrites_only) two rewrites for ONNX
Runtime itself, found with its profiler: the confidence max-pool as four strided slices and
strict comparisons (MaxPool with indices + GatherElements was its slowest small op), and the
cost volume per row shift as one product and a grouped 1x1 convolution (81 ReduceMean nodes
per level were a fifth of its time). torch 1.13's exporter writes the protobuf itself: the onnx
Python package is not needed.
"""
import argparse
import json
import os
import sys
import warnings

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import network_torch_peer as peer  # noqa: E402  (also puts dlf_torch on the path)
from dlf_torch import ops  # noqa: E402

OUTPUT_NAMES = ["flow6", "flow5", "flow4", "flow3", "flow2_refined", "flow2"]


def _correlation_planes(f1, f2w, search_range=ops.COST_VOLUME_RANGE):
    return torch.stack(ops.cost_volume_planes(f1, f2w, search_range), dim=1)


def _upsample_nearest2x(x):
    return F.interpolate(x, scale_factor=2.0, mode="nearest")


def _cost_volume(f1, f2w, search_range=ops.COST_VOLUME_RANGE):
    # The planes stacked along channels (NCHW): no transpose in the ONNX graph.
    return F.leaky_relu(_correlation_planes(f1, f2w, search_range), ops.LRELU_SLOPE)


def _cost_volume_ort(f1, f2w, search_range=ops.COST_VOLUME_RANGE):
    # For ONNX Runtime: per row shift dy, the 9 column shifts of f2w side by side in channels,
    # multiplied by f1 repeated 9 times, and the channel means as one grouped 1x1 convolution
    # (weights 1 / (C n), n = 81: the reference's double normalisation): 9 Concat + Mul + Conv
    # per level instead of 81 Slice + Mul + ReduceMean + Div + Unsqueeze. The same products,
    # summed in another order. About 12 % faster than the peer's form at 192x640 (2 threads).
    r = search_range
    k = 2 * r + 1
    c, h, w = f1.shape[1], f1.shape[2], f1.shape[3]
    padded = F.pad(f2w, (r, r, r, r))
    f1k = f1.repeat(1, k, 1, 1)
    weight = torch.full((k, c, 1, 1), 1.0 / (c * k * k), dtype=f1.dtype)
    rows = []
    for dy in range(k):
        band = padded[:, :, dy:dy + h, :]
        shifted = torch.cat([band[:, :, :, dx:dx + w] for dx in range(k)], dim=1)
        rows.append(F.conv2d(f1k * shifted, weight, groups=k))
    return F.leaky_relu(torch.cat(rows, dim=1), ops.LRELU_SLOPE)


def _max_pool_normalized_ort(x, conf):
    # For ONNX Runtime: the 2x2 windows as four strided slices, the first maximum in TL, TR,
    # BL, BR order kept by strict comparisons (the rule of ops.max_pool_normalized), elementwise
    # instead of MaxPool with indices + GatherElements.
    h2, w2 = conf.shape[2] // 2, conf.shape[3] // 2
    conf = conf[:, :, :2 * h2, :2 * w2]
    x = x[:, :, :2 * h2, :2 * w2]
    best_c, best_x = conf[:, :, 0::2, 0::2], x[:, :, 0::2, 0::2]
    for oy, ox in ((0, 1), (1, 0), (1, 1)):
        cc, xx = conf[:, :, oy::2, ox::2], x[:, :, oy::2, ox::2]
        take = cc > best_c
        best_c = torch.where(take, cc, best_c)
        best_x = torch.where(take, xx, best_x)
    return best_x, best_c


def use_export_ops(fast, ort=True):
    peer.use_fast_ops(fast)  # the peer's rewrites, or the originals back
    ops.correlation = _correlation_planes
    ops.upsample_nearest2x = _upsample_nearest2x
    if fast:
        ops.cost_volume = _cost_volume
    if fast and ort:
        ops.cost_volume = _cost_volume_ort
        ops.max_pool_normalized = _max_pool_normalized_ort


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True, help="the .onnx file to write")
    ap.add_argument("--height", type=int, default=384)
    ap.add_argument("--width", type=int, default=1216)
    ap.add_argument("--weights", default="")
    ap.add_argument("--plain", action="store_true",
                    help="only the two export swaps, not the PyTorch peer's rewrites")
    ap.add_argument("--torch_rewrites_only", action="store_true",
                    help="the PyTorch peer's rewrites without the ONNX Runtime ones")
    ap.add_argument("--opset", type=int, default=17)
    a = ap.parse_args()
    if not a.out.endswith(".onnx"):
        sys.exit("network_onnx_export: --out must end in .onnx")
    stem = a.out[:-len(".onnx")]
    warnings.filterwarnings("ignore", category=torch.jit.TracerWarning)
    warnings.filterwarnings("ignore", category=UserWarning)
    torch.set_num_threads(max(1, min(2, os.cpu_count() or 1)))

    model = peer.make_model(a.weights).to(memory_format=torch.contiguous_format)
    wrapped = peer._Outputs(model).eval()
    x = peer.make_inputs(a.height, a.width)
    with torch.no_grad():
        ref = wrapped(x)  # the untouched operators

    use_export_ops(not a.plain, ort=not a.torch_rewrites_only)
    with torch.inference_mode():
        model(x)  # fills the peer's deconvolution weight cache outside the trace
    with torch.no_grad():
        torch.onnx.export(wrapped, (x,), a.out, opset_version=a.opset, do_constant_folding=True,
                          input_names=["input"], output_names=OUTPUT_NAMES)

    x.numpy().astype("<f4").tofile(stem + ".input.f32")
    np.concatenate([r.numpy().astype("<f4").ravel() for r in ref]).tofile(stem + ".ref.f32")
    meta = {"input": {"name": "input", "shape": list(x.shape)},
            "outputs": [{"name": n, "shape": list(r.shape)} for n, r in zip(OUTPUT_NAMES, ref)],
            "weights": a.weights or "random uniform [-0.05, 0.05], seed 1",
            "rewrites": "plain" if a.plain else
                        ("torch peer" if a.torch_rewrites_only else "torch peer + onnxruntime"),
            "opset": a.opset}
    with open(stem + ".json", "w") as f:
        json.dump(meta, f, indent=1)
    print(f"EXPORTED {a.out} ({os.path.getsize(a.out) / 1e6:.1f} MB, rewrites: {meta['rewrites']})",
          flush=True)


if __name__ == "__main__":
    main()
