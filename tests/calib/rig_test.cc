// Rig files: reading the documented format, the default baseline, round trips and errors.
#include <dlf/calib/rig.h>

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <string>
#include <vector>

#include "common/test_util.h"

namespace dlf::calib {
namespace {

using dlf::testing::Contains;

std::string Write(const std::string& text, const std::string& name = "rig.json") {
  const std::string path = dlf::testing::MakeTempDir("rig") + "/" + name;
  std::ofstream(path) << text;
  return path;
}

// A 90 degree rotation about z (LiDAR x forward -> camera z forward needs more, but any
// rotation is a valid calibration) and a translation.
const char* kRig = R"({
  "camera": {"width": 640, "height": 480, "fx": 500, "fy": 510.5, "cx": 319.5, "cy": 239.25,
             "distortion": [-0.1, 0.01, 0.001, -0.002, 0]},
  "camera_from_lidar": [[0, -1, 0, 0.1], [0, 0, -1, -0.2], [1, 0, 0, -0.3]],
  "baseline_m": 0.75
})";

TEST(RigTest, ReadsTheDocumentedFields) {
  auto rig = ReadRigFile(Write(kRig));
  ASSERT_TRUE(rig.ok()) << rig.message();
  EXPECT_EQ(rig->width, 640);
  EXPECT_EQ(rig->height, 480);
  EXPECT_EQ(rig->camera.fx, 500);
  EXPECT_EQ(rig->camera.fy, 510.5);
  EXPECT_EQ(rig->camera.cx, 319.5);
  EXPECT_EQ(rig->camera.cy, 239.25);
  EXPECT_EQ(rig->camera.baseline, 0.75);
  EXPECT_EQ(rig->distortion, (std::vector<double>{-0.1, 0.01, 0.001, -0.002, 0}));
  EXPECT_TRUE(rig->HasDistortion());
  // A LiDAR point 10 m ahead (LiDAR x forward) lands on the optical axis at z = 10 - 0.3 m.
  const Eigen::Vector4d p = rig->camera_from_lidar * Eigen::Vector4d(10, 0, 0, 1);
  EXPECT_DOUBLE_EQ(p.x(), 0.1);
  EXPECT_DOUBLE_EQ(p.y(), -0.2);
  EXPECT_DOUBLE_EQ(p.z(), 9.7);
  EXPECT_EQ(rig->camera_from_lidar.row(3), Eigen::RowVector4d(0, 0, 0, 1));
}

TEST(RigTest, DefaultBaselineKeepsKittisFocalTimesBaseline) {
  auto rig = ReadRigFile(
      Write(R"({"camera": {"width": 100, "height": 50, "fx": 250, "fy": 250, "cx": 50, "cy": 25},
                                  "camera_from_lidar": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]})"));
  ASSERT_TRUE(rig.ok()) << rig.message();
  EXPECT_NEAR(rig->camera.fx * rig->camera.baseline, 721.5377 * 0.5327, 1e-9);
  EXPECT_FALSE(rig->HasDistortion());
}

TEST(RigTest, WriteReadsBackTheSameValues) {
  auto rig = ReadRigFile(Write(kRig));
  ASSERT_TRUE(rig.ok());
  rig->camera.fx = 1.0 / 3.0 * 1000;
  const std::string path = dlf::testing::MakeTempDir("rig_write") + "/out.json";
  ASSERT_TRUE(WriteRigFile(path, *rig).ok());
  auto back = ReadRigFile(path);
  ASSERT_TRUE(back.ok()) << back.message();
  EXPECT_EQ(back->camera.fx, rig->camera.fx);
  EXPECT_EQ(back->camera.baseline, rig->camera.baseline);
  EXPECT_EQ(back->distortion, rig->distortion);
  EXPECT_EQ(back->camera_from_lidar, rig->camera_from_lidar);
  EXPECT_EQ(back->width, 640);
}

TEST(RigTest, BadFilesNameTheFileAndTheField) {
  struct Case {
    std::string text, expect;
  };
  const std::string t = R"("camera_from_lidar": [[1,0,0,0],[0,1,0,0],[0,0,1,0]])";
  const std::vector<Case> cases = {
      {"not json", "not valid JSON"},
      {"[1, 2]", "JSON object"},
      {"{" + t + "}", "camera: missing"},
      {R"({"camera": {"width": 10, "height": 10, "fx": 1, "fy": 1, "cx": 0}, )" + t + "}",
       "camera.cy: missing"},
      {R"({"camera": {"width": 10, "height": 10, "fx": "500", "fy": 1, "cx": 0, "cy": 0}, )" + t +
           "}",
       "camera.fx: expected a number, got string"},
      {R"({"camera": {"width": 10.5, "height": 10, "fx": 1, "fy": 1, "cx": 0, "cy": 0}, )" + t +
           "}",
       "camera.width"},
      {R"({"camera": {"width": 10, "height": 10, "fx": -1, "fy": 1, "cx": 0, "cy": 0}, )" + t + "}",
       "focal lengths"},
      {R"({"camera": {"width": 10, "height": 10, "fx": 1, "fy": 1, "cx": 0, "cy": 0, "distortion": [1, 2, 3]}, )" +
           t + "}",
       "4, 5 or 8"},
      {R"({"camera": {"width": 10, "height": 10, "fx": 1, "fy": 1, "cx": 0, "cy": 0, "k1": 0}, )" +
           t + "}",
       "camera.k1: unknown key"},
      {R"({"camera": {"width": 10, "height": 10, "fx": 1, "fy": 1, "cx": 0, "cy": 0}})",
       "camera_from_lidar: missing"},
      {R"({"camera": {"width": 10, "height": 10, "fx": 1, "fy": 1, "cx": 0, "cy": 0},
           "camera_from_lidar": [[1,0,0],[0,1,0],[0,0,1]]})",
       "row 0"},
      {R"({"camera": {"width": 10, "height": 10, "fx": 1, "fy": 1, "cx": 0, "cy": 0},
           "camera_from_lidar": [[2,0,0,0],[0,1,0,0],[0,0,1,0]]})",
       "not a rotation"},
      {R"({"camera": {"width": 10, "height": 10, "fx": 1, "fy": 1, "cx": 0, "cy": 0},
           "camera_from_lidar": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,1,1]]})",
       "last row"},
      {R"({"camera": {"width": 10, "height": 10, "fx": 1, "fy": 1, "cx": 0, "cy": 0}, "baseline": 1, )" +
           t + "}",
       "unknown key 'baseline'"},
      {R"({"camera": {"width": 10, "height": 10, "fx": 1, "fy": 1, "cx": 0, "cy": 0}, "baseline_m": 0, )" +
           t + "}",
       "baseline"},
      // Regression (reliability issue, item 8): a repeated key was accepted, the last one winning.
      {R"({"camera": {"width": 10, "height": 10, "fx": 1, "fy": 1, "fx": 2, "cx": 0, "cy": 0}, )" +
           t + "}",
       "key 'fx' appears twice"},
      {R"({"baseline_m": 1, "camera": {"width": 10, "height": 10, "fx": 1, "fy": 1, "cx": 0, "cy": 0}, "baseline_m": 2, )" +
           t + "}",
       "key 'baseline_m' appears twice"},
  };
  for (const Case& c : cases) {
    auto r = ReadRigFile(Write(c.text, "bad_rig.json"));
    ASSERT_FALSE(r.ok()) << c.text;
    EXPECT_TRUE(Contains(r.message(), "bad_rig.json")) << r.message();
    EXPECT_TRUE(Contains(r.message(), c.expect))
        << r.message() << " (expected '" << c.expect << "')";
  }
  EXPECT_FALSE(ReadRigFile("/nonexistent/rig.json").ok());
}

TEST(RigTest, TheShippedExampleIsTheGeneratorsRig) {
  // examples/rig/kitti-like-rig.json, which the README shows, against the generator's rig
  // (synth: KITTI intrinsics; LiDAR x forward, y left, z up, 8 cm above, 27 cm behind).
  auto rig = ReadRigFile(dlf::testing::SourceDir() + "/examples/rig/kitti-like-rig.json");
  ASSERT_TRUE(rig.ok()) << rig.message();
  EXPECT_EQ(rig->width, 1242);
  EXPECT_EQ(rig->height, 375);
  EXPECT_EQ(rig->camera.fx, 721.5377);
  EXPECT_FALSE(rig->HasDistortion());
  const Eigen::Vector4d up =
      rig->camera_from_lidar * Eigen::Vector4d(0, 0, 1, 1);  // 1 m above the LiDAR
  EXPECT_NEAR(up.y(), -1.08, 1e-12);                         // camera y points down
  EXPECT_NEAR(up.z(), -0.27, 1e-12);
}

}  // namespace
}  // namespace dlf::calib
