// DeepLiDARFlow weights: the safetensors file of network/FORMAT.md, checked against the
// tensor list of reference-network.md section 10 (generated from the channel widths).
#pragma once

#include <dlf/core/status.h>

#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace dlf::network {

/// Channel widths of the graph (metadata key `dlf.widths`); defaults are the authors'.
struct Widths {
  std::vector<int> pyramid{16, 32, 64, 96, 128, 196};   ///< 6 entries: encoder/decoder level k+1
  int fusion_depth = 16;                                ///< convdepth_refine_* width
  int fusion_out = 64;                                  ///< convconcat_refine_* width (feature F)
  std::vector<int> estimator{128, 128, 96, 64, 32};     ///< conv1..conv4, conv_f of each estimator
  std::vector<int> context{128, 128, 128, 96, 64, 32};  ///< context conv1..conv6

  /// Sizes (6, 5, 6 entries) and positivity.
  Status Validate() const;
  /// Parses the JSON object of FORMAT.md; missing keys keep their defaults.
  static Result<Widths> FromJson(const std::string& json);
  std::string ToJson() const;
};

/// How a frame of arbitrary size becomes a network input (FORMAT.md "Input-size rules").
enum class InputRule {
  kResize64,  ///< nearest-resize to 64*round(H/64) x 64*round(W/64) (KITTI); ties round up
  kCrop64,    ///< centre-crop to 64*floor(H/64) x 64*floor(W/64) (FT3D)
};

/// What a pixel of the network's u, v outputs measures (FORMAT.md "Input-size rules"). It
/// matters only where the input rule resizes the frame (W' != W or H' != H).
enum class FlowUnits {
  /// Pixels of the input frame: the output is used as it is. The authors' KITTI fine-tuning
  /// resized its frames and scored the resized-back output against the frames' own flow, so
  /// their weights output input pixels (reference-network.md section 9, item 8).
  kInputPixels,
  /// Pixels of the network's input grid: after the resize back, u is multiplied by W / W' and
  /// v by H / H'. A model trained on unresized crops (this project's trainer) measures here.
  kNetworkPixels,
};

/// Preprocessing constants (metadata key `dlf.preprocessing`, required in a weights file). The
/// member defaults are the authors' KITTI constants; Kitti() and Ft3d() are the named sets of
/// the two published checkpoints (reference-network.md, "Preprocessing").
struct Preprocessing {
  std::array<double, 3> rgb_mean{0.3791041, 0.39846687, 0.38367166};  ///< subtracted from RGB/255
  double disp_mean = 28.1591;  ///< disparity normalisation (d - mean) / std, pixels
  double disp_std = 19.9899;
  InputRule input_rule = InputRule::kResize64;
  /// JSON key `flow_units`, "input" (the default when absent) or "network".
  FlowUnits flow_units = FlowUnits::kInputPixels;

  Status Validate() const;  ///< finite values, std > 0
  /// KITTI fine-tuned checkpoint: rgb_mean [0.3791041, 0.39846687, 0.38367166], disparity
  /// 28.1591 +- 19.9899, resize64.
  static Preprocessing Kitti();
  /// FlyingThings3D checkpoint: rgb_mean [0.424101, 0.40341005, 0.36796424], disparity
  /// 41.232 +- 35.423, crop64.
  static Preprocessing Ft3d();
  /// Kitti() for "KITTI", Ft3d() for "FT3D"; else an error naming `dataset`.
  static Result<Preprocessing> ForDataset(const std::string& dataset);
  static Result<Preprocessing> FromJson(const std::string& json);
  std::string ToJson() const;
};

/// One expected tensor: checkpoint name and TF-layout shape.
struct TensorSpec {
  std::string name;
  std::vector<int64_t> shape;
};

/// Every tensor the graph needs for `w`, in section 10 order (257 for the authors' widths).
std::vector<TensorSpec> ExpectedTensors(const Widths& w);

/// A loaded and checked weights file. All tensors are float32 (F16 files are converted).
struct Weights {
  Widths widths;
  Preprocessing preprocessing;
  std::string provenance;                             ///< `dlf.provenance`, may be empty
  std::map<std::string, std::string> metadata;        ///< all metadata as stored
  std::map<std::string, std::vector<float>> tensors;  ///< name -> row-major values

  /// The values of an expected tensor (aborts when absent: LoadWeights checked them).
  const std::vector<float>& Get(const std::string& name) const;
};

/// Reads and checks a weights file. Metadata: `dlf.format` must be `deeplidarflow-weights`
/// and `dlf.format_version` `1`; `dlf.preprocessing` is required (a file without it would run
/// with constants nothing ties to its training); `dlf.widths` is optional (the authors' widths).
/// Then every expected tensor must exist with the expected shape and dtype F32 or F16; the
/// first problem is reported by tensor name. Tensors not in the list are an error unless
/// `allow_extra_tensors`. Errors name the file.
Result<Weights> LoadWeights(const std::string& path, bool allow_extra_tensors = false);

}  // namespace dlf::network
