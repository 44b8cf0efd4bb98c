// The operators of the DeepLiDARFlow graph (reference-network.md section 2), on NHWC float32
// tensors (tensor.h). Two implementations:
//  - namespace ref:  plain loops, single-threaded, written for clarity; the ground truth;
//  - namespace fast: vectorised and multi-threaded (OpenMP worker pool, `num_threads`), with
//    convolutions through oneDNN when built with DLF_HAVE_DNNL (else a blocked direct kernel).
// Both compute the same function; tests compare them on random inputs (tolerance from float
// summation order only).
//
// Common conventions: output tensors are Reshape()d by the op (their storage is reused);
// an output must not alias an input. Kernels use the TensorFlow layouts of the checkpoint:
// conv [kh, kw, cin, cout], transposed conv [kh, kw, cout, cin]; biases [cout].
// `slope` is the leaky-ReLU slope applied after the bias: lrelu(x) = x > 0 ? x : slope*x;
// kLinear (= 1) means no activation. Shape mismatches are programming errors (DLF_CHECK).
#pragma once

#include <dlf/network/tensor.h>

#include <memory>
#include <vector>

namespace dlf::network {

/// Leaky-ReLU slope that means "no activation".
inline constexpr float kLinear = 1.0f;

/// Kernel of a standard (or transposed) convolution, pointing into memory owned elsewhere.
struct ConvKernel {
  const float* kernel = nullptr;  ///< TF layout: conv [kh,kw,cin,cout]; deconv [kh,kw,cout,cin]
  const float* bias = nullptr;    ///< [cout]; may be null (no bias)
  int kh = 3, kw = 3, cin = 0, cout = 0;
};

/// Kernel of a confidence convolution (section 2.3), with softplus already applied.
struct NConvKernel {
  const float* softplus_kernel = nullptr;  ///< S = softplus(W), [3,3,cin,cout]
  const float* bias = nullptr;             ///< b, [cout] (the stored [1,1,1,cout])
  int cin = 0, cout = 0;
};

/// TF 'SAME' padding for one axis: out = ceil(in/stride), pad_total = max((out-1)*stride +
/// (k-1)*dilation + 1 - in, 0), before = floor(pad_total/2), after = the rest.
struct SamePadding {
  int out, before, after;
};
SamePadding ComputeSamePadding(int in, int k, int stride, int dilation);

/// softplus(x) = log(1 + exp(x)), computed without overflow.
float Softplus(float x);

namespace ref {

/// 2-D convolution, TF 'SAME' zero padding, then bias and leaky ReLU.
/// in [n,h,w,cin] -> out [n, ceil(h/stride), ceil(w/stride), cout].
void Conv2D(const Tensor& in, const ConvKernel& k, int stride, int dilation, float slope,
            Tensor* out);

/// Transposed convolution 4x4, stride 2, 'SAME' (section 2.2): in [n,h,w,cin] ->
/// out [n,2h,2w,cout], out[2i+ky-1, 2j+kx-1, co] += in[i,j,ci] * K[ky,kx,co,ci]; then bias, act.
void ConvTranspose4x4s2(const Tensor& in, const ConvKernel& k, float slope, Tensor* out);

/// Confidence convolution (section 2.3), 3x3 stride 1 SAME:
/// den = conv(conf, S); num = conv(data*conf, S);
/// out_data = lrelu_0.2(num / (den + 1e-5) + b); out_conf = den / sum(S[..., co]).
void NConv(const Tensor& data, const Tensor& conf, const NConvKernel& k, Tensor* out_data,
           Tensor* out_conf);

/// Confidence max-pooling 2x2/2 VALID (section 2.4): out_conf = window max; out_data = data at
/// the first (row-major) argmax of conf, per channel.
void ConfMaxPool(const Tensor& data, const Tensor& conf, Tensor* out_data, Tensor* out_conf);

/// Nearest x2 upsampling (each pixel becomes a 2x2 block).
void UpsampleNearest2x(const Tensor& in, Tensor* out);

/// Bilinear backward warp (section 2.6) of `f2` [n,h,w,C] by displacement scale*flow[...,0:2]
/// (flow [n,h,w,>=2], channel 0 = u added to x, 1 = v added to y); corner indices clamped
/// independently to the image, weights unchanged.
void Warp(const Tensor& f2, const Tensor& flow, float scale, Tensor* out);

/// Cost volume, search range 4 (section 2.7): out[n,y,x,9*(dy+4)+(dx+4)] =
/// lrelu_slope( sum_c f1[y,x,c]*f2[y+dy,x+dx,c] / (81*C) ), f2 = 0 outside the image.
void CostVolume(const Tensor& f1, const Tensor& f2, float slope, Tensor* out);

/// out = lrelu_slope(in), element-wise.
void LeakyRelu(const Tensor& in, float slope, Tensor* out);

/// out = a + b (same shapes).
void Add(const Tensor& a, const Tensor& b, Tensor* out);

/// Concatenation along channels, in the given order (same n,h,w).
void Concat(const std::vector<const Tensor*>& parts, Tensor* out);

/// TF1 legacy resize_bilinear (align_corners=False, half_pixel_centers=False, section 2.8) to
/// [n, out_h, out_w, c]; a copy when the size is unchanged.
void ResizeBilinearLegacy(const Tensor& in, int out_h, int out_w, Tensor* out);

/// TF1 legacy resize_nearest_neighbor: src = min(floor(dst * (in/out)), in-1), float32 math.
void ResizeNearestLegacy(const Tensor& in, int out_h, int out_w, Tensor* out);

}  // namespace ref

namespace fast {

/// Which kernels a ConvOp may use (per op: a network sets them from NetworkOptions).
struct ConvKernels {
  /// oneDNN's convolutions when the library was built with oneDNN (HaveOneDnn()); false: the
  /// built-in direct kernel. Default true.
  bool onednn = true;
  /// With oneDNN, its Winograd F(4x4, 3x3) for the 3x3 stride-1 convolutions where it is
  /// faster (>= 32 inputs, >= 64 outputs, >= 400 output pixels). Winograd changes the rounding:
  /// about 3e-6 of the output's magnitude per convolution against the direct form. Default true.
  bool winograd = true;
};

/// A prepared (transposed) convolution: weights re-laid out once, execution plans cached per
/// input shape. With oneDNN, a plan is its direct NHWC convolution, or for the wide 3x3
/// stride-1 layers its Winograd F(4x4, 3x3) kernel (see ConvKernels); a dilated 3x3 layer
/// whose dilation d divides H and W runs as the undilated convolution over its d x d phase
/// images (space-to-batch) when those are large enough for Winograd. Scratch buffers are per
/// calling thread. Run() is not thread-safe on one object (it updates the cache).
class ConvOp {
 public:
  ConvOp();
  ~ConvOp();
  ConvOp(ConvOp&&) noexcept;
  ConvOp& operator=(ConvOp&&) noexcept;

  /// Standard convolution (k.kernel [kh,kw,cin,cout]) with the given stride and dilation.
  void InitConv(const ConvKernel& k, int stride, int dilation);
  /// Transposed 4x4/2 SAME convolution (k.kernel [4,4,cout,cin]).
  void InitDeconv(const ConvKernel& k);
  /// Convolution without bias used by the nconv (S [3,3,cin,cout]).
  void InitNConv(const NConvKernel& k);

  /// out = act(op(in) + bias), the same function as ref::Conv2D / ref::ConvTranspose4x4s2.
  void Run(const Tensor& in, float slope, Tensor* out, int num_threads);

  /// A chain of convolutions, out = ops[n-1](... ops[0](in)), each with activation `slope`,
  /// as Run() one after the other would give it. Where two consecutive convolutions both run
  /// Winograd on the same blocked layout, the intermediate stays in that layout (its activation
  /// applied in place): no conversion to NHWC and back between them. `temp` holds the NHWC
  /// intermediates of the other steps; in, temp and out must be distinct.
  static void RunChain(const std::vector<ConvOp*>& ops, const Tensor& in, float slope, Tensor* temp,
                       Tensor* out, int num_threads);

  /// Nconv (after InitNConv): the same function as ref::NConv. `scratch` is reused.
  void RunNConv(const Tensor& data, const Tensor& conf, Tensor* out_data, Tensor* out_conf,
                Tensor* scratch_in, Tensor* scratch_out, int num_threads);

  int cin() const;
  int cout() const;

  /// Selects the kernels (drops the cached plans); default ConvKernels{}.
  void SetKernels(const ConvKernels& kernels);
  /// True when Run() goes through oneDNN (built with it and kernels.onednn).
  bool UsesOneDnn() const;
  /// True when eligible shapes run through oneDNN's Winograd kernel.
  bool UsesWinograd() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

void ConfMaxPool(const Tensor& data, const Tensor& conf, Tensor* out_data, Tensor* out_conf,
                 int num_threads);
void UpsampleNearest2x(const Tensor& in, Tensor* out, int num_threads);
void Warp(const Tensor& f2, const Tensor& flow, float scale, Tensor* out, int num_threads);
void CostVolume(const Tensor& f1, const Tensor& f2, float slope, Tensor* out, int num_threads);
void Add(const Tensor& a, const Tensor& b, Tensor* out, int num_threads);
void Concat(const std::vector<const Tensor*>& parts, Tensor* out, int num_threads);
void ResizeBilinearLegacy(const Tensor& in, int out_h, int out_w, Tensor* out, int num_threads);
void ResizeNearestLegacy(const Tensor& in, int out_h, int out_w, Tensor* out, int num_threads);

/// True when the library was built with oneDNN.
bool HaveOneDnn();

}  // namespace fast
}  // namespace dlf::network
