// dlf-bench-pipeline: time and peak memory of a whole frame (what dlf-run computes: the
// network once, the conventional baseline, the anchor densification once, both refinements
// and the 3D motion) against image size and LiDAR density, so that a user can plan a drive.
//
//   dlf-bench-pipeline [--sizes 320x96,640x192,1242x375,2048x1024] [--size_points 5000]
//                      [--points 500,1000,5000,20000] [--points_size 1242x375]
//                      [--pattern uniform] [--runs 5] [--threads 2] [--methods all]
//                      [--model F] [--noparallel_refinements] [--json F] [--plot F.png]
//   dlf-bench-pipeline --replot F.json --plot F.png     (draws an earlier run's numbers)
//
// Two sweeps: every size of --sizes at --size_points LiDAR points, and every density of
// --points at --points_size. Each configuration runs in its own child process (fork) on one
// synthetic driving frame of that size (test split, frame 0, LiDAR at t and t+1 as
// --pattern): Pipeline::Process runs once to warm up (the network's kernels are created for
// the size) and then --runs times; the median of the runs is reported per stage and in all.
// Peak memory is the child's high-water resident set (VmHWM) over the timed runs, measured
// from just before the first Process call (the peak is reset there through
// /proc/self/clear_refs): it counts the loaded network, the frame, and everything Process
// allocates, not the generator.
#include "bench_util.h"
#include "chart.h"

#include <dlf/core/file_util.h>
#include <dlf/pipeline/pipeline.h>
#include <dlf/synth/dataset_writer.h>
#include <dlf/synth/generator.h>

#include <gflags/gflags.h>

#include <nlohmann/json.hpp>
#include "common/app_util.h"

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

DEFINE_string(sizes, "320x96,640x192,1242x375,2048x1024", "image sizes WxH of the size sweep");
DEFINE_int32(size_points, 5000, "LiDAR points per frame in the size sweep");
DEFINE_string(points, "500,1000,5000,20000", "LiDAR points per frame of the density sweep");
DEFINE_string(points_size, "1242x375", "image size of the density sweep");
DEFINE_string(pattern, "uniform", "LiDAR pattern: uniform, scan or raycast");
DEFINE_int32(runs, 5, "timed runs per configuration (median reported), after one warm-up");
DEFINE_int32(threads, 2, "threads of the network and the refinement");
DEFINE_string(methods, "all", "methods, as dlf-run --methods");
DEFINE_string(model, "", "weights file (default: the default model)");
DEFINE_bool(parallel_refinements, dlf::pipeline::PipelineOptions{}.parallel_refinements,
            "run the two refinements at the same time (PipelineOptions::parallel_refinements)");
DEFINE_string(json, "", "write every number here (JSON)");
DEFINE_string(plot, "", "write time and memory against size and density here (PNG)");
DEFINE_string(replot, "", "measure nothing: draw --plot from this earlier --json output");

namespace {

[[noreturn]] void Fail(const std::string& m) {
  std::fprintf(stderr, "dlf-bench-pipeline: error: %s\n", m.c_str());
  std::exit(1);
}

struct Config {
  int width = 0, height = 0, points = 0;
  std::string sweep;  // "size" or "points"
};

struct Measured {
  bool ok = false;
  std::string error;
  double median_s = NAN;
  double peak_mb = NAN;
  nlohmann::json stages;  // stage -> median seconds
};

std::pair<int, int> ParseSize(const std::string& s) {
  int w = 0, h = 0;
  char x = 0;
  std::istringstream in(s);
  if (!(in >> w >> x >> h) || x != 'x' || w < 16 || h < 16)
    Fail("not an image size WxH (both >= 16): '" + s + "'");
  return {w, h};
}

std::vector<std::string> SplitList(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string t; std::getline(ss, t, ',');)
    if (!t.empty()) out.push_back(t);
  return out;
}

using dlf::bench::Median;

// A "VmHWM" (peak) or "VmRSS" (current) line of /proc/self/status in MB (-1 when unreadable).
double StatusMb(const std::string& key) {
  std::ifstream f("/proc/self/status");
  for (std::string line; std::getline(f, line);)
    if (line.rfind(key + ":", 0) == 0) return std::stod(line.substr(key.size() + 1)) / 1024.0;
  return -1;
}

// Resets VmHWM to the current resident set (Linux >= 4.0). False when not possible.
bool ResetPeakRss() {
  std::ofstream f("/proc/self/clear_refs");
  f << "5";
  return static_cast<bool>(f.flush());
}

// The frame of configuration `c`: synthetic driving test frame 0 with its LiDAR of both times
// (the generator's other planes are freed on return).
dlf::Result<dlf::pipeline::FrameInput> MakeInput(const Config& c) {
  auto pattern = dlf::synth::ParseLidarPattern(FLAGS_pattern);
  if (!pattern.ok()) return pattern.status();
  dlf::synth::GeneratorOptions go;
  go.scene.width = c.width;
  go.scene.height = c.height;
  go.lidar.num_points = c.points;
  go.lidar.pattern = *pattern;
  go.num_threads = FLAGS_threads;
  auto f = dlf::synth::GenerateFrame(dlf::synth::SplitSeed(dlf::synth::Split::kTest, 0), go);
  if (!f.ok()) return f.status().WithContext("generator");
  dlf::pipeline::FrameInput in;
  in.image0 = f->image0;
  in.image1 = f->image1;
  in.lidar0 = f->lidar0;
  in.lidar1 = f->lidar1;
  in.camera = f->camera;
  return in;
}

// Runs in the child: generates the frame, builds the pipeline, times it.
nlohmann::json MeasureInChild(const Config& c, const dlf::pipeline::PipelineOptions& po) {
  nlohmann::json out;
  auto made = MakeInput(c);
  if (!made.ok()) return {{"error", made.message()}};
  const dlf::pipeline::FrameInput& in = *made;
  const int lidar_points = static_cast<int>(in.lidar0.points.size());
  auto pipe = dlf::pipeline::Pipeline::Create(po);
  if (!pipe.ok()) return {{"error", pipe.message()}};
  const bool reset = ResetPeakRss();
  std::vector<double> total;
  std::map<std::string, std::vector<double>> stages;
  for (int r = 0; r <= FLAGS_runs; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    auto res = (*pipe)->Process(in);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!res.ok()) return {{"error", res.message()}};
    if (r == 0) continue;  // warm-up
    total.push_back(s);
    for (const auto& [k, v] : res->stage_seconds) stages[k].push_back(v);
  }
  out["median_s"] = Median(total);
  out["peak_rss_mb"] = reset ? StatusMb("VmHWM") : -1.0;
  out["rss_after_mb"] = StatusMb("VmRSS");
  out["lidar_points"] = lidar_points;
  for (const auto& [k, v] : stages) out["stages"][k] = Median(v);
  return out;
}

// Forks, measures `c` in the child, and reads its JSON back through a pipe.
Measured Measure(const Config& c, const dlf::pipeline::PipelineOptions& po) {
  Measured m;
  int fd[2];
  if (pipe(fd) != 0) Fail("pipe() failed");
  std::fflush(nullptr);
  const pid_t pid = fork();
  if (pid < 0) Fail("fork() failed");
  if (pid == 0) {
    close(fd[0]);
    std::string s;
    try {
      s = MeasureInChild(c, po).dump();
    } catch (const std::exception& e) {
      s = nlohmann::json{{"error", e.what()}}.dump();
    }
    size_t done = 0;
    while (done < s.size()) {
      const ssize_t n = write(fd[1], s.data() + done, s.size() - done);
      if (n <= 0) break;
      done += static_cast<size_t>(n);
    }
    close(fd[1]);
    _exit(0);
  }
  close(fd[1]);
  std::string s;
  char buf[4096];
  for (ssize_t n; (n = read(fd[0], buf, sizeof buf)) > 0;) s.append(buf, static_cast<size_t>(n));
  close(fd[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  if (!WIFEXITED(status) || s.empty()) {
    m.error = "the child process died (signal " +
              std::to_string(WIFSIGNALED(status) ? WTERMSIG(status) : 0) + ")";
    return m;
  }
  const auto j = nlohmann::json::parse(s, nullptr, false);
  if (j.is_discarded()) {
    m.error = "unreadable result from the child";
  } else if (j.contains("error")) {
    m.error = j["error"].get<std::string>();
  } else {
    m.ok = true;
    m.median_s = j["median_s"];
    m.peak_mb = j["peak_rss_mb"];
    m.stages = j.value("stages", nlohmann::json::object());
    m.stages["lidar_points"] = j["lidar_points"];
    m.stages["rss_after_mb"] = j["rss_after_mb"];
  }
  return m;
}

cv::Mat Plot(const std::vector<Config>& sizes, const std::vector<Measured>& ms,
             const std::vector<Config>& dens, const std::vector<Measured>& md) {
  cv::Mat img(860, 1100, CV_8UC3, cv::Scalar(255, 255, 255));
  const cv::Scalar blue(200, 80, 0), orange(0, 140, 255);
  std::vector<double> xs, xd, ts, ps, td, pd;
  std::vector<std::string> xl;
  for (size_t k = 0; k < sizes.size(); ++k) {
    xs.push_back(double(sizes[k].width) * sizes[k].height);
    xl.push_back(std::to_string(sizes[k].width) + "x" + std::to_string(sizes[k].height));
    ts.push_back(ms[k].median_s);
    ps.push_back(ms[k].peak_mb / 1024.0);
  }
  for (size_t k = 0; k < dens.size(); ++k) {
    xd.push_back(dens[k].points);
    td.push_back(md[k].median_s);
    pd.push_back(md[k].peak_mb / 1024.0);
  }
  using dlf::bench::DrawLogXChart;
  if (!xs.empty()) {
    const std::string xlab =
        "image size (pixels, log scale), " + std::to_string(FLAGS_size_points) + " LiDAR points";
    DrawLogXChart(img, {0, 0, 550, 400}, "time per frame vs image size", xlab, "s", xs,
                  {{ts, blue}}, xl);
    DrawLogXChart(img, {550, 0, 550, 400}, "peak memory vs image size", xlab, "GiB", xs,
                  {{ps, orange}}, xl);
  }
  if (!xd.empty()) {
    const std::string xlab = "LiDAR points per frame (log scale), " + FLAGS_points_size;
    DrawLogXChart(img, {0, 420, 550, 400}, "time per frame vs LiDAR density", xlab, "s", xd,
                  {{td, blue}});
    DrawLogXChart(img, {550, 420, 550, 400}, "peak memory vs LiDAR density", xlab, "GiB", xd,
                  {{pd, orange}});
  }
  dlf::bench::DrawLegend(img, {80, 840},
                         {"median wall time per frame (" + FLAGS_methods + " methods, " +
                              std::to_string(FLAGS_threads) + " threads)",
                          "peak resident memory"},
                         {blue, orange}, 560);
  return img;
}

// --replot: the measurements of an earlier --json, split into the two sweeps.
void ReadMeasurements(const std::string& path, std::vector<Config>* sizes,
                      std::vector<Measured>* ms, std::vector<Config>* dens,
                      std::vector<Measured>* md) {
  std::ifstream f(path);
  const auto j = nlohmann::json::parse(f, nullptr, false);
  if (!f || j.is_discarded() || !j.contains("configurations"))
    Fail(path + ": not a dlf-bench-pipeline JSON file");
  for (const auto& c : j["configurations"]) {
    const Config cf{c.value("width", 0), c.value("height", 0), c.value("points", 0),
                    c.value("sweep", "")};
    Measured m;
    m.ok = c.contains("median_s");
    m.median_s = c.value("median_s", NAN);
    m.peak_mb = c.value("peak_rss_mb", NAN);
    (cf.sweep == "size" ? sizes : dens)->push_back(cf);
    (cf.sweep == "size" ? ms : md)->push_back(m);
  }
  FLAGS_methods = j.value("methods", FLAGS_methods);
  FLAGS_threads = j.value("threads", FLAGS_threads);
}

int Run() {
  if (!FLAGS_replot.empty()) {
    if (FLAGS_plot.empty()) Fail("--replot needs --plot");
    std::vector<Config> sizes, dens;
    std::vector<Measured> ms, md;
    ReadMeasurements(FLAGS_replot, &sizes, &ms, &dens, &md);
    if (!dens.empty())
      FLAGS_points_size = std::to_string(dens[0].width) + "x" + std::to_string(dens[0].height);
    if (!sizes.empty()) FLAGS_size_points = sizes[0].points;
    const dlf::Status s = dlf::WriteImageAtomically(FLAGS_plot, Plot(sizes, ms, dens, md));
    if (!s.ok()) Fail(s.message());
    return 0;
  }
  auto methods = dlf::pipeline::ParseMethods(FLAGS_methods);
  if (!methods.ok()) Fail("--methods: " + methods.message());
  if (FLAGS_runs < 1) Fail("--runs must be >= 1");
  if (auto p = dlf::synth::ParseLidarPattern(FLAGS_pattern); !p.ok())
    Fail("--pattern: " + p.message());
  dlf::pipeline::PipelineOptions po;
  po.methods = *methods;
  po.model_path = FLAGS_model;
  po.network.num_threads = FLAGS_threads;
  po.refinement.num_threads = FLAGS_threads;
  po.parallel_refinements = FLAGS_parallel_refinements;
  if (auto st = po.Validate(); !st.ok()) Fail(st.message());
  const bool network = std::any_of(po.methods.begin(), po.methods.end(),
                                   [](auto m) { return dlf::pipeline::NeedsNetwork(m); });
  if (auto model = dlf::pipeline::ResolveModelPath(FLAGS_model); network && !model.ok())
    Fail(model.message());

  std::vector<Config> sizes, dens;
  for (const auto& s : SplitList(FLAGS_sizes)) {
    const auto [w, h] = ParseSize(s);
    sizes.push_back({w, h, FLAGS_size_points, "size"});
  }
  const auto [pw, ph] = ParseSize(FLAGS_points_size);
  for (const auto& s : SplitList(FLAGS_points)) {
    int n = 0;
    try {
      n = std::stoi(s);
    } catch (const std::exception&) {
      Fail("--points: not a number: '" + s + "'");
    }
    dens.push_back({pw, ph, n, "points"});
  }
  nlohmann::json out;
  out["methods"] = FLAGS_methods;
  out["threads"] = FLAGS_threads;
  out["runs"] = FLAGS_runs;
  out["pattern"] = FLAGS_pattern;
  out["parallel_refinements"] = FLAGS_parallel_refinements;
  auto run = [&](const std::vector<Config>& cs, std::vector<Measured>* ms) {
    for (const Config& c : cs) {
      std::printf("%s sweep: %dx%d, %d points ... ", c.sweep.c_str(), c.width, c.height, c.points);
      std::fflush(stdout);
      const Measured m = Measure(c, po);
      nlohmann::json j{
          {"sweep", c.sweep}, {"width", c.width}, {"height", c.height}, {"points", c.points}};
      if (m.ok) {
        std::printf("median %.2f s, peak %.0f MB\n", m.median_s, m.peak_mb);
        j["median_s"] = m.median_s;
        j["peak_rss_mb"] = m.peak_mb;
        j["stages"] = m.stages;
      } else {
        std::printf("failed: %s\n", m.error.c_str());
        j["error"] = m.error;
      }
      out["configurations"].push_back(j);
      ms->push_back(m);
    }
  };
  std::vector<Measured> ms, md;
  run(sizes, &ms);
  run(dens, &md);
  if (!FLAGS_json.empty()) {
    const dlf::Status s = dlf::WriteFileAtomically(FLAGS_json, out.dump(2) + "\n");
    if (!s.ok()) Fail(s.message());
  }
  if (!FLAGS_plot.empty()) {
    const dlf::Status s = dlf::WriteImageAtomically(FLAGS_plot, Plot(sizes, ms, dens, md));
    if (!s.ok()) Fail(s.message());
  }
  const auto failed = [](const Measured& m) { return !m.ok; };
  if (std::any_of(ms.begin(), ms.end(), failed) || std::any_of(md.begin(), md.end(), failed)) {
    std::fprintf(stderr, "dlf-bench-pipeline: error: a configuration failed (above)\n");
    return 1;
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  dlf::apps::ParseFlags(
      "dlf-bench-pipeline",
      "time and peak memory of a whole frame against image size and LiDAR density\n"
      "  dlf-bench-pipeline [--sizes WxH,...] [--points N,...] [--runs 5] [--json F] "
      "[--plot F.png]",
      &argc, &argv,
      /*usage_without_arguments=*/false);
  try {
    return Run();
  } catch (const std::exception& e) {
    Fail(e.what());
  }
}
