// Shared by the dlf-run / dlf-batch tool tests: runs a built tool, and a tiny generated dataset.
#pragma once

#include <dlf/pipeline/demo_weights.h>
#include <dlf/synth/dataset_writer.h>

#include "common/test_util.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace dlf::tooltest {

namespace fs = std::filesystem;

using testing::BinDir;
using testing::ReadText;
using testing::RunTool;
using testing::ToolRun;

/// Number of regular files below `dir` (0 when it does not exist).
inline int CountFiles(const std::string& dir) {
  if (!fs::exists(dir)) return 0;
  int n = 0;
  for (const auto& e : fs::recursive_directory_iterator(dir)) n += e.is_regular_file() ? 1 : 0;
  return n;
}

/// Copies a folder tree.
inline void CopyTree(const std::string& from, const std::string& to) {
  fs::copy(from, to, fs::copy_options::recursive | fs::copy_options::overwrite_existing);
}

/// `count` frames of the synthetic test split at 96 x 320 with `points` LiDAR points, and demo
/// weights, in a fresh folder: <dir>/data (the dataset root) and <dir>/demo.safetensors.
inline std::string MakeDataset(const std::string& tag, int count, int points = 1500) {
  const std::string dir = dlf::testing::MakeTempDir(tag);
  synth::GeneratorOptions o;
  o.scene.width = 320;
  o.scene.height = 96;
  o.lidar.num_points = points;
  auto r = synth::WriteSyntheticDataset(dir + "/data", synth::Split::kTest, 0, count, o);
  EXPECT_TRUE(r.ok()) << r.message();
  EXPECT_TRUE(pipeline::WriteDemoWeights(dir + "/demo.safetensors").ok());
  return dir;
}

/// Flags that keep the refinement short in tests.
inline std::string FastFlags(const std::string& dir) {
  return "--model " + dir + "/demo.safetensors --levels 1 --iterations 2 --threads 1";
}

}  // namespace dlf::tooltest
