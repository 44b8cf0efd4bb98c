// dlf-stats: statistics of a dataset's scene-flow ground truth (flow magnitude, |d1 - d0|, d0:
// mean and percentiles p10 / p50 / p90 / p99, shares of large values), to compare a synthetic
// profile with real data such as KITTI 2015 (see dlf/core/statistics.h).
//
//   dlf-stats --root DIR [--frames 000000,000001] [--json FILE]
//
// --root: a folder in the KITTI 2015 layout with any of disp_occ_0/, disp_occ_1/, flow_occ/
// (NNNNNN_10.png); image_2/ is not needed. Frames: every id with ground truth, or --frames.
#include <dlf/core/dataset.h>
#include <dlf/core/file_util.h>
#include <dlf/core/statistics.h>

#include <gflags/gflags.h>

#include <algorithm>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <string>
#include <vector>

#include "common/app_util.h"

DEFINE_string(root, "",
              "Dataset root in the KITTI 2015 layout (disp_occ_0/, disp_occ_1/, flow_occ/)");
DEFINE_string(frames, "", "Comma-separated frame ids (default: every frame with ground truth)");
DEFINE_string(json, "", "Also write the statistics as JSON to this file");

namespace {

constexpr const char* kTool = "dlf-stats";

int Run() {
  using dlf::apps::Fail;
  if (FLAGS_root.empty()) Fail(kTool, "--root DIR is required");
  std::error_code ec;
  if (!std::filesystem::is_directory(FLAGS_root, ec))
    Fail(kTool, FLAGS_root + ": folder not found");
  const std::vector<std::string> all_ids = dlf::ListGroundTruthFrames(FLAGS_root);
  if (all_ids.empty())
    Fail(kTool,
         FLAGS_root +
             ": no ground truth found (disp_occ_0/, disp_occ_1/ or flow_occ/ with NNNNNN_10.png)");
  std::vector<std::string> ids = dlf::apps::SplitCommaList(FLAGS_frames);
  if (ids.empty()) ids = all_ids;
  for (const std::string& id : ids)
    if (!std::binary_search(all_ids.begin(), all_ids.end(), id))
      Fail(kTool, "frame '" + id + "' has no ground truth in " + FLAGS_root);

  dlf::GroundTruthStatisticsAccumulator acc;
  for (const std::string& id : ids) {
    dlf::Result<dlf::SceneFlow> gt = dlf::ReadOccGroundTruth(FLAGS_root, id);
    if (!gt.ok()) Fail(kTool, gt.message());
    if (auto st = acc.Add(gt->u, gt->v, gt->d0, gt->d1); !st.ok())
      Fail(kTool, FLAGS_root + ", frame " + id + ": " + st.message());
  }
  const dlf::GroundTruthStatistics s = acc.Summary();
  std::printf("%s: %s, %d frames\n%s", kTool, FLAGS_root.c_str(), s.frames,
              dlf::FormatStatisticsTable(s).c_str());
  if (!FLAGS_json.empty())
    if (auto st = dlf::WriteFileAtomically(FLAGS_json, dlf::StatisticsJson(s)); !st.ok())
      Fail(kTool, st.message());
  return 0;
}

}  // namespace

int ToolMain(int argc, char** argv) {
  dlf::apps::ParseFlags("dlf-stats", "dlf-stats --root DIR [--frames ID,ID] [--json FILE]", &argc,
                        &argv);
  if (argc > 1) dlf::apps::Fail(kTool, std::string("unexpected argument '") + argv[1] + "'");
  return Run();
}

int main(int argc, char** argv) { return dlf::apps::GuardedMain(kTool, argc, argv, ToolMain); }
