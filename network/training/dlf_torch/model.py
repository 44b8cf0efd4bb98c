"""PyTorch reference implementation of the DeepLiDARFlow graph (reference-network.md, section 3).

Parameters are named exactly after the TF1 checkpoint variables of section 10 through
DeepLiDARFlow.tf_parameters(); weights files store them in the TF layouts (FORMAT.md) and are
converted to torch layouts on load. Internally the graph runs in NCHW; forward() takes and
returns NHWC tensors like the reference.
"""

import collections
import math
import json

import torch
import torch.nn as nn

from . import ops
from . import safetensors_io

GN = "model/guidance_network/"
ENC = GN + "rgb_features_encoder_decoder/"
DCONN = GN + "rgb_guidance_connections"      # + "" (frame t) or "_1" (frame t+1)
FSF = GN + "final_scene_flow_tensors"        # + "" or "_1"

FORMAT_NAME = "deeplidarflow-weights"
FORMAT_VERSION = "1"

KITTI_PREPROCESSING = {"rgb_mean": [0.3791041, 0.39846687, 0.38367166], "disp_mean": 28.1591,
                       "disp_std": 19.9899, "input_rule": "resize64"}
# A model trained by this project's trainer on unresized crops measures flow in pixels of its
# input grid (network/FORMAT.md, flow_units): readers rescale u, v after a resize.
TRAINED_PREPROCESSING = dict(KITTI_PREPROCESSING, flow_units="network")
FT3D_PREPROCESSING = {"rgb_mean": [0.424101, 0.40341005, 0.36796424], "disp_mean": 41.232,
                      "disp_std": 35.423, "input_rule": "crop64"}

CONTEXT_DILATIONS = (1, 2, 4, 8, 16, 1)
FLOW_SCALE = 20.0
DECODER_LEVELS = (6, 5, 4, 3, 2)


class Widths:
    """Channel widths of the graph (FORMAT.md "dlf.widths"); defaults are the authors'."""

    def __init__(self, pyramid=(16, 32, 64, 96, 128, 196), fusion_depth=16, fusion_out=64,
                 estimator=(128, 128, 96, 64, 32), context=(128, 128, 128, 96, 64, 32)):
        self.pyramid = tuple(int(v) for v in pyramid)
        self.fusion_depth = int(fusion_depth)
        self.fusion_out = int(fusion_out)
        self.estimator = tuple(int(v) for v in estimator)
        self.context = tuple(int(v) for v in context)
        if len(self.pyramid) != 6 or len(self.estimator) != 5 or len(self.context) != 6:
            raise ValueError("widths: pyramid needs 6 entries, estimator 5, context 6")
        if min(self.pyramid + self.estimator + self.context
               + (self.fusion_depth, self.fusion_out)) < 1:
            raise ValueError("widths: every width must be >= 1")

    def to_json(self):
        return json.dumps({"pyramid": list(self.pyramid), "fusion_depth": self.fusion_depth,
                           "fusion_out": self.fusion_out, "estimator": list(self.estimator),
                           "context": list(self.context)}, separators=(",", ":"))

    @classmethod
    def from_json(cls, text):
        d = json.loads(text)
        if not isinstance(d, dict):
            raise ValueError("widths: JSON object expected")
        unknown = set(d) - {"pyramid", "fusion_depth", "fusion_out", "estimator", "context"}
        if unknown:
            raise ValueError(f"widths: unknown keys {sorted(unknown)}")
        return cls(**d)

    def __eq__(self, other):
        return isinstance(other, Widths) and self.to_json() == other.to_json()

    def __repr__(self):
        return f"Widths({self.to_json()})"


# ---------------------------------------------------------------------------------------------
# Layers
# ---------------------------------------------------------------------------------------------

class Conv(nn.Module):
    """tf.layers.conv2d: kernel k, SAME, bias, lrelu(0.1) unless act=False."""

    def __init__(self, cin, cout, k=3, stride=1, dilation=1, act=True):
        super().__init__()
        self.weight = nn.Parameter(torch.zeros(cout, cin, k, k))
        self.bias = nn.Parameter(torch.zeros(cout))
        self.stride, self.dilation, self.act = stride, dilation, act

    def forward(self, x):
        y = ops.conv2d_same(x, self.weight, self.bias, self.stride, self.dilation)
        return ops.lrelu(y) if self.act else y


class Deconv(nn.Module):
    """tf.layers.conv2d_transpose 4x4 / 2 / SAME with bias; lrelu(0.1) unless act=False."""

    def __init__(self, cin, cout, act=True):
        super().__init__()
        self.weight = nn.Parameter(torch.zeros(cin, cout, 4, 4))
        self.bias = nn.Parameter(torch.zeros(cout))
        self.act = act

    def forward(self, x):
        y = ops.deconv4x4_same(x, self.weight, self.bias)
        return ops.lrelu(y) if self.act else y


class NConv(nn.Module):
    """Confidence convolution with a shared raw kernel and one bias per frame (section 4.3)."""

    def __init__(self, cin, cout):
        super().__init__()
        self.weight = nn.Parameter(torch.zeros(cout, cin, 3, 3))  # raw, torch layout
        self.bias0 = nn.Parameter(torch.zeros(cout))  # frame t
        self.bias1 = nn.Parameter(torch.zeros(cout))  # frame t+1

    def forward(self, x, conf, frame):
        return ops.nconv(x, conf, self.weight, self.bias0 if frame == 0 else self.bias1)


# Kinds of checkpoint tensors: how the TF layout maps to the torch parameter.
CONV_KERNEL, DECONV_KERNEL, BIAS, NCONV_KERNEL, NCONV_BIAS = (
    "conv_kernel", "deconv_kernel", "bias", "nconv_kernel", "nconv_bias")


def _tf_to_torch(kind, arr):
    t = torch.as_tensor(arr, dtype=torch.float32)
    if kind in (CONV_KERNEL, NCONV_KERNEL):
        return ops.conv_kernel_tf_to_torch(t)
    if kind == DECONV_KERNEL:
        return ops.deconv_kernel_tf_to_torch(t)
    if kind == NCONV_BIAS:
        return t.reshape(-1)
    return t


def _torch_to_tf(kind, t):
    t = t.detach().to(torch.float32).cpu()
    if kind in (CONV_KERNEL, NCONV_KERNEL):
        return ops.conv_kernel_torch_to_tf(t)
    if kind == DECONV_KERNEL:
        return ops.deconv_kernel_torch_to_tf(t)
    if kind == NCONV_BIAS:
        return t.reshape(1, 1, 1, -1)
    return t.contiguous()


NetworkOutputs = collections.namedtuple("NetworkOutputs",
                                        ["multiscale", "flow2", "output", "matching", "features"],
                                        defaults=(None, None))
NetworkOutputs.__doc__ = """multiscale: [w6, w5, w4, w3, refined2], NHWC [B, H/2^l, W/2^l, 4],
in units of (full-resolution pixels) / 20; flow2: w2 NHWC [B, H/4, W/4, 4]; output: 20 * legacy
bilinear resize of refined2 to the requested size, NHWC, pixels (None when no size requested);
matching (only with forward(..., keep_matching=True), else None): per decoder level 6..2 the
cost volume's inputs (F1, F2w) [B, C, h, w] and the displacement F2 was warped by [B, 2, h, w]
in that level's pixels (None at level 6), for training losses on the matching itself;
features (with keep_matching=True): the guidance features of both frames, as features()
returns them (F2 unwarped)."""


class DeepLiDARFlow(nn.Module):
    """The DeepLiDARFlow network (guidance network per frame, 5-level PWC decoder, context net).

    forward(x, output_size=None): x NHWC float32 [B, 2, H, W, 4] (frame axis 1: 0 = t, 1 = t+1;
    channels R-mean, G-mean, B-mean, normalised disparity * mask, 0 = no LiDAR), H and W
    multiples of 64. Returns NetworkOutputs.
    """

    def __init__(self, widths=None):
        super().__init__()
        self.widths = widths if widths is not None else Widths()
        # dlf.preprocessing of the file the weights came from (from_safetensors), or of the
        # trainer (model_from_checkpoint); preprocess.predict uses it.
        self.preprocessing = dict(KITTI_PREPROCESSING)
        self._tf = collections.OrderedDict()  # tf name -> (kind, module, attr)
        # The graph's parts in the order of spec section 10 (the checkpoint's name order).
        self._build_rgb_encoder()
        nconv_biases = self._build_depth_branch()
        self._build_rgb_decoder()
        self._build_fusion()
        self._build_estimators()
        self._build_context()
        # Frame-specific nconv biases: frame t, then frame t+1 ("_1" name scopes).
        for suffix, attr in (("", "bias0"), ("_1", "bias1")):
            for scope, name, layer in nconv_biases:
                self._tf[f"{scope}{suffix}/{name}"] = (NCONV_BIAS, layer, attr)

    def _reg_layer(self, path, layer, deconv=False):
        """Name a conv / deconv layer's kernel and bias after checkpoint scope `path`."""
        self._tf[path + "/kernel"] = (DECONV_KERNEL if deconv else CONV_KERNEL, layer, "weight")
        self._tf[path + "/bias"] = (BIAS, layer, "bias")
        return layer

    def _build_rgb_encoder(self):
        """3.1 RGB encoder."""
        p = self.widths.pyramid
        self.rgb_encoder = nn.ModuleDict()
        cin = 3
        for lv in range(6):
            for sub, stride in (("a", 2), ("b", 1)):
                name = f"conv{lv + 1}{sub}"
                self.rgb_encoder[name] = self._reg_layer(ENC + name,
                                                         Conv(cin, p[lv], 3, stride=stride))
                cin = p[lv]

    def _build_depth_branch(self):
        """3.2 depth encoder and 3.3 depth decoder (nconv), kernels first as in section 10.
        Returns the (scope, name, layer) of every nconv bias, named after both frames later."""
        p = self.widths.pyramid
        self.depth_encoder = nn.ModuleList()
        nconv_biases = []
        cin = 1
        for k in range(6):
            layer = NConv(cin, p[k])
            self.depth_encoder.append(layer)
            self._tf[f"{DCONN}/kernels_{k}b"] = (NCONV_KERNEL, layer, "weight")
            nconv_biases.append((DCONN, f"biases{k}b", layer))
            cin = p[k]
        self.depth_top = NConv(p[5], p[5])
        self._tf[FSF + "/kernels__pyr_top"] = (NCONV_KERNEL, self.depth_top, "weight")
        nconv_biases.append((FSF, "biases_pyr_top", self.depth_top))
        self.depth_up = nn.ModuleList()
        self.depth_refine = nn.ModuleList()
        for j in range(4):  # levels 6->5, 5->4, 4->3, 3->2
            hi, lo = p[5 - j], p[4 - j]
            up, ref = NConv(hi, lo), NConv(lo, lo)
            self.depth_up.append(up)
            self.depth_refine.append(ref)
            a, b = 5 - j, 4 - j  # scope numbering "5to4" ... "2to1"
            c, d = 6 - j, 5 - j  # kernel suffix numbering "6to5" ... "3to2"
            up_scope = f"upsampling{a}to{b}"
            ref_scope = f"refine{b}"
            self._tf[f"{FSF}/{up_scope}/kernels_{c}to{d}"] = (NCONV_KERNEL, up, "weight")
            self._tf[f"{FSF}/{ref_scope}/kernels_refinement"] = (NCONV_KERNEL, ref, "weight")
            nconv_biases.append((FSF, f"{up_scope}/biases{c}to{d}", up))
            nconv_biases.append((FSF, f"{ref_scope}/biasesrefinement", ref))
        return nconv_biases

    def _build_rgb_decoder(self):
        """3.4 RGB decoder."""
        p = self.widths.pyramid
        fsf = FSF + "/"
        self.rgb_top = self._reg_layer(fsf + "conv_pyr_top", Conv(2 * p[5], p[5], 1))
        self.rgb_up = nn.ModuleList()
        self.rgb_refine = nn.ModuleList()
        for j in range(4):
            hi, lo = p[5 - j], p[4 - j]
            a, b = 5 - j, 4 - j
            self.rgb_up.append(self._reg_layer(fsf + f"deconv_upsample{a}to{b}", Deconv(hi, lo),
                                               deconv=True))
            self.rgb_refine.append(self._reg_layer(fsf + f"conv_refine{b}", Conv(2 * lo, lo)))

    def _build_fusion(self):
        """3.5 fusion modules."""
        p = self.widths.pyramid
        fd, fo = self.widths.fusion_depth, self.widths.fusion_out
        fsf = FSF + "/"
        self.fusion_depth = nn.ModuleList()
        self.fusion_concat = nn.ModuleList()
        for i in range(5):
            t_ch = p[5 - i]
            dm, cm = nn.ModuleList(), nn.ModuleList()
            for s, sub in enumerate("abcd"):
                dm.append(self._reg_layer(fsf + f"convdepth_refine_{sub}{i}",
                                          Conv(t_ch if s == 0 else fd, fd)))
            for s, sub in enumerate("abcd"):
                cm.append(self._reg_layer(fsf + f"convconcat_refine_{sub}{i}",
                                          Conv(t_ch + fd if s == 0 else fo, fo)))
            self.fusion_depth.append(dm)
            self.fusion_concat.append(cm)

    def _build_estimators(self):
        """3.6 scene-flow estimators."""
        est, fo = self.widths.estimator, self.widths.fusion_out
        n_cv = (2 * ops.COST_VOLUME_RANGE + 1) ** 2
        self.estimators = nn.ModuleList()
        for lv in DECODER_LEVELS:
            scope = f"model/scene_flow_estimator_{lv}/"
            m = nn.ModuleDict()
            cin = n_cv + 2 * fo + (0 if lv == 6 else 8)
            for name, cout in zip(("conv1", "conv2", "conv3", "conv4", "conv_f"), est):
                m[name] = self._reg_layer(scope + name, Conv(cin, cout))
                cin = cout
            m["conv_w"] = self._reg_layer(scope + "conv_w", Conv(cin, 4, act=False))
            if lv != 2:
                m["deconv_up_flow"] = self._reg_layer(scope + "deconv_up_flow",
                                                      Deconv(4, 4, act=False), deconv=True)
                m["deconv_up_feature"] = self._reg_layer(scope + "deconv_up_feature",
                                                         Deconv(est[4], 4, act=False),
                                                         deconv=True)
            self.estimators.append(m)

    def _build_context(self):
        """3.7 context network."""
        self.context = nn.ModuleList()
        cin = self.widths.estimator[4] + 4
        for n, (cout, dil) in enumerate(zip(self.widths.context, CONTEXT_DILATIONS)):
            self.context.append(self._reg_layer(f"model/context_network/conv{n + 1}",
                                                Conv(cin, cout, dilation=dil)))
            cin = cout
        self.context.append(self._reg_layer("model/context_network/conv7",
                                            Conv(cin, 4, act=False)))

    # -----------------------------------------------------------------------------------------
    # Parameter naming, weights files
    # -----------------------------------------------------------------------------------------

    def tf_parameters(self):
        """OrderedDict checkpoint name -> torch Parameter (in the order of spec section 10)."""
        return collections.OrderedDict(
            (name, getattr(mod, attr)) for name, (_, mod, attr) in self._tf.items())

    def tf_kind(self, name):
        return self._tf[name][0]

    def tf_shapes(self):
        """OrderedDict checkpoint name -> TF-layout shape tuple."""
        return collections.OrderedDict(
            (n, tuple(_torch_to_tf(kind, getattr(mod, a)).shape))
            for n, (kind, mod, a) in self._tf.items())

    def kernel_parameters(self):
        """Parameters the TF L2 regulariser acts on (all kernels, nconv raw kernels)."""
        return [getattr(m, a) for (k, m, a) in self._tf.values() if k != BIAS and k != NCONV_BIAS]

    def bias_parameters(self):
        return [getattr(m, a) for (k, m, a) in self._tf.values() if k in (BIAS, NCONV_BIAS)]

    def tf_state(self):
        """OrderedDict checkpoint name -> float32 TF-layout tensor (CPU)."""
        return collections.OrderedDict(
            (n, _torch_to_tf(kind, getattr(mod, a))) for n, (kind, mod, a) in self._tf.items())

    def load_tf_state(self, tensors, source="weights"):
        """Load a dict checkpoint name -> TF-layout array (numpy/torch, F32 or F16). Every
        name must be present with the exact shape; extra names are an error."""
        expected = self.tf_shapes()
        missing = [n for n in expected if n not in tensors]
        extra = [n for n in tensors if n not in expected]
        if missing:
            raise ValueError(f"{source}: {len(missing)} tensor(s) missing, e.g. '{missing[0]}'")
        if extra:
            raise ValueError(f"{source}: {len(extra)} unexpected tensor(s), e.g. '{extra[0]}'")
        for n, shape in expected.items():
            got = tuple(tensors[n].shape)
            if got != shape:
                raise ValueError(f"{source}: tensor '{n}' has shape {list(got)}, expected"
                                 f" {list(shape)}")
        with torch.no_grad():
            for n, (kind, mod, a) in self._tf.items():
                arr = tensors[n]
                if hasattr(arr, "detach"):
                    arr = arr.detach().cpu().numpy()
                param = getattr(mod, a)
                param.copy_(_tf_to_torch(kind, arr.astype("float32")).to(param.device))

    def save_safetensors(self, path, preprocessing=None, provenance=""):
        metadata = {
            "dlf.format": FORMAT_NAME,
            "dlf.format_version": FORMAT_VERSION,
            "dlf.widths": self.widths.to_json(),
            "dlf.preprocessing": json.dumps(preprocessing or self.preprocessing,
                                            separators=(",", ":")),
            "dlf.provenance": provenance,
        }
        state = collections.OrderedDict((n, t.numpy()) for n, t in self.tf_state().items())
        safetensors_io.save(path, state, metadata)

    @classmethod
    def from_safetensors(cls, path):
        """Build a model from a weights file. Returns (model, metadata dict)."""
        tensors, metadata = safetensors_io.load(path)
        fmt = metadata.get("dlf.format")
        if fmt is not None and fmt != FORMAT_NAME:
            raise ValueError(f"{path}: dlf.format is {fmt!r}, expected {FORMAT_NAME!r}")
        version = metadata.get("dlf.format_version")
        if version is not None and version != FORMAT_VERSION:
            raise ValueError(f"{path}: unsupported dlf.format_version {version!r}")
        try:
            widths = (Widths.from_json(metadata["dlf.widths"]) if "dlf.widths" in metadata
                      else Widths())
        except (ValueError, TypeError) as e:
            raise ValueError(f"{path}: invalid dlf.widths: {e}") from e
        model = cls(widths)
        model.load_tf_state(tensors, source=str(path))
        if "dlf.preprocessing" in metadata:
            try:
                prep = json.loads(metadata["dlf.preprocessing"])
            except ValueError as e:
                raise ValueError(f"{path}: invalid dlf.preprocessing: {e}") from e
            if not isinstance(prep, dict):
                raise ValueError(f"{path}: dlf.preprocessing is not a JSON object")
            if prep.get("flow_units", "input") not in ("input", "network"):
                raise ValueError(f"{path}: dlf.preprocessing flow_units must be \"input\" or"
                                 f" \"network\", got {prep['flow_units']!r}")
            model.preprocessing = dict(KITTI_PREPROCESSING, **prep)
        return model, metadata

    def init_weights_(self, generator=None, bias_range=0.0):
        """Section 2.1/2.3 initialisation: truncated-normal xavier (factor 1.3) for conv and
        deconv kernels, Glorot uniform for nconv raw kernels; biases zero, or uniform in
        [-bias_range, bias_range] when bias_range > 0 (used for test fixtures)."""
        with torch.no_grad():
            for kind, mod, a in self._tf.values():
                param = getattr(mod, a)
                if kind in (CONV_KERNEL, NCONV_KERNEL):
                    cout, cin, kh, kw = param.shape
                    fan_in, fan_out = kh * kw * cin, kh * kw * cout
                elif kind == DECONV_KERNEL:
                    cin, cout, kh, kw = param.shape  # TF: fan_in = 16*cout, fan_out = 16*cin
                    fan_in, fan_out = kh * kw * cout, kh * kw * cin
                if kind in (CONV_KERNEL, DECONV_KERNEL):
                    ops.truncated_normal_(param, ops.xavier_truncated_std(fan_in, fan_out),
                                          generator)
                elif kind == NCONV_KERNEL:
                    ops.glorot_uniform_(param, fan_in, fan_out, generator)
                elif bias_range > 0:
                    param.copy_((torch.rand(param.shape, generator=generator) * 2 - 1)
                                * bias_range)
                else:
                    param.zero_()
        return self

    def init_flow_heads_identity_(self):
        """Start every warp at the identity and every upsampling as a plain one: zero the
        kernels and biases of each level's flow output (conv_w) and of the context network's
        last layer, so that the initial flow is 0 at every level, and set each deconv_up_flow
        to channel-wise 2x bilinear upsampling (K[ky, kx] = k[ky] k[kx], k = 1/4, 3/4, 3/4,
        1/4; no mixing of u, v with d0, d1). The spec initialisation's random flow heads make
        the level-2 warp move frame t+1's features by ~13 px of the network grid on driving
        frames whose true level-2 flow is ~2.5 px, so the finer cost volumes start misaligned.
        The graph and the checkpoint names are unchanged."""
        k1 = torch.tensor([0.25, 0.75, 0.75, 0.25])
        with torch.no_grad():
            for est in self.estimators:
                est["conv_w"].weight.zero_()
                est["conv_w"].bias.zero_()
                if "deconv_up_flow" in est:
                    up = est["deconv_up_flow"]
                    up.weight.zero_()
                    up.bias.zero_()
                    for c in range(up.weight.shape[0]):
                        up.weight[c, c] = k1[:, None] * k1[None, :]
            self.context[-1].weight.zero_()
            self.context[-1].bias.zero_()
        return self

    def cost_volume_kernels(self):
        """The cost-volume input slices of every estimator's conv1 kernel: a list of (weight
        parameter [Cout, Cin, 3, 3], slice of its first 81 input channels, section 3.6)."""
        n_cv = (2 * ops.COST_VOLUME_RANGE + 1) ** 2
        return [(est["conv1"].weight, slice(0, n_cv)) for est in self.estimators]

    def scale_cost_volume_kernels_(self, scale):
        """Multiply the cost-volume slices of every estimator's conv1 kernel by `scale`."""
        with torch.no_grad():
            for w, sl in self.cost_volume_kernels():
                w[:, sl] *= scale
        return self

    def activated_layers(self):
        """The conv and deconv layers followed by lrelu, in the order forward() runs them
        (the nconv layers and the linear flow / feature outputs are not among them)."""
        order = []
        hooks = [m.register_forward_pre_hook(lambda m, _i: order.append(m))
                 for m in self.modules() if isinstance(m, (Conv, Deconv)) and m.act]
        return order, hooks

    def lsuv_(self, x, target_rms=1.0):
        """Data-dependent rescaling of an initialised model (layer-sequential unit variance,
        Mishkin and Matas 2016): in forward order, each conv / deconv kernel followed by lrelu
        is multiplied so that its pre-activation RMS on the network input x [B, 2, H, W, 4]
        is target_rms. Biases are left as they are (zero after init_weights_). The graph and
        the checkpoint names are unchanged; only the initial kernels' scale differs, so the
        fused features, and with them the cost volume, start with unit size instead of the
        ~0.02-0.1 RMS that the spec initialisation's 15-20 shrinking layers leave.
        Returns {layer index: RMS before its rescaling}."""
        order, hooks = self.activated_layers()
        try:
            with torch.no_grad():
                self(x)
        finally:
            for h in hooks:
                h.remove()
        seen, layers = set(), []
        for m in order:  # a layer runs once per frame: keep its first call
            if id(m) not in seen:
                seen.add(id(m))
                layers.append(m)
        before = {}
        for k, layer in enumerate(layers):
            box = []

            def grab(m, inp, _out):  # both frames' calls of the guidance layers
                box.append(_pre_activation(m, inp[0]))
            h = layer.register_forward_hook(grab)
            try:
                with torch.no_grad():
                    self(x)
            finally:
                h.remove()
            pre = torch.cat([b.flatten() for b in box])
            rms = float(pre.pow(2).mean().sqrt())
            before[k] = rms
            if rms > 0 and math.isfinite(rms):
                with torch.no_grad():
                    layer.weight.mul_(target_rms / rms)
        return before

    # -----------------------------------------------------------------------------------------
    # Forward pass
    # -----------------------------------------------------------------------------------------

    def guidance(self, rgb, disp, frame):
        """Feature network for one frame (NCHW). Returns [F_6, F_5, F_4, F_3, F_2]."""
        conf = (disp != 0).to(disp.dtype)
        # RGB encoder: E2..E6.
        enc = {}
        x = rgb
        for lv in range(6):
            x = self.rgb_encoder[f"conv{lv + 1}a"](x)
            x = self.rgb_encoder[f"conv{lv + 1}b"](x)
            enc[lv + 1] = x
        # Depth encoder: pool then nconv; outputs (Dd_l, Dc_l) at levels 1..6.
        dd, dc = {}, {}
        d, c = disp, conf
        for k in range(6):
            d, c = ops.max_pool_normalized(d, c)
            d, c = self.depth_encoder[k](d, c, frame)
            dd[k + 1], dc[k + 1] = d, c
        # Depth decoder: (T_l, K_l), l = 6..2.
        td, tc = {}, {}
        t, k_ = self.depth_top(dd[6], dc[6], frame)
        td[6], tc[6] = t, k_
        for j in range(4):
            lv = 5 - j
            ud, uc = self.depth_up[j](t, k_, frame)
            ud, uc = ops.upsample_nearest2x(ud), ops.upsample_nearest2x(uc)
            t, k_ = self.depth_refine[j](ud + dd[lv], uc + dc[lv], frame)
            td[lv], tc[lv] = t, k_
        # RGB decoder: G_l, l = 6..2.
        g = {6: self.rgb_top(torch.cat([enc[6], tc[6]], dim=1))}
        for j in range(4):
            lv = 5 - j
            up = self.rgb_up[j](g[lv + 1])
            g[lv] = self.rgb_refine[j](torch.cat([up + enc[lv], tc[lv]], dim=1))
        # Fusion: F_i at levels 6..2.
        feats = []
        for i, lv in enumerate(DECODER_LEVELS):
            r = td[lv]
            for layer in self.fusion_depth[i]:
                r = layer(r)
            f = torch.cat([g[lv], r], dim=1)
            for layer in self.fusion_concat[i]:
                f = layer(f)
            feats.append(f)
        return feats

    def features(self, x):
        """Guidance features of both frames of network input x [B, 2, H, W, 4]:
        ([F_6 .. F_2] of frame t, [F_6 .. F_2] of frame t+1), as forward() computes them."""
        frames = x.permute(0, 1, 4, 2, 3)  # [B, 2, 4, H, W]
        return (self.guidance(frames[:, 0, :3], frames[:, 0, 3:4], 0),
                self.guidance(frames[:, 1, :3], frames[:, 1, 3:4], 1))

    def forward(self, x, output_size=None, keep_matching=False):
        if x.dim() != 5 or x.shape[1] != 2 or x.shape[4] != 4:
            raise ValueError(f"input must be [B, 2, H, W, 4], got {list(x.shape)}")
        h, w = x.shape[2], x.shape[3]
        if h % 64 or w % 64 or h == 0 or w == 0:
            raise ValueError(f"input H and W must be positive multiples of 64, got {h}x{w}")
        f1s, f2s = self.features(x)

        flows, matching = [], []
        up_flow = up_feat = None
        feat = flow = None
        for p, lv in enumerate(DECODER_LEVELS):
            f1, f2 = f1s[p], f2s[p]
            if p == 0:
                f2w, disp = f2, None
            else:
                disp = up_flow[:, 0:2] * (FLOW_SCALE / 2 ** lv)
                f2w = ops.bilinear_warp(f2, disp)
            if keep_matching:
                matching.append((f1, f2w, disp))
            cv = ops.cost_volume(f1, f2w)
            parts = [cv, f1, f2w] + ([up_flow, up_feat] if p > 0 else [])
            est = self.estimators[p]
            y = torch.cat(parts, dim=1)
            for name in ("conv1", "conv2", "conv3", "conv4", "conv_f"):
                y = est[name](y)
            feat = y
            flow = est["conv_w"](feat)
            flows.append(flow)
            if lv != 2:
                up_flow = est["deconv_up_flow"](flow)
                up_feat = est["deconv_up_feature"](feat)

        y = torch.cat([feat, flow], dim=1)
        for layer in self.context:
            y = layer(y)
        refined2 = flow + y

        out = None
        if output_size is not None:
            out = FLOW_SCALE * ops.legacy_bilinear_resize(refined2, tuple(output_size))
            out = _nhwc(out)
        multiscale = [_nhwc(f) for f in flows[:4]] + [_nhwc(refined2)]
        return NetworkOutputs(multiscale, _nhwc(flows[4]), out,
                              matching if keep_matching else None,
                              (f1s, f2s) if keep_matching else None)


def _pre_activation(layer, x):
    """What a Conv / Deconv layer computes from x before its lrelu."""
    if isinstance(layer, Conv):
        return ops.conv2d_same(x, layer.weight, layer.bias, layer.stride, layer.dilation)
    return ops.deconv4x4_same(x, layer.weight, layer.bias)


def _nhwc(t):
    return t.permute(0, 2, 3, 1).contiguous()


def count_parameters(model):
    return sum(p.numel() for p in model.tf_parameters().values())
