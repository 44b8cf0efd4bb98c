// Shared by the dlf-run / dlf-batch tool tests: runs a built tool, and a tiny generated dataset.
#pragma once

#include <dlf/calib/rig.h>
#include <dlf/core/velodyne.h>
#include <dlf/pipeline/demo_weights.h>
#include <dlf/synth/dataset_writer.h>

#include "common/box_scene.h"
#include "common/test_util.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <opencv2/imgcodecs.hpp>

#include <cstdio>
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

/// A rig folder of `frames` box scenes (a wall at 20 m, three brighter boxes at 6-9 m, placed
/// differently in each frame), scanned in the LiDAR frame (x forward, y left, z up), under
/// <dir>/rig: images/NNNN.png, scans/NNNN.bin and rig.json, whose camera_from_lidar is the
/// right one rotated by `tilt_deg` about the camera's y axis. Returns the folder.
inline std::string MakeBoxRigFolder(const std::string& dir, int frames, double tilt_deg) {
  calib::Rig rig;
  rig.width = testing::BoxScene::kWidth;
  rig.height = testing::BoxScene::kHeight;
  rig.camera.fx = rig.camera.fy = testing::BoxScene::kF;
  rig.camera.cx = testing::BoxScene::kCx;
  rig.camera.cy = testing::BoxScene::kCy;
  Eigen::Matrix4d right = Eigen::Matrix4d::Identity();
  right.topLeftCorner<3, 3>() << 0, -1, 0, 0, 0, -1, 1, 0, 0;
  const std::string root = dir + "/rig";
  fs::create_directories(root + "/images");
  fs::create_directories(root + "/scans");
  for (int k = 0; k < frames; ++k) {
    const testing::BoxScene scene = testing::MakeBoxScene(k);
    std::vector<VelodynePoint> scan;
    for (const Eigen::Vector3d& pc : scene.points) {
      const Eigen::Vector4d pl = right.inverse() * pc.homogeneous();
      scan.push_back({static_cast<float>(pl.x()), static_cast<float>(pl.y()),
                      static_cast<float>(pl.z()), 0.0f});
    }
    char name[16];
    std::snprintf(name, sizeof name, "%04d", k);
    EXPECT_TRUE(cv::imwrite(root + "/images/" + name + ".png", scene.image));
    EXPECT_TRUE(WriteVelodyneBin(root + "/scans/" + name + ".bin", scan).ok());
  }
  Eigen::Matrix4d tilt = Eigen::Matrix4d::Identity();
  tilt.topLeftCorner<3, 3>() =
      Eigen::AngleAxisd(tilt_deg * 3.14159265358979323846 / 180, Eigen::Vector3d::UnitY())
          .toRotationMatrix();
  rig.camera_from_lidar = tilt * right;
  EXPECT_TRUE(calib::WriteRigFile(root + "/rig.json", rig).ok());
  return root;
}

/// The --rig / --images / --scans flags of a folder MakeBoxRigFolder wrote.
inline std::string RigFolderArgs(const std::string& root) {
  return "--rig " + root + "/rig.json --images " + root + "/images --scans " + root + "/scans";
}

}  // namespace dlf::tooltest
