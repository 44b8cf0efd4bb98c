// dlf-bench-network: speed and memory of the native DeepLiDARFlow forward pass (not a test).
//
//   dlf-bench-network [--weights FILE] [--height 384 --width 1216] [--threads 1,2] [--runs 7]
//                     [--torch] [--python /usr/bin/python3] [--onnxruntime] [--json
//                     benchmarks/results/network.json]
//
// Without --weights, random weights of the authors' widths are used (timing does not depend on
// the values). For each thread count: warm-up, then --runs timed forward passes (median),
// per-operator times (median over runs) and the process peak RSS. With --torch, the same graph
// in PyTorch (network/training/dlf_torch, CPU, channels_last, same thread count) is timed in a
// Python subprocess between the native runs (interleaved), and the ratio torch/native reported.
// With --onnxruntime, the graph is exported to ONNX once (--onnx_export_script, into a temporary
// folder), ONNX Runtime's output checked once against PyTorch's, and ONNX Runtime (CPU, through
// node and onnxruntime-node: --onnx_peer_script) timed interleaved in the same way; where
// onnxruntime-node is missing its SKIPPED line is printed and the benchmark goes on without it
// (docs/benchmarking-onnxruntime.md). Peer peak RSS: what each peer reports (its RSS_MB line).
#include "bench_util.h"

#include <dlf/core/file_util.h>
#include <dlf/core/util.h>
#include <dlf/network/deeplidarflow.h>
#include <dlf/network/ops.h>
#include <dlf/network/safetensors.h>

#include <gflags/gflags.h>

#include <nlohmann/json.hpp>
#include "common/app_util.h"

#include <sys/resource.h>
#include <sys/wait.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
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
DEFINE_bool(onnxruntime, false, "also time ONNX Runtime (CPU) on the exported graph (interleaved)");
DEFINE_string(onnx_export_script, "benchmarks/network_onnx_export.py",
              "exports the graph to ONNX, run with --python (from the source root)");
DEFINE_string(onnx_peer_script, "benchmarks/network_onnxruntime_peer.js",
              "the ONNX Runtime peer script, run with --node (from the source root)");
DEFINE_string(node, "/usr/bin/node", "node, for --onnxruntime");
DEFINE_string(ort_dir, "",
              "folder holding onnxruntime-node (default: the peer's, $DLF_ORT_DIR or "
              "~/.cache/dlf/onnxruntime-node/node_modules)");
DEFINE_string(json, "", "write the results as JSON to this file");
DEFINE_bool(winograd, true, "allow oneDNN's Winograd kernel for the eligible 3x3 convolutions");

namespace {

using dlf::Now;

using dlf::bench::Median;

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

std::string Quote(const std::string& s) {  // for /bin/sh
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

// What a peer subprocess printed: its "RUN <s>" times, its "RSS_MB <MB>" peak RSS, every line.
struct PeerOutput {
  std::vector<double> runs;
  double rss_mb = 0;
  std::vector<std::string> lines;
  int exit_code = -1;

  std::string Line(const std::string& prefix) const {  // the last line starting with prefix
    for (auto it = lines.rbegin(); it != lines.rend(); ++it)
      if (it->rfind(prefix, 0) == 0) return *it;
    return "";
  }
};

PeerOutput RunPeer(const std::string& cmd) {
  PeerOutput out;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return out;
  char line[1024];
  while (fgets(line, sizeof line, p)) {
    double v;
    if (std::sscanf(line, "RUN %lf", &v) == 1) out.runs.push_back(v);
    if (std::sscanf(line, "RSS_MB %lf", &v) == 1) out.rss_mb = std::max(out.rss_mb, v);
    std::string s(line);
    while (!s.empty() && (s.back() == '\n' || s.back() == '\r')) s.pop_back();
    out.lines.push_back(s);
  }
  const int status = pclose(p);
  out.exit_code = status != -1 && WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return out;
}

void PrintLines(const PeerOutput& o, size_t last) {
  const size_t n = o.lines.size();
  for (size_t i = n > last ? n - last : 0; i < n; ++i)
    std::printf("    | %s\n", o.lines[i].c_str());
}

// Runs one timed PyTorch forward batch in a subprocess.
PeerOutput TorchRuns(const std::string& script, int threads, int runs) {
  std::ostringstream cmd;
  cmd << "OMP_NUM_THREADS=" << threads << " OPENBLAS_NUM_THREADS=1 "
      << "MALLOC_MMAP_THRESHOLD_=33554432 MALLOC_TRIM_THRESHOLD_=17179869184 "
         "MALLOC_TOP_PAD_=268435456 "
      << FLAGS_python << " " << script << " --threads " << threads << " --runs " << runs
      << " --height " << FLAGS_height << " --width " << FLAGS_width
      << (FLAGS_weights.empty() ? "" : " --weights " + FLAGS_weights);
  return RunPeer(cmd.str());
}

// The ONNX Runtime peer: `args` after the script name (--ort_dir added where given).
std::string OrtCommand(const std::string& args) {
  return FLAGS_node + " " + Quote(FLAGS_onnx_peer_script) + " " + args +
         (FLAGS_ort_dir.empty() ? "" : " --ort_dir " + Quote(FLAGS_ort_dir));
}

// One peer process timing the exported model: 2 warm-up passes, then `runs` timed ones.
std::string OrtRunCommand(const std::string& model, int threads, int runs) {
  return OrtCommand("--model " + Quote(model) + " --threads " + std::to_string(threads) +
                    " --warmup 2 --runs " + std::to_string(runs));
}

// Probes onnxruntime-node, exports the graph into a fresh folder under /tmp (*dir) and checks
// ONNX Runtime's output against PyTorch's once. Returns the model path, or "" where ONNX Runtime
// cannot be timed (said why, on stdout and in *info).
std::string SetUpOnnx(int threads, std::string* dir, nlohmann::json* info) {
  const PeerOutput probe = RunPeer(OrtCommand("--version") + " 2>&1");
  if (probe.exit_code != 0) {  // 77: no onnxruntime-node; 127: no node
    std::string skipped = probe.Line("SKIPPED");
    if (skipped.empty())
      skipped = "SKIPPED: onnxruntime: cannot run " + FLAGS_node + " " + FLAGS_onnx_peer_script;
    std::printf("%s\n", skipped.c_str());
    *info = {{"status", "skipped"}, {"message", skipped}};
    return "";
  }
  *info = {{"status", "skipped"}, {"version", probe.Line("ONNXRUNTIME")}};
  char tmpl[] = "/tmp/dlf-onnx-XXXXXX";
  if (!mkdtemp(tmpl)) {
    std::printf("SKIPPED: onnxruntime: cannot create a temporary folder\n");
    (*info)["message"] = "cannot create a temporary folder";
    return "";
  }
  *dir = tmpl;
  const std::string model = *dir + "/dlf.onnx";
  std::ostringstream cmd;
  cmd << FLAGS_python << " " << Quote(FLAGS_onnx_export_script) << " --out " << Quote(model)
      << " --height " << FLAGS_height << " --width " << FLAGS_width
      << (FLAGS_weights.empty() ? "" : " --weights " + Quote(FLAGS_weights)) << " 2>&1";
  std::printf("onnxruntime: %s, exporting the graph to %s\n", probe.Line("ONNXRUNTIME").c_str(),
              model.c_str());
  std::fflush(stdout);
  const PeerOutput exp = RunPeer(cmd.str());
  if (exp.exit_code != 0) {
    std::printf("SKIPPED: onnxruntime: the ONNX export failed (exit %d):\n", exp.exit_code);
    PrintLines(exp, 8);
    (*info)["message"] = "ONNX export failed";
    return "";
  }
  const PeerOutput chk =
      RunPeer(OrtCommand("--model " + Quote(model) + " --threads " + std::to_string(threads) +
                         " --warmup 0 --runs 0 --check") +
              " 2>&1");
  const std::string line = chk.Line("CHECK");
  (*info)["check"] = line;
  if (chk.exit_code != 0) {
    std::printf("onnxruntime: parity check FAILED (exit %d), not timed:\n", chk.exit_code);
    PrintLines(chk, 8);
    (*info)["status"] = "failed";
    return "";
  }
  std::printf("onnxruntime: %s\n", line.c_str());
  (*info)["status"] = "ok";
  (*info)["export"] = exp.Line("EXPORTED");
  return model;
}

// The benchmark's input: both frames' RGB in [-0.4, 0.6] and 5 % of the pixels with a LiDAR
// disparity (fixed seed).
dlf::network::Tensor MakeInput() {
  dlf::network::Tensor input(2, FLAGS_height, FLAGS_width, 4);
  std::mt19937 rng(2);
  std::uniform_real_distribution<float> u(-0.4f, 0.6f), p(0, 1);
  for (size_t i = 0; i < input.size(); ++i)
    input.data()[i] = (i % 4 == 3) ? (p(rng) < 0.05f ? u(rng) * 2 : 0.0f) : u(rng);
  return input;
}

// One peer's timed runs, each with its ratio to the native run just before it, and its RSS.
struct PeerTimes {
  std::vector<double> runs, ratios;
  double rss_mb = 0;
  void Add(const PeerOutput& o, double native_s) {
    if (!o.runs.empty()) {
      runs.push_back(o.runs[0]);
      ratios.push_back(o.runs[0] / native_s);
    }
    rss_mb = std::max(rss_mb, o.rss_mb);
  }
};

// Times the native forward pass at `threads`, with the peers interleaved; prints and returns
// the results of this thread count (or an error message).
dlf::Result<nlohmann::json> TimeThreads(const dlf::network::Weights& weights,
                                        const dlf::network::Tensor& input, int threads,
                                        const std::string& onnx_model) {
  using namespace dlf::network;
  NetworkOptions opt;
  opt.num_threads = threads;
  opt.profile_ops = true;
  opt.use_winograd = FLAGS_winograd;
  DLF_ASSIGN_OR_RETURN(auto net, DeepLiDARFlow::Create(weights, opt));
  NetworkOutputs out;
  const double w0 = Now();
  (void)net->Forward(input, &out);  // warm-up: plans, buffers
  const double warm = Now() - w0;
  std::vector<double> native;
  PeerTimes torch, ort;
  std::map<std::string, std::vector<double>> ops;
  for (int r = 0; r < FLAGS_runs; ++r) {
    const double t0 = Now();
    (void)net->Forward(input, &out);
    native.push_back(Now() - t0);
    for (const auto& [k, v] : net->LastOpTimes()) ops[k].push_back(v);
    if (FLAGS_torch) torch.Add(TorchRuns(FLAGS_torch_script, threads, 1), native.back());
    if (!onnx_model.empty()) {
      const PeerOutput o = RunPeer(OrtRunCommand(onnx_model, threads, 1));
      if (o.runs.empty()) std::printf("    onnxruntime run failed (exit %d)\n", o.exit_code);
      ort.Add(o, native.back());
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
    jr["torch_median_s"] = Median(torch.runs);
    jr["torch_runs_s"] = torch.runs;
    jr["ratio_median"] = Median(torch.ratios);
    jr["torch_peak_rss_mb"] = torch.rss_mb;
    std::printf("    torch median %.3f s, median ratio torch/native %.2f, peak RSS %.0f MB\n",
                Median(torch.runs), Median(torch.ratios), torch.rss_mb);
  }
  if (!onnx_model.empty()) {
    jr["onnxruntime_median_s"] = Median(ort.runs);
    jr["onnxruntime_runs_s"] = ort.runs;
    jr["onnxruntime_ratio_median"] = Median(ort.ratios);
    jr["onnxruntime_peak_rss_mb"] = ort.rss_mb;
    std::printf(
        "    onnxruntime median %.3f s, median ratio onnxruntime/native %.2f, peak RSS %.0f MB\n",
        Median(ort.runs), Median(ort.ratios), ort.rss_mb);
  }
  return jr;
}

int Run() {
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
  const Tensor input = MakeInput();
  std::string onnx_dir, onnx_model;
  nlohmann::json onnx_info = nullptr;
  if (FLAGS_onnxruntime && !thread_counts.empty())
    onnx_model = SetUpOnnx(thread_counts.front(), &onnx_dir, &onnx_info);
  nlohmann::json results = {
      {"height", FLAGS_height},       {"width", FLAGS_width},
      {"onednn", fast::HaveOneDnn()}, {"winograd", fast::HaveOneDnn() && FLAGS_winograd},
      {"runs", FLAGS_runs},           {"per_threads", nlohmann::json::array()}};
  for (int threads : thread_counts) {
    auto jr = TimeThreads(weights, input, threads, onnx_model);
    if (!jr.ok()) {
      std::fprintf(stderr, "dlf-bench-network: %s\n", jr.message().c_str());
      return 1;
    }
    results["per_threads"].push_back(*jr);
  }
  if (FLAGS_onnxruntime) results["onnxruntime"] = onnx_info;
  if (!onnx_dir.empty()) {
    std::error_code ec;
    std::filesystem::remove_all(onnx_dir, ec);
  }
  if (!FLAGS_json.empty()) {
    dlf::Status s = dlf::WriteFileAtomically(FLAGS_json, results.dump(1) + "\n");
    if (!s.ok()) std::fprintf(stderr, "dlf-bench-network: %s\n", s.message().c_str());
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  dlf::apps::ParseFlags("dlf-bench-network",
                        "speed and memory of the native forward pass against PyTorch and ONNX "
                        "Runtime\n  dlf-bench-network [--weights F] [--threads 1,2] [--runs N] "
                        "[--torch] [--onnxruntime] [--json F]",
                        &argc, &argv,
                        /*usage_without_arguments=*/false);
  try {
    return Run();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "dlf-bench-network: unexpected failure: %s\n", e.what());
    return 1;
  }
}
