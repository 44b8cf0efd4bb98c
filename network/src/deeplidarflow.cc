// The DeepLiDARFlow graph (reference-network.md section 3) on top of the operators of ops.h.
// GCC 12 reports a false -Wrestrict inside std::string concatenation (GCC bug 105329).
#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ == 12
#pragma GCC diagnostic ignored "-Wrestrict"
#endif
#include <dlf/network/deeplidarflow.h>

#include <dlf/network/ops.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <string>

namespace dlf::network {
namespace {

constexpr float kAct = 0.1f;  // lrelu slope of every tf.layers conv / deconv and the cost volume

struct ConvLayer {
  ConvKernel k;
  int stride = 1, dilation = 1;
  bool deconv = false;
  fast::ConvOp op;
};

struct NConvLayer {
  std::vector<float> softplus;
  std::array<const float*, 2> bias{};  // frame t, frame t+1
  int cin = 0, cout = 0;
  std::array<fast::ConvOp, 2> op;
  NConvKernel Kernel(int f) const { return {softplus.data(), bias[f], cin, cout}; }
};

// The work tensors of one frame's guidance network (section 3), reused across forward passes.
// Index k is the scale (encoder level k + 1 for the encoders; decoder scale k = 1..5).
struct GuidanceBuffers {
  Tensor img, disp, conf;                         // the frame split into image, disparity, mask
  std::array<Tensor, 6> enc_a, enc;               // RGB encoder: conv_a, conv_b outputs
  std::array<Tensor, 6> pool_d, pool_c;           // depth encoder: max-pooled disparity, confidence
  std::array<Tensor, 6> enc_d, enc_c;             // depth encoder: after the nconv
  std::array<Tensor, 6> dec_d, dec_c;             // depth decoder T_k, K_k (k = 1..5)
  std::array<Tensor, 6> guided;                   // RGB decoder G_k (k = 1..5)
  std::array<Tensor, 5> fused;                    // fusion outputs F_0..F_4, coarse to fine
  Tensor up_d, up_c, up_d2, up_c2, sum_d, sum_c;  // depth decoder scratch
  Tensor deconv, skip_sum, cat;                   // RGB decoder scratch
  Tensor r0, r1, q0, q1;                          // fusion scratch
};

// The work tensors of the scene-flow decoder and the context network.
struct DecoderBuffers {
  Tensor warped, cost, est_in, e0, e1, feat, up_flow, up_feat;
  std::array<Tensor, 7> flow;  // flow[level], levels 2..6
  Tensor ctx_in, c0, c1;
};

}  // namespace

struct DeepLiDARFlow::Impl {
  Weights weights;
  NetworkOptions options;
  // Layers.
  std::array<ConvLayer, 6> enc_a, enc_b;
  std::array<NConvLayer, 6> denc;
  NConvLayer dtop;
  std::array<NConvLayer, 5> dup, dref;  // index k = 1..4
  ConvLayer conv_pyr_top;
  std::array<ConvLayer, 5> rgb_deconv, rgb_refine;  // index k = 1..4
  std::array<std::array<ConvLayer, 4>, 5> fuse_depth, fuse_concat;
  std::array<std::array<ConvLayer, 6>, 5> est;  // [p][conv1..4, conv_f, conv_w]
  std::array<ConvLayer, 5> up_flow, up_feat;    // p = 0..3
  std::array<ConvLayer, 7> ctx;
  // Work buffers, reused across forward passes.
  std::array<GuidanceBuffers, 2> guidance_ws;  // frames t, t+1
  DecoderBuffers decoder_ws;
  Tensor nconv_in, nconv_out;  // the optimised nconv's scratch
  std::map<std::string, double> times;

  // NetworkOptions::release_work_buffers: the next pass allocates them again.
  void ReleaseWorkBuffers() {
    guidance_ws = {};
    decoder_ws = {};
    nconv_in = Tensor();
    nconv_out = Tensor();
  }

  bool Ref() const { return options.backend == NetworkOptions::Backend::kReference; }
  int threads() const { return options.num_threads; }

  template <typename F>
  void Timed(const char* kind, F&& f) {
    if (!options.profile_ops) {
      f();
      return;
    }
    const auto t0 = std::chrono::steady_clock::now();
    f();
    times[kind] += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }

  void InitConv(ConvLayer* L, const std::string& path, int stride = 1, int dilation = 1,
                bool deconv = false) {
    const std::vector<float>& k = weights.Get(path + "/kernel");
    const std::vector<float>& b = weights.Get(path + "/bias");
    const int cout = static_cast<int>(b.size());
    const int ksz = deconv ? 4 : (path.find("conv_pyr_top") != std::string::npos ? 1 : 3);
    const int cin = static_cast<int>(k.size() / (static_cast<size_t>(ksz) * ksz * cout));
    L->k = {k.data(), b.data(), ksz, ksz, cin, cout};
    L->stride = stride;
    L->dilation = dilation;
    L->deconv = deconv;
    if (deconv)
      L->op.InitDeconv(L->k);
    else
      L->op.InitConv(L->k, stride, dilation);
    L->op.SetKernels(Kernels());
  }

  fast::ConvKernels Kernels() const { return {options.use_onednn, options.use_winograd}; }

  void InitNConv(NConvLayer* L, const std::string& kernel_path, const std::string& bias_path0,
                 const std::string& bias_path1) {
    const std::vector<float>& raw = weights.Get(kernel_path);
    L->bias = {weights.Get(bias_path0).data(), weights.Get(bias_path1).data()};
    L->cout = static_cast<int>(weights.Get(bias_path0).size());
    L->cin = static_cast<int>(raw.size() / (9 * static_cast<size_t>(L->cout)));
    L->softplus.resize(raw.size());
    for (size_t i = 0; i < raw.size(); ++i) L->softplus[i] = Softplus(raw[i]);
    for (int f = 0; f < 2; ++f) {
      L->op[f].InitNConv(L->Kernel(f));
      L->op[f].SetKernels(Kernels());
    }
  }

  void Init() {
    const std::string G = "model/guidance_network/";
    const std::string E = G + "rgb_features_encoder_decoder/";
    const std::string Cn = G + "rgb_guidance_connections";
    const std::string F = G + "final_scene_flow_tensors";
    for (int k = 0; k < 6; ++k) {
      InitConv(&enc_a[k], E + "conv" + std::to_string(k + 1) + "a", 2);
      InitConv(&enc_b[k], E + "conv" + std::to_string(k + 1) + "b");
      InitNConv(&denc[k], Cn + "/kernels_" + std::to_string(k) + "b",
                Cn + "/biases" + std::to_string(k) + "b",
                Cn + "_1/biases" + std::to_string(k) + "b");
    }
    InitNConv(&dtop, F + "/kernels__pyr_top", F + "/biases_pyr_top", F + "_1/biases_pyr_top");
    for (int k = 4; k >= 1; --k) {
      const std::string up = "/upsampling" + std::to_string(k + 1) + "to" + std::to_string(k);
      InitNConv(&dup[k],
                F + up + "/kernels_" + std::to_string(k + 2) + "to" + std::to_string(k + 1),
                F + up + "/biases" + std::to_string(k + 2) + "to" + std::to_string(k + 1),
                F + "_1" + up + "/biases" + std::to_string(k + 2) + "to" + std::to_string(k + 1));
      const std::string rf = "/refine" + std::to_string(k);
      InitNConv(&dref[k], F + rf + "/kernels_refinement", F + rf + "/biasesrefinement",
                F + "_1" + rf + "/biasesrefinement");
      InitConv(&rgb_deconv[k],
               F + "/deconv_upsample" + std::to_string(k + 1) + "to" + std::to_string(k), 2, 1,
               true);
      InitConv(&rgb_refine[k], F + "/conv_refine" + std::to_string(k));
    }
    InitConv(&conv_pyr_top, F + "/conv_pyr_top");
    const char* abcd[4] = {"a", "b", "c", "d"};
    for (int i = 0; i < 5; ++i)
      for (int j = 0; j < 4; ++j) {
        InitConv(&fuse_depth[i][j], F + "/convdepth_refine_" + abcd[j] + std::to_string(i));
        InitConv(&fuse_concat[i][j], F + "/convconcat_refine_" + abcd[j] + std::to_string(i));
      }
    const char* names[6] = {"conv1", "conv2", "conv3", "conv4", "conv_f", "conv_w"};
    for (int p = 0; p < 5; ++p) {
      const std::string P = "model/scene_flow_estimator_" + std::to_string(6 - p) + "/";
      for (int j = 0; j < 6; ++j) InitConv(&est[p][j], P + names[j]);
      if (p < 4) {
        InitConv(&up_flow[p], P + "deconv_up_flow", 2, 1, true);
        InitConv(&up_feat[p], P + "deconv_up_feature", 2, 1, true);
      }
    }
    const int dil[7] = {1, 2, 4, 8, 16, 1, 1};
    for (int j = 0; j < 7; ++j)
      InitConv(&ctx[j], "model/context_network/conv" + std::to_string(j + 1), 1, dil[j]);
  }

  // ---- operator dispatch ----
  void Conv(ConvLayer& L, const Tensor& in, float slope, Tensor* out) {
    Timed(L.deconv ? "deconv" : "conv", [&] {
      if (Ref()) {
        if (L.deconv)
          ref::ConvTranspose4x4s2(in, L.k, slope, out);
        else
          ref::Conv2D(in, L.k, L.stride, L.dilation, slope, out);
      } else {
        L.op.Run(in, slope, out, threads());
      }
    });
  }
  // Convolutions one after the other with the same activation (ConvOp::RunChain: consecutive
  // Winograd layers keep their intermediates in the blocked layout). temp: an intermediate.
  void ConvChain(const std::vector<ConvLayer*>& layers, const Tensor& in, float slope, Tensor* temp,
                 Tensor* out) {
    Timed("conv", [&] {
      if (Ref()) {
        const Tensor* cur = &in;
        for (size_t i = 0; i < layers.size(); ++i) {
          Tensor* dst = (layers.size() - 1 - i) % 2 == 0 ? out : temp;
          ref::Conv2D(*cur, layers[i]->k, layers[i]->stride, layers[i]->dilation, slope, dst);
          cur = dst;
        }
        return;
      }
      std::vector<fast::ConvOp*> ops;
      for (ConvLayer* L : layers) ops.push_back(&L->op);
      fast::ConvOp::RunChain(ops, in, slope, temp, out, threads());
    });
  }
  void NConv(NConvLayer& L, int f, const Tensor& d, const Tensor& c, Tensor* od, Tensor* oc) {
    Timed("nconv", [&] {
      if (Ref())
        ref::NConv(d, c, L.Kernel(f), od, oc);
      else
        L.op[f].RunNConv(d, c, od, oc, &nconv_in, &nconv_out, threads());
    });
  }
  void Pool(const Tensor& d, const Tensor& c, Tensor* od, Tensor* oc) {
    Timed("pool", [&] {
      Ref() ? ref::ConfMaxPool(d, c, od, oc) : fast::ConfMaxPool(d, c, od, oc, threads());
    });
  }
  void Up(const Tensor& in, Tensor* out) {
    Timed("other", [&] {
      Ref() ? ref::UpsampleNearest2x(in, out) : fast::UpsampleNearest2x(in, out, threads());
    });
  }
  void Add(const Tensor& a, const Tensor& b, Tensor* out) {
    Timed("other", [&] { Ref() ? ref::Add(a, b, out) : fast::Add(a, b, out, threads()); });
  }
  void Cat(const std::vector<const Tensor*>& parts, Tensor* out) {
    Timed("other", [&] { Ref() ? ref::Concat(parts, out) : fast::Concat(parts, out, threads()); });
  }
  void WarpOp(const Tensor& f2, const Tensor& flow, float scale, Tensor* out) {
    Timed("warp", [&] {
      Ref() ? ref::Warp(f2, flow, scale, out) : fast::Warp(f2, flow, scale, out, threads());
    });
  }
  void Cost(const Tensor& a, const Tensor& b, Tensor* out) {
    Timed("cost_volume", [&] {
      Ref() ? ref::CostVolume(a, b, kAct, out) : fast::CostVolume(a, b, kAct, out, threads());
    });
  }
  void Bilinear(const Tensor& in, int h, int w, Tensor* out) {
    Timed("resize", [&] {
      Ref() ? ref::ResizeBilinearLegacy(in, h, w, out)
            : fast::ResizeBilinearLegacy(in, h, w, out, threads());
    });
  }

  // ---- graph ----
  // Guidance network of frame f (section 3.1 to 3.5): input [1,H,W,4] -> F{f}_{0..4}.
  void Guidance(int f, const Tensor& frame, NetworkOutputs* outs) {
    GuidanceBuffers& g = guidance_ws[f];
    const int H = frame.h(), W = frame.w();
    g.img.Reshape(1, H, W, 3);
    g.disp.Reshape(1, H, W, 1);
    g.conf.Reshape(1, H, W, 1);
    for (size_t i = 0; i < static_cast<size_t>(H) * W; ++i) {
      const float* s = frame.data() + 4 * i;
      g.img.data()[3 * i] = s[0];
      g.img.data()[3 * i + 1] = s[1];
      g.img.data()[3 * i + 2] = s[2];
      g.disp.data()[i] = s[3];
      g.conf.data()[i] = s[3] != 0.0f ? 1.0f : 0.0f;  // confidence rebuilt from disparity != 0
    }
    // RGB encoder.
    const Tensor* x = &g.img;
    for (int k = 0; k < 6; ++k) {
      Conv(enc_a[k], *x, kAct, &g.enc_a[k]);
      Conv(enc_b[k], g.enc_a[k], kAct, &g.enc[k]);
      x = &g.enc[k];
    }
    // Depth encoder.
    const Tensor* d = &g.disp;
    const Tensor* c = &g.conf;
    for (int k = 0; k < 6; ++k) {
      Pool(*d, *c, &g.pool_d[k], &g.pool_c[k]);
      NConv(denc[k], f, g.pool_d[k], g.pool_c[k], &g.enc_d[k], &g.enc_c[k]);
      d = &g.enc_d[k];
      c = &g.enc_c[k];
    }
    // Depth decoder.
    NConv(dtop, f, g.enc_d[5], g.enc_c[5], &g.dec_d[5], &g.dec_c[5]);
    for (int k = 4; k >= 1; --k) {
      NConv(dup[k], f, g.dec_d[k + 1], g.dec_c[k + 1], &g.up_d, &g.up_c);
      Up(g.up_d, &g.up_d2);
      Up(g.up_c, &g.up_c2);
      Add(g.up_d2, g.enc_d[k], &g.sum_d);
      Add(g.up_c2, g.enc_c[k], &g.sum_c);
      NConv(dref[k], f, g.sum_d, g.sum_c, &g.dec_d[k], &g.dec_c[k]);
    }
    // RGB decoder guided by the depth confidences.
    Cat({&g.enc[5], &g.dec_c[5]}, &g.cat);
    Conv(conv_pyr_top, g.cat, kAct, &g.guided[5]);
    for (int k = 4; k >= 1; --k) {
      Conv(rgb_deconv[k], g.guided[k + 1], kAct, &g.deconv);
      Add(g.deconv, g.enc[k], &g.skip_sum);
      Cat({&g.skip_sum, &g.dec_c[k]}, &g.cat);
      Conv(rgb_refine[k], g.cat, kAct, &g.guided[k]);
    }
    // Fusion modules.
    for (int i = 0; i < 5; ++i) {
      const int k = 5 - i;
      Conv(fuse_depth[i][0], g.dec_d[k], kAct, &g.r0);
      Conv(fuse_depth[i][1], g.r0, kAct, &g.r1);
      Conv(fuse_depth[i][2], g.r1, kAct, &g.r0);
      Conv(fuse_depth[i][3], g.r0, kAct, &g.r1);
      Cat({&g.guided[k], &g.r1}, &g.cat);
      ConvChain({&fuse_concat[i][0], &fuse_concat[i][1], &fuse_concat[i][2], &fuse_concat[i][3]},
                g.cat, kAct, &g.q0, &g.fused[i]);
    }
    if (outs) {
      for (int i = 0; i < 5; ++i) outs->confidences[f][i] = g.dec_c[5 - i].Clone();
    }
  }

  void Forward(const Tensor& input, NetworkOutputs* outs) {
    times.clear();
    const int H = input.h(), W = input.w();
    const size_t frame_size = static_cast<size_t>(H) * W * 4;
    for (int f = 0; f < 2; ++f) {
      const Tensor frame =
          Tensor::View(const_cast<float*>(input.data()) + f * frame_size, 1, H, W, 4);
      Guidance(f, frame, outs);
    }
    // Scene-flow decoder, p = 0..4 (level 6 - p).
    DecoderBuffers& w = decoder_ws;
    for (int p = 0; p < 5; ++p) {
      const int level = 6 - p;
      const Tensor& F1 = guidance_ws[0].fused[p];
      const Tensor& F2 = guidance_ws[1].fused[p];
      const Tensor* F2w = &F2;
      if (p > 0) {
        WarpOp(F2, w.up_flow, 20.0f / static_cast<float>(1 << level), &w.warped);
        F2w = &w.warped;
      }
      Cost(F1, *F2w, &w.cost);
      if (p == 0)
        Cat({&w.cost, &F1, F2w}, &w.est_in);
      else
        Cat({&w.cost, &F1, F2w, &w.up_flow, &w.up_feat}, &w.est_in);
      ConvChain({&est[p][0], &est[p][1], &est[p][2], &est[p][3]}, w.est_in, kAct, &w.e0, &w.e1);
      Conv(est[p][4], w.e1, kAct, &w.feat);
      Conv(est[p][5], w.feat, kLinear, &w.flow[level]);
      if (p < 4) {
        Conv(up_flow[p], w.flow[level], kLinear, &w.up_flow);
        Conv(up_feat[p], w.feat, kLinear, &w.up_feat);
      }
    }
    // Context network.
    Cat({&w.feat, &w.flow[2]}, &w.ctx_in);
    const Tensor* x = &w.ctx_in;
    for (int j = 0; j < 7; ++j) {
      Tensor* out = j % 2 ? &w.c1 : &w.c0;
      Conv(ctx[j], *x, j < 6 ? kAct : kLinear, out);
      x = out;
    }
    Add(w.flow[2], *x, &outs->refined2);
    for (int p = 0; p < 5; ++p) outs->flows[p] = w.flow[6 - p].Clone();
    Bilinear(outs->refined2, H, W, &outs->output);
    for (size_t i = 0; i < outs->output.size(); ++i) outs->output.data()[i] *= 20.0f;
  }
};

Status NetworkOptions::Validate() const {
  if (num_threads < 1 || num_threads > 256)
    return Status::Error("NetworkOptions.num_threads must be in [1, 256]");
  return Status::Ok();
}

Result<cv::Size> NetworkInputSize(int h, int w, InputRule rule) {
  if (h <= 0 || w <= 0) return Status::Error("empty image");
  if (rule == InputRule::kResize64) {
    auto r = [](int v) { return std::max(1, (v + 32) / 64) * 64; };  // 64*round(v/64), halves up
    return cv::Size(r(w), r(h));
  }
  if (h < 64 || w < 64)
    return Status::Error("image " + std::to_string(w) + "x" + std::to_string(h) +
                         " is smaller than 64x64, the minimum for the crop64 input rule");
  return cv::Size(w / 64 * 64, h / 64 * 64);
}

DeepLiDARFlow::DeepLiDARFlow() : impl_(std::make_unique<Impl>()) {}
DeepLiDARFlow::~DeepLiDARFlow() = default;

Result<std::unique_ptr<DeepLiDARFlow>> DeepLiDARFlow::Load(const std::string& path,
                                                           const NetworkOptions& options) {
  DLF_RETURN_IF_ERROR(options.Validate());
  DLF_ASSIGN_OR_RETURN(Weights w, LoadWeights(path, options.allow_extra_tensors));
  return Create(std::move(w), options);
}

Result<std::unique_ptr<DeepLiDARFlow>> DeepLiDARFlow::Create(Weights weights,
                                                             const NetworkOptions& options) {
  DLF_RETURN_IF_ERROR(options.Validate());
  DLF_RETURN_IF_ERROR(weights.widths.Validate());
  for (const TensorSpec& s : ExpectedTensors(weights.widths)) {
    auto it = weights.tensors.find(s.name);
    int64_t n = 1;
    for (int64_t d : s.shape) n *= d;
    if (it == weights.tensors.end() || static_cast<int64_t>(it->second.size()) != n)
      return Status::Error("weights: tensor '" + s.name + "' missing or of the wrong size");
  }
  std::unique_ptr<DeepLiDARFlow> net(new DeepLiDARFlow());
  net->impl_->weights = std::move(weights);
  net->impl_->options = options;
  net->impl_->Init();
  return net;
}

const Widths& DeepLiDARFlow::widths() const { return impl_->weights.widths; }
const Preprocessing& DeepLiDARFlow::preprocessing() const { return impl_->weights.preprocessing; }
const std::map<std::string, std::string>& DeepLiDARFlow::metadata() const {
  return impl_->weights.metadata;
}
std::map<std::string, double> DeepLiDARFlow::LastOpTimes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return impl_->times;
}

Status DeepLiDARFlow::Forward(const Tensor& input, NetworkOutputs* outputs) {
  if (outputs == nullptr) return Status::Error("Forward: outputs must not be null");
  if (input.n() != 2 || input.c() != 4)
    return Status::Error("Forward: input must have shape [2, H, W, 4], got [" +
                         std::to_string(input.n()) + ", " + std::to_string(input.h()) + ", " +
                         std::to_string(input.w()) + ", " + std::to_string(input.c()) + "]");
  if (input.h() <= 0 || input.w() <= 0 || input.h() % 64 != 0 || input.w() % 64 != 0)
    return Status::Error("Forward: input height and width must be positive multiples of 64, got " +
                         std::to_string(input.h()) + "x" + std::to_string(input.w()));
  for (size_t i = 0; i < input.size(); ++i)
    if (!std::isfinite(input.data()[i]))
      return Status::Error("Forward: input holds a non-finite value (NaN or inf) at element " +
                           std::to_string(i));
  std::lock_guard<std::mutex> lock(mutex_);
  impl_->Forward(input, outputs);
  if (impl_->options.release_work_buffers) impl_->ReleaseWorkBuffers();
  return Status::Ok();
}

Result<Tensor> DeepLiDARFlow::Preprocess(const cv::Mat& image0, const cv::Mat& image1,
                                         const cv::Mat& disp0, const cv::Mat& disp1,
                                         cv::Rect* crop) const {
  const cv::Mat* imgs[2] = {&image0, &image1};
  const cv::Mat* disps[2] = {&disp0, &disp1};
  for (int f = 0; f < 2; ++f) {
    if (imgs[f]->empty() || imgs[f]->type() != CV_8UC3)
      return Status::Error("image" + std::to_string(f) +
                           ": expected a non-empty 8-bit 3-channel RGB image");
    if (disps[f]->type() != CV_32FC1)
      return Status::Error("disp" + std::to_string(f) + ": expected a CV_32FC1 disparity map");
  }
  if (image0.size() != image1.size())
    return Status::Error("images of different sizes: image0 " + std::to_string(image0.cols) + "x" +
                         std::to_string(image0.rows) + ", image1 " + std::to_string(image1.cols) +
                         "x" + std::to_string(image1.rows));
  for (int f = 0; f < 2; ++f)
    if (disps[f]->size() != image0.size())
      return Status::Error("disp" + std::to_string(f) + " is " + std::to_string(disps[f]->cols) +
                           "x" + std::to_string(disps[f]->rows) + " but the images are " +
                           std::to_string(image0.cols) + "x" + std::to_string(image0.rows));
  const Preprocessing& pp = impl_->weights.preprocessing;
  const int H = image0.rows, W = image0.cols;
  DLF_ASSIGN_OR_RETURN(cv::Size ns, NetworkInputSize(H, W, pp.input_rule));
  cv::Rect window(0, 0, W, H);
  if (pp.input_rule == InputRule::kCrop64)
    window = cv::Rect((W - ns.width) / 2, (H - ns.height) / 2, ns.width, ns.height);
  // Full-resolution input of the window (float64 math, then float32, as the authors).
  Tensor full(2, window.height, window.width, 4);
  for (int f = 0; f < 2; ++f)
    for (int y = 0; y < window.height; ++y) {
      const uint8_t* ip = imgs[f]->ptr<uint8_t>(window.y + y) + 3 * window.x;
      const float* dp = disps[f]->ptr<float>(window.y + y) + window.x;
      for (int x = 0; x < window.width; ++x) {
        float* o = full.pixel(f, y, x);
        for (int c = 0; c < 3; ++c)
          o[c] = static_cast<float>(ip[3 * x + c] / 255.0 - pp.rgb_mean[c]);
        const float d = dp[x];
        if (std::isinf(d))
          return Status::Error("disp" + std::to_string(f) + ": infinite disparity at (" +
                               std::to_string(window.x + x) + ", " + std::to_string(window.y + y) +
                               ")");
        o[3] = (d > 0) ? static_cast<float>((static_cast<double>(d) - pp.disp_mean) / pp.disp_std)
                       : 0.0f;
      }
    }
  if (crop) *crop = window;
  if (ns.height == window.height && ns.width == window.width) return full;
  Tensor out;
  ref::ResizeNearestLegacy(full, ns.height, ns.width, &out);
  return out;
}

Result<SceneFlow> DeepLiDARFlow::Estimate(const cv::Mat& image0, const cv::Mat& image1,
                                          const cv::Mat& disp0, const cv::Mat& disp1,
                                          NetworkOutputs* extras) {
  cv::Rect window;
  DLF_ASSIGN_OR_RETURN(Tensor input, Preprocess(image0, image1, disp0, disp1, &window));
  NetworkOutputs local;
  NetworkOutputs* outs = extras ? extras : &local;
  DLF_RETURN_IF_ERROR(Forward(input, outs));
  const Tensor* net = &outs->output;
  Tensor resized;
  if (window.height != input.h() || window.width != input.w()) {
    ref::ResizeBilinearLegacy(outs->refined2, window.height, window.width, &resized);
    // Flow in network-grid pixels becomes input pixels (FlowUnits); d0, d1 are left as they
    // are: the LiDAR input gives them in input pixels.
    const bool rescale = impl_->weights.preprocessing.flow_units == FlowUnits::kNetworkPixels;
    const float gain[4] = {20.0f * (rescale ? static_cast<float>(window.width) / input.w() : 1.0f),
                           20.0f * (rescale ? static_cast<float>(window.height) / input.h() : 1.0f),
                           20.0f, 20.0f};
    for (size_t i = 0; i < resized.size(); ++i) resized.data()[i] *= gain[i % 4];
    net = &resized;
  }
  SceneFlow sf = SceneFlow::Create(image0.rows, image0.cols);
  cv::Mat* planes[4] = {&sf.u, &sf.v, &sf.d0, &sf.d1};
  for (int y = 0; y < window.height; ++y)
    for (int x = 0; x < window.width; ++x) {
      const float* o = net->pixel(0, y, x);
      for (int c = 0; c < 4; ++c) planes[c]->at<float>(window.y + y, window.x + x) = o[c];
    }
  return sf;
}

}  // namespace dlf::network
