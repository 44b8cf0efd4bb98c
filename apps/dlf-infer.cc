// dlf-infer: runs the native DeepLiDARFlow network on the frames of a dataset root.
//
//   dlf-infer [--weights FILE] --root DIR [--frames ID,...] --out OUT [--threads 2]   (default
//   model without --weights)
//
// Reads image_2/<id>_10.png, _11.png and the sparse disparity rasters lidar_0/<id>_10.png
// (frame t) and lidar_1/<id>_10.png (frame t+1, on its own grid); make them from scans with
// dlf-project. A missing lidar file is treated as "no LiDAR" for that frame (with a warning).
// Writes the KITTI submission layout, atomically: OUT/flow/<id>_10.png, OUT/disp_0/<id>_10.png,
// OUT/disp_1/<id>_10.png, and OUT/timing.json (seconds per frame: total and forward pass).
#include <dlf/core/dataset.h>
#include <dlf/core/file_util.h>
#include <dlf/core/kitti_png.h>
#include <dlf/core/metrics.h>
#include <dlf/core/util.h>
#include <dlf/network/deeplidarflow.h>
#include <dlf/pipeline/pipeline.h>

#include <gflags/gflags.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdio>
#include <string>

#include "common/app_util.h"
#include "common/run_support.h"

DEFINE_string(
    weights, "",
    "DeepLiDARFlow weights (.safetensors, network/FORMAT.md); default: the default model, "
    "found as dlf-run finds it ($DLF_MODEL, the installed models/, the source tree)");
DEFINE_string(root, "", "dataset root in the KITTI 2015 layout (image_2, lidar_0, lidar_1)");
DEFINE_string(frames, "", "comma-separated frame ids (default: every frame found)");
DEFINE_string(out, "", "output folder");
DEFINE_int32(threads, 2, "worker threads of the forward pass");

namespace {
constexpr const char* kTool = "dlf-infer";
using dlf::Now;
}  // namespace

static int ToolMain(int argc, char** argv) {
  dlf::apps::ParseFlags("dlf-infer",
                        "dlf-infer [--weights FILE] --root DIR [--frames ID,...] --out OUT", &argc,
                        &argv);
  using dlf::apps::Fail;
  auto weights = dlf::pipeline::ResolveModelPath(FLAGS_weights);  // the default model when empty
  if (!weights.ok()) Fail(kTool, weights.message());
  if (FLAGS_root.empty()) Fail(kTool, "--root is required");
  if (FLAGS_out.empty()) Fail(kTool, "--out is required");
  auto ds = dlf::Dataset::Open(FLAGS_root);
  if (!ds.ok()) Fail(kTool, ds.message());
  auto ids = ds->Select(dlf::apps::SplitCommaList(FLAGS_frames));
  if (!ids.ok()) Fail(kTool, ids.message());
  dlf::network::NetworkOptions opt;
  opt.num_threads = FLAGS_threads;
  auto net = dlf::network::DeepLiDARFlow::Load(*weights, opt);
  if (!net.ok()) Fail(kTool, net.message());
  for (const char* sub : {"flow", "disp_0", "disp_1"}) {
    dlf::Status s = dlf::MakeDirectories(FLAGS_out + "/" + sub);
    if (!s.ok()) Fail(kTool, s.message());
  }
  nlohmann::json timing = nlohmann::json::object();
  double total = 0;
  for (const std::string& id : *ids) {
    const double t0 = Now();
    auto frame = ds->Load(id, /*load_ground_truth=*/false);
    if (!frame.ok()) Fail(kTool, frame.message());
    cv::Mat* lidar[2] = {&frame->lidar0, &frame->lidar1};
    const bool any_lidar = !frame->lidar0.empty() || !frame->lidar1.empty() ||
                           !frame->velodyne0_path.empty() || !frame->velodyne1_path.empty();
    if (any_lidar) {
      // The one frame loader: rasters or scans, calibration (a broken file is an error), range
      // checks.
      auto input = dlf::pipeline::MakeFrameInput(*frame);
      if (!input.ok()) Fail(kTool, "frame " + id + ": " + input.message());
      dlf::apps::WarnAboutLidar(*input, "frame " + id);
      frame->lidar0 = input->lidar0.ToRaster();
      frame->lidar1 = input->lidar1.ToRaster();
    } else {
      std::fprintf(
          stderr,
          "%s: warning: frame %s has no LiDAR (no lidar_0/, lidar_1/ or velodyne/ file); running "
          "without LiDAR for it\n",
          kTool, id.c_str());
      for (cv::Mat* m : lidar) *m = cv::Mat::zeros(frame->image0.size(), CV_32FC1);
    }
    const double t1 = Now();
    auto sf = (*net)->Estimate(frame->image0, frame->image1, frame->lidar0, frame->lidar1);
    if (!sf.ok()) Fail(kTool, "frame " + id + ": " + sf.message());
    const double t2 = Now();
    auto agreement = dlf::CountLidarAgreement(sf->d0, dlf::SparseDepth::FromRaster(frame->lidar0));
    if (!agreement.ok()) Fail(kTool, "frame " + id + ": " + agreement.message());
    const std::string disagree = dlf::pipeline::LidarDisagreementWarning("network", *agreement);
    if (!disagree.empty())
      std::fprintf(stderr,
                   "%s: warning: frame %s: %s: its depth is not as accurate as the LiDAR; "
                   "dlf-run --methods network_refined anchors it to the points\n",
                   kTool, id.c_str(), disagree.c_str());
    const std::string name = "/" + id + "_10.png";
    dlf::Status s = dlf::WriteKittiFlow(FLAGS_out + "/flow" + name, sf->u, sf->v);
    if (s.ok()) s = dlf::WriteKittiDisparity(FLAGS_out + "/disp_0" + name, sf->d0);
    if (s.ok()) s = dlf::WriteKittiDisparity(FLAGS_out + "/disp_1" + name, sf->d1);
    if (!s.ok()) Fail(kTool, s.message());
    const double t3 = Now();
    timing[id] = {{"total_s", t3 - t0},
                  {"forward_s", t2 - t1},
                  {"lidar_points", agreement->points},
                  {"lidar_disagreeing_percent", agreement->Percent()}};  // NaN -> null
    total += t3 - t0;
    std::printf("%s: %dx%d  forward %.3f s  total %.3f s\n", id.c_str(), frame->image0.cols,
                frame->image0.rows, t2 - t1, t3 - t0);
  }
  nlohmann::json out = {
      {"frames", timing},
      {"threads", FLAGS_threads},
      {"weights", *weights},
      {"mean_total_s", ids->empty() ? 0.0 : total / static_cast<double>(ids->size())}};
  dlf::Status s = dlf::WriteFileAtomically(FLAGS_out + "/timing.json", out.dump(1) + "\n");
  if (!s.ok()) Fail(kTool, s.message());
  return 0;
}

int main(int argc, char** argv) { return dlf::apps::GuardedMain(kTool, argc, argv, ToolMain); }
