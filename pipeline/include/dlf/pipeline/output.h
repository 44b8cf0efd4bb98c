// Files the frame tools (dlf-run, dlf-batch) write for one frame (the evaluation they share is
// in method_evaluator.h).
//
// Layout under the output folder OUT, per selected method M (MethodName: network,
// network_refined, conventional, conventional_refined) and frame id ID:
//   OUT/M/flow/ID_10.png, OUT/M/disp_0/ID_10.png, OUT/M/disp_1/ID_10.png   KITTI submission PNGs
//                           (core/kitti_scene_flow.h, the one home of that layout)
//   OUT/M/pfm/ID_flow.pfm   "PF", channels (u, v, 0), pixels, NaN = invalid
//   OUT/M/pfm/ID_disp_0.pfm, OUT/M/pfm/ID_disp_1.pfm   "Pf", pixels, NaN = invalid
//   OUT/M/vis/ID_flow.png, ID_disp_0.png, ID_disp_1.png   KITTI colour codings (and
//   ID_sf_error.png, the KITTI scene-flow error map, when ground truth is present)
//   OUT/M/flo/ID_10.flo     Middlebury flow (u, v pixels; unknown = 1e10), with write_flo
//   OUT/M/ply/ID.ply        binary PLY: 3D points at t (camera frame, metres), motion to t+1,
//                           colour of I0; pixels without a valid 3D motion are left out
//   OUT/panel/ID.png        side-by-side panel: I0, LiDAR over I0, ground-truth or I1, then per
//                           method flow, d0 and d1 (or the scene-flow error map with GT), and a
//                           colour key (flow wheel, disparity scale; PanelLegend)
//   OUT/summary/ID.json     written LAST: stage times, refinement summaries, LiDAR counts,
//                           metrics per method when ground truth is present; the tools add
//                           the project version, the options, the model file and its SHA-256
// Every file is written atomically. A frame is complete when its summary and every method's
// three KITTI PNGs exist (FrameOutputsComplete); when a write fails, the files of that frame
// written so far are removed, so a failed frame leaves nothing that looks finished.
#pragma once

#include <dlf/calib/alignment.h>
#include <dlf/core/dataset.h>
#include <dlf/core/metrics.h>
#include <dlf/core/status.h>
#include <dlf/pipeline/method_evaluator.h>
#include <dlf/pipeline/pipeline.h>

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace dlf::pipeline {

struct OutputOptions {
  bool write_pfm = true;       ///< float32 PFM maps. Default true.
  bool write_pictures = true;  ///< colour visualisations per method. Default true.
  bool write_panel = true;     ///< the side-by-side panel. Default true.
  bool write_ply = true;       ///< 3D scene flow as PLY. Default true.
  bool write_flo = false;  ///< Middlebury .flo of the flow (OUT/M/flo/ID_10.flo). Default false.
  /// Keep every ply_stride-th pixel in x and y for the PLY (>= 1). Default 1 (all pixels).
  int ply_stride = 1;
  /// Depth range of the 3D outputs (m): PLY points deeper than this at t or t+1 are left out,
  /// and the summary's 3D metrics use it (CountSparseErrors). Default 80 (KITTI's range).
  double max_depth_m = kDefaultMaxDepthM;
  /// Colour scales of the pictures and the panel (px): disparity maps and LiDAR points span
  /// [0, picture_max_disparity_px], the flow colouring saturates at picture_max_flow_px / 8.
  /// 0 = per frame (the largest ground-truth d0 and flow, else the LiDAR's and the first
  /// estimate's), so colours differ between frames; a fixed scale (dlf-batch's default,
  /// kFixedPictureMaxDisparityPx / kFixedPictureMaxFlowPx) makes pictures comparable across
  /// frames. Default 0 (per frame). Must be finite and >= 0.
  double picture_max_disparity_px = 0;
  double picture_max_flow_px = 0;
  Status Validate() const;
};

/// dlf-batch's fixed picture scales (OutputOptions): disparity 0-96 px (KITTI: about 4 m and
/// beyond), flow saturating at 256 / 8 = 32 px.
inline constexpr double kFixedPictureMaxDisparityPx = 96;
inline constexpr double kFixedPictureMaxFlowPx = 256;

/// The options that shape the estimates (methods, densifiers, optical flow, the refinement's
/// levels, iterations, threads and scene-model switches), as a JSON object text, for the
/// summaries: what produced a file can be read off the file.
std::string OptionsJson(const PipelineOptions& options);

/// The refinement's Summary as the summaries hold it: times, ego-motion (rotation, translation_m),
/// scene model (pixel counts, objects and their motions), flow selection, photometric guard
/// and per level size, blocks, iterations, costs, seconds and termination.
nlohmann::json RefinementSummaryJson(const refinement::Summary& summary);

/// A calibration check as JSON: checked, frames, edges_checked, edge_points, lift, gain,
/// warn_threshold, gaps {checked, contours, gain, warn_threshold, looks_wrong}, looks_wrong,
/// best_perturbation (the summaries' `lidar_alignment`, OUT/lidar_alignment.json).
nlohmann::json AlignmentCheckJson(const calib::AlignmentCheck& check);

/// Creates `out` (and parents) and checks that a file can be written in it; the error names
/// the folder ("output folder cannot be written").
Status CheckOutputFolder(const std::string& out);

/// Writes every file of one frame (see the layout). An existing summary of the frame is removed
/// first (so the frame is incomplete until the new summary is written last). `gt` may be null.
/// `summary_extra` (a JSON object text, may be empty) is merged into the summary. Returns the
/// summary JSON text. On error, removes the files of this frame it wrote.
Result<std::string> WriteFrameOutputs(const std::string& out, const std::string& id,
                                      const FrameInput& input, const FrameResult& result,
                                      const GroundTruth* gt, const OutputOptions& options,
                                      const std::string& summary_extra = "");

/// True when OUT/summary/ID.json and the three KITTI PNGs of every method exist.
bool FrameOutputsComplete(const std::string& out, const std::string& id,
                          const std::vector<Method>& methods);

/// Whether a run may keep the outputs it finds for a frame (resuming, dlf-batch).
enum class FrameOutputState {
  kMissing,       ///< not complete (FrameOutputsComplete false): compute it
  kComplete,      ///< complete and made with the same options: keep it
  kOtherOptions,  ///< complete but made with other options or another model: redo it
};

/// Compares the options recorded in the frame's summary with OptionsJson(options), every
/// field but the ones that do not change the estimates (threads, max_memory_gb), and, when
/// `model_sha256` is non-empty (a method needs the network), the model file's SHA-256. A
/// summary that records no options counts as other options. `difference` (may be null) gets
/// the first difference, e.g. "refinement.levels: 1 -> 2".
FrameOutputState CheckFrameOutputs(const std::string& out, const std::string& id,
                                   const PipelineOptions& options, const std::string& model_sha256,
                                   std::string* difference = nullptr);

/// Path of the summary JSON of a frame.
std::string SummaryPath(const std::string& out, const std::string& id);

/// The "total_seconds" of `method` in a frame summary's text (SummaryPath's file), as
/// dlf-batch --evaluate_only reads it back. NaN when the summary has no number there. Errors:
/// text that is not a JSON object (the summary is untrusted input: any other shape is NaN).
Result<double> SummaryMethodSeconds(const std::string& summary_text, Method method);

}  // namespace dlf::pipeline
