#include <dlf/calib/kitti_calib.h>

#include "common/test_util.h"

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include <fstream>
#include <string>

namespace dlf::calib {
namespace {

// KITTI raw 2011_09_26 calibration, in the files' own syntax (values as published).
const char kCamToCam[] =
    "calib_time: 09-Jan-2012 13:57:47\n"
    "corner_dist: 9.950000e-02\n"
    "S_00: 1.392000e+03 5.120000e+02\n"
    "K_00: 9.842439e+02 0.000000e+00 6.900000e+02 0.000000e+00 9.808141e+02 2.331966e+02 "
    "0.000000e+00 0.000000e+00 1.000000e+00\n"
    "D_00: -3.728755e-01 2.037299e-01 2.219027e-03 1.383707e-03 -7.233722e-02\n"
    "R_00: 1.000000e+00 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00 "
    "0.000000e+00 0.000000e+00 1.000000e+00\n"
    "T_00: 2.573699e-16 -1.059758e-16 1.614870e-16\n"
    "S_rect_00: 1.242000e+03 3.750000e+02\n"
    "R_rect_00: 9.999239e-01 9.837760e-03 -7.445048e-03 -9.869795e-03 9.999421e-01 "
    "-4.278459e-03 7.402527e-03 4.351614e-03 9.999631e-01\n"
    "P_rect_00: 7.215377e+02 0.000000e+00 6.095593e+02 0.000000e+00 0.000000e+00 7.215377e+02 "
    "1.728540e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00\n"
    "S_rect_02: 1.242000e+03 3.750000e+02\n"
    "P_rect_02: 7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01 0.000000e+00 7.215377e+02 "
    "1.728540e+02 2.163791e-01 0.000000e+00 0.000000e+00 1.000000e+00 2.745884e-03\n"
    "S_rect_03: 1.242000e+03 3.750000e+02\n"
    "P_rect_03: 7.215377e+02 0.000000e+00 6.095593e+02 -3.395242e+02 0.000000e+00 7.215377e+02 "
    "1.728540e+02 2.199936e+00 0.000000e+00 0.000000e+00 1.000000e+00 2.729905e-03\n";

const char kVeloToCam[] =
    "calib_time: 15-Mar-2012 11:37:16\n"
    "R: 7.533745e-03 -9.999714e-01 -6.166020e-04 1.480249e-02 7.280733e-04 -9.998902e-01 "
    "9.998621e-01 7.523790e-03 1.480755e-02\n"
    "T: -4.069766e-03 -7.631618e-02 -2.717806e-01\n"
    "delta_f: 0.000000e+00 0.000000e+00\n"
    "delta_c: 0.000000e+00 0.000000e+00\n";

// The same rig in the object-benchmark single-file syntax.
const char kObjectStyle[] =
    "P0: 7.215377e+02 0.000000e+00 6.095593e+02 0.000000e+00 0.000000e+00 7.215377e+02 "
    "1.728540e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00\n"
    "P1: 7.215377e+02 0.000000e+00 6.095593e+02 -3.875744e+02 0.000000e+00 7.215377e+02 "
    "1.728540e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00\n"
    "P2: 7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01 0.000000e+00 7.215377e+02 "
    "1.728540e+02 2.163791e-01 0.000000e+00 0.000000e+00 1.000000e+00 2.745884e-03\n"
    "P3: 7.215377e+02 0.000000e+00 6.095593e+02 -3.395242e+02 0.000000e+00 7.215377e+02 "
    "1.728540e+02 2.199936e+00 0.000000e+00 0.000000e+00 1.000000e+00 2.729905e-03\n"
    "R0_rect: 9.999239e-01 9.837760e-03 -7.445048e-03 -9.869795e-03 9.999421e-01 "
    "-4.278459e-03 7.402527e-03 4.351614e-03 9.999631e-01\n"
    "Tr_velo_to_cam: 7.533745e-03 -9.999714e-01 -6.166020e-04 -4.069766e-03 1.480249e-02 "
    "7.280733e-04 -9.998902e-01 -7.631618e-02 9.998621e-01 7.523790e-03 1.480755e-02 "
    "-2.717806e-01\n"
    "Tr_imu_to_velo: 9.999976e-01 7.553071e-04 -2.035826e-03 -8.086759e-01 -7.854027e-04 "
    "9.998898e-01 -1.482298e-02 3.195559e-01 2.024406e-03 1.482454e-02 9.998881e-01 "
    "-7.997231e-01\n";

// KITTI odometry sequence 00 calib.txt syntax: P0..P3 and "Tr", no R0_rect.
const char kOdometryStyle[] =
    "P0: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 0.000000000000e+00 "
    "0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 0.000000000000e+00 "
    "0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 0.000000000000e+00\n"
    "P1: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 -3.861448000000e+02 "
    "0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 0.000000000000e+00 "
    "0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 0.000000000000e+00\n"
    "P2: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 4.538225000000e+01 "
    "0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 -1.130887000000e-01 "
    "0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 3.779761000000e-03\n"
    "P3: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 -3.372877000000e+02 "
    "0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 2.369057000000e+00 "
    "0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 4.915215000000e-03\n"
    "Tr: 4.276802385584e-04 -9.999672484946e-01 -8.084491683471e-03 -1.198459927713e-02 "
    "-7.210626507497e-03 8.081198471645e-03 -9.999413164504e-01 -5.403984729748e-02 "
    "9.999738645903e-01 4.859485810390e-04 -7.206933692422e-03 -2.921968648686e-01\n";

std::string WriteText(const std::string& dir, const std::string& name, const std::string& text) {
  const std::string path = dir + "/" + name;
  std::ofstream(path, std::ios::binary) << text;
  return path;
}

// Replaces the first line starting with `key` by `line` (or removes it when `line` is empty).
std::string ReplaceLine(std::string text, const std::string& key, const std::string& line) {
  const size_t b = text.find(key);
  EXPECT_NE(b, std::string::npos) << key;
  const size_t e = text.find('\n', b);
  text.replace(b, e + 1 - b, line.empty() ? "" : line + "\n");
  return text;
}

Eigen::Vector2d Pixel(const KittiCalibration& c, const Eigen::Vector3d& p_velo) {
  const Eigen::Vector4d q = c.camera_from_velodyne * p_velo.homogeneous();
  return c.camera.Project(q.head<3>());
}

class KittiCalibTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = dlf::testing::MakeTempDir("kitti_calib"); }
  std::string dir_;
};

TEST_F(KittiCalibTest, RawFilesGiveIntrinsicsAndBaseline) {
  auto c = ReadKittiCalibration(WriteText(dir_, "cam.txt", kCamToCam),
                                WriteText(dir_, "velo.txt", kVeloToCam));
  ASSERT_TRUE(c.ok()) << c.message();
  EXPECT_DOUBLE_EQ(c->camera.fx, 721.5377);
  EXPECT_DOUBLE_EQ(c->camera.fy, 721.5377);
  EXPECT_DOUBLE_EQ(c->camera.cx, 609.5593);
  EXPECT_DOUBLE_EQ(c->camera.cy, 172.854);
  // (44.85728 + 339.5242) / 721.5377, by hand.
  EXPECT_NEAR(c->camera.baseline, 0.5327254, 1e-7);
  EXPECT_DOUBLE_EQ(c->p_rect_03(0, 3), -339.5242);
  EXPECT_DOUBLE_EQ(c->r_rect_00(2, 1), 4.351614e-03);
}

TEST_F(KittiCalibTest, RawFilesProjectLikeTheDevkitFormula) {
  auto c = ReadKittiCalibration(WriteText(dir_, "cam.txt", kCamToCam),
                                WriteText(dir_, "velo.txt", kVeloToCam));
  ASSERT_TRUE(c.ok()) << c.message();
  // Pixels of P_rect_02 * R_rect_00 * [R|T] * p computed separately (plain double arithmetic
  // on the published matrices), for three velodyne points.
  EXPECT_NEAR(Pixel(*c, {10, 0, 0}).x(), 613.964148689, 1e-6);
  EXPECT_NEAR(Pixel(*c, {10, 0, 0}).y(), 175.006537231, 1e-6);
  EXPECT_NEAR(Pixel(*c, {20, 5, -1}).x(), 429.266842222, 1e-6);
  EXPECT_NEAR(Pixel(*c, {20, 5, -1}).y(), 216.258090720, 1e-6);
  EXPECT_NEAR(Pixel(*c, {5.5, -2.0, 0.3}).x(), 892.905165297, 1e-6);
  EXPECT_NEAR(Pixel(*c, {5.5, -2.0, 0.3}).y(), 126.100944009, 1e-6);
  // Rectified camera-0 depth of (10, 0, 0); image_2 adds P_rect_02(2,3) = 2.745884e-3 m.
  const Eigen::Vector4d r = c->rectified_from_velodyne * Eigen::Vector4d(10, 0, 0, 1);
  EXPECT_NEAR(r.z(), 9.727321089, 1e-8);
  const Eigen::Vector4d q = c->camera_from_velodyne * Eigen::Vector4d(10, 0, 0, 1);
  EXPECT_NEAR(q.z(), 9.727321089 + 2.745884e-3, 1e-8);
  // image_2 sits about 6 cm to the left of camera 0: t2.x = (44.85728 - 609.5593 * 2.745884e-3) /
  // fx.
  const Eigen::Vector4d o = c->camera_from_velodyne * Eigen::Vector4d(0, 0, 0, 1) -
                            c->rectified_from_velodyne * Eigen::Vector4d(0, 0, 0, 1);
  EXPECT_NEAR(o.x(), 5.984926480e-02, 1e-10);
  EXPECT_NEAR(o.y(), -3.579271505e-04, 1e-12);
  // The velodyne sits above (y < 0) and behind (z < 0) the camera.
  const Eigen::Vector4d velo_origin = c->camera_from_velodyne * Eigen::Vector4d(0, 0, 0, 1);
  EXPECT_LT(velo_origin.y(), -0.05);
  EXPECT_LT(velo_origin.z(), -0.2);
}

TEST_F(KittiCalibTest, ObjectStyleFileMatchesRawFiles) {
  auto raw = ReadKittiCalibration(WriteText(dir_, "cam.txt", kCamToCam),
                                  WriteText(dir_, "velo.txt", kVeloToCam));
  auto obj = ReadKittiCalibrationSingleFile(WriteText(dir_, "obj.txt", kObjectStyle));
  ASSERT_TRUE(raw.ok()) << raw.message();
  ASSERT_TRUE(obj.ok()) << obj.message();
  EXPECT_DOUBLE_EQ(obj->camera.fx, raw->camera.fx);
  EXPECT_DOUBLE_EQ(obj->camera.baseline, raw->camera.baseline);
  EXPECT_TRUE(obj->camera_from_velodyne.isApprox(raw->camera_from_velodyne, 1e-15));
}

TEST_F(KittiCalibTest, OdometryStyleFileWithTr) {
  auto c = ReadKittiCalibrationSingleFile(WriteText(dir_, "calib.txt", kOdometryStyle));
  ASSERT_TRUE(c.ok()) << c.message();
  EXPECT_DOUBLE_EQ(c->camera.fx, 718.856);
  EXPECT_DOUBLE_EQ(c->camera.cx, 607.1928);
  EXPECT_DOUBLE_EQ(c->camera.cy, 185.2157);
  // (45.38225 + 337.2877) / 718.856 by hand.
  EXPECT_NEAR(c->camera.baseline, 0.532331858, 1e-9);
  EXPECT_TRUE(c->r_rect_00.isIdentity());  // no R0_rect in odometry files
  // Tr maps into rectified camera 0 directly: its translation is the velodyne origin there.
  EXPECT_NEAR(c->rectified_from_velodyne(0, 3), -1.198459927713e-02, 1e-15);
  EXPECT_NEAR(c->rectified_from_velodyne(2, 3), -2.921968648686e-01, 1e-15);
  // image_2 adds t2 = K^-1 * P2(:,3): z = 3.779761e-3, x = (45.38225 - 607.1928 * 3.779761e-3) /
  // 718.856.
  EXPECT_NEAR(c->camera_from_velodyne(2, 3), -2.921968648686e-01 + 3.779761e-03, 1e-12);
  EXPECT_NEAR(c->camera_from_velodyne(0, 3), -1.198459927713e-02 + 0.0599385779, 1e-9);
}

TEST_F(KittiCalibTest, WriteReadRoundTripIsExact) {
  CameraIntrinsics cam;
  cam.fx = 707.0912345678901;
  cam.fy = 707.0912345678901;
  cam.cx = 601.88731;
  cam.cy = 183.1104;
  cam.baseline = 0.537150588;
  Eigen::Matrix4d t = Eigen::Matrix4d::Identity();
  t.topLeftCorner<3, 3>() = (Eigen::AngleAxisd(0.013, Eigen::Vector3d::UnitX()) *
                             Eigen::AngleAxisd(-1.5707, Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(1.5712, Eigen::Vector3d::UnitZ()))
                                .toRotationMatrix();
  t.topRightCorner<3, 1>() = Eigen::Vector3d(-0.0040697, -0.0763162, -0.2717806);
  const std::string cp = dir_ + "/calib_cam_to_cam.txt", vp = dir_ + "/calib_velo_to_cam.txt";
  ASSERT_TRUE(WriteKittiCalibration(cp, vp, cam, t, 1242, 375).ok());
  auto c = ReadKittiCalibration(cp, vp);
  ASSERT_TRUE(c.ok()) << c.message();
  EXPECT_EQ(c->image_width, 1242);  // S_rect_02 as written
  EXPECT_EQ(c->image_height, 375);
  EXPECT_EQ(c->camera.fx, cam.fx);
  EXPECT_EQ(c->camera.fy, cam.fy);
  EXPECT_EQ(c->camera.cx, cam.cx);
  EXPECT_EQ(c->camera.cy, cam.cy);
  EXPECT_NEAR(c->camera.baseline, cam.baseline, 1e-15);
  for (int r = 0; r < 4; ++r)
    for (int k = 0; k < 4; ++k) EXPECT_EQ(c->camera_from_velodyne(r, k), t(r, k)) << r << "," << k;
  // The written file has the real-file keys and KITTI's P_rect_03 convention (-fx * B).
  std::ifstream in(cp);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  for (const char* key :
       {"calib_time:", "K_02:", "D_03:", "R_rect_00:", "P_rect_02:", "P_rect_03:"})
    EXPECT_NE(text.find(key), std::string::npos) << key;
  EXPECT_NEAR(c->p_rect_03(0, 3), -cam.fx * cam.baseline, 1e-12);
}

TEST_F(KittiCalibTest, WriteErrors) {
  CameraIntrinsics bad;
  bad.baseline = 0;
  EXPECT_FALSE(
      WriteKittiCalibration(dir_ + "/a.txt", dir_ + "/b.txt", bad, Eigen::Matrix4d::Identity(),
                            1242, 375)
          .ok());
  EXPECT_FALSE(WriteKittiCalibration(dir_ + "/a.txt", dir_ + "/b.txt", CameraIntrinsics{},
                                     Eigen::Matrix4d::Identity(), 0, 375)
                   .ok());
  Eigen::Matrix4d scaled = Eigen::Matrix4d::Identity() * 2.0;
  scaled(3, 3) = 1;
  auto s = WriteKittiCalibration(dir_ + "/a.txt", dir_ + "/b.txt", CameraIntrinsics{}, scaled,
                                 1242, 375);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("not a rotation"), std::string::npos) << s.message();
  auto m = WriteKittiCalibration(dir_ + "/no/such/dir/a.txt", dir_ + "/no/such/dir/b.txt",
                                 CameraIntrinsics{}, Eigen::Matrix4d::Identity(), 1242, 375);
  EXPECT_FALSE(m.ok());
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/a.txt"));
}

// Expects an error whose message names `path` and contains `what`.
void ExpectError(const Result<KittiCalibration>& r, const std::string& path,
                 const std::string& what) {
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find(path), std::string::npos) << r.message();
  EXPECT_NE(r.message().find(what), std::string::npos) << r.message();
}

TEST_F(KittiCalibTest, MalformedRawFiles) {
  const std::string velo = WriteText(dir_, "velo.txt", kVeloToCam);
  const std::string cam = WriteText(dir_, "cam.txt", kCamToCam);
  {
    const std::string p = WriteText(dir_, "missing.txt", ReplaceLine(kCamToCam, "P_rect_03:", ""));
    ExpectError(ReadKittiCalibration(p, velo), p, "missing key 'P_rect_03'");
  }
  {
    const std::string p = WriteText(
        dir_, "count.txt", ReplaceLine(kCamToCam, "R_rect_00:", "R_rect_00: 1 0 0 0 1 0 0 0"));
    ExpectError(ReadKittiCalibration(p, velo), p, "'R_rect_00' has 8 values, expected 9");
  }
  {
    const std::string p = WriteText(
        dir_, "nan.txt",
        ReplaceLine(kCamToCam, "P_rect_02:",
                    "P_rect_02: 7.215377e+02 0 6.095593e+02 abc 0 7.2e2 1.7e2 0 0 0 1 0"));
    ExpectError(ReadKittiCalibration(p, velo), p,
                "'P_rect_02': value 4 'abc' is not a finite number");
  }
  {
    const std::string p = WriteText(dir_, "velo_t.txt", ReplaceLine(kVeloToCam, "T:", "T: 1 2"));
    ExpectError(ReadKittiCalibration(cam, p), p, "'T' has 2 values, expected 3");
  }
  {
    const std::string p = WriteText(dir_, "velo_r.txt", ReplaceLine(kVeloToCam, "R:", ""));
    ExpectError(ReadKittiCalibration(cam, p), p, "missing key 'R'");
  }
  {
    const std::string p =
        WriteText(dir_, "velo_rot.txt", ReplaceLine(kVeloToCam, "R:", "R: 1 0 0 0 1 0 0 0 2"));
    ExpectError(ReadKittiCalibration(cam, p), p, "'R' is not a rotation");
  }
  {
    const std::string p = WriteText(dir_, "dup.txt", std::string(kCamToCam) + "P_rect_02: 1 2 3\n");
    ExpectError(ReadKittiCalibration(p, velo), p, "'P_rect_02' appears twice");
  }
  {
    // Camera 3 to the left of camera 2: negative baseline.
    std::string t =
        ReplaceLine(kCamToCam, "P_rect_03:",
                    "P_rect_03: 7.215377e+02 0 6.095593e+02 3.395242e+02 0 7.215377e+02 "
                    "1.728540e+02 0 0 0 1 0");
    const std::string p = WriteText(dir_, "neg.txt", t);
    ExpectError(ReadKittiCalibration(p, velo), p, "baseline");
  }
  {
    const std::string p = WriteText(dir_, "nocolon.txt", std::string(kCamToCam) + "garbage line\n");
    ExpectError(ReadKittiCalibration(p, velo), p, "line 15");
  }
  ExpectError(ReadKittiCalibration(dir_ + "/nope.txt", velo), dir_ + "/nope.txt", "");
  ExpectError(ReadKittiCalibration(cam, dir_ + "/nope_velo.txt"), dir_ + "/nope_velo.txt", "");
  ExpectError(ReadKittiCalibration(WriteText(dir_, "empty.txt", ""), velo), dir_ + "/empty.txt",
              "missing key 'P_rect_02'");
}

TEST_F(KittiCalibTest, MalformedSingleFiles) {
  {
    const std::string p = WriteText(dir_, "no_tr.txt", ReplaceLine(kOdometryStyle, "Tr:", ""));
    ExpectError(ReadKittiCalibrationSingleFile(p), p, "missing key 'Tr_velo_to_cam' (or 'Tr')");
  }
  {
    const std::string p = WriteText(dir_, "no_p3.txt", ReplaceLine(kOdometryStyle, "P3:", ""));
    ExpectError(ReadKittiCalibrationSingleFile(p), p, "missing key 'P3'");
  }
  {
    const std::string p = WriteText(
        dir_, "tr11.txt",
        ReplaceLine(kObjectStyle, "Tr_velo_to_cam:", "Tr_velo_to_cam: 1 0 0 0 0 1 0 0 0 0 1"));
    ExpectError(ReadKittiCalibrationSingleFile(p), p,
                "'Tr_velo_to_cam' has 11 values, expected 12");
  }
  {
    const std::string p = WriteText(
        dir_, "inf.txt", ReplaceLine(kObjectStyle, "R0_rect:", "R0_rect: 1 0 0 0 1 0 0 0 inf"));
    ExpectError(ReadKittiCalibrationSingleFile(p), p,
                "'R0_rect': value 9 'inf' is not a finite number");
  }
  ExpectError(ReadKittiCalibrationSingleFile(dir_ + "/none.txt"), dir_ + "/none.txt", "");
}

}  // namespace
}  // namespace dlf::calib
