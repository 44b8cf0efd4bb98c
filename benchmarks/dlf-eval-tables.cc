// dlf-eval-tables: the paper-style evaluation tables on a synthetic split (test by default).
//
//   dlf-eval-tables --out DIR [--frames 4] [--width 1242 --height 375] [--model FILE]
//       [--densities 100,500,1000,5000,10000,20000] [--main_density 5000] [--methods all]
//
// For every LiDAR density (uniformly sampled points per frame) the frames 0 .. frames-1 of the
// fixed synthetic test split (dlf/synth/dataset_writer.h: seeds 3000000 + i; the same scene at
// every density, only the LiDAR differs) go through the pipeline (every selected method) and
// are scored against the exact ground truth in memory (KITTI 2015 outlier rule, occ). Writes
//   DIR/tables.md    methods x (D1, D2, Fl, SF, SF-EPE, time) at --main_density; the density
//                    sweep (SF and SF-EPE per method); sparse metrics at the LiDAR points
//                    (Fl-EPE, Fl, SF-EPE-3D, SF-3D) at --main_density
//   DIR/sweep.png    SF % and SF-EPE against the number of points (log axis), one line per method
//   DIR/results.json every number (dense and sparse per method and density)
#include "chart.h"

#include <dlf/core/file_util.h>
#include <dlf/core/metrics_report.h>
#include <dlf/core/util.h>
#include <dlf/densify/densify.h>
#include <dlf/pipeline/output.h>
#include <dlf/pipeline/pipeline.h>
#include <dlf/synth/dataset_writer.h>
#include <dlf/synth/generator.h>

#include <gflags/gflags.h>

#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include "common/app_util.h"

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <sstream>

DEFINE_string(out, "", "output folder");
DEFINE_int32(frames, 4, "frames of the synthetic split");
DEFINE_string(split, "test", "synthetic split: test, or validation to tune on");
DEFINE_string(profile, "driving", "scene profile of the generated frames: driving, easy or hard");
DEFINE_int32(width, 1242, "image width");
DEFINE_int32(height, 375, "image height");
DEFINE_string(model, "", "network weights (default: the default model)");
DEFINE_string(densities, "100,500,1000,5000,10000,20000", "LiDAR points per frame of the sweep");
DEFINE_int32(main_density, 5000, "density of the main and sparse tables (must be in --densities)");
DEFINE_string(methods, "all", "methods (see dlf-run --methods)");
DEFINE_int32(threads, 2, "threads");
DEFINE_int32(levels, 3, "refinement pyramid levels");
DEFINE_string(lidar_pattern, "uniform",
              "LiDAR pattern of the generated frames: uniform, scan or raycast");
DEFINE_bool(scene_model, true,
            "refinement: static background and rigid objects (RefinementOptions::scene_model)");
DEFINE_bool(rigid_objects, true, "refinement: fit moving segments as rigid bodies");
DEFINE_bool(solve_motions, true, "refinement: refine the motions in the solve");
DEFINE_double(static_explained_scale, 1.0,
              "refinement: RefinementOptions::static_explained_scale (0 = off)");
DEFINE_string(densify, "epic", "densifier of the conventional baseline (see dlf-run --densify)");
DEFINE_string(anchor_densify, "dtnc", "densifier of the refinement's LiDAR anchors");
DEFINE_string(flow, "dis_medium", "optical flow of the conventional baseline (see dlf-run --flow)");
DEFINE_int32(first_frame, 0, "first frame of the synthetic split");
DEFINE_string(refine, "", "refinement options by name, NAME=VALUE,... (see dlf-run --refine)");
DEFINE_bool(network_free_to_static, dlf::pipeline::PipelineOptions{}.network_free_to_static,
            "network + refined also sends its free pixels to the static background");
DEFINE_bool(network_lidar_scale, true,
            "network + refined starts from the network's d0 and d1 scaled to the LiDAR");

namespace {
using dlf::pipeline::Method;
using dlf::pipeline::MethodEvaluator;

[[noreturn]] void Fail(const std::string& m) {
  std::fprintf(stderr, "dlf-eval-tables: error: %s\n", m.c_str());
  std::exit(1);
}
void Check(const dlf::Status& s) {
  if (!s.ok()) Fail(s.message());
}

// BGR colours of the methods in the plot.
const cv::Scalar kColours[] = {{200, 80, 0}, {0, 140, 255}, {40, 160, 40}, {60, 40, 200}};

// Baseline (a) of issue #8: zero flow, d0 = d1 = the LiDAR at t filled by its Euclidean
// nearest point (densify::NearestFill).
dlf::SceneFlow ZeroFlowNearestLidar(const dlf::SparseDepth& lidar0) {
  auto fill = dlf::densify::NearestFill(lidar0.ToRaster());
  Check(fill.status());
  dlf::SceneFlow e;
  e.u = cv::Mat(lidar0.height, lidar0.width, CV_32FC1, cv::Scalar(0.0f));
  e.v = e.u.clone();
  e.d0 = *fill;
  e.d1 = fill->clone();
  return e;
}

// One table row of the baseline in the layout of MethodEvaluator::DenseTable.
std::string BaselineRow(const dlf::EvaluationReport& r) {
  std::string row = "| zero flow + NN-filled LiDAR (baseline) |";
  for (dlf::Metric m : {dlf::Metric::kD1, dlf::Metric::kD2, dlf::Metric::kFl, dlf::Metric::kSF}) {
    row += ' ';
    row += dlf::pipeline::FormatNumber(r.occ[m][dlf::Region::kAll].OutlierPercent(), 2);
    row += " |";
  }
  return row + " " +
         dlf::pipeline::FormatNumber(r.occ[dlf::Metric::kSF][dlf::Region::kAll].Epe(), 3) +
         " | - |\n";
}

using dlf::Now;
std::vector<int> ParseDensities() {
  std::vector<int> densities;
  std::stringstream list(FLAGS_densities);
  for (std::string s; std::getline(list, s, ',');) {
    int v = 0;
    const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
    if (r.ec != std::errc() || r.ptr != s.data() + s.size() || v < 1)
      Fail("--densities: '" + s + "' is not a positive integer");
    densities.push_back(v);
  }
  std::sort(densities.begin(), densities.end());
  if (densities.empty() ||
      std::find(densities.begin(), densities.end(), FLAGS_main_density) == densities.end())
    Fail("--main_density must be one of --densities");
  return densities;
}

dlf::pipeline::PipelineOptions OptionsFromFlags() {
  dlf::pipeline::PipelineOptions po;
  auto methods = dlf::pipeline::ParseMethods(FLAGS_methods);
  if (!methods.ok()) Fail(methods.message());
  po.methods = *methods;
  po.model_path = FLAGS_model;
  po.network.num_threads = FLAGS_threads;
  po.refinement.num_threads = FLAGS_threads;
  po.refinement.levels = FLAGS_levels;
  po.refinement.scene_model = FLAGS_scene_model;
  po.refinement.rigid_objects = FLAGS_rigid_objects;
  po.refinement.solve_motions = FLAGS_solve_motions;
  po.refinement.static_explained_scale = FLAGS_static_explained_scale;
  auto dm = dlf::densify::ParseDensifyMethod(FLAGS_densify);
  if (!dm.ok()) Fail("--densify: " + dm.message());
  po.conventional.densify.method = *dm;
  auto am = dlf::densify::ParseDensifyMethod(FLAGS_anchor_densify);
  if (!am.ok()) Fail("--anchor_densify: " + am.message());
  po.anchor_densify.method = *am;
  auto fm = dlf::densify::ParseFlowMethod(FLAGS_flow);
  if (!fm.ok()) Fail("--flow: " + fm.message());
  po.conventional.flow.method = *fm;
  po.refinement.finest_level = std::min(po.refinement.finest_level, FLAGS_levels - 1);
  po.network_lidar_scale = FLAGS_network_lidar_scale;
  po.network_free_to_static = FLAGS_network_free_to_static;
  if (auto st = dlf::refinement::SetRefinementOptions(FLAGS_refine, &po.refinement); !st.ok())
    Fail(st.message());
  return po;
}

// The metrics of every method and of the zero-flow baseline at each density.
struct Evaluation {
  std::string split_name;
  std::vector<MethodEvaluator> methods;
  std::vector<dlf::SceneFlowEvaluator> baseline;
};

Evaluation EvaluateFrames(dlf::pipeline::Pipeline& pipe,
                          const std::vector<dlf::pipeline::Method>& methods,
                          const std::vector<int>& densities) {
  auto pattern = dlf::synth::ParseLidarPattern(FLAGS_lidar_pattern);
  if (!pattern.ok()) Fail(pattern.message());
  auto split = dlf::synth::ParseSplit(FLAGS_split);
  if (!split.ok()) Fail("--split: " + split.message());
  auto profile = dlf::synth::ParseSceneProfile(FLAGS_profile);
  if (!profile.ok()) Fail("--profile: " + profile.message());
  Evaluation ev;
  ev.split_name = dlf::synth::SplitName(*split);
  ev.baseline.resize(densities.size());
  for (size_t k = 0; k < densities.size(); ++k) ev.methods.emplace_back(methods);
  for (size_t k = 0; k < densities.size(); ++k) {
    for (int i = 0; i < FLAGS_frames; ++i) {
      dlf::synth::GeneratorOptions go;
      go.scene = dlf::synth::ProfileScene(*profile);
      go.scene.width = FLAGS_width;
      go.scene.height = FLAGS_height;
      go.lidar.num_points = densities[k];
      go.lidar.pattern = *pattern;
      go.num_threads = FLAGS_threads;
      auto f = dlf::synth::GenerateFrame(dlf::synth::SplitSeed(*split, FLAGS_first_frame + i), go);
      if (!f.ok()) Fail(f.message());
      dlf::pipeline::FrameInput in;
      in.image0 = f->image0;
      in.image1 = f->image1;
      in.lidar0 = f->lidar0;
      in.lidar1 = f->lidar1;
      in.camera = f->camera;
      const double t0 = Now();
      auto r = pipe.Process(in);
      if (!r.ok()) Fail(r.message());
      dlf::GroundTruth gt;
      gt.occ = f->gt;
      gt.noc = f->Noc();
      gt.obj_map = f->obj_map;
      char id[16];
      std::snprintf(id, sizeof id, "%06d", FLAGS_first_frame + i);
      Check(ev.baseline[k].AddFrame(id, ZeroFlowNearestLidar(in.lidar0), gt));
      for (const auto& e : r->estimates) {
        Check(ev.methods[k].Add(e.method, id, e.flow, gt, in.lidar0, in.camera));
        ev.methods[k].AddTime(e.method, r->MethodTotalSeconds(e.method));
      }
      std::fprintf(stderr, "density %d frame %d: %.1f s\n", densities[k], i, Now() - t0);
    }
  }
  return ev;
}

// tables.md: the main density's table, the SF % and SF-EPE sweeps over densities, the sparse
// table. `sf` and `epe` receive the sweeps per method (for the plot).
std::string TablesMarkdown(const Evaluation& ev, const std::vector<dlf::pipeline::Method>& methods,
                           const std::vector<int>& densities, const std::string& model_path,
                           std::vector<std::vector<double>>* sf,
                           std::vector<std::vector<double>>* epe) {
  const size_t main_k =
      std::find(densities.begin(), densities.end(), FLAGS_main_density) - densities.begin();
  std::string md;
  char head[256];
  std::snprintf(head, sizeof head,
                "Synthetic %s split (profile %s), frames %d-%d at %dx%d, model %s.\n\n",
                ev.split_name.c_str(), FLAGS_profile.c_str(), FLAGS_first_frame,
                FLAGS_first_frame + FLAGS_frames - 1, FLAGS_width, FLAGS_height,
                model_path.empty() ? "(none)" : model_path.c_str());
  md += head;
  md += "### Methods at " + std::to_string(FLAGS_main_density) +
        " LiDAR points (outliers % over all pixels, occ; SF-EPE px; time s per frame)\n\n" +
        ev.methods[main_k].DenseTable() + BaselineRow(ev.baseline[main_k].Report());
  sf->assign(methods.size(), {});
  epe->assign(methods.size(), {});
  for (const bool is_sf : {true, false}) {
    md += std::string("\n### LiDAR density sweep: ") + (is_sf ? "SF %" : "SF-EPE px") +
          "\n\n| method |";
    for (int d : densities) md += " " + std::to_string(d) + " |";
    md += "\n|---|";
    for (size_t k = 0; k < densities.size(); ++k) md += "---:|";
    md += "\n";
    auto cell = [&](const dlf::EvaluationReport& rep, std::vector<double>* sweep) {
      const auto& c = rep.occ[dlf::Metric::kSF][dlf::Region::kAll];
      const double v = is_sf ? c.OutlierPercent() : c.Epe();
      if (sweep != nullptr) sweep->push_back(v);
      return " " + dlf::pipeline::FormatNumber(v, is_sf ? 2 : 3) + " |";
    };
    for (size_t m = 0; m < methods.size(); ++m) {
      md += std::string("| ") + dlf::pipeline::MethodLabel(methods[m]) + " |";
      for (size_t k = 0; k < densities.size(); ++k)
        md += cell(ev.methods[k].Report(methods[m]), &(is_sf ? *sf : *epe)[m]);
      md += "\n";
    }
    md += "| zero flow + NN-filled LiDAR (baseline) |";
    for (size_t k = 0; k < densities.size(); ++k) md += cell(ev.baseline[k].Report(), nullptr);
    md += "\n";
  }
  md += "\n### Sparse evaluation at the LiDAR points of frame t (" +
        std::to_string(FLAGS_main_density) +
        " points; Fl-EPE px, Fl %, SF-EPE-3D m, SF-3D %: > 0.3 m and > 10 %)\n\n" +
        ev.methods[main_k].SparseTable();
  return md;
}

cv::Mat SweepPlot(const std::vector<dlf::pipeline::Method>& methods,
                  const std::vector<int>& densities, const std::vector<std::vector<double>>& sf,
                  const std::vector<std::vector<double>>& epe) {
  cv::Mat plot(440, 1100, CV_8UC3, cv::Scalar(255, 255, 255));
  const std::vector<double> xs(densities.begin(), densities.end());
  std::vector<cv::Scalar> colours;
  std::vector<std::string> labels;
  for (Method m : methods) {
    colours.push_back(kColours[static_cast<int>(m) % 4]);
    labels.push_back(dlf::pipeline::MethodLabel(m));
  }
  auto series = [&](const std::vector<std::vector<double>>& v) {
    std::vector<dlf::bench::ChartSeries> s;
    for (size_t m = 0; m < v.size(); ++m) s.push_back({v[m], colours[m]});
    return s;
  };
  const std::string xlabel = "LiDAR points per frame (log scale)";
  dlf::bench::DrawLogXChart(plot, {0, 0, 550, 380}, "SF outliers vs LiDAR density", xlabel, "SF %",
                            xs, series(sf));
  dlf::bench::DrawLogXChart(plot, {550, 0, 550, 380}, "SF-EPE vs LiDAR density", xlabel,
                            "SF-EPE px", xs, series(epe));
  dlf::bench::DrawLegend(plot, {80, 412}, labels, colours, 250);
  return plot;
}

int Run() {
  if (FLAGS_out.empty()) Fail("--out is required");
  const std::vector<int> densities = ParseDensities();
  const dlf::pipeline::PipelineOptions po = OptionsFromFlags();
  auto pipe = dlf::pipeline::Pipeline::Create(po);
  if (!pipe.ok()) Fail(pipe.message());
  Check(dlf::MakeDirectories(FLAGS_out));
  const Evaluation ev = EvaluateFrames(**pipe, po.methods, densities);
  std::vector<std::vector<double>> sf, epe;
  const std::string md =
      TablesMarkdown(ev, po.methods, densities, (*pipe)->model_path(), &sf, &epe);
  Check(dlf::WriteFileAtomically(FLAGS_out + "/tables.md", md));
  nlohmann::json j;
  for (size_t k = 0; k < densities.size(); ++k) {
    j[std::to_string(densities[k])] = nlohmann::json::parse(ev.methods[k].ToJsonText());
    j[std::to_string(densities[k])]["zero_flow_nn_lidar"]["dense"] =
        nlohmann::json::parse(dlf::ToJson(ev.baseline[k].Report()));
  }
  Check(dlf::WriteFileAtomically(FLAGS_out + "/results.json", j.dump(1) + "\n"));
  Check(dlf::WriteImageAtomically(FLAGS_out + "/sweep.png",
                                  SweepPlot(po.methods, densities, sf, epe)));
  std::printf("%s", md.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  dlf::apps::ParseFlags(
      "dlf-eval-tables",
      "the paper-style evaluation tables on a synthetic split\n  dlf-eval-tables --out DIR "
      "[--frames N] [--densities N,...] [--methods all] [--lidar_pattern P]",
      &argc, &argv,
      /*usage_without_arguments=*/true);
  try {
    return Run();
  } catch (const std::exception& e) {
    Fail(std::string("unexpected failure: ") + e.what());
  }
}
