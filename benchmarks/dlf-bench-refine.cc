// dlf-bench-refine: time and memory of the Ceres refinement at full resolution.
//
//   dlf-bench-refine --root DIR [--frames ID,...] [--runs 3] [--threads 2] [--json F]
//                    [--refine NAME=VALUE,...] [--report]
//
// For each frame of a KITTI-layout root with lidar_0/lidar_1 (e.g. written by dlf-synth), the
// MonoLiDAR-Flow baseline gives the initial estimate, the LiDAR of both times is densified, and
// Refine() runs `runs` times with the default options. Prints the median time per level, the
// problem size and the process peak RSS, and writes the numbers as JSON (--json). --report
// prints Ceres' full report (its time per stage) of each level's last solve.
#include "bench_util.h"

#include <dlf/core/dataset.h>
#include <dlf/core/file_util.h>
#include <dlf/densify/densify.h>
#include <dlf/densify/mono_lidar_flow.h>
#include <dlf/pipeline/pipeline.h>
#include <dlf/refinement/refinement.h>

#include <gflags/gflags.h>

#include <nlohmann/json.hpp>
#include "common/app_util.h"

#include <sys/resource.h>

#include <algorithm>
#include <cstdio>
#include <sstream>

DEFINE_string(root, "", "dataset root (KITTI layout with lidar_0 and lidar_1)");
DEFINE_string(frames, "", "comma-separated frame ids (default: all)");
DEFINE_int32(runs, 3, "refinement runs per frame (median reported)");
DEFINE_int32(threads, 2, "Ceres threads");
DEFINE_string(json, "", "write the results here (JSON)");
DEFINE_string(refine, "", "other RefinementOptions fields, NAME=VALUE,... (as dlf-run --refine)");
DEFINE_bool(report, false, "print Ceres' full report of each level's last solve");

namespace {
using dlf::bench::Median;
double PeakRssMb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_maxrss / 1024.0;
}
[[noreturn]] void Fail(const std::string& m) {
  std::fprintf(stderr, "dlf-bench-refine: error: %s\n", m.c_str());
  std::exit(1);
}
}  // namespace

int main(int argc, char** argv) {
  dlf::apps::ParseFlags(
      "dlf-bench-refine",
      "time and memory of the Ceres refinement at full resolution\n"
      "  dlf-bench-refine --root DIR [--frames ID,...] [--runs 3] [--threads 2] [--json F] "
      "[--refine NAME=VALUE,...] [--report]",
      &argc, &argv,
      /*usage_without_arguments=*/true);
  if (FLAGS_root.empty()) Fail("--root is required");
  auto ds = dlf::Dataset::Open(FLAGS_root);
  if (!ds.ok()) Fail(ds.message());
  std::vector<std::string> want;
  std::stringstream ss(FLAGS_frames);
  for (std::string t; std::getline(ss, t, ',');)
    if (!t.empty()) want.push_back(t);
  auto ids = ds->Select(want);
  if (!ids.ok()) Fail(ids.message());

  dlf::refinement::RefinementOptions ro;
  ro.num_threads = FLAGS_threads;
  ro.keep_solver_reports = FLAGS_report;
  if (auto st = dlf::refinement::SetRefinementOptions(FLAGS_refine, &ro); !st.ok())
    Fail("--refine: " + st.message());
  nlohmann::json out;
  out["threads"] = FLAGS_threads;
  std::vector<double> totals;
  for (const auto& id : *ids) {
    auto f = ds->Load(id, false);
    if (!f.ok()) Fail(f.message());
    if (f->lidar0.empty() || f->lidar1.empty()) Fail("frame " + id + " has no lidar_0/lidar_1");
    const auto l0 = dlf::SparseDepth::FromRaster(f->lidar0),
               l1 = dlf::SparseDepth::FromRaster(f->lidar1);
    auto conv = dlf::densify::EstimateMonoLidarFlow(f->image0, f->image1, l0, l1);
    if (!conv.ok()) Fail(conv.message());
    // Anchors densified as the pipeline does by default (PipelineOptions::anchor_densify).
    const dlf::densify::DensifyOptions anchors = dlf::pipeline::PipelineOptions{}.anchor_densify;
    auto d0 = dlf::densify::Densify(f->image0, l0, anchors);
    auto d1 = dlf::densify::Densify(f->image1, l1, anchors);
    if (!d0.ok() || !d1.ok()) Fail("densification failed");
    dlf::refinement::RefinementInput in;
    in.image0 = f->image0;
    in.image1 = f->image1;
    in.lidar0 = l0;
    in.lidar0_dense = d0->disparity;
    in.lidar0_confidence = d0->confidence;
    in.lidar1_dense = d1->disparity;
    in.lidar1_confidence = d1->confidence;
    in.init = conv->scene_flow;
    std::vector<double> t, outside;
    std::vector<dlf::refinement::StageSeconds> stages;
    std::vector<std::vector<double>> per_level, per_level_build, per_level_solve;
    dlf::refinement::Summary sum;
    for (int r = 0; r < FLAGS_runs; ++r) {
      auto res = dlf::refinement::Refine(in, ro, &sum);
      if (!res.ok()) Fail(res.message());
      t.push_back(sum.total_seconds);
      double in_levels = 0;
      for (const auto& L : sum.levels) in_levels += L.seconds;
      outside.push_back(sum.total_seconds - in_levels);
      stages.push_back(sum.stage_seconds);
      per_level.resize(sum.levels.size());
      per_level_build.resize(sum.levels.size());
      per_level_solve.resize(sum.levels.size());
      for (size_t l = 0; l < sum.levels.size(); ++l) {
        per_level[l].push_back(sum.levels[l].seconds);
        per_level_build[l].push_back(sum.levels[l].build_seconds);
        per_level_solve[l].push_back(sum.levels[l].solve_seconds);
      }
    }
    nlohmann::json fj;
    fj["frame"] = id;
    fj["width"] = f->image0.cols;
    fj["height"] = f->image0.rows;
    fj["median_s"] = Median(t);
    fj["outside_levels_median_s"] = Median(outside);
    std::printf("%s %dx%d: refine median %.2f s over %d runs\n", id.c_str(), f->image0.cols,
                f->image0.rows, Median(t), FLAGS_runs);
    std::printf(
        "  outside the level solves (input checks, ego-motion, scene model, pyramid, "
        "finish): median %.2f s\n",
        Median(outside));
    auto stage_median = [&](double dlf::refinement::StageSeconds::*field) {
      std::vector<double> v;
      for (const auto& s : stages) v.push_back(s.*field);
      return Median(v);
    };
    const std::pair<const char*, double dlf::refinement::StageSeconds::*> fields[] = {
        {"prepare", &dlf::refinement::StageSeconds::prepare},
        {"ego_motion", &dlf::refinement::StageSeconds::ego_motion},
        {"pyramid", &dlf::refinement::StageSeconds::pyramid},
        {"scene_model", &dlf::refinement::StageSeconds::scene_model},
        {"finish", &dlf::refinement::StageSeconds::finish}};
    std::printf("   ");
    for (const auto& [name, field] : fields) {
      fj["stage_median_s"][name] = stage_median(field);
      std::printf(" %s %.3f s", name, stage_median(field));
    }
    std::printf("\n");
    for (size_t l = 0; l < sum.levels.size(); ++l) {
      const auto& L = sum.levels[l];
      std::printf(
          "  level %d %dx%d: %d residual blocks, %d iterations, median %.2f s (build %.2f s, "
          "ceres::Solve %.2f s)\n",
          L.level, L.width, L.height, L.residual_blocks, L.iterations, Median(per_level[l]),
          Median(per_level_build[l]), Median(per_level_solve[l]));
      if (FLAGS_report) std::printf("%s\n", L.solver_report.c_str());
      fj["levels"].push_back({{"level", L.level},
                              {"width", L.width},
                              {"height", L.height},
                              {"residual_blocks", L.residual_blocks},
                              {"iterations", L.iterations},
                              {"median_s", Median(per_level[l])},
                              {"build_median_s", Median(per_level_build[l])},
                              {"solve_median_s", Median(per_level_solve[l])}});
    }
    out["frames"].push_back(fj);
    totals.push_back(Median(t));
  }
  out["median_s"] = Median(totals);
  out["peak_rss_mb"] = PeakRssMb();
  std::printf(
      "median over frames %.2f s, process peak RSS %.0f MB (includes densification and the "
      "baseline)\n",
      Median(totals), PeakRssMb());
  if (!FLAGS_json.empty()) {
    const dlf::Status s = dlf::WriteFileAtomically(FLAGS_json, out.dump(2) + "\n");
    if (!s.ok()) Fail(s.message());
  }
  return 0;
}
