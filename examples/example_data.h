// Shared by the examples: a small generated frame pair and a model to run the network with.
#pragma once

#include <dlf/dlf.h>

#include <cstdio>
#include <cstdlib>
#include <string>

namespace example {

/// One synthetic frame pair with exact ground truth (dlf/synth/generator.h), small enough for
/// a quick run: 96 x 320 pixels, `lidar_points` uniform LiDAR points per frame.
inline dlf::synth::SyntheticFrame MakeFrame(uint64_t seed = 3000000, int lidar_points = 1000) {
  dlf::synth::GeneratorOptions o;
  o.scene.width = 320;
  o.scene.height = 96;
  o.scene.max_objects = 8;
  o.lidar.num_points = lidar_points;
  auto f = dlf::synth::GenerateFrame(seed, o);
  if (!f.ok()) {
    std::fprintf(stderr, "error: %s\n", f.message().c_str());
    std::exit(1);
  }
  return std::move(*f);
}

/// The default model (dlf::pipeline::ResolveModelPath) or, when none is installed, random demo
/// weights written to `work_dir` (the estimates are then meaningless, the calls are the same).
inline std::string ModelOrDemo(const std::string& work_dir) {
  auto m = dlf::pipeline::ResolveModelPath();
  if (m.ok()) return *m;
  const std::string demo = work_dir + "/demo_weights.safetensors";
  std::printf("no trained model found; using random demo weights %s\n", demo.c_str());
  dlf::Status s = dlf::pipeline::WriteDemoWeights(demo);
  if (!s.ok()) {
    std::fprintf(stderr, "error: %s\n", s.message().c_str());
    std::exit(1);
  }
  return demo;
}

/// Exits with a message when `s` failed.
inline void Check(const dlf::Status& s) {
  if (!s.ok()) {
    std::fprintf(stderr, "error: %s\n", s.message().c_str());
    std::exit(1);
  }
}

}  // namespace example
