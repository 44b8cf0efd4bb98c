"""Primitive operators of the DeepLiDARFlow graph, emulating TensorFlow 1.14 semantics.

Every function here works on NCHW float32 torch tensors (the model converts from/to the NHWC
layout of the reference at its boundaries) and is built from differentiable torch ops, so a
trainer can back-propagate through all of them. Section numbers refer to
shared/design/reference-network.md.
"""

import math

import numpy as np
import torch
import torch.nn.functional as F

# Leaky-ReLU slopes: tf.layers helper activation (0.1) and tf.nn.leaky_relu default (0.2).
LRELU_SLOPE = 0.1
NCONV_LRELU_SLOPE = 0.2
NCONV_EPS = 1e-5
COST_VOLUME_RANGE = 4


def lrelu(x, slope=LRELU_SLOPE):
    return F.leaky_relu(x, negative_slope=slope)


# ---------------------------------------------------------------------------------------------
# TF <-> torch weight layouts
# ---------------------------------------------------------------------------------------------

def conv_kernel_tf_to_torch(k):
    """TF conv kernel [kh, kw, cin, cout] -> torch Conv2d weight [cout, cin, kh, kw]."""
    return k.permute(3, 2, 0, 1).contiguous()


def conv_kernel_torch_to_tf(w):
    """torch Conv2d weight [cout, cin, kh, kw] -> TF conv kernel [kh, kw, cin, cout]."""
    return w.permute(2, 3, 1, 0).contiguous()


def deconv_kernel_tf_to_torch(k):
    """TF conv2d_transpose kernel [kh, kw, cout, cin] -> torch ConvTranspose2d weight
    [cin, cout, kh, kw] (no spatial flip)."""
    return k.permute(3, 2, 0, 1).contiguous()


def deconv_kernel_torch_to_tf(w):
    """torch ConvTranspose2d weight [cin, cout, kh, kw] -> TF kernel [kh, kw, cout, cin]."""
    return w.permute(2, 3, 1, 0).contiguous()


# ---------------------------------------------------------------------------------------------
# Convolutions (section 2.1, 2.2)
# ---------------------------------------------------------------------------------------------

def same_padding(in_size, kernel, stride=1, dilation=1):
    """TF 'SAME' padding along one axis: returns (pad_before, pad_after)."""
    out = (in_size + stride - 1) // stride
    k_eff = (kernel - 1) * dilation + 1
    total = max((out - 1) * stride + k_eff - in_size, 0)
    return total // 2, total - total // 2


def conv2d_same(x, weight, bias=None, stride=1, dilation=1):
    """Convolution with TF 'SAME' zero padding (asymmetric for stride 2 on even inputs).

    x: [B, cin, H, W]; weight: torch layout [cout, cin, kh, kw]; returns [B, cout, ceil(H/s),
    ceil(W/s)].
    """
    kh, kw = weight.shape[2], weight.shape[3]
    top, bottom = same_padding(x.shape[2], kh, stride, dilation)
    left, right = same_padding(x.shape[3], kw, stride, dilation)
    if top or bottom or left or right:
        x = F.pad(x, (left, right, top, bottom))
    return F.conv2d(x, weight, bias, stride=stride, padding=0, dilation=dilation)


def deconv4x4_same(x, weight, bias=None):
    """TF conv2d_transpose 4x4 / stride 2 / 'SAME': output exactly [2h, 2w].

    out[2i + ky - 1, 2j + kx - 1, co] += in[i, j, ci] * K_tf[ky, kx, co, ci]; weight is the
    torch layout [cin, cout, 4, 4] = K_tf permuted (3, 2, 0, 1).
    """
    return F.conv_transpose2d(x, weight, bias, stride=2, padding=1)


# ---------------------------------------------------------------------------------------------
# Confidence convolution and pooling (section 2.3, 2.4)
# ---------------------------------------------------------------------------------------------

def nconv(x, conf, raw_kernel, bias):
    """Normalised (confidence) convolution, 3x3, stride 1, SAME.

    x, conf: [B, cin, h, w]; raw_kernel: torch layout [cout, cin, 3, 3] holding the RAW variable
    (softplus applied here); bias: [cout]. Returns (data, confidence), both [B, cout, h, w]:
      data = lrelu_0.2(conv(x*conf, S) / (conv(conf, S) + 1e-5) + b)
      confidence = conv(conf, S) / sum_{ky,kx,ci} S[co]  (no eps, bias, activation or clamp).
    """
    s = F.softplus(raw_kernel)
    den = conv2d_same(conf, s)
    num = conv2d_same(x * conf, s)
    data = lrelu(num / (den + NCONV_EPS) + bias.view(1, -1, 1, 1), NCONV_LRELU_SLOPE)
    norm = s.sum(dim=(1, 2, 3)).view(1, -1, 1, 1)
    return data, den / norm


def max_pool_normalized(x, conf):
    """Confidence max-pool 2x2 / stride 2 / VALID with the data gathered at the confidence argmax.

    Ties: the first maximum in row-major window order (TL, TR, BL, BR) wins, made explicit here
    rather than relying on the backend's scan order. Returns (data, confidence) [B, C, h//2, w//2].
    """
    b, c, h, w = conf.shape
    h2, w2 = h // 2, w // 2
    conf = conf[:, :, :2 * h2, :2 * w2]
    x = x[:, :, :2 * h2, :2 * w2]

    def windows(t):
        # [B, C, h2, 2, w2, 2] -> [B, C, h2, w2, 4] in order (0,0), (0,1), (1,0), (1,1).
        return t.reshape(b, c, h2, 2, w2, 2).permute(0, 1, 2, 4, 3, 5).reshape(b, c, h2, w2, 4)

    cw = windows(conf)
    xw = windows(x)
    cmax = cw.max(dim=-1, keepdim=True).values
    # Among the positions equal to the max, rank earlier positions higher: the product is
    # unique per window, so argmax is unambiguous.
    rank = torch.tensor([4.0, 3.0, 2.0, 1.0], dtype=cw.dtype, device=cw.device)
    idx = ((cw == cmax).to(cw.dtype) * rank).argmax(dim=-1, keepdim=True)
    return xw.gather(-1, idx).squeeze(-1), cw.gather(-1, idx).squeeze(-1)


# ---------------------------------------------------------------------------------------------
# Legacy TF1 resampling (section 1.3, 2.5, 2.8)
# ---------------------------------------------------------------------------------------------

def _legacy_scale(in_size, out_size):
    return np.float32(in_size) / np.float32(out_size)


def legacy_nearest_indices(in_size, out_size):
    """Source index per output index: min(floor(float32(y) * float32(in/out)), in - 1)."""
    s = _legacy_scale(in_size, out_size)
    pos = np.arange(out_size, dtype=np.float32) * s
    return np.minimum(np.floor(pos).astype(np.int64), in_size - 1)


def legacy_bilinear_coords(in_size, out_size):
    """(lower, upper, lerp) per output index for TF1 resize_bilinear, align_corners=False and
    half_pixel_centers=False: in = float32(y) * float32(in/out), lower = floor(in),
    upper = min(ceil(in), in - 1), lerp = in - floor(in) (float32)."""
    s = _legacy_scale(in_size, out_size)
    pos = np.arange(out_size, dtype=np.float32) * s
    lower_f = np.floor(pos)
    lower = np.maximum(lower_f.astype(np.int64), 0)
    upper = np.minimum(np.ceil(pos).astype(np.int64), in_size - 1)
    lerp = (pos - lower_f).astype(np.float32)
    return lower, upper, lerp


def legacy_nearest_resize(x, size):
    """TF1 legacy nearest resize of an NCHW tensor to size = (H_out, W_out)."""
    h_out, w_out = size
    if (x.shape[2], x.shape[3]) == (h_out, w_out):
        return x
    rows = torch.from_numpy(legacy_nearest_indices(x.shape[2], h_out)).to(x.device)
    cols = torch.from_numpy(legacy_nearest_indices(x.shape[3], w_out)).to(x.device)
    return x.index_select(2, rows).index_select(3, cols)


def upsample_nearest2x(x):
    """Legacy nearest x2 (source = floor(dst * 0.5)): each pixel becomes a 2x2 block."""
    return x.repeat_interleave(2, dim=2).repeat_interleave(2, dim=3)


def legacy_bilinear_resize(x, size):
    """TF1 legacy bilinear resize (top-left aligned grid) of an NCHW tensor to (H_out, W_out).

    top = TL + (TR - TL) * a_x; bottom = BL + (BR - BL) * a_x; out = top + (bottom - top) * a_y.
    Returns x unchanged when the size already matches (as resize_images does).
    """
    h_out, w_out = size
    if (x.shape[2], x.shape[3]) == (h_out, w_out):
        return x
    y0, y1, ay = legacy_bilinear_coords(x.shape[2], h_out)
    x0, x1, ax = legacy_bilinear_coords(x.shape[3], w_out)
    dev = x.device
    y0, y1, x0, x1 = (torch.from_numpy(a).to(dev) for a in (y0, y1, x0, x1))
    ay = torch.from_numpy(ay).to(device=dev, dtype=x.dtype).view(1, 1, -1, 1)
    ax = torch.from_numpy(ax).to(device=dev, dtype=x.dtype).view(1, 1, 1, -1)
    top_rows = x.index_select(2, y0)
    bot_rows = x.index_select(2, y1)
    tl, tr = top_rows.index_select(3, x0), top_rows.index_select(3, x1)
    bl, br = bot_rows.index_select(3, x0), bot_rows.index_select(3, x1)
    top = tl + (tr - tl) * ax
    bottom = bl + (br - bl) * ax
    return top + (bottom - top) * ay


# ---------------------------------------------------------------------------------------------
# Warping and correlation (section 2.6, 2.7)
# ---------------------------------------------------------------------------------------------

def bilinear_warp(f2, flow):
    """Backward warp f2 [B, C, h, w] by flow [B, 2, h, w] (channel 0 = u along x, 1 = v along y).

    Corner indices are clamped independently to the image; the bilinear weights come from the
    unclamped fractional parts. Gradients reach the flow through the weights only.
    """
    b, c, h, w = f2.shape
    dev = f2.device
    u = flow[:, 0]
    v = flow[:, 1]
    fu = torch.floor(u)
    fv = torch.floor(v)
    ax = (u - fu).unsqueeze(1)
    ay = (v - fv).unsqueeze(1)
    gx = torch.arange(w, device=dev, dtype=f2.dtype).view(1, 1, w)
    gy = torch.arange(h, device=dev, dtype=f2.dtype).view(1, h, 1)
    x0 = (gx + fu).long()
    y0 = (gy + fv).long()
    x1 = x0 + 1
    y1 = y0 + 1
    x0, x1 = x0.clamp(0, w - 1), x1.clamp(0, w - 1)
    y0, y1 = y0.clamp(0, h - 1), y1.clamp(0, h - 1)
    flat = f2.reshape(b, c, h * w)

    def corner(yi, xi):
        idx = (yi * w + xi).reshape(b, 1, h * w).expand(b, c, h * w)
        return flat.gather(2, idx).reshape(b, c, h, w)

    return ((1 - ay) * (1 - ax) * corner(y0, x0) + (1 - ay) * ax * corner(y0, x1)
            + ay * (1 - ax) * corner(y1, x0) + ay * ax * corner(y1, x1))


def cost_volume_planes(f1, f2w, search_range=COST_VOLUME_RANGE):
    """The (2r+1)^2 correlation planes [B, h, w] before activation, in channel order
    k = 9*(dy+4) + (dx+4) (dy slow): mean_c(f1 * f2w[y+dy, x+dx]) / 81, f2w zero outside."""
    r = search_range
    n = (2 * r + 1) ** 2
    h, w = f1.shape[2], f1.shape[3]
    padded = F.pad(f2w, (r, r, r, r))
    planes = []
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            shifted = padded[:, :, r + dy:r + dy + h, r + dx:r + dx + w]
            planes.append((f1 * shifted).mean(dim=1) / float(n))
    return planes


class _Correlation(torch.autograd.Function):
    """correlation() with a hand-written backward (same values as stacking cost_volume_planes,
    summed in another order). Autograd through the 81 shifted slices allocates and zero-fills a
    padded gradient per offset and then adds them up (a third of a training step's CPU time on
    the light widths); this accumulates into one padded buffer in place instead.

    out[:, k] = sum_c(f1 * f2p[.., r + dy : r + dy + h, r + dx : r + dx + w]) * s, s = 1 / (C n)
    d f1      = sum_k g[:, k] * f2p[slice_k] * s
    d f2p[slice_k] += g[:, k] * f1 * s            (f2p = f2w zero-padded by r; d f2w its centre)
    """

    @staticmethod
    def forward(ctx, f1, f2w, r):
        b, c, h, w = f1.shape
        n = (2 * r + 1) ** 2
        scale = 1.0 / (c * n)
        padded = F.pad(f2w, (r, r, r, r))
        out = f1.new_empty((b, n, h, w))
        k = 0
        for dy in range(2 * r + 1):
            for dx in range(2 * r + 1):
                torch.sum(f1 * padded[:, :, dy:dy + h, dx:dx + w], dim=1, out=out[:, k])
                k += 1
        out.mul_(scale)
        ctx.save_for_backward(f1, padded)
        ctx.r = r
        return out

    @staticmethod
    def backward(ctx, grad):
        f1, padded = ctx.saved_tensors
        r = ctx.r
        b, c, h, w = f1.shape
        scale = 1.0 / (c * (2 * r + 1) ** 2)
        g = (grad * scale).unsqueeze(2)  # [B, n, 1, h, w]
        need_f1, need_f2 = ctx.needs_input_grad[0], ctx.needs_input_grad[1]
        d1 = torch.zeros_like(f1) if need_f1 else None
        d2 = torch.zeros_like(padded) if need_f2 else None
        k = 0
        for dy in range(2 * r + 1):
            for dx in range(2 * r + 1):
                gk = g[:, k]
                if need_f1:
                    d1.addcmul_(gk, padded[:, :, dy:dy + h, dx:dx + w])
                if need_f2:
                    d2[:, :, dy:dy + h, dx:dx + w].addcmul_(gk, f1)
                k += 1
        if need_f2:
            d2 = d2[:, :, r:r + h, r:r + w]
        return d1, d2, None


def correlation(f1, f2w, search_range=COST_VOLUME_RANGE):
    """cost_volume_planes stacked into channels: [B, (2r+1)^2, h, w], before activation
    (computed by _Correlation: equal values up to float rounding, a faster backward)."""
    if f1.shape != f2w.shape or f1.dim() != 4:
        raise ValueError(f"correlation: f1 {tuple(f1.shape)} and f2w {tuple(f2w.shape)} must be"
                         " equal [B, C, h, w]")
    return _Correlation.apply(f1, f2w, search_range)


def cost_volume(f1, f2w, search_range=COST_VOLUME_RANGE):
    """Correlation with double normalisation, followed by lrelu(0.1).

    CV[k] (k = 9*(dy+4) + (dx+4), dy slow) = lrelu_0.1(mean_c(f1 * f2w[y+dy, x+dx]) / 81), with
    f2w zero outside the image. Returns [B, (2r+1)^2, h, w].
    """
    return lrelu(correlation(f1, f2w, search_range), LRELU_SLOPE)


# ---------------------------------------------------------------------------------------------
# Initialisation (section 2.1, 2.3)
# ---------------------------------------------------------------------------------------------

def truncated_normal_(t, std, generator=None):
    """Fill t with N(0, std^2) truncated at +-2 std (resampling outside values)."""
    with torch.no_grad():
        out = torch.empty(t.numel(), dtype=torch.float32)
        todo = torch.arange(t.numel())
        while todo.numel() > 0:
            draw = torch.randn(todo.numel(), generator=generator) * std
            ok = draw.abs() <= 2.0 * std
            out[todo[ok]] = draw[ok]
            todo = todo[~ok]
        t.copy_(out.view_as(t))
    return t


def xavier_truncated_std(fan_in, fan_out):
    """contrib xavier_initializer(uniform=False): sigma = sqrt(1.3 * 2 / (fan_in + fan_out))."""
    return math.sqrt(1.3 * 2.0 / (fan_in + fan_out))


def glorot_uniform_(t, fan_in, fan_out, generator=None):
    limit = math.sqrt(6.0 / (fan_in + fan_out))
    with torch.no_grad():
        t.copy_((torch.rand(t.shape, generator=generator) * 2.0 - 1.0) * limit)
    return t
