// dlf-bench-synth: median time to generate one synthetic frame pair with all ground truth
// (images I0, I1, u, v, d0, d1, occlusion, object map, dense t+1 disparity, LiDAR at t and t+1).
//
//   dlf-bench-synth [--frames 15] [--width 1242] [--height 375] [--threads 1] [--lidar_points 5000]
//
// Each repetition generates a different seed of the test split (3000000 + i), so the median
// covers the spread of scene content (5 to 30 objects). Prints one line per frame and a summary;
// Wall time and process CPU time are both reported (CPU time is the robust number on a loaded
// machine with --threads 1). --json writes {"median_s", "median_cpu_s", "min_s", "max_s", ...}.
#include "bench_util.h"

#include <dlf/synth/dataset_writer.h>
#include <dlf/synth/generator.h>

#include <gflags/gflags.h>

#include <nlohmann/json.hpp>
#include "common/app_util.h"

#include <time.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <vector>

DEFINE_int32(frames, 15, "Number of frame pairs to time (different seeds)");
DEFINE_int32(width, 1242, "Image width");
DEFINE_int32(height, 375, "Image height");
DEFINE_int32(threads, 1, "Rendering threads");
DEFINE_int32(lidar_points, 5000, "LiDAR points per frame");
DEFINE_string(json, "", "Optional JSON output file");

int main(int argc, char** argv) {
  dlf::apps::ParseFlags("dlf-bench-synth",
                        "median time to generate one synthetic frame pair\n  dlf-bench-synth "
                        "[--frames 15] [--width 1242] [--height 375] [--threads 1] [--json F]",
                        &argc, &argv,
                        /*usage_without_arguments=*/false);
  dlf::synth::GeneratorOptions o;
  o.scene.width = FLAGS_width;
  o.scene.height = FLAGS_height;
  o.num_threads = FLAGS_threads;
  o.lidar.num_points = FLAGS_lidar_points;
  if (auto st = o.Validate(); !st.ok()) {
    std::fprintf(stderr, "dlf-bench-synth: error: %s\n", st.message().c_str());
    return 1;
  }
  auto cpu_now = [] {
    timespec ts{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
  };
  std::vector<double> times, cpu_times;
  for (int i = 0; i < std::max(1, FLAGS_frames); ++i) {
    const uint64_t seed = dlf::synth::SplitSeed(dlf::synth::Split::kTest, i);
    const auto t0 = std::chrono::steady_clock::now();
    const double c0 = cpu_now();
    auto f = dlf::synth::GenerateFrame(seed, o);
    const double cpu = cpu_now() - c0;
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!f.ok()) {
      std::fprintf(stderr, "dlf-bench-synth: error: %s\n", f.message().c_str());
      return 1;
    }
    times.push_back(s);
    cpu_times.push_back(cpu);
    std::printf("seed %llu: %zu objects, wall %.4f s, cpu %.4f s\n",
                static_cast<unsigned long long>(seed), f->objects.size(), s, cpu);
  }
  std::vector<double> sorted = times;
  std::sort(sorted.begin(), sorted.end());
  const size_t n = sorted.size();
  const double median = dlf::bench::Median(times), cpu_median = dlf::bench::Median(cpu_times);
  std::printf(
      "frame pair %dx%d, %d thread(s), %zu frames: median wall %.4f s (min %.4f, max %.4f), "
      "median cpu %.4f s\n",
      FLAGS_width, FLAGS_height, FLAGS_threads, n, median, sorted.front(), sorted.back(),
      cpu_median);
  if (!FLAGS_json.empty()) {
    nlohmann::json j = {{"benchmark", "synth_frame_pair"},
                        {"width", FLAGS_width},
                        {"height", FLAGS_height},
                        {"threads", FLAGS_threads},
                        {"frames", n},
                        {"median_s", median},
                        {"min_s", sorted.front()},
                        {"max_s", sorted.back()},
                        {"times_s", times},
                        {"median_cpu_s", cpu_median}};
    std::ofstream(FLAGS_json) << j.dump(1) << "\n";
  }
  return 0;
}
