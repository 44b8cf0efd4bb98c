#include <dlf/synth/lidar_sim.h>

#include <gtest/gtest.h>

#include <cmath>
#include <set>

namespace dlf::synth {
namespace {

calib::CameraIntrinsics Camera() {
  calib::CameraIntrinsics c;
  c.fx = c.fy = 200;
  c.cx = 160;
  c.cy = 48;
  c.baseline = 0.5;
  return c;
}

// Fronto-parallel wall at 10 m: disparity fx * B / 10 = 10 px everywhere.
cv::Mat Wall() { return cv::Mat(96, 320, CV_32FC1, cv::Scalar(10.0f)); }

TEST(LidarSimTest, UniformGivesExactlyNDistinctPointsWithTheir3DCoordinates) {
  LidarOptions o;
  o.num_points = 1000;
  auto s = SimulateLidar(Wall(), Camera(), o, 5);
  ASSERT_TRUE(s.ok()) << s.message();
  ASSERT_EQ(s->points.size(), 1000u);
  std::set<std::pair<int, int>> pixels;
  for (const auto& p : s->points) {
    EXPECT_TRUE(pixels.insert({static_cast<int>(p.x), static_cast<int>(p.y)}).second);
    EXPECT_EQ(p.d, 10.0f);
    EXPECT_NEAR(p.Z, 10.0, 1e-5);
    EXPECT_NEAR(p.X, (p.x - 160) * 10.0 / 200, 1e-5);
    EXPECT_NEAR(p.Y, (p.y - 48) * 10.0 / 200, 1e-5);
  }
  // Spread over the image, not clustered: every quarter gets a fair share.
  int left = 0;
  for (const auto& p : s->points) left += p.x < 160;
  EXPECT_GT(left, 400);
  EXPECT_LT(left, 600);
}

TEST(LidarSimTest, OnlyPixelsWithASurfaceAreSampled) {
  cv::Mat d = Wall();
  d.rowRange(0, 48).setTo(cv::Scalar(std::nan("")));
  LidarOptions o;
  o.num_points = 20000;  // more than the 48 * 320 = 15360 valid pixels
  auto s = SimulateLidar(d, Camera(), o, 1);
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->points.size(), 48u * 320u);
  for (const auto& p : s->points) EXPECT_GE(p.y, 48);
}

TEST(LidarSimTest, ScanPatternStaysNearTheTargetCountAndFollowsRings) {
  LidarOptions o;
  o.pattern = LidarOptions::Pattern::kScanLines;
  o.num_points = 1000;
  calib::CameraIntrinsics cam = Camera();  // KITTI-like focal length: rings 5 px apart
  cam.fx = cam.fy = 721;
  auto s = SimulateLidar(Wall(), cam, o, 1);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_LE(s->points.size(), 1030u);
  EXPECT_GE(s->points.size(), 500u);
  // Rings: far fewer distinct rows than a uniform sample of the same size would hit.
  std::set<int> rows;
  for (const auto& p : s->points) rows.insert(static_cast<int>(p.y));
  LidarOptions uo;
  uo.num_points = 1000;
  auto u = SimulateLidar(Wall(), cam, uo, 1);
  ASSERT_TRUE(u.ok());
  std::set<int> urows;
  for (const auto& p : u->points) urows.insert(static_cast<int>(p.y));
  EXPECT_LT(rows.size() * 2, urows.size() + 1);
}

TEST(LidarSimTest, RangeNoiseHasTheRequestedSpread) {
  LidarOptions o;
  o.num_points = 5000;
  o.range_noise_sigma = 0.1;
  auto s = SimulateLidar(Wall(), Camera(), o, 3);
  ASSERT_TRUE(s.ok());
  double sum = 0, sum2 = 0;
  for (const auto& p : s->points) {
    const double ray =
        std::sqrt(1 + std::pow((p.x - 160) / 200, 2) + std::pow((p.y - 48) / 200, 2));
    const double err = (p.Z - 10.0) * ray;  // range error along the ray
    sum += err, sum2 += err * err;
    EXPECT_NEAR(p.d, 0.5 * 200 / p.Z, 1e-3);  // d stays consistent with the noisy point
  }
  const double n = s->points.size(), mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
  EXPECT_NEAR(mean, 0.0, 0.01);
  EXPECT_NEAR(sd, 0.1, 0.01);
}

TEST(LidarSimTest, OutliersHitTheRequestedFraction) {
  LidarOptions o;
  o.num_points = 2000;
  o.outlier_fraction = 0.1;
  o.outlier_min_disparity = 40;
  o.outlier_max_disparity = 80;
  auto s = SimulateLidar(Wall(), Camera(), o, 3);
  ASSERT_TRUE(s.ok());
  int outliers = 0;
  for (const auto& p : s->points) outliers += p.d >= 40;
  EXPECT_EQ(outliers, 200);
}

TEST(LidarSimTest, SameSeedSamePointsOtherSeedOtherPoints) {
  LidarOptions o;
  o.num_points = 300;
  auto a = SimulateLidar(Wall(), Camera(), o, 8), b = SimulateLidar(Wall(), Camera(), o, 8),
       c = SimulateLidar(Wall(), Camera(), o, 9);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  bool differs = false;
  for (size_t i = 0; i < 300; ++i) {
    EXPECT_EQ(a->points[i].x, b->points[i].x);
    EXPECT_EQ(a->points[i].y, b->points[i].y);
    differs |= a->points[i].x != c->points[i].x || a->points[i].y != c->points[i].y;
  }
  EXPECT_TRUE(differs);
}

TEST(LidarSimTest, BadInputIsRejectedWithAMessage) {
  LidarOptions o;
  auto r = SimulateLidar(cv::Mat(), Camera(), o, 1);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("CV_32FC1"), std::string::npos) << r.message();
  r = SimulateLidar(cv::Mat(10, 10, CV_8UC1, cv::Scalar(1)), Camera(), o, 1);
  ASSERT_FALSE(r.ok());
  o.num_points = 50;
  r = SimulateLidar(Wall(), Camera(), o, 1);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("num_points"), std::string::npos);
  o = LidarOptions{};
  o.outlier_fraction = 1.5;
  EXPECT_FALSE(SimulateLidar(Wall(), Camera(), o, 1).ok());
  o = LidarOptions{};
  o.max_range_m = 0;
  r = SimulateLidar(Wall(), Camera(), o, 1);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("max_range_m"), std::string::npos) << r.message();
  o = LidarOptions{};
  o.sensor_in_camera.x() = std::nan("");
  r = SimulateLidar(Wall(), Camera(), o, 1);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("sensor_in_camera"), std::string::npos) << r.message();
  calib::CameraIntrinsics bad = Camera();
  bad.baseline = 0;
  EXPECT_FALSE(SimulateLidar(Wall(), bad, LidarOptions{}, 1).ok());
  EXPECT_EQ(*ParseLidarPattern("scan"), LidarOptions::Pattern::kScanLines);
  auto p = ParseLidarPattern("spiral");
  ASSERT_FALSE(p.ok());
  EXPECT_NE(p.message().find("spiral"), std::string::npos);
}

}  // namespace
}  // namespace dlf::synth
