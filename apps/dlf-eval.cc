// dlf-eval: evaluates scene-flow estimates against KITTI 2015 ground truth with the devkit's
// definitions (D1, D2, Fl, SF outliers: > 3 px and > 5 %; bg / fg / all; noc / occ; SF-EPE,
// Fl-EPE).
//
//   dlf-eval --gt KITTI/training --est results/run1 [--frames 000000,000001]
//       [--json metrics.json] [--csv metrics.csv] [--interpolate_background=false]
//
// --gt: a folder in the KITTI 2015 layout with any of disp_occ_0, disp_occ_1, flow_occ (and
// optionally disp_noc_0, disp_noc_1, flow_noc, obj_map), files named NNNNNN_10.png. The frames are
// the ids found in those ground-truth folders (or --frames).
// --est: a folder with flow/, disp_0/, disp_1/ (KITTI PNG, named like the ground truth). Any of
// the three may be absent; then only the metrics it allows are computed (D1 needs disp_0, D2
// disp_1, Fl flow, SF all three). A present folder must hold a file for every frame.
// Prints the KITTI-style table; --json and --csv write the numbers (see dlf/core/metrics.h).
#include <dlf/core/dataset.h>
#include <dlf/core/file_util.h>
#include <dlf/core/kitti_scene_flow.h>
#include <dlf/core/kitti_png.h>
#include <dlf/core/metrics.h>
#include <dlf/core/metrics_report.h>
#include <dlf/core/util.h>

#include <gflags/gflags.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "common/app_util.h"

DEFINE_string(
    gt, "", "Ground-truth folder in the KITTI 2015 layout (disp_occ_0, disp_occ_1, flow_occ, ...)");
DEFINE_string(est, "",
              "Estimate folder with flow/, disp_0/, disp_1/ (KITTI PNGs, any may be absent)");
DEFINE_string(frames, "", "Comma-separated frame ids (default: every frame with ground truth)");
DEFINE_string(json, "", "Write the metrics as JSON to this file");
DEFINE_string(csv, "", "Write the metrics as CSV to this file");
DEFINE_bool(
    interpolate_background, true,
    "Fill missing estimate pixels with the KITTI devkit's background interpolation before scoring");
DEFINE_bool(quiet, false, "Do not print the table");

namespace {

constexpr const char* kTool = "dlf-eval";
namespace fs = std::filesystem;

using dlf::IsDir;
using dlf::IsFile;
using dlf::SizeText;

// Reads `folder/<id>_10.png` as a disparity into *out when the folder exists.
// `required`: the folder exists, so the file must too.
dlf::Status ReadDispIfPresent(const std::string& folder, const std::string& id, bool required,
                              cv::Mat* out) {
  const std::string path = folder + "/" + id + "_10.png";
  if (!IsDir(folder)) return dlf::Status::Ok();
  if (!required && !IsFile(path)) return dlf::Status::Ok();
  DLF_ASSIGN_OR_RETURN(cv::Mat d, dlf::ReadKittiDisparity(path));
  *out = d;
  return dlf::Status::Ok();
}

dlf::Status ReadFlowIfPresent(const std::string& folder, const std::string& id, bool required,
                              cv::Mat* u, cv::Mat* v) {
  const std::string path = folder + "/" + id + "_10.png";
  if (!IsDir(folder)) return dlf::Status::Ok();
  if (!required && !IsFile(path)) return dlf::Status::Ok();
  DLF_ASSIGN_OR_RETURN(dlf::FlowField f, dlf::ReadKittiFlow(path));
  *u = f.u;
  *v = f.v;
  return dlf::Status::Ok();
}

// Every file of a frame must have the size of the first ground-truth file found.
struct SizeChecker {
  std::string ref_path;
  cv::Size ref;
  dlf::Status Check(const std::string& path, const cv::Mat& m) {
    if (m.empty()) return dlf::Status::Ok();
    if (ref_path.empty()) {
      ref_path = path;
      ref = m.size();
      return dlf::Status::Ok();
    }
    if (m.size() != ref)
      return dlf::Status::Error(path + ": size " + SizeText(m) + " (width x height) differs from " +
                                ref_path + " (" + std::to_string(ref.width) + "x" +
                                std::to_string(ref.height) + ")");
    return dlf::Status::Ok();
  }
};

void Check(const dlf::Status& s) {
  if (!s.ok()) dlf::apps::Fail(kTool, s.message());
}

}  // namespace

static int ToolMain(int argc, char** argv) {
  dlf::apps::ParseFlags("dlf-eval",
                        "dlf-eval --gt DIR --est DIR [--frames ID,ID] [--json FILE] [--csv FILE] "
                        "[--interpolate_background=false]",
                        &argc, &argv);
  using dlf::apps::Fail;
  if (argc > 1) Fail(kTool, std::string("unexpected argument '") + argv[1] + "'");
  if (FLAGS_gt.empty() || FLAGS_est.empty()) Fail(kTool, "--gt DIR and --est DIR are required");
  if (!IsDir(FLAGS_gt)) Fail(kTool, FLAGS_gt + ": ground-truth folder not found");
  if (!IsDir(FLAGS_est)) Fail(kTool, FLAGS_est + ": estimate folder not found");

  const std::string gt = FLAGS_gt, est = FLAGS_est;
  using dlf::KittiPlane;
  auto est_dir = [&](KittiPlane p) { return est + "/" + dlf::KittiPlaneFolder(p); };
  const bool est_d0 = IsDir(est_dir(KittiPlane::kDisp0)), est_d1 = IsDir(est_dir(KittiPlane::kDisp1)),
             est_fl = IsDir(est_dir(KittiPlane::kFlow));
  if (!est_d0 && !est_d1 && !est_fl) Fail(kTool, est + ": holds none of flow/, disp_0/, disp_1/");

  const std::vector<std::string> all_ids = dlf::ListGroundTruthFrames(gt);
  if (all_ids.empty())
    Fail(kTool,
         gt + ": no ground truth found (disp_occ_0/, disp_occ_1/ or flow_occ/ with NNNNNN_10.png)");
  std::vector<std::string> ids = dlf::apps::SplitCommaList(FLAGS_frames);
  if (ids.empty()) ids = all_ids;
  for (const std::string& id : ids)
    if (!std::binary_search(all_ids.begin(), all_ids.end(), id))
      Fail(kTool, "frame '" + id + "' has no ground truth in " + gt);

  const bool has_noc =
      IsDir(gt + "/disp_noc_0") || IsDir(gt + "/disp_noc_1") || IsDir(gt + "/flow_noc");

  dlf::EvaluationOptions options;
  options.interpolate_background = FLAGS_interpolate_background;
  dlf::SceneFlowEvaluator evaluator(options);
  for (const std::string& id : ids) {
    dlf::GroundTruth g;
    SizeChecker sizes;
    auto path = [&](const std::string& root, const std::string& sub) {
      return root + "/" + sub + "/" + id + "_10.png";
    };
    Check(ReadDispIfPresent(gt + "/disp_occ_0", id, false, &g.occ.d0));
    Check(ReadDispIfPresent(gt + "/disp_occ_1", id, false, &g.occ.d1));
    Check(ReadFlowIfPresent(gt + "/flow_occ", id, false, &g.occ.u, &g.occ.v));
    Check(sizes.Check(path(gt, "disp_occ_0"), g.occ.d0));
    Check(sizes.Check(path(gt, "disp_occ_1"), g.occ.d1));
    Check(sizes.Check(path(gt, "flow_occ"), g.occ.u));
    if (has_noc) {
      dlf::SceneFlow noc;
      Check(ReadDispIfPresent(gt + "/disp_noc_0", id, false, &noc.d0));
      Check(ReadDispIfPresent(gt + "/disp_noc_1", id, false, &noc.d1));
      Check(ReadFlowIfPresent(gt + "/flow_noc", id, false, &noc.u, &noc.v));
      Check(sizes.Check(path(gt, "disp_noc_0"), noc.d0));
      Check(sizes.Check(path(gt, "disp_noc_1"), noc.d1));
      Check(sizes.Check(path(gt, "flow_noc"), noc.u));
      g.noc = noc;
    }
    const std::string obj_path = path(gt, "obj_map");
    if (IsFile(obj_path)) {
      dlf::Result<cv::Mat> obj = dlf::ReadObjectMap(obj_path);
      if (!obj.ok()) Fail(kTool, obj.message());
      g.obj_map = *obj;
      Check(sizes.Check(obj_path, g.obj_map));
    }

    dlf::SceneFlow e;
    Check(ReadDispIfPresent(est_dir(KittiPlane::kDisp0), id, true, &e.d0));
    Check(ReadDispIfPresent(est_dir(KittiPlane::kDisp1), id, true, &e.d1));
    Check(ReadFlowIfPresent(est_dir(KittiPlane::kFlow), id, true, &e.u, &e.v));
    for (KittiPlane p : dlf::kKittiPlanes)
      Check(sizes.Check(est + "/" + dlf::KittiPlaneFile(p, id),
                        p == KittiPlane::kFlow ? e.u : (p == KittiPlane::kDisp0 ? e.d0 : e.d1)));

    Check(evaluator.AddFrame(id, e, g));
  }

  const dlf::EvaluationReport report = evaluator.Report();
  if (!FLAGS_json.empty()) Check(dlf::WriteFileAtomically(FLAGS_json, dlf::ToJson(report)));
  if (!FLAGS_csv.empty()) Check(dlf::WriteFileAtomically(FLAGS_csv, dlf::ToCsv(report)));
  if (!FLAGS_quiet) std::fputs(dlf::FormatKittiTable(report).c_str(), stdout);
  return 0;
}

int main(int argc, char** argv) { return dlf::apps::GuardedMain(kTool, argc, argv, ToolMain); }
