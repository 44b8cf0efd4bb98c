// Conversion of the authors' TensorFlow 1 checkpoints (DeepLiDARFlow-KITTI,
// DeepLiDARFlow-FT3D) into the project's safetensors weights (network/FORMAT.md).
//
// Mapping: the checkpoint names are the safetensors names (reference-network.md section 10),
// with TF layouts unchanged: conv kernel [kh,kw,cin,cout], deconv kernel [kh,kw,cout,cin],
// bias [cout], nconv kernel [3,3,cin,cout] (raw, softplus at run time), nconv bias
// [1,1,1,cout]. Exactly the 257 model variables are written; every one must be present,
// DT_FLOAT, with the section-10 shape, else the conversion fails and nothing is written.
//
// Ignored checkpoint keys (optimiser slots and bookkeeping, section 4.4): any key that
// contains "Adam_optimizer", starts with "train/", ends in "/Adam" or "/Adam_1" (TF's default
// slot names), or is one of "global_step", "beta1_power", "beta2_power",
// "_CHECKPOINTABLE_OBJECT_GRAPH". Any other key that is not a model variable is
// "unexpected": an error by default (the message lists them), or only reported when
// TfConvertOptions::allow_unexpected is set.
//
// The 15 frame-(t+1) confidence-convolution biases are marked uncertain in section 10. Their
// canonical (output) names put "_1" on the scope under guidance_network, e.g.
//   model/guidance_network/rgb_guidance_connections_1/biases0b
//   model/guidance_network/final_scene_flow_tensors_1/upsampling5to4/biases6to5
// The converter accepts any one of these checkpoint namings (all 15 must use the same one)
// and reports which one the file had; the output always uses the canonical names:
//   kScopeSuffix           "_1" on rgb_guidance_connections / final_scene_flow_tensors (spec)
//   kGuidanceNetworkSuffix model/guidance_network_1/rgb_guidance_connections/biases0b
//                          (the guidance network's name scope re-opened for frame t+1)
//   kModelSuffix           model_1/guidance_network/rgb_guidance_connections/biases0b
//                          (the whole model scope re-opened)
//   kVariableSuffix        model/guidance_network/rgb_guidance_connections/biases0b_1
//                          (same name scope re-entered, the variable name uniquified)
#pragma once

#include <dlf/core/status.h>
#include <dlf/network/safetensors.h>
#include <dlf/network/tf_bundle.h>

#include <cstdint>
#include <string>
#include <vector>

namespace dlf::network {

/// One model variable of reference-network.md section 10.
struct TfVariableSpec {
  std::string name;            ///< canonical checkpoint / safetensors name
  std::vector<int64_t> shape;  ///< TF layout
  bool frame_t1_bias = false;  ///< one of the 15 uncertain frame-(t+1) nconv biases
};

/// The 257 model variables, in the order of section 10, for the authors' widths.
const std::vector<TfVariableSpec>& DeepLiDARFlowTfVariables();

/// How a checkpoint names the frame-(t+1) nconv biases (see the file comment).
enum class TfT1BiasNaming { kScopeSuffix, kGuidanceNetworkSuffix, kModelSuffix, kVariableSuffix };
constexpr TfT1BiasNaming kAllTfT1BiasNamings[] = {
    TfT1BiasNaming::kScopeSuffix, TfT1BiasNaming::kGuidanceNetworkSuffix,
    TfT1BiasNaming::kModelSuffix, TfT1BiasNaming::kVariableSuffix};

/// "scope_1 (spec)", "guidance_network_1", "model_1", "variable_1".
std::string TfT1BiasNamingName(TfT1BiasNaming naming);

/// The checkpoint key of the frame-(t+1) bias whose canonical name is `canonical` under
/// `naming` (identity for kScopeSuffix). `canonical` must be a frame_t1_bias name.
std::string TfT1BiasCheckpointName(const std::string& canonical, TfT1BiasNaming naming);

/// True for optimiser slots and bookkeeping keys the converter skips (see the file comment).
bool IsIgnoredTfVariable(const std::string& name);

/// Options of the conversion.
struct TfConvertOptions {
  /// Required, "KITTI" or "FT3D": which preprocessing constants go into dlf.preprocessing
  /// (Preprocessing::Kitti() / Ft3d()). A checkpoint whose file name names the other dataset
  /// (DatasetNamedBy) is refused. No default: the constants cannot be read from a checkpoint.
  std::string dataset;
  /// When false (default) a checkpoint key that is neither a model variable nor ignored makes
  /// the conversion fail; when true such keys are only listed in the report.
  bool allow_unexpected = false;
  /// Free text appended to dlf.provenance (e.g. where the checkpoint was downloaded). Default "".
  std::string provenance_note;

  /// Error unless dataset is "KITTI" or "FT3D".
  Status Validate() const;
};

/// "KITTI" or "FT3D" when the file name of a checkpoint prefix names exactly one of them
/// (case-insensitive, e.g. "model/DeepLiDARFlow-FT3D"), else "".
std::string DatasetNamedBy(const std::string& prefix);

/// What the conversion found.
struct TfConvertReport {
  int num_converted = 0;                                         ///< model tensors written (257)
  TfT1BiasNaming t1_bias_naming = TfT1BiasNaming::kScopeSuffix;  ///< naming the file had
  std::vector<std::string> ignored;     ///< skipped optimiser / bookkeeping keys
  std::vector<std::string> unexpected;  ///< keys neither model nor ignored
};

/// Converts an opened bundle to the in-memory safetensors content (all tensors F32 values,
/// metadata dlf.format, dlf.format_version, dlf.widths, dlf.preprocessing, dlf.provenance).
/// Errors name the bundle and list every missing, mistyped, misshapen or unexpected variable.
Result<SafeTensors> ConvertTfBundle(const TfBundle& bundle, const TfConvertOptions& options,
                                    TfConvertReport* report);

/// Opens the checkpoint `prefix` (e.g. "model/DeepLiDARFlow-KITTI"), converts it and writes
/// `out_path` atomically. On any error nothing is written (an existing file is untouched).
Status ConvertTfCheckpoint(const std::string& prefix, const std::string& out_path,
                           const TfConvertOptions& options, TfConvertReport* report);

}  // namespace dlf::network
