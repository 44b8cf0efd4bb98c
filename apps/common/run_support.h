// What dlf-run and dlf-batch share: pipeline flags -> options, one dataset frame through the
// pipeline to files, and evaluation of written outputs.
#pragma once

#include <dlf/core/dataset.h>
#include <dlf/core/frame_source.h>
#include <dlf/core/status.h>
#include <dlf/pipeline/output.h>
#include <dlf/pipeline/pipeline.h>

#include <gflags/gflags.h>

#include <functional>

#include <string>
#include <vector>

namespace dlf::apps {

/// Values of the pipeline flags (see DLF_DEFINE_PIPELINE_FLAGS). Each default is the library's
/// own (PipelineOptions, RefinementOptions, OutputOptions): one home per default, so a changed
/// library default is the tools' default too (DefaultRunFlags() gives them to the flags).
struct RunFlags {
  std::string methods = "all", model;
  std::string densify =
      densify::DensifyMethodName(pipeline::PipelineOptions{}.conventional.densify.method);
  std::string anchor_densify =
      densify::DensifyMethodName(pipeline::PipelineOptions{}.anchor_densify.method);
  std::string flow = densify::FlowMethodName(pipeline::PipelineOptions{}.conventional.flow.method);
  std::string iterations, refine;  ///< empty: the library's iterations, no override
  int threads = refinement::RefinementOptions{}.num_threads;
  int levels = refinement::RefinementOptions{}.levels;
  int ply_stride = pipeline::OutputOptions{}.ply_stride;
  bool ego_motion = refinement::RefinementOptions{}.use_ego_motion;
  bool scene_model = refinement::RefinementOptions{}.scene_model;
  bool network_lidar_scale = pipeline::PipelineOptions{}.network_lidar_scale;
  bool network_free_to_static = pipeline::PipelineOptions{}.network_free_to_static;
  bool conventional_motion_stereo_gate =
      pipeline::PipelineOptions{}.conventional_motion_stereo_gate;
  bool parallel_refinements = pipeline::PipelineOptions{}.parallel_refinements;
  bool pfm = pipeline::OutputOptions{}.write_pfm,
       pictures = pipeline::OutputOptions{}.write_pictures,
       panel = pipeline::OutputOptions{}.write_panel, ply = pipeline::OutputOptions{}.write_ply,
       flo = pipeline::OutputOptions{}.write_flo;
  double time_budget = refinement::RefinementOptions{}.time_budget_seconds;
  double max_memory_gb = pipeline::PipelineOptions{}.max_memory_gb;
  double max_depth = pipeline::OutputOptions{}.max_depth_m;
  double picture_max_disparity = pipeline::OutputOptions{}.picture_max_disparity_px;
  double picture_max_flow = pipeline::OutputOptions{}.picture_max_flow_px;
};

/// The flags' defaults (a RunFlags{} kept for the process: its strings outlive flag parsing).
const RunFlags& DefaultRunFlags();

/// PipelineOptions and OutputOptions from the flag values; errors name the flag.
Status MakeOptions(const RunFlags& flags, pipeline::PipelineOptions* options,
                   pipeline::OutputOptions* output);

/// Loads frame `id` of `source` (with ground truth), runs it, writes its outputs under `out`
/// and, when the frame has ground truth, adds it to `evaluator` (may be null). `*has_gt`
/// tells which. Errors are prefixed with "frame <id>".
Status RunSourceFrame(pipeline::Pipeline& pipe, const FrameSource& source, const std::string& id,
                      const std::string& out, const pipeline::OutputOptions& output,
                      pipeline::MethodEvaluator* evaluator, bool* has_gt);

/// Prints a warning line to stderr for each time whose LiDAR had out-of-range points dropped,
/// or had both a raster and a scan (the raster was used).
void WarnAboutLidar(const pipeline::FrameInput& input, const std::string& context);

/// Runs a loaded Frame (explicit files or a dataset frame): same as RunSourceFrame.
Status RunFrame(pipeline::Pipeline& pipe, const Frame& frame, const std::string& out,
                const pipeline::OutputOptions& output, pipeline::MethodEvaluator* evaluator,
                bool* has_gt);

/// Re-evaluates frame `id` from the PNGs written under `out` (for frames processed by an earlier
/// run), and adds the time recorded in its summary. `*has_gt` false when the frame has none.
Status EvaluateWrittenFrame(const FrameSource& source, const std::string& id,
                            const std::string& out, pipeline::MethodEvaluator* evaluator,
                            bool* has_gt);

/// The drive-level LiDAR -> camera calibration check: up to `max_frames` frames evenly spread
/// over `ids` whose scans went through a calibration (a rig, KITTI's files) are pooled into one
/// calib::CheckLidarAlignment over frames (it tells smaller errors than one frame does),
/// written to `json_path` (pipeline::AlignmentCheckJson plus frame_ids), with a warning on stderr
/// (prefixed `tool`) when it looks wrong. Nothing when no frame has such a scan or max_frames is 0.
/// Frames that fail to load are left out (the tool reports them when it runs them). Errors:
/// max_frames < 0, the JSON cannot be written.
Status CheckDriveCalibration(const char* tool, const std::vector<std::string>& ids, int max_frames,
                             const std::function<Result<Frame>(const std::string&)>& load,
                             const std::string& json_path);
/// Writes <out>/<basename>.md (dense and sparse tables) and <out>/metrics.json; returns the
/// Markdown. `basename` "metrics" gives metrics.md / metrics.json.
Result<std::string> WriteMetrics(const std::string& out, const pipeline::MethodEvaluator& evaluator,
                                 int frames, const std::string& basename = "metrics");

}  // namespace dlf::apps

/// Defines the frame-source flags (--root, --kitti_raw, --rig, --images, --scans) in a tool's
/// translation unit and CollectSourceSpec().
#define DLF_DEFINE_SOURCE_FLAGS()                                                               \
  DEFINE_string(root, "", "dataset root in the KITTI 2015 layout");                             \
  DEFINE_string(kitti_raw, "",                                                                  \
                "a KITTI raw drive, DATE/DATE_drive_NNNN_sync (image_02, velodyne_points, the " \
                "date's calibration)");                                                         \
  DEFINE_string(rig, "",                                                                        \
                "a rig file (JSON: camera, distortion, camera_from_lidar; README 'Your own "    \
                "rig'), with --images and --scans");                                            \
  DEFINE_string(images, "", "with --rig: folder of images (consecutive pairs by name)");        \
  DEFINE_string(scans, "",                                                                      \
                "with --rig: folder of scans (.bin, .ply or .pcd) named like the images");      \
  static dlf::FrameSourceSpec CollectSourceSpec() {                                             \
    dlf::FrameSourceSpec s;                                                                     \
    s.root = FLAGS_root;                                                                        \
    s.kitti_raw = FLAGS_kitti_raw;                                                              \
    s.rig = FLAGS_rig;                                                                          \
    s.images = FLAGS_images;                                                                    \
    s.scans = FLAGS_scans;                                                                      \
    return s;                                                                                   \
  }

/// Defines the pipeline flags in a tool's translation unit and CollectRunFlags(). The bulky
/// float and 3D outputs default to `heavy_outputs` (false for dlf-run and dlf-batch: KITTI
/// PNGs, pictures, panels and summaries by default; PFM and PLY on request). With
/// `fixed_picture_scales` (dlf-batch) the pictures' colour scales default to
/// kFixedPictureMaxDisparityPx / kFixedPictureMaxFlowPx, so a drive's pictures compare; else
/// to the library's (per frame).
#define DLF_DEFINE_PIPELINE_FLAGS(heavy_outputs, fixed_picture_scales)                             \
  DEFINE_string(                                                                                   \
      methods, "all",                                                                              \
      "comma list of network, network_refined, conventional, conventional_refined (or all)");      \
  DEFINE_string(model, "", "network weights (.safetensors); default: the embedded default model"); \
  DEFINE_int32(threads, dlf::apps::DefaultRunFlags().threads,                                      \
               "threads of the network, the optical flow and Ceres");                              \
  DEFINE_int32(levels, dlf::apps::DefaultRunFlags().levels, "refinement pyramid levels");          \
  DEFINE_string(iterations, "",                                                                    \
                "refinement LM iterations per level, coarse to fine, e.g. 10,5,3");                \
  DEFINE_string(densify, dlf::apps::DefaultRunFlags().densify.c_str(),                             \
                "densifier of the conventional baseline: epic, fbs, dtnc, nnjbf, geonn");          \
  DEFINE_string(anchor_densify, dlf::apps::DefaultRunFlags().anchor_densify.c_str(),               \
                "densifier of the refinement's LiDAR anchors: epic, fbs, dtnc, nnjbf, geonn");     \
  DEFINE_string(                                                                                   \
      flow, dlf::apps::DefaultRunFlags().flow.c_str(),                                             \
      "optical flow of the baseline: dis_fast, dis_medium, deepflow, rlof, farneback, pcaflow");   \
  DEFINE_bool(ego_motion, dlf::apps::DefaultRunFlags().ego_motion,                                 \
              "refinement: estimate the camera motion and pull static pixels to it");              \
  DEFINE_bool(scene_model, dlf::apps::DefaultRunFlags().scene_model,                               \
              "refinement: static background and rigid objects (RefinementOptions::scene_model)"); \
  DEFINE_double(time_budget, dlf::apps::DefaultRunFlags().time_budget,                             \
                "refinement wall-clock budget per estimate, seconds (0 = none)");                  \
  DEFINE_bool(network_lidar_scale, dlf::apps::DefaultRunFlags().network_lidar_scale,               \
              "network + refined starts from the network's d0 and d1 scaled to the LiDAR");        \
  DEFINE_bool(network_free_to_static, dlf::apps::DefaultRunFlags().network_free_to_static,         \
              "network + refined also sends its free pixels to the static background "             \
              "(refinement free_to_static; on for conventional + refined)");                       \
  DEFINE_bool(conventional_motion_stereo_gate,                                                     \
              dlf::apps::DefaultRunFlags().conventional_motion_stereo_gate,                        \
              "conventional + refined also lets motion stereo move d0 only where the flow "        \
              "explains the images better (refinement motion_stereo_photometric_gate; on for "     \
              "network + refined)");                                                               \
  DEFINE_bool(parallel_refinements, dlf::apps::DefaultRunFlags().parallel_refinements,             \
              "run the two refinements at the same time (same results, less time, more memory: "   \
              "about 1.4 GB instead of 1.0 at 1242x375 with all four methods)");                   \
  DEFINE_string(refine, "",                                                                        \
                "refinement options by name, NAME=VALUE,... (any scalar RefinementOptions field, " \
                "e.g. border_rigid_px=0); applied after the other flags");                         \
  DEFINE_double(max_memory_gb, dlf::apps::DefaultRunFlags().max_memory_gb,                         \
                "refuse frames whose estimated peak memory exceeds this (GiB)");                   \
  DEFINE_bool(pfm, heavy_outputs,                                                                  \
              "write float32 PFM maps (about 9 MB per method and frame at 1242x375)");             \
  DEFINE_bool(pictures, dlf::apps::DefaultRunFlags().pictures,                                     \
              "write colour visualisations (about 1 MB per method and frame at 1242x375)");        \
  DEFINE_bool(panel, dlf::apps::DefaultRunFlags().panel, "write the side-by-side panel");          \
  DEFINE_bool(ply, heavy_outputs,                                                                  \
              "write the 3D scene flow as PLY (about 12 MB per method and frame at 1242x375; "     \
              "--ply_stride 2 a quarter)");                                                        \
  DEFINE_bool(flo, dlf::apps::DefaultRunFlags().flo,                                               \
              "also write the flow as Middlebury .flo (M/flo/ID_10.flo)");                         \
  DEFINE_int32(ply_stride, dlf::apps::DefaultRunFlags().ply_stride,                                \
               "keep every n-th pixel in x and y for the PLY");                                    \
  DEFINE_double(max_depth, dlf::apps::DefaultRunFlags().max_depth,                                 \
                "depth range of the PLY and the 3D metrics (m; KITTI: 80)");                       \
  DEFINE_double(picture_max_disparity,                                                             \
                (fixed_picture_scales) ? dlf::pipeline::kFixedPictureMaxDisparityPx                \
                                       : dlf::apps::DefaultRunFlags().picture_max_disparity,       \
                "colour scale of the disparity pictures and LiDAR points, px (0 = per frame)");    \
  DEFINE_double(picture_max_flow,                                                                  \
                (fixed_picture_scales) ? dlf::pipeline::kFixedPictureMaxFlowPx                     \
                                       : dlf::apps::DefaultRunFlags().picture_max_flow,            \
                "colour scale of the flow pictures, px: saturation at this / 8 (0 = per frame)");  \
  static dlf::apps::RunFlags CollectRunFlags() {                                                   \
    dlf::apps::RunFlags f;                                                                         \
    f.methods = FLAGS_methods;                                                                     \
    f.model = FLAGS_model;                                                                         \
    f.threads = FLAGS_threads;                                                                     \
    f.levels = FLAGS_levels;                                                                       \
    f.iterations = FLAGS_iterations;                                                               \
    f.densify = FLAGS_densify;                                                                     \
    f.anchor_densify = FLAGS_anchor_densify;                                                       \
    f.flow = FLAGS_flow;                                                                           \
    f.ego_motion = FLAGS_ego_motion;                                                               \
    f.scene_model = FLAGS_scene_model;                                                             \
    f.time_budget = FLAGS_time_budget;                                                             \
    f.refine = FLAGS_refine;                                                                       \
    f.network_lidar_scale = FLAGS_network_lidar_scale;                                             \
    f.network_free_to_static = FLAGS_network_free_to_static;                                       \
    f.conventional_motion_stereo_gate = FLAGS_conventional_motion_stereo_gate;                     \
    f.parallel_refinements = FLAGS_parallel_refinements;                                           \
    f.max_memory_gb = FLAGS_max_memory_gb;                                                         \
    f.pfm = FLAGS_pfm;                                                                             \
    f.pictures = FLAGS_pictures;                                                                   \
    f.panel = FLAGS_panel;                                                                         \
    f.ply = FLAGS_ply;                                                                             \
    f.flo = FLAGS_flo;                                                                             \
    f.ply_stride = FLAGS_ply_stride;                                                               \
    f.max_depth = FLAGS_max_depth;                                                                 \
    f.picture_max_disparity = FLAGS_picture_max_disparity;                                         \
    f.picture_max_flow = FLAGS_picture_max_flow;                                                   \
    return f;                                                                                      \
  }
