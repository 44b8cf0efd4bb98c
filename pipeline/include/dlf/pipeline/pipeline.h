// The whole DeepLiDARFlow-native pipeline on one frame pair (ARCHITECTURE.md section 2):
// network, conventional baseline (MonoLiDAR-Flow) and the Ceres refinement of each.
//
//   images I0, I1 (CV_8UC3 R, G, B) + sparse LiDAR D0 (frame t grid), D1 (frame t+1 grid)
//   + camera intrinsics  ->  for each selected Method: SceneFlow (u, v, d0, d1 on frame t's
//   grid, pixels, NaN = invalid) and its 3D form (points at t, t+1 and motion, camera frame of
//   time t, metres; calib/scene_flow_3d.h).
//
// The default model. When PipelineOptions::model_path is empty the weights are looked for, in
// this order, at
//   1. $DLF_MODEL (an environment variable holding a path),
//   2. <A>/share/deeplidarflow/models/ for A the folder of the file that holds this library
//      (the executable it is linked into, or the Python module) and up to four of its
//      parents: bin/ or lib/python3/dist-packages/ below an install prefix, wherever that
//      prefix was moved; a build tree has the same layout (the models are copied into it),
//   3. the same for the folder of the running program,
//   4. <install prefix configured at build time>/share/deeplidarflow/models/,
// taking in each folder default.safetensors, else deeplidarflow-default.safetensors (the name
// the training export gives the project's trained model; models/MODEL_CARD.md).
// An explicit model_path is used as is (and must exist). ResolveModelPath() applies the rule.
//
// One Pipeline object holds the loaded network; Process() may be called for any number of
// frames (calls on one object are serialised by the network's own mutex).
#pragma once

#include <dlf/calib/alignment.h>
#include <dlf/calib/camera.h>
#include <dlf/calib/scene_flow_3d.h>
#include <dlf/core/dataset.h>
#include <dlf/core/metrics.h>
#include <dlf/core/status.h>
#include <dlf/core/types.h>
#include <dlf/densify/densify.h>
#include <dlf/densify/mono_lidar_flow.h>
#include <dlf/network/deeplidarflow.h>
#include <dlf/refinement/refinement.h>

#include <opencv2/core.hpp>

#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace dlf::pipeline {

/// The four estimates the product compares.
enum class Method {
  kNetwork,              ///< native DeepLiDARFlow forward pass
  kNetworkRefined,       ///< the network estimate refined with Ceres
  kConventional,         ///< MonoLiDAR-Flow (densified LiDAR + classical optical flow)
  kConventionalRefined,  ///< the conventional estimate refined with Ceres
};

/// Machine name used for folders and JSON keys: "network", "network_refined",
/// "conventional", "conventional_refined".
const char* MethodName(Method method);
/// Human label for tables: "network", "network + refined", "conventional", "conventional +
/// refined".
const char* MethodLabel(Method method);
/// All four methods, in the order above.
std::vector<Method> AllMethods();
/// Parses a comma-separated list of method names (or "all"); the error names the bad entry.
/// Repeated or empty entries are errors.
Result<std::vector<Method>> ParseMethods(const std::string& comma_list);
/// True for the two methods that need the network weights.
bool NeedsNetwork(Method method);

/// The paths ResolveModelPath() tries for an empty explicit path, in order (see above).
std::vector<std::string> DefaultModelCandidates();
/// `explicit_path` when non-empty (error when it is not a readable file), else the first
/// existing default candidate; the error lists every path tried.
Result<std::string> ResolveModelPath(const std::string& explicit_path = "");

struct PipelineOptions {
  /// Methods to compute and return, in this order. Default: all four. Must be non-empty and
  /// without repeats. A refined method computes its initial estimate internally even when that
  /// method is not listed.
  std::vector<Method> methods = AllMethods();
  /// Weights file of the network; empty = the default model (see the file comment). Unused
  /// when no network method is selected.
  std::string model_path;
  network::NetworkOptions network;             ///< forward-pass options (threads, backend)
  densify::MonoLidarFlowOptions conventional;  ///< the baseline (densifier, optical flow)
  /// Densifier of the LiDAR anchors of the refinement (D0 on I0, D1 on I1). Default geonn
  /// (geodesic nearest point: exact next to the points, edge-aware between them; chosen on
  /// the real and the synthetic validation sets, docs/defaults.md).
  densify::DensifyOptions anchor_densify = [] {
    densify::DensifyOptions d;
    d.method = densify::DensifyMethod::kGeodesicNearest;
    return d;
  }();
  refinement::RefinementOptions refinement;  ///< energy weights, levels, iterations, threads
  /// network + refined starts from the network's estimate with d0 and d1 scaled to the LiDAR
  /// (densify::LidarScaleCorrection of d0 with the frame-t points; d1 takes the same factor,
  /// so d1 / d0 is the network's); the pure network output is unchanged. Default true
  /// (docs/defaults.md).
  bool network_lidar_scale = true;
  /// Whether network + refined sends its free pixels to the static background too
  /// (RefinementOptions::free_to_static, on by default, applies to conventional + refined).
  /// From the network's initialisation it turns moving-object pixels that the sparse LiDAR does
  /// not fit as rigid objects static, so it is off there. Default false (docs/defaults.md).
  bool network_free_to_static = false;
  /// Whether conventional + refined gates motion stereo by the images too
  /// (RefinementOptions::motion_stereo_photometric_gate, on by default, applies to network +
  /// refined). From DIS's flow, motion stereo is what corrects the extrapolated d0 above a ring
  /// LiDAR's top beam, and the gate blocks some of it. Default false (docs/defaults.md).
  bool conventional_motion_stereo_gate = false;
  /// Sigma of that correction, pixels; 0 = automatic (a third of the mean LiDAR point spacing).
  double network_lidar_scale_sigma_px = 0;
  /// Compute the per-pixel 3D form of every estimate (MethodEstimate::motion). Default true.
  bool compute_3d = true;
  /// With both refined methods selected, run the two refinements at the same time (each with
  /// refinement.num_threads threads): the estimates are the same as one after the other, the
  /// frame takes less time (much of a refinement is serial), and the peak memory holds both
  /// refinements. Their stage_seconds then overlap (each includes sharing the CPU with the
  /// other). Default true.
  bool parallel_refinements = true;
  /// Process() refuses a frame whose estimated peak memory (EstimatePeakMemoryBytes) exceeds
  /// this many GiB, before allocating anything large. Default 16; (0, 1024].
  double max_memory_gb = 16.0;

  /// Checks the method list and every nested options struct (the message names the field).
  Status Validate() const;
};

/// Smallest image side every method accepts (OpenCV's DIS flow and the network's pyramid need
/// a few pixels per level): 32 px.
inline constexpr int kMinImageSide = 32;

/// An upper estimate of Process()'s peak memory for a width x height frame with `options`'
/// methods (bytes): a fixed 0.3 GiB plus about 4.5 KiB per pixel when a network method runs
/// (its activations at the resize64 grid and the refinement), 3 KiB per pixel otherwise;
/// docs/defaults.md has the measurement behind it.
double EstimatePeakMemoryBytes(int width, int height, const PipelineOptions& options);

/// Sets every non-positive or non-finite value of d0 and d1 to NaN (invalid): a disparity <= 0
/// has no depth. Process() applies it to every estimate it returns, so the files, the 3D form
/// and every metric see the same valid pixels.
void MarkInvalidDisparities(SceneFlow* flow);

/// The order of the channels of an 8-bit colour image: R, G, B (the project's readers,
/// PIL, numpy images of most libraries) or B, G, R (what cv::imread gives).
enum class ChannelOrder { kRgb, kBgr };

/// One frame pair ready for the pipeline.
struct FrameInput {
  cv::Mat image0, image1;          ///< CV_8UC3, same size (frames t and t+1), in channel_order
  SparseDepth lidar0;              ///< LiDAR at t on frame t's grid (x, y, d in pixels)
  SparseDepth lidar1;              ///< LiDAR at t+1 on frame t+1's own grid
  calib::CameraIntrinsics camera;  ///< rectified left camera and (virtual) baseline
  /// Points MakeFrameInput dropped as out of range (see LidarRange), per time t, t+1.
  int lidar_out_of_range[2] = {0, 0};
  /// Where MakeFrameInput took the LiDAR of t and t+1 from (the raster PNG or the scan file;
  /// empty when the caller filled lidar0 / lidar1), and whether the frame also had the other
  /// kind for that time (a raster and a scan: the raster is used, and the tools warn).
  std::string lidar_source[2];
  bool lidar_other_ignored[2] = {false, false};
  /// For a time whose LiDAR came from a scan file: the scan's points, and how many of them
  /// project into the image (in front of the camera, inside the frame; occluded ones
  /// included). Both 0 for rasters. A small share flags a wrong camera_from_lidar
  /// (FrameInputWarnings).
  long long lidar_scan_points[2] = {0, 0}, lidar_scan_in_image[2] = {0, 0};
  /// When the LiDAR of time t came from a scan file: how well its depth edges line up with
  /// frame t's image edges (calib::CheckLidarAlignment with default options; a ring scan alone
  /// is usually too sparse in depth edges: checked false), which flags a calibration that is
  /// clearly off (FrameInputWarnings). nullopt for rasters.
  std::optional<calib::AlignmentCheck> lidar_alignment;
  /// The LiDAR -> camera transform of the frame's calibration (rig or KITTI files), metres;
  /// nullopt when the frame came without one (rasters only, or filled by the caller).
  std::optional<Eigen::Matrix4d> camera_from_lidar;
  /// The channel order of image0 and image1. Default kRgb (what MakeFrameInput gives);
  /// Process() converts kBgr images itself.
  ChannelOrder channel_order = ChannelOrder::kRgb;

  /// Errors: empty or non-CV_8UC3 images, a side below kMinImageSide, different image sizes,
  /// LiDAR raster sizes that are not the image size, a frame without any LiDAR point ("empty
  /// LiDAR"), invalid camera.
  Status Validate() const;
};

/// One estimate with its 3D form and what it cost.
struct MethodEstimate {
  Method method = Method::kNetwork;
  SceneFlow flow;  ///< u, v, d0, d1 on frame t's grid (CV_32FC1, pixels, NaN = invalid)
  /// Per pixel, camera frame of time t (empty when !compute_3d). motion.motion = P1 - P0 is
  /// the scene flow as the camera sees it: it includes the camera's own motion.
  calib::SceneFlow3D motion;
  /// CV_32FC3, per pixel, camera frame of time t, metres: the point's own motion, with the
  /// camera's removed: R^T (P1 - t) - P0 for ego_motion (R, t); about 0 for static points.
  /// NaN where motion is. Empty without compute_3d or without ego_motion (the unrefined
  /// methods, or a refinement that found no camera motion).
  cv::Mat own_motion;
  double seconds = 0;  ///< wall time of this method's own stage (excluding its init)
  std::optional<refinement::Summary> refinement;  ///< for the refined methods
  /// The camera motion t -> t+1 (camera_t1_from_camera_t: a static point P of frame t's camera
  /// is at R P + t at t+1; metres) a refined method estimated; nullopt for the unrefined
  /// methods and when the refinement found none.
  std::optional<refinement::EgoMotion> ego_motion;
  /// CV_8UC1, 255 = static background (moves with the camera), 0 = moving or free: a copy of
  /// refinement::Summary::static_mask (motion label 0) for a refined method whose refinement
  /// used the scene model; else empty. The static_mask PNG holds the same pixels.
  cv::Mat static_mask;
  /// CV_32FC1 in [0, 1]: confidence of d0 where the method has one (the conventional
  /// method: its densifier's confidence, 1 at a LiDAR point, falling with edge-aware
  /// distance); empty for the others.
  cv::Mat confidence;
  /// How many of frame t's LiDAR points (the method's own input) its d0 disagrees with
  /// (CountLidarAgreement: error > 3 px and > 5 % of the point's disparity). Needs no ground
  /// truth. The conventional and refined methods keep or anchor the points; the network has to
  /// learn to (EstimateWarnings).
  LidarAgreement lidar_agreement;
};

struct FrameResult {
  std::vector<MethodEstimate> estimates;  ///< in PipelineOptions::methods order
  /// Wall time per stage in seconds: "network", "conventional", "densify_anchors",
  /// "network_refined", "conventional_refined", "motion_3d", "total" (stages that ran).
  std::map<std::string, double> stage_seconds;
  densify::DensifyDiagnostics anchor0, anchor1;  ///< diagnostics of the refinement anchors

  /// The estimate of `method`, or nullptr when it was not selected.
  const MethodEstimate* Find(Method method) const;
  /// Seconds the method costs on its own from the inputs: its stage, plus for a refined method
  /// its initial estimate's stage and the anchor densification. NaN when it did not run.
  double MethodTotalSeconds(Method method) const;
};

namespace internal {
class Worker;
}

class Pipeline {
 public:
  ~Pipeline();
  /// Validates the options and loads the network when a network method is selected.
  /// Errors: invalid options, no model found, a weights file that does not load.
  static Result<std::unique_ptr<Pipeline>> Create(const PipelineOptions& options);

  /// Runs the selected methods on one frame. Errors: an invalid FrameInput, and any stage's
  /// error prefixed with the stage name ("network: ...", "conventional: ...", "refinement: ...").
  Result<FrameResult> Process(const FrameInput& input);

  const PipelineOptions& options() const { return options_; }
  /// The weights file in use (empty when no network method is selected).
  const std::string& model_path() const { return model_path_; }
  /// SHA-256 of that file (64 hex digits; empty when no network method is selected).
  const std::string& model_sha256() const { return model_sha256_; }

 private:
  Pipeline() = default;
  // The steps of Process; each adds its estimate to `done` and its time to `result`.
  Status RunNetwork(const FrameInput& input, std::map<Method, MethodEstimate>* done,
                    FrameResult* result) const;
  Status RunConventional(const FrameInput& input, std::map<Method, MethodEstimate>* done,
                         FrameResult* result) const;
  Result<refinement::RefinementInput> DensifyAnchors(const FrameInput& input,
                                                     FrameResult* result) const;
  /// The refined estimate from `init` (base's estimate); reads only its arguments, so two
  /// calls may run at the same time.
  Result<MethodEstimate> RunRefined(Method refined, const SceneFlow& init, const FrameInput& input,
                                    refinement::RefinementInput in) const;
  PipelineOptions options_;
  std::string model_path_, model_sha256_;
  std::unique_ptr<network::DeepLiDARFlow> net_;
  std::unique_ptr<internal::Worker>
      worker_;  ///< the parallel refinement's thread, made on first use
};

/// The plausible range of a LiDAR point, by its depth Z in the camera frame (metres). Points
/// outside it (and non-finite ones) are dropped and counted: a real sensor returns nothing
/// nearer than about 1 m (HDL-64E: 0.9 m) and nothing past about 120 m; a disparity map
/// claiming otherwise (e.g. 256 px, 1.5 m at KITTI's fx * B) holds encoding errors.
struct LidarRange {
  double min_depth_m = 2.0;    ///< default 2 m (fx * B / 2 m = 192 px at KITTI's calibration)
  double max_depth_m = 150.0;  ///< default 150 m
  /// More than this share of one time's points out of range is an error, not a warning.
  double max_dropped_share = 0.5;
};

/// Builds a FrameInput from a Frame of any source (core/dataset.h, core/frame_source.h). The
/// LiDAR of each time from lidar_<time>/<id>_10.png when present, else from its scan file
/// (.bin, .ply or .pcd) projected with the frame's calibration. The calibration: the rig file
/// (calib/rig.h) when the frame names one: the images must have its size, and are undistorted
/// onto the pinhole camera of the same K when it has distortion (bilinear; the scans are then
/// projected with that K); else calib_cam_to_cam (+ calib_velo_to_cam) when present; else the
/// KITTI-like defaults of calib::CameraIntrinsics (LiDAR rasters only). X, Y, Z of the points
/// are filled; points outside `range` are dropped and counted in lidar_out_of_range. This is
/// the one loader of every frame tool. Errors name the file (full path): no LiDAR source, an
/// unreadable scan, calibration or rig file (one that exists must be readable), images of
/// another size than the rig file says, empty LiDAR, more than range.max_dropped_share of a
/// time's points out of range.
Result<FrameInput> MakeFrameInput(const Frame& frame, const LidarRange& range = {});

/// A scan whose share of points in the image is below this (1 %) gets a warning: a
/// 360-degree scan puts 15-30 % of its points into a forward camera's image, a scan cropped to
/// the camera's view nearly all, and a camera_from_lidar with the wrong axes (e.g. the LiDAR's
/// x-forward, z-up frame taken as the camera's) only the few points above the sensor.
inline constexpr double kMinScanShareInImage = 0.01;

/// What a tool should warn about in a loaded frame, one line each (no trailing newline):
/// a raster that hides a scan, LiDAR points dropped as out of range, a scan with fewer than
/// kMinScanShareInImage of its points in the image (with the numbers), a scan whose depth edges
/// line up clearly better with the image after a small rotation or shift (lidar_alignment).
std::vector<std::string> FrameInputWarnings(const FrameInput& input);

/// Tools warn when an estimate's d0 disagrees with more than this share (%) of its frame-t LiDAR
/// points (MethodEstimate::lidar_agreement): a network that honours its LiDAR stays below it.
inline constexpr double kMaxLidarDisagreementPercent = 5.0;

/// The warning line for an estimate named `what` whose d0 disagrees with more than
/// kMaxLidarDisagreementPercent of its LiDAR points (with the share and the count); empty when
/// it does not, or when it had no point.
std::string LidarDisagreementWarning(const std::string& what, const LidarAgreement& agreement);

/// What a tool should warn about in a frame's estimates, one line each (no trailing newline):
/// an estimate whose d0 disagrees with more than kMaxLidarDisagreementPercent of the LiDAR
/// points it was given, with the numbers.
std::vector<std::string> EstimateWarnings(const FrameResult& result);

/// The warning line for a scan (named `source`) whose alignment check looks wrong: the gain,
/// the perturbation that aligns better and what to check; empty when !check.looks_wrong.
std::string LidarAlignmentWarning(const std::string& source, const calib::AlignmentCheck& check);

}  // namespace dlf::pipeline
