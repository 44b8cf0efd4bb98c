// Native forward pass of DeepLiDARFlow (reference-network.md): load a weights file once, then
// map (I0, I1, sparse D0, sparse D1) to dense scene flow.
#pragma once

#include <dlf/core/status.h>
#include <dlf/core/types.h>
#include <dlf/core/util.h>
#include <dlf/network/tensor.h>
#include <dlf/network/weights.h>

#include <array>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include <opencv2/core.hpp>

namespace dlf::network {

/// Options of the forward pass.
struct NetworkOptions {
  /// Worker threads for the optimised operators (>= 1; default 2). Ignored by kReference.
  int num_threads = 2;
  /// kOptimized: vectorised / multi-threaded ops (oneDNN convolutions when available);
  /// kReference: the plain single-threaded reference ops (slow; for testing).
  enum class Backend { kOptimized, kReference } backend = Backend::kOptimized;
  /// Accept tensors in the weights file beyond the expected list (default: error).
  bool allow_extra_tensors = false;
  /// Record per-operator wall time of each forward pass (see LastOpTimes()).
  bool profile_ops = false;
  /// kOptimized: oneDNN's convolutions when built with it (fast::HaveOneDnn()); false: the
  /// built-in direct kernel. Per network (fast::ConvKernels). Default true.
  bool use_onednn = true;
  /// kOptimized with oneDNN: its Winograd F(4x4, 3x3) on the wide 3x3 stride-1 layers (about
  /// 3e-6 relative rounding difference per convolution). Default true.
  bool use_winograd = true;
  /// Free the work tensors of a forward pass when it ends instead of keeping them for the next
  /// one: about 0.35 GB less held between frames at 1242x375 (memory the refinements of the
  /// frame then reuse), at no cost in time under tcmalloc; under glibc's malloc the next pass
  /// pays for the memory again (about 0.4 s at that size). Default: whether tcmalloc is the
  /// process's allocator (TcmallocIsTheAllocator(); true in the dlf-* tools).
  bool release_work_buffers = TcmallocIsTheAllocator();

  Status Validate() const;  ///< num_threads in [1, 256]
};

/// Optional intermediate results of one forward pass (network grid, NHWC, batch 1).
struct NetworkOutputs {
  /// Per-level flows w_6, w_5, w_4, w_3, w_2: [1, H/2^l, W/2^l, 4], in units of
  /// (full-resolution pixels)/20, channels (u, v, d0, d1).
  std::array<Tensor, 5> flows;
  Tensor refined2;  ///< w_2 + context residual, [1, H/4, W/4, 4], same units
  Tensor output;    ///< 20 * legacy bilinear resize of refined2 to the network input size, pixels
  /// Depth-decoder confidences K6, K5, K4, K3, K2 (section 3.3) of frame t [0] and t+1 [1].
  std::array<std::array<Tensor, 5>, 2> confidences;
};

/// The network with its weights. Safe to call from several threads at once: calls on one
/// object are serialised by an internal mutex (they share the reused work buffers); use one
/// object per thread for parallel throughput.
class DeepLiDARFlow {
 public:
  /// Loads and checks the weights (LoadWeights) and prepares the operators.
  static Result<std::unique_ptr<DeepLiDARFlow>> Load(const std::string& weights_path,
                                                     const NetworkOptions& options = {});
  /// Builds from already loaded weights.
  static Result<std::unique_ptr<DeepLiDARFlow>> Create(Weights weights,
                                                       const NetworkOptions& options = {});
  ~DeepLiDARFlow();

  /// Scene flow at input resolution.
  ///  - image0, image1: CV_8UC3, R,G,B order, same size (frames t and t+1);
  ///  - disp0, disp1: CV_32FC1 sparse disparities in pixels of frames t and t+1, each on its own
  ///    frame's grid, same size as the images; 0, negative or NaN = no LiDAR sample (an
  ///    all-missing map is valid); +-inf is an error.
  /// Preprocessing per the weights' input rule (FORMAT.md): resize64 nearest-resizes to
  /// 64*round(H/64) x 64*round(W/64) (halves round up, at least 64) and resizes the output back;
  /// crop64 centre-crops to multiples of 64 and leaves pixels outside the crop NaN. Where the
  /// frame was resized and the weights' flow_units are network pixels, u and v are rescaled to
  /// input pixels (u * W / W', v * H / H').
  /// Returns (u, v, d0, d1) in pixels on frame t's grid. `extras` (optional) receives the
  /// network-grid intermediates.
  Result<SceneFlow> Estimate(const cv::Mat& image0, const cv::Mat& image1, const cv::Mat& disp0,
                             const cv::Mat& disp1, NetworkOutputs* extras = nullptr);

  /// Network-level forward pass. `input`: [2, H, W, 4] (frame t, frame t+1; channels
  /// R-mean, G-mean, B-mean, normalised disparity * mask; 0 = no LiDAR), H and W positive
  /// multiples of 64, finite. Fills `outputs` (flows, refined2, output, confidences).
  Status Forward(const Tensor& input, NetworkOutputs* outputs);

  /// Builds the [2, H', W', 4] network input from frames (the preprocessing of Estimate).
  /// `crop` receives the crop window in input pixels (whole image for resize64).
  Result<Tensor> Preprocess(const cv::Mat& image0, const cv::Mat& image1, const cv::Mat& disp0,
                            const cv::Mat& disp1, cv::Rect* crop) const;

  const Widths& widths() const;
  const Preprocessing& preprocessing() const;
  const std::map<std::string, std::string>& metadata() const;
  /// Seconds per operator kind (conv, deconv, nconv, pool, warp, cost_volume, resize, other)
  /// of the last forward pass; empty unless options.profile_ops.
  std::map<std::string, double> LastOpTimes() const;

 private:
  DeepLiDARFlow();
  struct Impl;
  std::unique_ptr<Impl> impl_;
  mutable std::mutex mutex_;
};

/// The network input size for an image of h x w under `rule` (FORMAT.md); error when the
/// image is smaller than 64 pixels on a side under crop64, or empty.
Result<cv::Size> NetworkInputSize(int h, int w, InputRule rule);

}  // namespace dlf::network
