// dlf-bench-network: speed and memory of the native DeepLiDARFlow forward pass (not a test).
//
//   dlf-bench-network [--weights FILE] [--height 384 --width 1216] [--threads 1,2] [--runs 7]
//                     [--torch] [--python /usr/bin/python3] [--json
//                     benchmarks/results/network.json]
//
// Without --weights, random weights of the authors' widths are used (timing does not depend on
// the values). For each thread count: warm-up, then --runs timed forward passes (median),
// per-operator times (median over runs) and the process peak RSS. With --torch, the same graph
// in PyTorch (network/training/dlf_torch, CPU, channels_last, same thread count) is timed in a
// Python subprocess between the native runs (interleaved), and the ratio torch/native reported.
#include <dlf/core/file_util.h>
#include <dlf/core/util.h>
#include <dlf/network/deeplidarflow.h>
#include <dlf/network/ops.h>
#include <dlf/network/safetensors.h>

#include <gflags/gflags.h>
#include <nlohmann/json.hpp>

#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

DEFINE_string(weights, "", "weights file (default: random weights, authors' widths)");
DEFINE_int32(height, 384, "network input height (multiple of 64)");
DEFINE_int32(width, 1216, "network input width (multiple of 64)");
DEFINE_string(threads, "1,2", "comma-separated thread counts");
DEFINE_int32(runs, 7, "timed runs per thread count");
DEFINE_bool(torch, false, "also time the PyTorch graph (interleaved)");
DEFINE_string(python, "/usr/bin/python3", "python with torch, for --torch");
DEFINE_string(torch_script, "benchmarks/network_torch_peer.py",
              "the PyTorch peer script (run from the source root)");
DEFINE_string(json, "", "write the results as JSON to this file");
DEFINE_bool(winograd, true, "allow oneDNN's Winograd kernel for the eligible 3x3 convolutions");

namespace {

using dlf::Now;

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double PeakRssMb() {
  struct rusage ru;
  getrusage(RUSAGE_SELF, &ru);
  return static_cast<double>(ru.ru_maxrss) / 1024.0;  // Linux: kilobytes
}

dlf::network::Weights RandomWeights() {
  dlf::network::Weights w;
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(-0.05f, 0.05f);
  for (const auto& s : dlf::network::ExpectedTensors(w.widths)) {
    int64_t n = 1;
    for (int64_t d : s.shape) n *= d;
    std::vector<float> v(n);
    for (float& x : v) x = u(rng);
    w.tensors[s.name] = std::move(v);
  }
  return w;
}

// Runs one timed PyTorch forward batch in a subprocess; returns per-run seconds.
std::vector<double> TorchRuns(const std::string& script, int threads, int runs) {
  std::ostringstream cmd;
  cmd << "OMP_NUM_THREADS=" << threads << " OPENBLAS_NUM_THREADS=1 "
      << "MALLOC_MMAP_THRESHOLD_=33554432 MALLOC_TRIM_THRESHOLD_=17179869184 "
         "MALLOC_TOP_PAD_=268435456 "
      << FLAGS_python << " " << script << " --threads " << threads << " --runs " << runs
      << " --height " << FLAGS_height << " --width " << FLAGS_width
      << (FLAGS_weights.empty() ? "" : " --weights " + FLAGS_weights);
  FILE* p = popen(cmd.str().c_str(), "r");
  std::vector<double> out;
  if (!p) return out;
  char line[512];
  while (fgets(line, sizeof line, p)) {
    double t;
    if (std::sscanf(line, "RUN %lf", &t) == 1) out.push_back(t);
  }
  pclose(p);
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  gflags::ParseCommandLineFlags(&argc, &argv, true);
  using namespace dlf::network;
  std::vector<int> thread_counts;
  {
    std::stringstream ss(FLAGS_threads);
    std::string t;
    while (std::getline(ss, t, ',')) thread_counts.push_back(std::stoi(t));
  }
  Weights weights;
  if (!FLAGS_weights.empty()) {
    auto w = LoadWeights(FLAGS_weights);
    if (!w.ok()) {
      std::fprintf(stderr, "dlf-bench-network: %s\n", w.message().c_str());
      return 1;
    }
    weights = std::move(w).value();
  } else {
    weights = RandomWeights();
  }
  Tensor input(2, FLAGS_height, FLAGS_width, 4);
  {
    std::mt19937 rng(2);
    std::uniform_real_distribution<float> u(-0.4f, 0.6f), p(0, 1);
    for (size_t i = 0; i < input.size(); ++i)
      input.data()[i] = (i % 4 == 3) ? (p(rng) < 0.05f ? u(rng) * 2 : 0.0f) : u(rng);
  }
  const std::string script = FLAGS_torch_script;
  nlohmann::json results = {{"height", FLAGS_height},
                            {"width", FLAGS_width},
                            {"onednn", fast::HaveOneDnn()},
                            {"winograd", fast::HaveOneDnn() && FLAGS_winograd},
                            {"runs", FLAGS_runs},
                            {"per_threads", nlohmann::json::array()}};
  for (int threads : thread_counts) {
    NetworkOptions opt;
    opt.num_threads = threads;
    opt.profile_ops = true;
    opt.use_winograd = FLAGS_winograd;
    auto net = DeepLiDARFlow::Create(weights, opt);
    if (!net.ok()) {
      std::fprintf(stderr, "dlf-bench-network: %s\n", net.message().c_str());
      return 1;
    }
    NetworkOutputs out;
    const double w0 = Now();
    (void)(*net)->Forward(input, &out);  // warm-up: plans, buffers
    const double warm = Now() - w0;
    std::vector<double> native, torch, ratios;
    std::map<std::string, std::vector<double>> ops;
    for (int r = 0; r < FLAGS_runs; ++r) {
      const double t0 = Now();
      (void)(*net)->Forward(input, &out);
      native.push_back(Now() - t0);
      for (const auto& [k, v] : (*net)->LastOpTimes()) ops[k].push_back(v);
      if (FLAGS_torch) {
        std::vector<double> t = TorchRuns(script, threads, 1);
        if (!t.empty()) {
          torch.push_back(t[0]);
          ratios.push_back(t[0] / native.back());
        }
      }
    }
    nlohmann::json jr = {{"threads", threads},
                         {"warmup_s", warm},
                         {"native_median_s", Median(native)},
                         {"native_runs_s", native},
                         {"peak_rss_mb", PeakRssMb()}};
    std::printf("threads %d: native median %.3f s (warm-up %.2f s), peak RSS %.0f MB\n", threads,
                Median(native), warm, PeakRssMb());
    nlohmann::json jo = nlohmann::json::object();
    for (const auto& [k, v] : ops) {
      jo[k] = Median(v);
      std::printf("    %-12s %.4f s\n", k.c_str(), Median(v));
    }
    jr["ops_median_s"] = jo;
    if (FLAGS_torch) {
      jr["torch_median_s"] = Median(torch);
      jr["torch_runs_s"] = torch;
      jr["ratio_median"] = Median(ratios);
      std::printf("    torch median %.3f s, median ratio torch/native %.2f\n", Median(torch),
                  Median(ratios));
    }
    results["per_threads"].push_back(jr);
  }
  if (!FLAGS_json.empty()) {
    dlf::Status s = dlf::WriteFileAtomically(FLAGS_json, results.dump(1) + "\n");
    if (!s.ok()) std::fprintf(stderr, "dlf-bench-network: %s\n", s.message().c_str());
  }
  return 0;
}
