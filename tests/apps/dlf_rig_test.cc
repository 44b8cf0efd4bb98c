// Runs build/bin/dlf-rig on a KITTI raw calibration (the published values of the 2011_09_26
// drives, R_rect_00 not the identity, camera 2 offset from camera 0) and checks that the rig
// file it writes projects points exactly as KITTI's own formula P_rect_0x * R_rect_00 * [R|T]
// does, evaluated here independently of the library.
#include <dlf/calib/rig.h>

#include "common/test_util.h"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace dlf {
namespace {

namespace fs = std::filesystem;
using testing::ToolRun;

// calib_cam_to_cam.txt / calib_velo_to_cam.txt of KITTI raw 2011_09_26 (the keys the reader
// needs; KITTI 2015's scene-flow calibration files have the same values).
constexpr const char* kP2 =
    "7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01 0.000000e+00 7.215377e+02 "
    "1.728540e+02 2.163791e-01 0.000000e+00 0.000000e+00 1.000000e+00 2.745884e-03";
constexpr const char* kP3 =
    "7.215377e+02 0.000000e+00 6.095593e+02 -3.395242e+02 0.000000e+00 7.215377e+02 "
    "1.728540e+02 2.199936e+00 0.000000e+00 0.000000e+00 1.000000e+00 2.729905e-03";
constexpr const char* kRRect =
    "9.999239e-01 9.837760e-03 -7.445048e-03 -9.869795e-03 9.999421e-01 -4.278459e-03 "
    "7.402527e-03 4.351614e-03 9.999631e-01";
constexpr const char* kR =
    "7.533745e-03 -9.999714e-01 -6.166020e-04 1.480249e-02 7.280733e-04 -9.998902e-01 "
    "9.998621e-01 7.523790e-03 1.480755e-02";
constexpr const char* kT = "-4.069766e-03 -7.631618e-02 -2.717806e-01";

template <int R, int C>
Eigen::Matrix<double, R, C> Parse(const char* s) {
  std::istringstream in(s);
  Eigen::Matrix<double, R, C> m;
  for (int r = 0; r < R; ++r)
    for (int c = 0; c < C; ++c) in >> m(r, c);
  return m;
}

class DlfRigTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(testing::BinDir() + "/dlf-rig")) GTEST_SKIP() << "SKIPPED: dlf-rig not built";
    dir_ = testing::MakeTempDir("dlf_rig");
    WriteCamToCam(dir_ + "/cam.txt", true);
    WriteCamToCam(dir_ + "/cam_nosize.txt", false);
    std::ofstream(dir_ + "/velo.txt")
        << "calib_time: 15-Mar-2012 11:37:16\nR: " << kR << "\nT: " << kT << "\n";
  }
  void WriteCamToCam(const std::string& path, bool with_size) {
    std::ofstream f(path);
    f << "calib_time: 09-Jan-2012 13:57:47\nR_rect_00: " << kRRect << "\nP_rect_02: " << kP2
      << "\nP_rect_03: " << kP3 << "\n";
    if (with_size) f << "S_rect_02: 1.242000e+03 3.750000e+02\n";
  }
  ToolRun Run(const std::string& args) { return testing::RunTool("dlf-rig", args, dir_); }
  std::string Calib() const {
    return "--calib_cam_to_cam " + dir_ + "/cam.txt --calib_velo_to_cam " + dir_ + "/velo.txt";
  }

  // Largest pixel distance between the rig's projection of LiDAR points and KITTI's formula
  // P * R_rect_00 * [R|T] * p for camera projection matrix `p_rect`.
  static double MaxPixelError(const calib::Rig& rig, const char* p_rect) {
    const Eigen::Matrix<double, 3, 4> P = Parse<3, 4>(p_rect);
    Eigen::Matrix4d rect = Eigen::Matrix4d::Identity();
    rect.topLeftCorner<3, 3>() = Parse<3, 3>(kRRect);
    Eigen::Matrix4d velo = Eigen::Matrix4d::Identity();
    velo.topLeftCorner<3, 3>() = Parse<3, 3>(kR);
    velo.topRightCorner<3, 1>() = Parse<3, 1>(kT);
    double worst = 0;
    for (const Eigen::Vector3d& p : {Eigen::Vector3d(10, 2, -1.5), Eigen::Vector3d(5, -3, 0.5),
                                     Eigen::Vector3d(40, 10, -1.7), Eigen::Vector3d(7, 0, 1)}) {
      const Eigen::Vector3d k = P * rect * velo * p.homogeneous();
      const Eigen::Vector3d c = (rig.camera_from_lidar * p.homogeneous()).head<3>();
      const Eigen::Vector2d want = k.hnormalized();
      const Eigen::Vector2d got(rig.camera.fx * c.x() / c.z() + rig.camera.cx,
                                rig.camera.fy * c.y() / c.z() + rig.camera.cy);
      worst = std::max(worst, (want - got).norm());
    }
    return worst;
  }
  std::string dir_;
};

TEST_F(DlfRigTest, CameraTwoProjectsAsKittisFormula) {
  const ToolRun r = Run(Calib() + " --out " + dir_ + "/rig.json");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("camera 2, 1242x375"), std::string::npos) << r.out;
  auto rig = calib::ReadRigFile(dir_ + "/rig.json");
  ASSERT_TRUE(rig.ok()) << rig.message();
  EXPECT_EQ(rig->width, 1242);
  EXPECT_EQ(rig->height, 375);
  EXPECT_FALSE(rig->HasDistortion());
  EXPECT_DOUBLE_EQ(rig->camera.fx, 721.5377);
  // The 02-03 baseline: (44.85728 + 339.5242) / 721.5377 m.
  EXPECT_NEAR(rig->camera.baseline, (44.85728 + 339.5242) / 721.5377, 1e-12);
  EXPECT_LT(MaxPixelError(*rig, kP2), 1e-6);
  // The rig a user would write from velo_to_cam alone is off by pixels: the trap this tool
  // removes.
  calib::Rig naive = *rig;
  naive.camera_from_lidar.setIdentity();
  naive.camera_from_lidar.topLeftCorner<3, 3>() = Parse<3, 3>(kR);
  naive.camera_from_lidar.topRightCorner<3, 1>() = Parse<3, 1>(kT);
  EXPECT_GT(MaxPixelError(naive, kP2), 3.0);
}

TEST_F(DlfRigTest, CameraThreeAndTheImageSize) {
  const ToolRun r =
      Run(Calib() + " --camera 3 --width 1240 --height 376 --out " + dir_ + "/rig3.json");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.err.find("differs from S_rect_02 1242x375"), std::string::npos) << r.err;
  auto rig = calib::ReadRigFile(dir_ + "/rig3.json");
  ASSERT_TRUE(rig.ok()) << rig.message();
  EXPECT_EQ(rig->width, 1240);
  EXPECT_EQ(rig->height, 376);
  EXPECT_LT(MaxPixelError(*rig, kP3), 1e-6);
  // Camera 3 sits one baseline (0.53 m) to the right of camera 2 along the rectified x axis;
  // the two P_rect's small z offsets (2.7 mm each) move it by cx * dz / fx = 1.3e-5 m.
  ASSERT_EQ(Run(Calib() + " --quiet --out " + dir_ + "/rig.json").rc, 0);
  auto rig2 = calib::ReadRigFile(dir_ + "/rig.json");
  ASSERT_TRUE(rig2.ok()) << rig2.message();
  const double dx = rig2->camera_from_lidar(0, 3) - rig->camera_from_lidar(0, 3);
  EXPECT_NEAR(dx, rig2->camera.baseline, 2e-5);
}

TEST_F(DlfRigTest, ErrorsNameTheProblemAndWriteNothing) {
  const std::string out = dir_ + "/never.json";
  ToolRun r = Run(Calib() + " --camera 1 --out " + out);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("only the rectified colour cameras 2"), std::string::npos) << r.err;
  r = Run("--calib_cam_to_cam " + dir_ + "/cam_nosize.txt --calib_velo_to_cam " + dir_ +
          "/velo.txt --out " + out);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("no image size"), std::string::npos) << r.err;
  r = Run("--calib_cam_to_cam " + dir_ + "/missing.txt --calib_velo_to_cam " + dir_ +
          "/velo.txt --out " + out);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("missing.txt"), std::string::npos) << r.err;
  r = Run(Calib() + " --width 100 --out " + out);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("--width and --height go together"), std::string::npos) << r.err;
  r = Run(Calib());
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("--out"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
}  // namespace dlf
