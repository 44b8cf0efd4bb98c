#!/usr/bin/python3
"""PyTorch peer of dlf-bench-network: times the same graph (network/training/dlf_torch) on CPU.

  network_torch_peer.py --threads N --runs R --height H --width W [--weights FILE]
                        [--plain] [--check]

Prints one line "RUN <seconds>" per timed forward pass (after warm-up passes), then
"RSS_MB <peak resident MB of this process>"; dlf-bench-network parses these lines. Without
--weights the parameters are uniform in [-0.05, 0.05] (seed 1), as in the native benchmark, so
flows, warps and activations are non-trivial.

To give PyTorch its best on this graph (shared/design/BENCHMARKING.md), the peer, and only the
peer, swaps the primitive operators of dlf_torch.ops for equivalent ones that keep every tensor
in channels_last and avoid needless copies (the model file and its default behaviour are not
touched):
  - SAME convolutions pass symmetric padding to the convolution instead of an F.pad copy;
  - deconvolution outputs, warps and cost volumes come back in channels_last (a warp gathers
    whole pixel rows of the channels_last tensor; the cost volume is the loop over the 81 shifts
    of the zero-padded tensor, its planes stacked straight into channels_last);
  - the confidence max-pool uses max_pool2d's argmax (first maximum in TL, TR, BL, BR order,
    the rule of ops.max_pool_normalized) and gathers the data with it;
  - the two convolutions of a confidence convolution (same kernel) run as one batch of two;
  - leaky ReLUs run in place on fresh tensors; nearest 2x upsampling is F.interpolate;
  - each 4x4 / 2 transposed convolution runs as one 3x3 convolution producing its four output
    phases, then pixel_shuffle (the same products: conv_transpose2d misses oneDNN here and
    takes a slow path).
The model and its parameters are converted to channels_last, and that fast path is traced with
torch.jit.trace for the benchmark's input shape and frozen (torch.jit.freeze) so that no Python
runs per operator; torch.set_num_threads(N). Tried and dropped (slower or no gain on the 2-core
machine): torch.jit.optimize_for_inference (mkldnn layouts: 1.6 s vs 1.0 s at 1 thread), oneDNN
graph fusion, the cost volume as batched matmuls or as 9 broadcast products of 9 shifts.
--check prints the largest output difference of the fast path against the plain model (it must
stay below 1e-4 relative; it is about 6e-7); --plain times the plain model (channels_last,
no_grad) instead. Run it with the environment of BENCHMARKING.md (dlf-bench-network sets it:
OMP_NUM_THREADS=N, OPENBLAS_NUM_THREADS=1 and the glibc MALLOC_*_ settings that stop per-pass
page faults). On a loaded machine (load average above the 2 cores) the spinning OpenMP barriers
make 2-thread passes 5-19 s; OMP_WAIT_POLICY=PASSIVE brought them back to about 1.0 s there, so
time 2 threads on a quiet machine (or with PASSIVE, and say so).
"""
import argparse
import os
import resource
import sys
import time
import warnings

import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "network", "training"))
from dlf_torch import ops  # noqa: E402
from dlf_torch.model import DeepLiDARFlow  # noqa: E402

CL = torch.channels_last


# DLF_PEER_SPACE_TO_BATCH=1: the dilated convolutions in the native engine's space-to-batch
# form. Off: it made this peer slower at every dilation (docs/results.md, "Network speed").
SPACE_TO_BATCH = os.environ.get("DLF_PEER_SPACE_TO_BATCH", "0") == "1"


def _conv2d_dilated_space_to_batch(x, weight, bias, d):
    """A dilated 3x3 SAME convolution as an undilated one over the d * d phase images (the
    native engine's form; TF's atrous convolution): when d divides H and W, output pixel
    (d i + py, d j + px) reads only input pixels of phase (py, px)."""
    b, c, h, w = x.shape
    ph = x.reshape(b, c, h // d, d, w // d, d).permute(0, 3, 5, 1, 2, 4)
    ph = ph.reshape(b * d * d, c, h // d, w // d).contiguous(memory_format=CL)
    y = F.conv2d(ph, weight, bias, padding=1)
    co = y.shape[1]
    y = y.reshape(b, d, d, co, h // d, w // d).permute(0, 3, 4, 1, 5, 2)
    return y.reshape(b, co, h, w).contiguous(memory_format=CL)


def _conv2d_same(x, weight, bias=None, stride=1, dilation=1):
    kh, kw = weight.shape[2], weight.shape[3]
    if (SPACE_TO_BATCH and dilation > 1 and stride == 1 and kh == 3 and kw == 3
            and x.shape[2] % dilation == 0 and x.shape[3] % dilation == 0):
        return _conv2d_dilated_space_to_batch(x, weight, bias, dilation)
    top, bottom = ops.same_padding(x.shape[2], kh, stride, dilation)
    left, right = ops.same_padding(x.shape[3], kw, stride, dilation)
    if top == bottom and left == right:
        return F.conv2d(x, weight, bias, stride=stride, padding=(top, left), dilation=dilation)
    return F.conv2d(F.pad(x, (left, right, top, bottom)), weight, bias, stride=stride,
                    dilation=dilation)


# Output phase p of a 4x4 / stride 2 / pad 1 transposed convolution along one axis, read through
# a 3-tap window over input positions m-1, m, m+1: out[2m] = in[m-1] W[3] + in[m] W[1],
# out[2m+1] = in[m] W[2] + in[m+1] W[0] (the same products; the third tap is zero).
_DECONV_TAPS = {0: ((0, 3), (1, 1)), 1: ((1, 2), (2, 0))}
_deconv_cache = {}


def _deconv_as_conv(weight, bias):
    key = (id(weight), weight._version)
    if key not in _deconv_cache:
        cin, cout = weight.shape[0], weight.shape[1]
        wc = torch.zeros(cout, 2, 2, cin, 3, 3, dtype=weight.dtype)
        for py, ty in _DECONV_TAPS.items():
            for px, tx in _DECONV_TAPS.items():
                for jy, ky in ty:
                    for jx, kx in tx:
                        wc[:, py, px, :, jy, jx] = weight[:, :, ky, kx].t()
        wc = wc.reshape(4 * cout, cin, 3, 3).contiguous(memory_format=CL)
        bc = None if bias is None else bias.detach().repeat_interleave(4).contiguous()
        _deconv_cache[key] = (weight, wc, bc)  # keeps weight alive so its id stays unique
    return _deconv_cache[key][1:]


def _deconv4x4_same(x, weight, bias=None):
    """The transposed convolution as one 3x3 convolution giving the four output phases
    (pixel_shuffle order), which oneDNN runs; conv_transpose2d falls to a slow path here."""
    wc, bc = _deconv_as_conv(weight, bias)
    y = F.pixel_shuffle(F.conv2d(x, wc, bc, padding=1), 2)
    return y.contiguous(memory_format=CL)


def _lrelu(x, slope=ops.LRELU_SLOPE):
    return F.leaky_relu_(x, slope)  # every caller passes a freshly computed tensor


def _nconv(x, conf, raw_kernel, bias):
    s = F.softplus(raw_kernel)
    both = _conv2d_same(torch.cat([conf, x * conf], dim=0), s)
    b = conf.shape[0]
    den, num = both[:b], both[b:]
    data = _lrelu(num / (den + ops.NCONV_EPS) + bias.view(1, -1, 1, 1), ops.NCONV_LRELU_SLOPE)
    norm = s.sum(dim=(1, 2, 3)).view(1, -1, 1, 1)
    return data, den / norm


def _max_pool_normalized(x, conf):
    b, c, h, w = conf.shape
    cmax, idx = F.max_pool2d(conf, 2, 2, return_indices=True)
    data = x.reshape(b, c, h * w).gather(2, idx.reshape(b, c, -1)).view(cmax.shape)
    return data.contiguous(memory_format=CL), cmax.contiguous(memory_format=CL)


def _upsample_nearest2x(x):
    return F.interpolate(x, scale_factor=2.0, mode="nearest")


def _bilinear_warp(f2, flow):
    b, c, h, w = f2.shape
    u, v = flow[:, 0], flow[:, 1]
    fu, fv = torch.floor(u), torch.floor(v)
    ax = (u - fu).reshape(b, h * w, 1)
    ay = (v - fv).reshape(b, h * w, 1)
    gx = torch.arange(w, dtype=f2.dtype).view(1, 1, w)
    gy = torch.arange(h, dtype=f2.dtype).view(1, h, 1)
    x0 = (gx + fu).long()
    y0 = (gy + fv).long()
    x1, y1 = (x0 + 1).clamp(0, w - 1), (y0 + 1).clamp(0, h - 1)
    x0, y0 = x0.clamp(0, w - 1), y0.clamp(0, h - 1)
    rows = f2.permute(0, 2, 3, 1).reshape(b * h * w, c)  # a view when f2 is channels_last
    base = (torch.arange(b) * (h * w)).view(b, 1, 1)

    def corner(yi, xi):
        return rows.index_select(0, (base + yi * w + xi).reshape(-1)).view(b, h * w, c)

    out = ((1 - ay) * (1 - ax) * corner(y0, x0) + (1 - ay) * ax * corner(y0, x1)
           + ay * (1 - ax) * corner(y1, x0) + ay * ax * corner(y1, x1))
    return out.view(b, h, w, c).permute(0, 3, 1, 2)


def _cost_volume(f1, f2w, search_range=ops.COST_VOLUME_RANGE):
    # The reference's planes, stacked straight into channels_last.
    planes = ops.cost_volume_planes(f1, f2w, search_range)
    return _lrelu(torch.stack(planes, dim=3).permute(0, 3, 1, 2), ops.LRELU_SLOPE)


FAST_OPS = {"conv2d_same": _conv2d_same, "deconv4x4_same": _deconv4x4_same, "lrelu": _lrelu,
            "nconv": _nconv, "max_pool_normalized": _max_pool_normalized,
            "upsample_nearest2x": _upsample_nearest2x, "bilinear_warp": _bilinear_warp,
            "cost_volume": _cost_volume}
PLAIN_OPS = {name: getattr(ops, name) for name in FAST_OPS}


def use_fast_ops(enabled):
    """Swaps the peer's operators into dlf_torch.ops (enabled) or restores the originals."""
    for name, fn in (FAST_OPS if enabled else PLAIN_OPS).items():
        setattr(ops, name, fn)


def make_inputs(height, width):
    torch.manual_seed(0)
    x = torch.rand(1, 2, height, width, 4) - 0.4
    mask = torch.rand(1, 2, height, width) < 0.05
    x[..., 3] = torch.where(mask, x[..., 3], torch.zeros_like(x[..., 3]))
    return x


def make_model(weights):
    if weights:
        model, _ = DeepLiDARFlow.from_safetensors(weights)
    else:
        model = DeepLiDARFlow()
        g = torch.Generator().manual_seed(1)
        with torch.no_grad():
            for p in model.parameters():
                p.copy_(torch.rand(p.shape, generator=g) * 0.1 - 0.05)
    return model.eval().to(memory_format=CL)


def outputs(res):
    return list(res.multiscale) + [res.flow2]


class _Outputs(torch.nn.Module):
    """The model with its outputs as a plain tuple (what torch.jit.trace accepts)."""

    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, x):
        return tuple(outputs(self.model(x)))


def fast_forward(model, x):
    """The peer's fast path: the fast operators, traced for x's shape and frozen (constants
    folded, no Python per operator). Returns a function of x giving the output tuple."""
    use_fast_ops(True)
    with torch.inference_mode():
        model(x)  # fills the deconvolution weight cache outside the trace
    with torch.no_grad():
        traced = torch.jit.freeze(torch.jit.trace(_Outputs(model).eval(), x, check_trace=False))

    def run(inp):
        with torch.no_grad():
            return traced(inp)
    return run


def plain_forward(model):
    def run(inp):
        use_fast_ops(False)
        with torch.no_grad():
            return tuple(outputs(model(inp)))
    return run


def check(ref_run, fast_run, x):
    ref, got = ref_run(x), fast_run(x)
    worst = 0.0
    for r, g in zip(ref, got):
        err, mag = (r - g).abs().max().item(), r.abs().max().item()
        worst = max(worst, err / max(mag, 1e-30))
        print(f"CHECK max_abs_diff {err:.3e} max_abs {mag:.3e} rel {err / max(mag, 1e-30):.3e}",
              flush=True)
    return worst


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--height", type=int, default=384)
    ap.add_argument("--width", type=int, default=1216)
    ap.add_argument("--weights", default="")
    ap.add_argument("--plain", action="store_true", help="time the plain model (no peer fast path)")
    ap.add_argument("--check", action="store_true", help="compare the fast path with the plain model")
    a = ap.parse_args()
    warnings.filterwarnings("ignore", category=torch.jit.TracerWarning)
    torch.set_num_threads(a.threads)
    model = make_model(a.weights)
    x = make_inputs(a.height, a.width)
    run = plain_forward(model) if a.plain else fast_forward(model, x)
    if a.check:
        worst = check(plain_forward(model), run, x)
        print(f"CHECK worst_rel {worst:.3e} {'OK' if worst < 1e-4 else 'FAIL'}", flush=True)
        if worst >= 1e-4:
            sys.exit(1)
    for _ in range(2):
        run(x)
    for _ in range(a.runs):
        t0 = time.perf_counter()
        run(x)
        print(f"RUN {time.perf_counter() - t0:.6f}", flush=True)
    print(f"RSS_MB {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.1f}", flush=True)


if __name__ == "__main__":
    main()
