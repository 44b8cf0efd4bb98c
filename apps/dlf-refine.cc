// dlf-refine: Ceres variational refinement of scene-flow estimates anchored to the LiDAR.
//
//   dlf-refine --root DIR --init DIR --out DIR [--frames ID,...]
//
// Reads, per frame, image_2/<id>_10.png and _11.png, the LiDAR of both times (lidar_0/lidar_1
// sparse disparity PNGs, or velodyne scans with their calibration), and the initial estimate
// <init>/flow, <init>/disp_0, <init>/disp_1 (KITTI PNGs). The LiDAR of each time is densified on
// its own image (densify::Densify) to anchor d0 and, through the flow, d1. Writes the refined
// estimate to <out>/flow, <out>/disp_0, <out>/disp_1 and the per-level summary to
// <out>/refine/<id>.json.
#include "common/app_util.h"
#include "common/run_support.h"

#include <dlf/core/dataset.h>
#include <dlf/core/file_util.h>
#include <dlf/core/kitti_scene_flow.h>
#include <dlf/core/util.h>
#include <dlf/densify/densify.h>
#include <dlf/pipeline/pipeline.h>
#include <dlf/refinement/refinement.h>

#include <dlf/pipeline/output.h>

#include <gflags/gflags.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdio>
#include <cstdlib>

DEFINE_string(root, "", "dataset root in the KITTI 2015 layout");
DEFINE_string(frames, "", "comma-separated frame ids (default: every frame found)");
DEFINE_string(init, "", "folder with the initial estimates (flow/, disp_0/, disp_1/)");
DEFINE_string(out, "", "output folder");
namespace {
// Every flag's default is the library's (one truth: RefinementOptions{}).
const dlf::refinement::RefinementOptions kDefaults;
}  // namespace

DEFINE_int32(threads, kDefaults.num_threads, "threads for Ceres");
DEFINE_int32(levels, kDefaults.levels, "coarse-to-fine pyramid levels");
DEFINE_string(
    densify,
    dlf::densify::DensifyMethodName(dlf::pipeline::PipelineOptions{}.anchor_densify.method).c_str(),
    "densifier for the LiDAR anchors: epic, fbs, dtnc, nnjbf, geonn (default: the "
    "pipeline's)");
DEFINE_bool(ego_motion, kDefaults.use_ego_motion,
            "estimate the camera motion and pull static pixels to it");
DEFINE_bool(scene_model, kDefaults.scene_model,
            "static background and rigid objects (RefinementOptions::scene_model)");
DEFINE_double(time_budget, kDefaults.time_budget_seconds,
              "wall-clock budget per frame in seconds (0 = none)");
DEFINE_bool(verbose, kDefaults.verbose, "print Ceres progress");
DEFINE_int32(
    finest_level, kDefaults.finest_level,
    "finest solved level (0 = full resolution); finer levels get the upsampled correction");
DEFINE_bool(flow_selection, kDefaults.flow_selection,
            "keep the initial flow where its photometric cost is lower than the refined flow's");
DEFINE_bool(flow_selection_rigid, kDefaults.flow_selection_rigid,
            "offer the ego-motion flow as a flow-selection candidate");
DEFINE_string(iterations, "",
              "LM iterations per solved level, coarse to fine, e.g. 10,5 (default: the "
              "library's)");
DEFINE_string(refine, "",
              "other RefinementOptions fields, NAME=VALUE,... (e.g. "
              "photometric_weight=0,smooth_alpha=8; the names are RefinementOptions' fields, as "
              "in dlf-run --refine)");

namespace {
constexpr const char* kTool = "dlf-refine";
void Check(const dlf::Status& s) {
  if (!s.ok()) dlf::apps::Fail(kTool, s.message());
}
using dlf::Now;
}  // namespace

static int ToolMain(int argc, char** argv) {
  dlf::apps::ParseFlags(
      "dlf-refine", "dlf-refine --root DIR --init DIR --out DIR [--frames ID,...]", &argc, &argv);
  if (FLAGS_root.empty() || FLAGS_init.empty() || FLAGS_out.empty())
    dlf::apps::Fail(kTool, "--root, --init and --out are required");
  auto ds = dlf::Dataset::Open(FLAGS_root);
  if (!ds.ok()) dlf::apps::Fail(kTool, ds.message());
  auto ids = ds->Select(dlf::apps::SplitCommaList(FLAGS_frames));
  if (!ids.ok()) dlf::apps::Fail(kTool, ids.message());
  auto method = dlf::densify::ParseDensifyMethod(FLAGS_densify);
  if (!method.ok()) dlf::apps::Fail(kTool, method.message());

  dlf::refinement::RefinementOptions ro;
  ro.num_threads = FLAGS_threads;
  ro.levels = FLAGS_levels;
  ro.use_ego_motion = FLAGS_ego_motion;
  ro.scene_model = FLAGS_scene_model;
  ro.time_budget_seconds = FLAGS_time_budget;
  ro.verbose = FLAGS_verbose;
  ro.finest_level = FLAGS_finest_level;
  ro.flow_selection = FLAGS_flow_selection;
  ro.flow_selection_rigid = FLAGS_flow_selection_rigid;
  if (!FLAGS_iterations.empty()) {
    ro.iterations.clear();
    for (const std::string& t : dlf::apps::SplitCommaList(FLAGS_iterations)) {
      char* end = nullptr;
      const long v = std::strtol(t.c_str(), &end, 10);
      if (end == t.c_str() || *end != 0)
        dlf::apps::Fail(kTool, "--iterations: '" + t + "' is not an integer");
      ro.iterations.push_back(static_cast<int>(v));
    }
  }
  if (auto st = dlf::refinement::SetRefinementOptions(FLAGS_refine, &ro); !st.ok())
    dlf::apps::Fail(kTool, "--refine: " + st.message());
  Check(ro.Validate());
  dlf::densify::DensifyOptions dopt;
  dopt.method = *method;
  Check(dopt.Validate());
  Check(dlf::MakeDirectories(FLAGS_out + "/refine"));

  for (const std::string& id : *ids) {
    const double t0 = Now();
    auto frame = ds->Load(id, /*load_ground_truth=*/false);
    if (!frame.ok()) dlf::apps::Fail(kTool, frame.message());
    auto init = dlf::ReadKittiSceneFlow(FLAGS_init, id, frame->image0.size());
    if (!init.ok()) dlf::apps::Fail(kTool, init.message());
    auto input = dlf::pipeline::MakeFrameInput(*frame);
    if (!input.ok()) dlf::apps::Fail(kTool, "frame " + id + ": " + input.message());
    dlf::apps::WarnAboutLidar(*input, "frame " + id);
    const dlf::SparseDepth* l0 = &input->lidar0;
    const dlf::SparseDepth* l1 = &input->lidar1;
    const dlf::calib::CameraIntrinsics* cam = &input->camera;

    dlf::refinement::RefinementInput in;
    in.image0 = frame->image0;
    in.image1 = frame->image1;
    in.lidar0 = *l0;
    in.init = *init;
    in.camera = *cam;
    const double t_dens = Now();
    if (!l0->points.empty()) {
      auto d0 = dlf::densify::Densify(frame->image0, *l0, dopt);
      if (!d0.ok()) dlf::apps::Fail(kTool, "frame " + id + ": densifying lidar_0: " + d0.message());
      in.lidar0_dense = d0->disparity;
      in.lidar0_confidence = d0->confidence;
    }
    if (!l1->points.empty()) {
      auto d1 = dlf::densify::Densify(frame->image1, *l1, dopt);
      if (!d1.ok()) dlf::apps::Fail(kTool, "frame " + id + ": densifying lidar_1: " + d1.message());
      in.lidar1_dense = d1->disparity;
      in.lidar1_confidence = d1->confidence;
    }
    const double densify_s = Now() - t_dens;
    dlf::refinement::Summary summary;
    auto refined = dlf::refinement::Refine(in, ro, &summary);
    if (!refined.ok()) dlf::apps::Fail(kTool, "frame " + id + ": " + refined.message());
    Check(dlf::WriteKittiSceneFlow(FLAGS_out, id, *refined));

    nlohmann::json j;
    j["frame"] = id;
    // Every option that shaped the estimate (as dlf-run's summaries: one writer, OptionsJson).
    dlf::pipeline::PipelineOptions used;
    used.refinement = ro;
    used.anchor_densify = dopt;
    const nlohmann::json all = nlohmann::json::parse(dlf::pipeline::OptionsJson(used));
    j["options"] = {{"anchor_densify", all["anchor_densify"]}, {"refinement", all["refinement"]}};
    j["densify_s"] = densify_s;
    j["refine_s"] = summary.total_seconds;
    // The refinement's summary as dlf-run's summaries hold it (one writer, pipeline/output.h).
    j["refinement"] = dlf::pipeline::RefinementSummaryJson(summary);
    Check(dlf::WriteFileAtomically(FLAGS_out + "/refine/" + id + ".json", j.dump(2) + "\n"));
    std::printf("%s: %s: densify %.2f s, refine %.2f s, total %.2f s\n", kTool, id.c_str(),
                densify_s, summary.total_seconds, Now() - t0);
    if (FLAGS_verbose) std::printf("%s", summary.BriefReport().c_str());
  }
  return 0;
}

int main(int argc, char** argv) { return dlf::apps::GuardedMain(kTool, argc, argv, ToolMain); }
