// dlf-densify: densifies the sparse LiDAR of every frame of a dataset root, or runs the whole
// conventional MonoLiDAR-Flow baseline (--conventional).
//
//   dlf-densify --root DIR [--frames ID,...] --out OUT [--method epic] [--num_points N]
//   dlf-densify --root DIR --out OUT --conventional [--flow dis_medium] [--occlusion depth]
//
// Reads image_2/<id>_10.png, _11.png and the sparse disparity rasters lidar_0/<id>_10.png,
// lidar_1/<id>_10.png (KITTI disparity PNGs; make them from scans with dlf-project).
// Writes (KITTI PNGs, atomically):
//   densify only:   OUT/disp_0/<id>_10.png        densified D0 on frame t
//                   OUT/dense_lidar_1/<id>_10.png densified D1 on frame t+1's own grid (when
//                   lidar_1 exists) OUT/confidence_0/<id>_10.png  confidence of D0, 16-bit grey,
//                   value = round(65535 * c)
//   --conventional: OUT/flow/<id>_10.png, OUT/disp_0/<id>_10.png, OUT/disp_1/<id>_10.png (the KITTI
//                   submission layout, d1 on frame t's grid), OUT/confidence_0/<id>_10.png
//   --vis:          OUT/vis/<id>_disp_0.png, _disp_1.png, _flow.png (KITTI colour maps)
#include <dlf/core/dataset.h>
#include <dlf/core/file_util.h>
#include <dlf/core/kitti_png.h>
#include <dlf/core/kitti_scene_flow.h>
#include <dlf/core/visualization.h>
#include <dlf/densify/densify.h>
#include <dlf/densify/mono_lidar_flow.h>
#include <dlf/pipeline/pipeline.h>

#include <gflags/gflags.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>

#include "common/app_util.h"
#include "common/run_support.h"

DEFINE_string(root, "", "dataset root in the KITTI 2015 layout (image_2, lidar_0, lidar_1)");
DEFINE_string(frames, "", "comma-separated frame ids (default: every frame found)");
DEFINE_string(out, "", "output folder");
DEFINE_bool(conventional, false,
            "run the whole MonoLiDAR-Flow baseline instead of densification alone");
DEFINE_string(method, "epic", "densifier: epic, fbs, dtnc, nnjbf, geonn");
DEFINE_string(
    flow, "dis_medium",
    "optical flow (with --conventional): dis_fast, dis_medium, deepflow, rlof, farneback, pcaflow");
DEFINE_string(occlusion, "depth", "occlusion check for d1 (with --conventional): none, depth, fb");
DEFINE_bool(see_through, true, "detect and drop LiDAR points that see through foreground objects");
DEFINE_int32(num_points, 0,
             "keep only N LiDAR points per raster (seeded uniform subsample); 0 = all");
DEFINE_uint64(seed, 1, "seed of --num_points");
DEFINE_bool(vis, true, "write colour pictures to OUT/vis");
DEFINE_bool(quiet, false, "no per-frame lines");

namespace {

constexpr const char* kTool = "dlf-densify";

dlf::SparseDepth ToPoints(dlf::SparseDepth s, int n, uint64_t seed) {
  if (n > 0 && static_cast<size_t>(n) < s.points.size()) {
    std::mt19937_64 rng(seed);
    std::shuffle(s.points.begin(), s.points.end(), rng);
    s.points.resize(n);
  }
  return s;
}

void Check(const dlf::Status& s) {
  if (!s.ok()) dlf::apps::Fail(kTool, s.message());
}

dlf::Status WriteConfidence(const std::string& path, const cv::Mat& conf) {
  cv::Mat c16;
  conf.convertTo(c16, CV_16UC1, 65535.0);
  return dlf::WriteImageAtomically(path, c16);
}

}  // namespace

// The whole MonoLiDAR-Flow baseline on one frame: its scene flow, confidence and pictures.
// Returns the frame's seconds.
static double RunConventional(const dlf::Frame& frame, const std::string& id,
                              const dlf::SparseDepth& p0, const dlf::SparseDepth& p1,
                              const dlf::densify::MonoLidarFlowOptions& opt,
                              const std::string& out) {
  const std::string name = id + "_10.png";
  auto res = dlf::densify::EstimateMonoLidarFlow(frame.image0, frame.image1, p0, p1, opt);
  if (!res.ok()) dlf::apps::Fail(kTool, "frame " + id + ": " + res.message());
  const auto& sf = res->scene_flow;
  Check(dlf::WriteKittiSceneFlow(out, id, sf));
  Check(WriteConfidence(out + "/confidence_0/" + name, res->confidence0));
  if (FLAGS_vis) {
    Check(
        dlf::WriteRgbImage(out + "/vis/" + id + "_disp_0.png", dlf::DisparityToColorKitti(sf.d0)));
    Check(
        dlf::WriteRgbImage(out + "/vis/" + id + "_disp_1.png", dlf::DisparityToColorKitti(sf.d1)));
    Check(dlf::WriteRgbImage(out + "/vis/" + id + "_flow.png", dlf::FlowToColorKitti(sf.u, sf.v)));
  }
  const auto& t = res->timing;
  if (!FLAGS_quiet)
    std::printf(
        "%s: %d + %d points (%d + %d see-through dropped), %d px d1 filled; %.2f s "
        "(densify %.2f + %.2f, flow %.2f, compose %.2f)\n",
        id.c_str(), res->densify0.used_points, res->densify1.used_points, res->densify0.see_through,
        res->densify1.see_through, cv::countNonZero(res->d1_status), t.total_ms / 1000,
        t.densify0_ms / 1000, t.densify1_ms / 1000, t.flow_ms / 1000, t.compose_ms / 1000);
  return t.total_ms / 1000;
}

// The densified LiDAR of both times of one frame, with the confidence at t and pictures.
// Returns the frame's seconds.
static double RunDensify(const dlf::Frame& frame, const std::string& id, const dlf::SparseDepth& p0,
                         const dlf::SparseDepth& p1, const dlf::densify::DensifyOptions& opt,
                         const std::string& out) {
  const std::string name = id + "_10.png";
  auto r0 = dlf::densify::Densify(frame.image0, p0, opt);
  if (!r0.ok()) dlf::apps::Fail(kTool, "frame " + id + ", LiDAR at t: " + r0.message());
  Check(dlf::WriteKittiDisparity(out + "/" + dlf::KittiPlaneFile(dlf::KittiPlane::kDisp0, id),
                                 r0->disparity));
  Check(WriteConfidence(out + "/confidence_0/" + name, r0->confidence));
  if (FLAGS_vis)
    Check(dlf::WriteRgbImage(out + "/vis/" + id + "_disp_0.png",
                             dlf::DisparityToColorKitti(r0->disparity)));
  double ms = r0->diagnostics.time_ms;
  {
    auto r1 = dlf::densify::Densify(frame.image1, p1, opt);
    if (!r1.ok()) dlf::apps::Fail(kTool, "frame " + id + ", LiDAR at t+1: " + r1.message());
    Check(dlf::WriteKittiDisparity(out + "/dense_lidar_1/" + name, r1->disparity));
    if (FLAGS_vis)
      Check(dlf::WriteRgbImage(out + "/vis/" + id + "_dense_lidar_1.png",
                               dlf::DisparityToColorKitti(r1->disparity)));
    ms += r1->diagnostics.time_ms;
  }
  if (!FLAGS_quiet)
    std::printf(
        "%s: %d points used (%d see-through dropped, %d outside, %d invalid)%s; %.2f s\n",
        id.c_str(), r0->diagnostics.used_points, r0->diagnostics.see_through,
        r0->diagnostics.rejected_outside, r0->diagnostics.rejected_invalid,
        r0->diagnostics.fallback.empty() ? "" : (" [" + r0->diagnostics.fallback + "]").c_str(),
        ms / 1000);
  return ms / 1000;
}

static int ToolMain(int argc, char** argv) {
  dlf::apps::ParseFlags("dlf-densify",
                        "densify sparse LiDAR or run the MonoLiDAR-Flow baseline on a dataset root",
                        &argc, &argv);
  if (FLAGS_root.empty()) dlf::apps::Fail(kTool, "--root is required");
  if (FLAGS_out.empty()) dlf::apps::Fail(kTool, "--out is required");
  if (FLAGS_num_points < 0) dlf::apps::Fail(kTool, "--num_points must be >= 0");

  dlf::densify::MonoLidarFlowOptions opt;
  auto method = dlf::densify::ParseDensifyMethod(FLAGS_method);
  if (!method.ok()) dlf::apps::Fail(kTool, "--method: " + method.message());
  opt.densify.method = *method;
  opt.densify.see_through.enabled = FLAGS_see_through;
  auto flow = dlf::densify::ParseFlowMethod(FLAGS_flow);
  if (!flow.ok()) dlf::apps::Fail(kTool, "--flow: " + flow.message());
  opt.flow.method = *flow;
  if (FLAGS_occlusion == "none")
    opt.occlusion = dlf::densify::OcclusionCheck::kNone;
  else if (FLAGS_occlusion == "depth")
    opt.occlusion = dlf::densify::OcclusionCheck::kDepthOrder;
  else if (FLAGS_occlusion == "fb")
    opt.occlusion = dlf::densify::OcclusionCheck::kForwardBackward;
  else
    dlf::apps::Fail(kTool, "--occlusion must be none, depth or fb, got '" + FLAGS_occlusion + "'");
  Check(opt.Validate());

  auto ds = dlf::Dataset::Open(FLAGS_root);
  if (!ds.ok()) dlf::apps::Fail(kTool, ds.message());
  auto ids = ds->Select(dlf::apps::SplitCommaList(FLAGS_frames));
  if (!ids.ok()) dlf::apps::Fail(kTool, ids.message());
  if (ids->empty())
    dlf::apps::Fail(kTool, FLAGS_root + ": no frames found (image_2/<id>_10.png and _11.png)");

  const std::string out = FLAGS_out;
  for (const char* sub : {dlf::KittiPlaneFolder(dlf::KittiPlane::kDisp0), "confidence_0"})
    Check(dlf::MakeDirectories(out + "/" + sub));
  if (!FLAGS_conventional) Check(dlf::MakeDirectories(out + "/dense_lidar_1"));
  if (FLAGS_vis) Check(dlf::MakeDirectories(out + "/vis"));

  double total_s = 0;
  for (size_t k = 0; k < ids->size(); ++k) {
    const std::string& id = (*ids)[k];
    auto frame = ds->Load(id, /*load_ground_truth=*/false);
    if (!frame.ok()) dlf::apps::Fail(kTool, frame.message());
    // The one frame loader (LiDAR rasters or velodyne scans, calibration, range checks).
    auto input = dlf::pipeline::MakeFrameInput(*frame);
    if (!input.ok()) dlf::apps::Fail(kTool, "frame " + id + ": " + input.message());
    dlf::apps::WarnAboutLidar(*input, "frame " + id);
    const auto p0 = ToPoints(input->lidar0, FLAGS_num_points, FLAGS_seed + 2 * k);
    const auto p1 = ToPoints(input->lidar1, FLAGS_num_points, FLAGS_seed + 2 * k + 1);
    total_s += FLAGS_conventional ? RunConventional(*frame, id, p0, p1, opt, out)
                                  : RunDensify(*frame, id, p0, p1, opt.densify, out);
  }
  std::printf("%s: %zu frame(s), %.2f s per frame, output in %s\n", kTool, ids->size(),
              total_s / ids->size(), out.c_str());
  return 0;
}

int main(int argc, char** argv) { return dlf::apps::GuardedMain(kTool, argc, argv, ToolMain); }
