// Optimised operators (see ops.h): OpenMP-parallel loops written for auto-vectorisation, and
// convolutions through oneDNN (DLF_HAVE_DNNL) or a blocked direct kernel.
#include <dlf/core/status.h>
#include <dlf/network/ops.h>

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <mutex>

#if DLF_HAVE_DNNL
#include <oneapi/dnnl/dnnl.hpp>
#endif

namespace dlf::network::fast {
namespace {

inline float Act(float v, float slope) { return v > 0 ? v : v * slope; }

// acc[p][co] += sum_ci in_p[ci] * w[ci][co] for P pixels (in_p = in + p * in_stride).
template <int P>
inline void MicroKernel(float* __restrict acc, const float* __restrict in, size_t in_stride,
                        const float* __restrict w, int cin, int cout) {
  for (int ci = 0; ci < cin; ++ci) {
    const float* __restrict wr = w + static_cast<size_t>(ci) * cout;
    for (int p = 0; p < P; ++p) {
      const float a = in[p * in_stride + ci];
      float* __restrict ap = acc + p * cout;
#pragma omp simd
      for (int co = 0; co < cout; ++co) ap[co] += a * wr[co];
    }
  }
}

#if DLF_HAVE_DNNL
dnnl::engine& Engine() {
  static dnnl::engine e(dnnl::engine::kind::cpu, 0);
  return e;
}

// The calling thread's oneDNN scratchpad for a primitive, grown to the largest one it has run.
dnnl::memory ScratchpadFor(const dnnl::memory::desc& md) {
  thread_local Tensor scratchpad;
  scratchpad.Reshape(1, 1, 1,
                     static_cast<int>((md.get_size() + sizeof(float) - 1) / sizeof(float)));
  return dnnl::memory(md, Engine(), scratchpad.data());
}

// The calling thread's two blocked buffers of the Winograd plans (input and output copies),
// shared by every op and by the chains of ConvOp::RunChain, grown to the largest use.
Tensor& BlockedScratch(int which) {
  thread_local Tensor buffers[2];
  return buffers[which];
}

// Executes a convolution primitive on src -> dst with its weights, bias and the calling
// thread's scratchpad (the caller waits on the stream).
void ExecuteConv(const dnnl::primitive& prim, const dnnl::memory& weights, const dnnl::memory& bias,
                 const dnnl::memory::desc& scratchpad_md, const dnnl::memory& src,
                 const dnnl::memory& dst, dnnl::stream& s) {
  prim.execute(s, {{DNNL_ARG_SRC, src},
                   {DNNL_ARG_WEIGHTS, weights},
                   {DNNL_ARG_BIAS, bias},
                   {DNNL_ARG_DST, dst},
                   {DNNL_ARG_SCRATCHPAD, ScratchpadFor(scratchpad_md)}});
}
#endif

}  // namespace

bool HaveOneDnn() { return DLF_HAVE_DNNL + 0 != 0; }

struct ConvOp::Impl {
  int kh = 3, kw = 3, cin = 0, cout = 0, stride = 1, dilation = 1;
  bool deconv = false;
  ConvKernels kernels;
  std::vector<float> w;                       // [kh][kw][cin][cout] for both kinds
  std::vector<float> bias;                    // [cout], zeros when absent
  std::vector<float> nconv_bias, nconv_sums;  // nconv only: b and sum of S per output channel
#if DLF_HAVE_DNNL
  // Deconvolution through oneDNN runs as a 3x3 stride-1 convolution (pad 1) with 4 * cout
  // outputs, one group of cout per output phase (py, px) = (oy % 2, ox % 2), followed by a
  // pixel shuffle. oneDNN's own deconvolution primitive reaches ~20 GMAC/s on these shapes,
  // its convolution ~175; the phase form does 9/4 of the multiply-adds (zero taps) and is
  // still about 4x faster. Tap map (oy = 2i + ky - 1): phase 0 takes rows i = a - 1, a through
  // ky = 3, 1; phase 1 takes rows i = a, a + 1 through ky = 2, 0 (columns alike).
  std::vector<float> phase_w;     // [3][3][cin][4 * cout]
  std::vector<float> phase_bias;  // [4 * cout]
  Tensor phase_out;               // [n, H, W, 4 * cout] scratch

  struct Plan {
    int n, h, w;
    float slope;
    int dilation;  // the dilation the plan runs (1 for the space-to-batch form)
    dnnl::primitive prim;
    dnnl::memory weights, bias;
    dnnl::memory::desc src_md, dst_md;
    dnnl::memory::desc scratchpad_md;
    // Winograd plans run on oneDNN's blocked layout: `to_blocked` reorders the NHWC input
    // into a blocked copy; the primitive writes a blocked output (nChw16c, no activation),
    // which BlockedToNhwc() converts back with the activation applied. The two blocked
    // buffers are per-thread scratch shared by all ops (BlockedScratch()), not per plan.
    bool winograd = false;
    dnnl::reorder to_blocked;
    dnnl::memory::desc blocked_src_md, blocked_dst_md;
  };
  std::vector<Plan> plans;

  Plan& GetPlan(int n, int h, int wd, int oh, int ow, float slope, int dil) {
    for (Plan& p : plans)
      if (p.n == n && p.h == h && p.w == wd && p.slope == slope && p.dilation == dil) return p;
    using tag = dnnl::memory::format_tag;
    using dt = dnnl::memory::data_type;
    // A deconvolution runs as its phase convolution (see phase_w): 3x3, 4 * cout outputs.
    const int pcout = deconv ? 4 * cout : cout, pkh = deconv ? 3 : kh, pkw = deconv ? 3 : kw;
    if (deconv) {
      oh = h;
      ow = wd;
    }
    dnnl::memory::desc src_md({n, cin, h, wd}, dt::f32, tag::nhwc);
    dnnl::memory::desc dst_md({n, pcout, oh, ow}, dt::f32, tag::nhwc);
    dnnl::memory::desc w_any({pcout, cin, pkh, pkw}, dt::f32, tag::any);
    dnnl::memory::desc b_md({pcout}, dt::f32, tag::x);
    // User-managed scratchpads: one per-thread buffer (ScratchpadFor) serves every primitive
    // instead of one allocation per primitive (Winograd's transform buffers reach ~40 MB).
    dnnl::primitive_attr attr, wino_attr;
    attr.set_scratchpad_mode(dnnl::scratchpad_mode::user);
    wino_attr.set_scratchpad_mode(dnnl::scratchpad_mode::user);
    if (slope != kLinear) {
      dnnl::post_ops po;
      po.append_eltwise(1.0f, dnnl::algorithm::eltwise_relu, slope, 0.0f);
      attr.set_post_ops(po);
    }
    Plan plan{n, h, wd, slope, dil, {}, {}, {}, src_md, dst_md, {}, false, {}, {}, {}};
    dnnl::memory::desc weights_md;
    if (UseWinograd(oh, ow, dil)) {
      // oneDNN's Winograd F(4x4, 3x3) (jit_wino_4x3) needs its blocked layouts and takes no
      // leaky-ReLU post-op; the activation is applied in BlockedToNhwc().
      dnnl::memory::desc any_src({n, cin, h, wd}, dt::f32, tag::any);
      dnnl::memory::desc any_dst({n, cout, oh, ow}, dt::f32, tag::any);
      try {
        dnnl::convolution_forward::desc d(dnnl::prop_kind::forward_inference,
                                          dnnl::algorithm::convolution_winograd, any_src, w_any,
                                          b_md, any_dst, {1, 1}, {1, 1}, {1, 1});
        dnnl::convolution_forward::primitive_desc pd(d, wino_attr, Engine());
        const dnnl::memory::desc blocked16({n, cout, oh, ow}, dt::f32, tag::nChw16c);
        if (pd.dst_desc() == blocked16) {
          weights_md = pd.weights_desc();
          plan.prim = dnnl::convolution_forward(pd);
          plan.scratchpad_md = pd.scratchpad_desc();
          plan.blocked_src_md = pd.src_desc();
          plan.blocked_dst_md = pd.dst_desc();
          plan.to_blocked = dnnl::reorder(dnnl::memory(src_md, Engine(), nullptr),
                                          dnnl::memory(plan.blocked_src_md, Engine(), nullptr));
          plan.winograd = true;
        }
      } catch (const dnnl::error&) {
        // Not available on this CPU or for this shape: the direct plan below.
      }
    }
    if (!plan.winograd && !deconv) {
      const SamePadding py = ComputeSamePadding(h, kh, stride, dil);
      const SamePadding px = ComputeSamePadding(wd, kw, stride, dil);
      dnnl::convolution_forward::desc d(dnnl::prop_kind::forward_inference,
                                        dnnl::algorithm::convolution_direct, src_md, w_any, b_md,
                                        dst_md, {stride, stride}, {dil - 1, dil - 1},
                                        {py.before, px.before}, {py.after, px.after});
      dnnl::convolution_forward::primitive_desc pd(d, attr, Engine());
      weights_md = pd.weights_desc();
      plan.prim = dnnl::convolution_forward(pd);
      plan.scratchpad_md = pd.scratchpad_desc();
    } else if (!plan.winograd) {
      dnnl::convolution_forward::desc d(dnnl::prop_kind::forward_inference,
                                        dnnl::algorithm::convolution_direct, src_md, w_any, b_md,
                                        dst_md, {1, 1}, {0, 0}, {1, 1}, {1, 1});
      dnnl::convolution_forward::primitive_desc pd(d, attr, Engine());
      weights_md = pd.weights_desc();
      plan.prim = dnnl::convolution_forward(pd);
      plan.scratchpad_md = pd.scratchpad_desc();
    }
    // Reorder the [kh][kw][cin][cout] (= hwio) weights once into the primitive's layout.
    float* user = deconv ? phase_w.data() : w.data();
    dnnl::memory user_w({{pcout, cin, pkh, pkw}, dt::f32, tag::hwio}, Engine(), user);
    plan.weights = dnnl::memory(weights_md, Engine());
    dnnl::stream s(Engine());
    dnnl::reorder(user_w, plan.weights).execute(s, user_w, plan.weights);
    s.wait();
    plan.bias = dnnl::memory(b_md, Engine(), deconv ? phase_bias.data() : bias.data());
    plans.push_back(std::move(plan));
    return plans.back();
  }

  // Winograd rule, from timings of oneDNN 2.6 on the development CPU (2 cores, AVX-512,
  // README.md, "Network speed"): 1.3-1.9x faster than the direct NHWC convolution, reorders
  // included, for 3x3 stride-1 convolutions with >= 64 outputs and >= 32 inputs on maps of
  // >= 400 pixels; slower for narrower layers and tiny maps.
  bool UseWinograd(int oh, int ow, int dil) const {
    return kernels.winograd && !deconv && kh == 3 && kw == 3 && stride == 1 && dil == 1 &&
           cin >= 32 && cout >= 64 && oh * ow >= 400;
  }

  // The space-to-batch form of a dilated 3x3 stride-1 convolution (TF's atrous convolution):
  // when d divides H and W, output pixel (d i + py, d j + px) reads only input pixels of the
  // same phase (py, px), so the convolution equals an undilated one (SAME padding 1) over the
  // d * d phase images [n d^2, H / d, W / d, C]. Used where those images are large enough for
  // the Winograd kernel (on the context network at 384x1216 the dilated direct kernels took a
  // third of the convolution time).
  bool UseSpaceToBatch(int h, int wd) const {
    const int d = dilation;
    return d > 1 && h % d == 0 && wd % d == 0 && UseWinograd(h / d, wd / d, 1);
  }

  void RunSpaceToBatch(const Tensor& in, float slope, Tensor* out, int num_threads);
  // A Winograd plan on in (phases 1) or on the d * d phase images of in (phases d).
  void RunWinograd(Plan& plan, const Tensor& in, int phases, float slope, Tensor* out,
                   int num_threads) const;
#endif

  // out (NHWC, already shaped [n, oh, ow, cout]) = act(blk), blk in nChw16c layout. With
  // phases d > 1, blk holds the d * d phase images of out (space-to-batch order, see
  // UseSpaceToBatch), each written back to its pixels.
  void BlockedToNhwc(const float* blk, float slope, Tensor* out, int phases,
                     int num_threads) const {
    const int d = phases, H = out->h() / d, W = out->w() / d, C = cout, CB = (C + 15) / 16;
    const int rows = out->n() * d * d * H;
#pragma omp parallel for num_threads(num_threads) schedule(static)
    for (int r = 0; r < rows; ++r) {
      const int b = r / H, y = r % H;
      const int n = b / (d * d), py = (b / d) % d, px = b % d;
      for (int cb = 0; cb < CB; ++cb) {
        const int nc = std::min(16, C - 16 * cb);
        const float* src = blk + ((static_cast<size_t>(b) * CB + cb) * H + y) * W * 16;
        float* dst = out->pixel(n, py + d * y, px) + 16 * cb;
        for (int x = 0; x < W; ++x) {
          const float* sp = src + 16 * x;
          float* dp = dst + static_cast<size_t>(d) * x * C;
#pragma omp simd
          for (int c = 0; c < nc; ++c) dp[c] = Act(sp[c], slope);
        }
      }
    }
  }

  void RunDirect(const Tensor& in, float slope, Tensor* out, int num_threads) const;
};

ConvOp::ConvOp() : impl_(std::make_unique<Impl>()) {}
ConvOp::~ConvOp() = default;
ConvOp::ConvOp(ConvOp&&) noexcept = default;
ConvOp& ConvOp::operator=(ConvOp&&) noexcept = default;
int ConvOp::cin() const { return impl_->cin; }
int ConvOp::cout() const { return impl_->cout; }

void ConvOp::SetKernels(const ConvKernels& kernels) {
  impl_->kernels = kernels;
#if DLF_HAVE_DNNL
  impl_->plans.clear();  // a cached plan may have been made for the other kernel
#endif
}
bool ConvOp::UsesOneDnn() const { return HaveOneDnn() && impl_->kernels.onednn; }
bool ConvOp::UsesWinograd() const { return UsesOneDnn() && impl_->kernels.winograd; }

void ConvOp::InitConv(const ConvKernel& k, int stride, int dilation) {
  Impl& m = *impl_;
  m = Impl();
  m.kh = k.kh;
  m.kw = k.kw;
  m.cin = k.cin;
  m.cout = k.cout;
  m.stride = stride;
  m.dilation = dilation;
  m.w.assign(k.kernel, k.kernel + static_cast<size_t>(k.kh) * k.kw * k.cin * k.cout);
  m.bias.assign(k.cout, 0.0f);
  if (k.bias) m.bias.assign(k.bias, k.bias + k.cout);
}

void ConvOp::InitDeconv(const ConvKernel& k) {
  DLF_CHECK(k.kh == 4 && k.kw == 4);
  InitConv(k, 2, 1);
  Impl& m = *impl_;
  m.deconv = true;
  // [ky][kx][co][ci] -> [ky][kx][ci][co]
  for (int t = 0; t < 16; ++t)
    for (int co = 0; co < k.cout; ++co)
      for (int ci = 0; ci < k.cin; ++ci)
        m.w[(static_cast<size_t>(t) * k.cin + ci) * k.cout + co] =
            k.kernel[(static_cast<size_t>(t) * k.cout + co) * k.cin + ci];
#if DLF_HAVE_DNNL
  // Phase convolution weights: kernel row r = dy + 1 of phase py uses deconv tap ky (or none).
  const int tap_of[2][3] = {{3, 1, -1}, {-1, 2, 0}};  // [phase][r] -> ky / kx, -1 = zero
  const int pc = 4 * k.cout;
  m.phase_w.assign(static_cast<size_t>(9) * k.cin * pc, 0.0f);
  m.phase_bias.resize(pc);
  for (int ph = 0; ph < 4; ++ph) {
    const int py = ph / 2, px = ph % 2;
    for (int co = 0; co < k.cout; ++co) m.phase_bias[ph * k.cout + co] = m.bias[co];
    for (int r = 0; r < 3; ++r)
      for (int q = 0; q < 3; ++q) {
        const int ky = tap_of[py][r], kx = tap_of[px][q];
        if (ky < 0 || kx < 0) continue;
        for (int ci = 0; ci < k.cin; ++ci)
          for (int co = 0; co < k.cout; ++co)
            m.phase_w[((static_cast<size_t>(r) * 3 + q) * k.cin + ci) * pc + ph * k.cout + co] =
                m.w[((static_cast<size_t>(ky) * 4 + kx) * k.cin + ci) * k.cout + co];
      }
  }
#endif
}

void ConvOp::InitNConv(const NConvKernel& k) {
  InitConv({k.softplus_kernel, nullptr, 3, 3, k.cin, k.cout}, 1, 1);
  Impl& m = *impl_;
  m.nconv_bias.assign(k.bias, k.bias + k.cout);
  std::vector<double> sums(k.cout, 0.0);
  for (int t = 0; t < 9 * k.cin; ++t)
    for (int co = 0; co < k.cout; ++co) sums[co] += m.w[static_cast<size_t>(t) * k.cout + co];
  m.nconv_sums.assign(sums.begin(), sums.end());
}

void ConvOp::Impl::RunDirect(const Tensor& in, float slope, Tensor* out, int num_threads) const {
  const int H = in.h(), W = in.w();
  int oh, ow, pad_t = 0, pad_l = 0;
  if (deconv) {
    oh = 2 * H;
    ow = 2 * W;
  } else {
    const SamePadding py = ComputeSamePadding(H, kh, stride, dilation);
    const SamePadding px = ComputeSamePadding(W, kw, stride, dilation);
    oh = py.out;
    ow = px.out;
    pad_t = py.before;
    pad_l = px.before;
  }
  out->Reshape(in.n(), oh, ow, cout);
  const size_t tap = static_cast<size_t>(cin) * cout;
  const int rows = in.n() * oh;
#pragma omp parallel num_threads(num_threads)
  {
    std::vector<float> accv(static_cast<size_t>(4) * cout);
    float* acc = accv.data();
#pragma omp for schedule(static)
    for (int r = 0; r < rows; ++r) {
      const int n = r / oh, oy = r % oh;
      for (int ox0 = 0; ox0 < ow; ox0 += 4) {
        const int np = std::min(4, ow - ox0);
        for (int p = 0; p < np; ++p) std::memcpy(acc + p * cout, bias.data(), sizeof(float) * cout);
        if (!deconv) {
          for (int ky = 0; ky < kh; ++ky) {
            const int iy = oy * stride - pad_t + ky * dilation;
            if (iy < 0 || iy >= H) continue;
            for (int kx = 0; kx < kw; ++kx) {
              const float* wk = w.data() + (static_cast<size_t>(ky) * kw + kx) * tap;
              const int ix0 = ox0 * stride - pad_l + kx * dilation;
              const int ixl = (ox0 + np - 1) * stride - pad_l + kx * dilation;
              if (np == 4 && ix0 >= 0 && ixl < W) {
                MicroKernel<4>(acc, in.pixel(n, iy, ix0), static_cast<size_t>(stride) * cin, wk,
                               cin, cout);
              } else {
                for (int p = 0; p < np; ++p) {
                  const int ix = ix0 + p * stride;
                  if (ix < 0 || ix >= W) continue;
                  MicroKernel<1>(acc + p * cout, in.pixel(n, iy, ix), 0, wk, cin, cout);
                }
              }
            }
          }
        } else {
          // Gather form: output (oy, ox) receives input (i, j) through tap (ky, kx) with
          // oy = 2i + ky - 1, ox = 2j + kx - 1.
          for (int p = 0; p < np; ++p) {
            const int ox = ox0 + p;
            for (int ky = (oy + 1) & 1; ky < 4; ky += 2) {
              const int i = (oy + 1 - ky) / 2;
              if (i < 0 || i >= H) continue;
              for (int kx = (ox + 1) & 1; kx < 4; kx += 2) {
                const int j = (ox + 1 - kx) / 2;
                if (j < 0 || j >= W) continue;
                MicroKernel<1>(acc + p * cout, in.pixel(n, i, j), 0,
                               w.data() + (static_cast<size_t>(ky) * 4 + kx) * tap, cin, cout);
              }
            }
          }
        }
        for (int p = 0; p < np; ++p) {
          float* dst = out->pixel(n, oy, ox0 + p);
          for (int co = 0; co < cout; ++co) dst[co] = Act(acc[p * cout + co], slope);
        }
      }
    }
  }
}

#if DLF_HAVE_DNNL
// The phase images of in, b = (n d + py) d + px: phase(b, i, j) = in(n, d i + py, d j + px),
// channels [c0, c0 + nc) of each pixel, to dst + b * b_stride + i * row_stride + j * px_stride.
void GatherPhases(const Tensor& in, int d, int c0, int nc, float* dst, size_t b_stride,
                  size_t row_stride, size_t px_stride, int num_threads) {
  const int h = in.h() / d, w = in.w() / d, C = in.c();
  const int rows = in.n() * d * d * h;
#pragma omp parallel for num_threads(num_threads) schedule(static)
  for (int r = 0; r < rows; ++r) {
    const int b = r / h, i = r % h;
    const int nn = b / (d * d), py = (b / d) % d, px = b % d;
    const float* src = in.pixel(nn, d * i + py, px) + c0;
    float* row = dst + b * b_stride + i * row_stride;
    for (int j = 0; j < w; ++j)
      std::memcpy(row + j * px_stride, src + static_cast<size_t>(d) * j * C, sizeof(float) * nc);
  }
}

void ConvOp::Impl::RunWinograd(Plan& plan, const Tensor& in, int phases, float slope, Tensor* out,
                               int num_threads) const {
  // Per-thread scratch for the blocked copies, grown to the largest plan run on the thread.
  Tensor& scratch_src = BlockedScratch(0);
  Tensor& scratch_dst = BlockedScratch(1);
  scratch_src.Reshape(1, 1, 1, static_cast<int>(plan.blocked_src_md.get_size() / sizeof(float)));
  scratch_dst.Reshape(1, 1, 1, static_cast<int>(plan.blocked_dst_md.get_size() / sizeof(float)));
  dnnl::memory bsrc(plan.blocked_src_md, Engine(), scratch_src.data());
  dnnl::memory bdst(plan.blocked_dst_md, Engine(), scratch_dst.data());
  omp_set_num_threads(num_threads);
  dnnl::stream s(Engine());
  const int d = phases, h = in.h() / d, w = in.w() / d;
  const dnnl::memory::desc nchw16c({plan.n, cin, h, w}, dnnl::memory::data_type::f32,
                                   dnnl::memory::format_tag::nChw16c);
  if (d > 1 && cin % 16 == 0 && plan.blocked_src_md == nchw16c) {
    // The phase images gathered straight into the kernel's blocked layout, 16 channels at a
    // time: blocked(b, cb, i, j, 0..15) = phase(b, i, j, 16 cb ..).
    const int cb_count = cin / 16;
    const size_t plane = static_cast<size_t>(h) * w * 16;
    for (int cb = 0; cb < cb_count; ++cb)
      GatherPhases(in, d, 16 * cb, 16, scratch_src.data() + cb * plane, cb_count * plane,
                   static_cast<size_t>(w) * 16, 16, num_threads);
  } else if (d > 1) {
    // Another layout: the phase images in NHWC, then oneDNN's reorder.
    thread_local Tensor phase_nhwc;
    phase_nhwc.Reshape(plan.n, h, w, cin);
    GatherPhases(in, d, 0, cin, phase_nhwc.data(), static_cast<size_t>(h) * w * cin,
                 static_cast<size_t>(w) * cin, cin, num_threads);
    dnnl::memory src(plan.src_md, Engine(), phase_nhwc.data());
    plan.to_blocked.execute(s, src, bsrc);
  } else {
    dnnl::memory src(plan.src_md, Engine(), const_cast<float*>(in.data()));
    plan.to_blocked.execute(s, src, bsrc);
  }
  ExecuteConv(plan.prim, plan.weights, plan.bias, plan.scratchpad_md, bsrc, bdst, s);
  s.wait();
  BlockedToNhwc(scratch_dst.data(), slope, out, phases, num_threads);
}

void ConvOp::Impl::RunSpaceToBatch(const Tensor& in, float slope, Tensor* out, int num_threads) {
  const int d = dilation, n = in.n(), H = in.h(), W = in.w(), h = H / d, w = W / d;
  out->Reshape(n, H, W, cout);
  Plan& plan = GetPlan(n * d * d, h, w, h, w, slope, 1);
  if (plan.winograd) {
    RunWinograd(plan, in, d, slope, out, num_threads);
    return;
  }
  // No Winograd kernel on this CPU: the undilated direct plan on the phase images, then the
  // phases written back. (thread_local buffers: the OpenMP workers get them through pointers.)
  thread_local Tensor phase_in_buffer, phase_out_buffer;
  Tensor* phase_in = &phase_in_buffer;
  Tensor* phase_out = &phase_out_buffer;
  phase_in->Reshape(n * d * d, h, w, cin);
  phase_out->Reshape(n * d * d, h, w, cout);
  GatherPhases(in, d, 0, cin, phase_in->data(), static_cast<size_t>(h) * w * cin,
               static_cast<size_t>(w) * cin, cin, num_threads);
  dnnl::memory src(plan.src_md, Engine(), phase_in->data());
  dnnl::memory dst(plan.dst_md, Engine(), phase_out->data());
  omp_set_num_threads(num_threads);
  dnnl::stream s(Engine());
  ExecuteConv(plan.prim, plan.weights, plan.bias, plan.scratchpad_md, src, dst, s);
  s.wait();
  const int rows = n * d * d * h;
#pragma omp parallel for num_threads(num_threads) schedule(static)
  for (int r = 0; r < rows; ++r) {
    const int b = r / h, i = r % h;
    const int nn = b / (d * d), py = (b / d) % d, px = b % d;
    const float* src_row = phase_out->pixel(b, i, 0);
    float* dst_row = out->pixel(nn, d * i + py, px);
    for (int j = 0; j < w; ++j)
      std::memcpy(dst_row + static_cast<size_t>(d) * j * cout,
                  src_row + static_cast<size_t>(j) * cout, sizeof(float) * cout);
  }
}
#endif

void ConvOp::Run(const Tensor& in, float slope, Tensor* out, int num_threads) {
  Impl& m = *impl_;
  DLF_CHECK(in.c() == m.cin && in.data() != out->data());
#if DLF_HAVE_DNNL
  if (!m.kernels.onednn) {
    m.RunDirect(in, slope, out, num_threads);
    return;
  }
  int oh, ow;
  if (m.deconv) {
    oh = 2 * in.h();
    ow = 2 * in.w();
  } else {
    oh = ComputeSamePadding(in.h(), m.kh, m.stride, m.dilation).out;
    ow = ComputeSamePadding(in.w(), m.kw, m.stride, m.dilation).out;
  }
  if (!m.deconv && m.UseSpaceToBatch(in.h(), in.w())) {
    m.RunSpaceToBatch(in, slope, out, num_threads);
    return;
  }
  out->Reshape(in.n(), oh, ow, m.cout);
  Impl::Plan& plan = m.GetPlan(in.n(), in.h(), in.w(), oh, ow, slope, m.dilation);
  dnnl::memory src(plan.src_md, Engine(), const_cast<float*>(in.data()));
  if (plan.winograd) {
    m.RunWinograd(plan, in, 1, slope, out, num_threads);
    return;
  }
  if (m.deconv) m.phase_out.Reshape(in.n(), in.h(), in.w(), 4 * m.cout);
  dnnl::memory dst(plan.dst_md, Engine(), m.deconv ? m.phase_out.data() : out->data());
  omp_set_num_threads(num_threads);
  dnnl::stream s(Engine());
  ExecuteConv(plan.prim, plan.weights, plan.bias, plan.scratchpad_md, src, dst, s);
  s.wait();
  if (m.deconv) {
    // Pixel shuffle: out(2a + py, 2b + px, co) = phase_out(a, b, (2 py + px) * cout + co).
    const int H = in.h(), W = in.w(), C = m.cout;
    const int rows = in.n() * H;
    const Tensor& po = m.phase_out;
#pragma omp parallel for num_threads(num_threads) schedule(static)
    for (int rr = 0; rr < rows; ++rr) {
      const int n = rr / H, a = rr % H;
      for (int b = 0; b < W; ++b) {
        const float* src_px = po.pixel(n, a, b);
        for (int ph = 0; ph < 4; ++ph)
          std::memcpy(out->pixel(n, 2 * a + ph / 2, 2 * b + ph % 2), src_px + ph * C,
                      sizeof(float) * C);
      }
    }
  }
#else
  m.RunDirect(in, slope, out, num_threads);
#endif
}

void ConvOp::RunChain(const std::vector<ConvOp*>& ops, const Tensor& in, float slope, Tensor* temp,
                      Tensor* out, int num_threads) {
  DLF_CHECK(!ops.empty() && temp != out && &in != out && &in != temp);
  // NHWC ping-pong: step i writes to out when the number of steps left is odd, so that the
  // last one lands in out.
  const Tensor* cur = &in;
  size_t i = 0;
  auto nhwc_dst = [&](size_t last) { return (ops.size() - 1 - last) % 2 == 0 ? out : temp; };
#if DLF_HAVE_DNNL
  while (i < ops.size()) {
    // The longest run of Winograd plans from op i whose layouts match end to end.
    std::vector<Impl::Plan*> run;
    for (size_t j = i; j < ops.size(); ++j) {
      Impl& m = *ops[j]->impl_;
      if (!m.kernels.onednn || m.deconv || m.dilation != 1 || m.stride != 1 || m.kh != 3 ||
          m.kw != 3 || m.cin != (j == i ? cur->c() : ops[j - 1]->impl_->cout) ||
          !m.UseWinograd(cur->h(), cur->w(), 1))
        break;
      Impl::Plan& plan = m.GetPlan(cur->n(), cur->h(), cur->w(), cur->h(), cur->w(), slope, 1);
      // A blocked intermediate must have no padding channels (cout a multiple of 16): the
      // next layer reads every channel of the blocked layout.
      if (!plan.winograd ||
          (!run.empty() && (ops[j - 1]->impl_->cout % 16 != 0 ||
                            !(run.back()->blocked_dst_md == plan.blocked_src_md))))
        break;
      run.push_back(&plan);
    }
    if (run.size() < 2) {
      Tensor* dst = nhwc_dst(i);
      ops[i]->Run(*cur, slope, dst, num_threads);
      cur = dst;
      ++i;
      continue;
    }
    // Blocked ping-pong buffers of the run: the thread's two Winograd scratch buffers.
    Tensor* a = &BlockedScratch(0);
    Tensor* b = &BlockedScratch(1);
    omp_set_num_threads(num_threads);
    dnnl::stream s(Engine());
    for (size_t k = 0; k < run.size(); ++k) {
      Impl::Plan& plan = *run[k];
      const Impl& m = *ops[i + k]->impl_;
      b->Reshape(1, 1, 1, static_cast<int>(plan.blocked_dst_md.get_size() / sizeof(float)));
      if (k == 0) {
        a->Reshape(1, 1, 1, static_cast<int>(plan.blocked_src_md.get_size() / sizeof(float)));
        dnnl::memory src(plan.src_md, Engine(), const_cast<float*>(cur->data()));
        dnnl::memory bsrc(plan.blocked_src_md, Engine(), a->data());
        plan.to_blocked.execute(s, src, bsrc);
      }
      dnnl::memory bsrc(plan.blocked_src_md, Engine(), a->data());
      dnnl::memory bdst(plan.blocked_dst_md, Engine(), b->data());
      ExecuteConv(plan.prim, plan.weights, plan.bias, plan.scratchpad_md, bsrc, bdst, s);
      s.wait();
      if (k + 1 < run.size()) {
        // The activation in place on the blocked output, which the next step reads as is.
        float* v = b->data();
        const size_t count = b->size();
#pragma omp parallel for simd num_threads(num_threads) schedule(static)
        for (size_t q = 0; q < count; ++q) v[q] = Act(v[q], slope);
        std::swap(a, b);
      } else {
        Tensor* dst = nhwc_dst(i + k);
        dst->Reshape(cur->n(), cur->h(), cur->w(), m.cout);
        m.BlockedToNhwc(b->data(), slope, dst, 1, num_threads);
        cur = dst;
      }
    }
    i += run.size();
  }
#else
  for (; i < ops.size(); ++i) {
    Tensor* dst = nhwc_dst(i);
    ops[i]->Run(*cur, slope, dst, num_threads);
    cur = dst;
  }
#endif
}

void ConvOp::RunNConv(const Tensor& data, const Tensor& conf, Tensor* out_data, Tensor* out_conf,
                      Tensor* scratch_in, Tensor* scratch_out, int num_threads) {
  Impl& m = *impl_;
  DLF_CHECK(data.SameShape(conf) && data.c() == m.cin && !m.nconv_bias.empty());
  // One convolution over a batch of 2n images: [conf ; data * conf] (same kernel S).
  const int n = data.n();
  const size_t half = data.size();
  scratch_in->Reshape(2 * n, data.h(), data.w(), data.c());
  float* si = scratch_in->data();
  std::memcpy(si, conf.data(), half * sizeof(float));
  const float* d = data.data();
  const float* c = conf.data();
#pragma omp parallel for simd num_threads(num_threads) schedule(static)
  for (size_t i = 0; i < half; ++i) si[half + i] = d[i] * c[i];
  Run(*scratch_in, kLinear, scratch_out, num_threads);
  const int H = scratch_out->h(), W = scratch_out->w(), C = m.cout;
  out_data->Reshape(n, H, W, C);
  out_conf->Reshape(n, H, W, C);
  const size_t pixels = static_cast<size_t>(n) * H * W;
  const float* den = scratch_out->data();
  const float* num = den + pixels * C;
  const float* b = m.nconv_bias.data();
  const float* sums = m.nconv_sums.data();
  float* od = out_data->data();
  float* oc = out_conf->data();
#pragma omp parallel for num_threads(num_threads) schedule(static)
  for (size_t p = 0; p < pixels; ++p) {
    const size_t o = p * C;
#pragma omp simd
    for (int co = 0; co < C; ++co) {
      const float dd = den[o + co];
      od[o + co] = Act(num[o + co] / (dd + 1e-5f) + b[co], 0.2f);
      oc[o + co] = dd / sums[co];
    }
  }
}

void ConfMaxPool(const Tensor& data, const Tensor& conf, Tensor* out_data, Tensor* out_conf,
                 int num_threads) {
  DLF_CHECK(data.SameShape(conf));
  const int oh = data.h() / 2, ow = data.w() / 2, C = data.c();
  out_data->Reshape(data.n(), oh, ow, C);
  out_conf->Reshape(data.n(), oh, ow, C);
  const int rows = data.n() * oh;
#pragma omp parallel for num_threads(num_threads) schedule(static)
  for (int r = 0; r < rows; ++r) {
    const int n = r / oh, y = r % oh;
    for (int x = 0; x < ow; ++x) {
      const float* c00 = conf.pixel(n, 2 * y, 2 * x);
      const float* c01 = c00 + C;
      const float* c10 = conf.pixel(n, 2 * y + 1, 2 * x);
      const float* c11 = c10 + C;
      const float* d00 = data.pixel(n, 2 * y, 2 * x);
      const float* d01 = d00 + C;
      const float* d10 = data.pixel(n, 2 * y + 1, 2 * x);
      const float* d11 = d10 + C;
      float* oc = out_conf->pixel(n, y, x);
      float* od = out_data->pixel(n, y, x);
#pragma omp simd
      for (int c = 0; c < C; ++c) {
        float best = c00[c], val = d00[c];
        if (c01[c] > best) {
          best = c01[c];
          val = d01[c];
        }
        if (c10[c] > best) {
          best = c10[c];
          val = d10[c];
        }
        if (c11[c] > best) {
          best = c11[c];
          val = d11[c];
        }
        oc[c] = best;
        od[c] = val;
      }
    }
  }
}

void UpsampleNearest2x(const Tensor& in, Tensor* out, int num_threads) {
  out->Reshape(in.n(), 2 * in.h(), 2 * in.w(), in.c());
  const int rows = out->n() * out->h();
  const size_t bytes = sizeof(float) * in.c();
#pragma omp parallel for num_threads(num_threads) schedule(static)
  for (int r = 0; r < rows; ++r) {
    const int n = r / out->h(), y = r % out->h();
    for (int x = 0; x < out->w(); ++x)
      std::memcpy(out->pixel(n, y, x), in.pixel(n, y / 2, x / 2), bytes);
  }
}

void Warp(const Tensor& f2, const Tensor& flow, float scale, Tensor* out, int num_threads) {
  DLF_CHECK(flow.n() == f2.n() && flow.h() == f2.h() && flow.w() == f2.w() && flow.c() >= 2);
  const int H = f2.h(), W = f2.w(), C = f2.c();
  out->Reshape(f2.n(), H, W, C);
  const int rows = f2.n() * H;
#pragma omp parallel for num_threads(num_threads) schedule(static)
  for (int r = 0; r < rows; ++r) {
    const int n = r / H, y = r % H;
    for (int x = 0; x < W; ++x) {
      const float u = flow.at(n, y, x, 0) * scale, v = flow.at(n, y, x, 1) * scale;
      const float fu = std::floor(u), fv = std::floor(v);
      const float ax = u - fu, ay = v - fv;
      // Clamp in float first so that huge displacements cannot overflow the int conversion.
      const float x0f = std::clamp(static_cast<float>(x) + fu, -1.0f, static_cast<float>(W));
      const float y0f = std::clamp(static_cast<float>(y) + fv, -1.0f, static_cast<float>(H));
      const int x0 = static_cast<int>(x0f), y0 = static_cast<int>(y0f);
      const int cx0 = std::clamp(x0, 0, W - 1), cx1 = std::clamp(x0 + 1, 0, W - 1);
      const int cy0 = std::clamp(y0, 0, H - 1), cy1 = std::clamp(y0 + 1, 0, H - 1);
      const float w00 = (1 - ay) * (1 - ax), w01 = (1 - ay) * ax, w10 = ay * (1 - ax),
                  w11 = ay * ax;
      const float* p00 = f2.pixel(n, cy0, cx0);
      const float* p01 = f2.pixel(n, cy0, cx1);
      const float* p10 = f2.pixel(n, cy1, cx0);
      const float* p11 = f2.pixel(n, cy1, cx1);
      float* o = out->pixel(n, y, x);
#pragma omp simd
      for (int c = 0; c < C; ++c) o[c] = w00 * p00[c] + w01 * p01[c] + w10 * p10[c] + w11 * p11[c];
    }
  }
}

void CostVolume(const Tensor& f1, const Tensor& f2, float slope, Tensor* out, int num_threads) {
  DLF_CHECK(f1.SameShape(f2));
  const int H = f1.h(), W = f1.w(), C = f1.c();
  out->Reshape(f1.n(), H, W, 81);
  const float norm = 1.0f / static_cast<float>(C);
  const int rows = f1.n() * H;
#pragma omp parallel for num_threads(num_threads) schedule(static)
  for (int r = 0; r < rows; ++r) {
    const int n = r / H, y = r % H;
    for (int x = 0; x < W; ++x) {
      const float* a = f1.pixel(n, y, x);
      float* o = out->pixel(n, y, x);
      for (int dy = -4; dy <= 4; ++dy) {
        const int yy = y + dy;
        for (int dx = -4; dx <= 4; ++dx) {
          const int xx = x + dx;
          float s = 0.0f;
          if (yy >= 0 && yy < H && xx >= 0 && xx < W) {
            const float* b = f2.pixel(n, yy, xx);
#pragma omp simd reduction(+ : s)
            for (int c = 0; c < C; ++c) s += a[c] * b[c];
          }
          o[9 * (dy + 4) + (dx + 4)] = Act((s * norm) / 81.0f, slope);
        }
      }
    }
  }
}

void Add(const Tensor& a, const Tensor& b, Tensor* out, int num_threads) {
  DLF_CHECK(a.SameShape(b));
  out->Reshape(a.n(), a.h(), a.w(), a.c());
  const float* pa = a.data();
  const float* pb = b.data();
  float* po = out->data();
  const size_t n = a.size();
#pragma omp parallel for simd num_threads(num_threads) schedule(static)
  for (size_t i = 0; i < n; ++i) po[i] = pa[i] + pb[i];
}

void Concat(const std::vector<const Tensor*>& parts, Tensor* out, int num_threads) {
  DLF_CHECK(!parts.empty());
  int C = 0;
  for (const Tensor* p : parts) {
    DLF_CHECK(p->n() == parts[0]->n() && p->h() == parts[0]->h() && p->w() == parts[0]->w());
    C += p->c();
  }
  out->Reshape(parts[0]->n(), parts[0]->h(), parts[0]->w(), C);
  const long pixels = static_cast<long>(out->n()) * out->h() * out->w();
#pragma omp parallel for num_threads(num_threads) schedule(static)
  for (long p = 0; p < pixels; ++p) {
    float* o = out->data() + p * C;
    for (const Tensor* t : parts) {
      std::memcpy(o, t->data() + p * t->c(), sizeof(float) * t->c());
      o += t->c();
    }
  }
}

void ResizeBilinearLegacy(const Tensor& in, int out_h, int out_w, Tensor* out, int num_threads) {
  out->Reshape(in.n(), out_h, out_w, in.c());
  const float sy = static_cast<float>(in.h()) / static_cast<float>(out_h);
  const float sx = static_cast<float>(in.w()) / static_cast<float>(out_w);
  const int C = in.c(), rows = in.n() * out_h;
#pragma omp parallel for num_threads(num_threads) schedule(static)
  for (int r = 0; r < rows; ++r) {
    const int n = r / out_h, y = r % out_h;
    const float fy = static_cast<float>(y) * sy;
    const int y0 = static_cast<int>(std::floor(fy));
    const int y1 = std::min(static_cast<int>(std::ceil(fy)), in.h() - 1);
    const float ay = fy - static_cast<float>(y0);
    for (int x = 0; x < out_w; ++x) {
      const float fx = static_cast<float>(x) * sx;
      const int x0 = static_cast<int>(std::floor(fx));
      const int x1 = std::min(static_cast<int>(std::ceil(fx)), in.w() - 1);
      const float ax = fx - static_cast<float>(x0);
      const float* tl = in.pixel(n, y0, x0);
      const float* tr = in.pixel(n, y0, x1);
      const float* bl = in.pixel(n, y1, x0);
      const float* br = in.pixel(n, y1, x1);
      float* o = out->pixel(n, y, x);
      for (int c = 0; c < C; ++c) {
        const float top = tl[c] + (tr[c] - tl[c]) * ax, bottom = bl[c] + (br[c] - bl[c]) * ax;
        o[c] = top + (bottom - top) * ay;
      }
    }
  }
}

void ResizeNearestLegacy(const Tensor& in, int out_h, int out_w, Tensor* out, int num_threads) {
  out->Reshape(in.n(), out_h, out_w, in.c());
  const float sy = static_cast<float>(in.h()) / static_cast<float>(out_h);
  const float sx = static_cast<float>(in.w()) / static_cast<float>(out_w);
  const int rows = in.n() * out_h;
  const size_t bytes = sizeof(float) * in.c();
#pragma omp parallel for num_threads(num_threads) schedule(static)
  for (int r = 0; r < rows; ++r) {
    const int n = r / out_h, y = r % out_h;
    const int iy = std::min(static_cast<int>(std::floor(static_cast<float>(y) * sy)), in.h() - 1);
    for (int x = 0; x < out_w; ++x) {
      const int ix = std::min(static_cast<int>(std::floor(static_cast<float>(x) * sx)), in.w() - 1);
      std::memcpy(out->pixel(n, y, x), in.pixel(n, iy, ix), bytes);
    }
  }
}

}  // namespace dlf::network::fast
