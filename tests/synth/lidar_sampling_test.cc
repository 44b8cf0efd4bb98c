#include <dlf/synth/lidar_sampling.h>
#include <dlf/synth/random.h>

#include "common/test_util.h"

#include <dlf/core/kitti_png.h>

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <numbers>
#include <set>
#include <vector>

namespace dlf::synth {
namespace {

// 40 x 50 map with NaN, 0 and negative holes; returns the number of valid pixels counted here.
cv::Mat HoleyDense(size_t* valid) {
  cv::Mat m(40, 50, CV_32FC1);
  *valid = 0;
  for (int r = 0; r < m.rows; ++r)
    for (int c = 0; c < m.cols; ++c) {
      float v = 1.0f + 0.25f * float(r) + 0.01f * float(c);
      if ((r + c) % 7 == 0)
        v = kInvalid;
      else if ((r * c) % 11 == 3)
        v = 0.0f;
      else if ((r + 2 * c) % 13 == 5)
        v = -2.0f;
      else
        ++*valid;
      m.at<float>(r, c) = v;
    }
  return m;
}

std::set<std::pair<int, int>> PixelSet(const SparseDepth& s) {
  std::set<std::pair<int, int>> out;
  for (const auto& p : s.points) out.insert({int(p.y), int(p.x)});
  return out;
}

TEST(RandomTest, EngineIsTheStandardMt19937_64) {
  // C++ standard [rand.predef]: the 10000th output of a default-constructed mt19937_64
  // (seed 5489) is 9981545732273789042.
  DeterministicRng rng(5489);
  uint64_t v = 0;
  for (int i = 0; i < 10000; ++i) v = rng.Next();
  EXPECT_EQ(v, 9981545732273789042ull);
}

TEST(RandomTest, MappingsAreInRangeAndUnbiased) {
  DeterministicRng rng(42);
  std::vector<int> counts(6, 0);
  for (int i = 0; i < 60000; ++i) {
    const uint64_t k = rng.UniformIndex(6);
    ASSERT_LT(k, 6u);
    ++counts[k];
  }
  for (int c : counts) EXPECT_NEAR(c, 10000, 500);  // 5 sigma = 5 * 91
  for (int i = 0; i < 100; ++i) EXPECT_EQ(rng.UniformIndex(1), 0u);
  const uint64_t big = (uint64_t(1) << 63) + 12345;  // rejection is frequent here
  for (int i = 0; i < 100; ++i) EXPECT_LT(rng.UniformIndex(big), big);
  double sum = 0, sum2 = 0, lo = 1, hi = 0;
  for (int i = 0; i < 20000; ++i) {
    const double u = rng.Uniform01();
    lo = std::min(lo, u);
    hi = std::max(hi, u);
    const double z = rng.Normal();
    sum += z;
    sum2 += z * z;
  }
  EXPECT_GE(lo, 0.0);
  EXPECT_LT(hi, 1.0);
  EXPECT_NEAR(sum / 20000, 0.0, 0.04);   // sigma of the mean 0.007
  EXPECT_NEAR(sum2 / 20000, 1.0, 0.05);  // sigma of the variance 0.01
}

TEST(SampleUniformTest, ExactCountDistinctValidPixels) {
  size_t valid = 0;
  const cv::Mat dense = HoleyDense(&valid);
  ASSERT_GT(valid, 1000u);
  auto s = SampleUniform(dense, 300, 1);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(s->width, 50);
  EXPECT_EQ(s->height, 40);
  ASSERT_EQ(s->points.size(), 300u);
  EXPECT_EQ(PixelSet(*s).size(), 300u);
  for (size_t i = 0; i < s->points.size(); ++i) {
    const LidarPoint& p = s->points[i];
    const float v = dense.at<float>(int(p.y), int(p.x));
    EXPECT_TRUE(v > 0 && std::isfinite(v));
    EXPECT_EQ(p.d, v);
    EXPECT_TRUE(std::isnan(p.Z));
    if (i > 0) {
      const LidarPoint& q = s->points[i - 1];
      EXPECT_LT(q.y * 50 + q.x, p.y * 50 + p.x);  // row-major order
    }
  }
}

TEST(SampleUniformTest, DeterministicBySeed) {
  size_t valid = 0;
  const cv::Mat dense = HoleyDense(&valid);
  auto a = SampleUniform(dense, 200, 77), b = SampleUniform(dense, 200, 77),
       c = SampleUniform(dense, 200, 78);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  EXPECT_EQ(PixelSet(*a), PixelSet(*b));
  EXPECT_NE(PixelSet(*a), PixelSet(*c));
}

TEST(SampleUniformTest, MoreThanValidTakesAllAndZeroTakesNone) {
  size_t valid = 0;
  const cv::Mat dense = HoleyDense(&valid);
  auto all = SampleUniform(dense, valid + 10, 3);
  ASSERT_TRUE(all.ok());
  EXPECT_EQ(all->points.size(), valid);
  auto none = SampleUniform(dense, 0, 3);
  ASSERT_TRUE(none.ok());
  EXPECT_TRUE(none->points.empty());
  cv::Mat empty_valid(5, 5, CV_32FC1, cv::Scalar(0));
  auto z = SampleUniform(empty_valid, 10, 3);
  ASSERT_TRUE(z.ok());
  EXPECT_TRUE(z->points.empty());
}

TEST(SampleUniformTest, EveryValidPixelEquallyLikely) {
  cv::Mat dense(2, 3, CV_32FC1, cv::Scalar(kInvalid));
  dense.at<float>(0, 0) = 1;
  dense.at<float>(0, 2) = 2;
  dense.at<float>(1, 1) = 3;
  dense.at<float>(1, 2) = 4;
  std::map<float, int> hits;
  for (uint64_t seed = 0; seed < 4000; ++seed) {
    auto s = SampleUniform(dense, 2, seed);
    ASSERT_EQ(s->points.size(), 2u);
    ASSERT_NE(s->points[0].d, s->points[1].d);
    for (const auto& p : s->points) ++hits[p.d];
  }
  ASSERT_EQ(hits.size(), 4u);
  for (const auto& [d, n] : hits) EXPECT_NEAR(n, 2000, 160) << d;  // 5 sigma of Bin(4000, 0.5)
}

TEST(SampleBernoulliTest, CountIsBinomialAroundN) {
  cv::Mat dense(100, 100, CV_32FC1, cv::Scalar(5.0f));
  dense(cv::Rect(0, 0, 100, 20)).setTo(kInvalid);  // 8000 valid
  auto s = SampleBernoulli(dense, 800, 9);
  ASSERT_TRUE(s.ok());
  EXPECT_NEAR(double(s->points.size()), 800.0, 5 * std::sqrt(800 * 0.9));
  for (const auto& p : s->points) EXPECT_GE(p.y, 20.0f);
  EXPECT_EQ(PixelSet(*s).size(), s->points.size());
  auto again = SampleBernoulli(dense, 800, 9), other = SampleBernoulli(dense, 800, 10);
  EXPECT_EQ(PixelSet(*s), PixelSet(*again));
  EXPECT_NE(PixelSet(*s), PixelSet(*other));
  auto all = SampleBernoulli(dense, 8000, 9);
  EXPECT_EQ(all->points.size(), 8000u);
  // Averaged over seeds the mean count is N.
  double total = 0;
  for (uint64_t seed = 0; seed < 50; ++seed)
    total += double(SampleBernoulli(dense, 800, seed)->points.size());
  EXPECT_NEAR(total / 50, 800.0, 5 * std::sqrt(800 * 0.9 / 50));
}

TEST(SamplingTest, BadInputsAreErrors) {
  EXPECT_FALSE(SampleUniform(cv::Mat(), 10, 0).ok());
  EXPECT_FALSE(SampleUniform(cv::Mat(3, 3, CV_16UC1, cv::Scalar(1)), 10, 0).ok());
  EXPECT_FALSE(SampleBernoulli(cv::Mat(3, 3, CV_64FC1, cv::Scalar(1)), 10, 0).ok());
  const cv::Mat d(3, 3, CV_32FC1, cv::Scalar(1));
  ScanLineOptions o;
  o.rings = 0;
  EXPECT_FALSE(SampleScanLines(d, CameraIntrinsics{}, o).ok());
  o = {};
  o.elevation_min_deg = 5;
  EXPECT_FALSE(SampleScanLines(d, CameraIntrinsics{}, o).ok());
  o = {};
  o.azimuth_step_deg = 0;
  EXPECT_FALSE(SampleScanLines(d, CameraIntrinsics{}, o).ok());
  o = {};
  o.elevation_tolerance_px = -1;
  EXPECT_FALSE(o.Validate().ok());
  EXPECT_FALSE(SampleScanLines(cv::Mat(3, 3, CV_8UC1), CameraIntrinsics{}, {}).ok());
  EXPECT_TRUE(ScanLineOptions{}.Validate().ok());
}

constexpr double kDeg = std::numbers::pi / 180.0;

// Elevation of a camera-frame point seen from the sensor (up positive), radians.
double Elevation(const Eigen::Vector3d& p, const Eigen::Vector3d& sensor) {
  const Eigen::Vector3d q = p - sensor;
  return std::atan2(-q.y(), std::hypot(q.x(), q.z()));
}

TEST(SampleScanLinesTest, SamplesLieOnRings) {
  const CameraIntrinsics cam;  // KITTI-like
  const int w = 1242, h = 375;
  const double z = 10.0;
  const float d = float(cam.DisparityFromDepth(z));
  const cv::Mat plane(h, w, CV_32FC1, cv::Scalar(d));  // fronto-parallel wall 10 m ahead
  const ScanLineOptions o;                             // 64 rings, +2 .. -24.8 deg
  auto s = SampleScanLines(plane, cam, o);
  ASSERT_TRUE(s.ok()) << s.message();
  const double spacing = (2.0 + 24.8) / 63 * kDeg;
  const double tol = 0.5 / cam.fy;
  std::map<int, int> per_ring;
  for (const auto& p : s->points) {
    // X, Y, Z are the back-projected pixel.
    const Eigen::Vector3d q = cam.BackProject(p.x, p.y, p.d);
    EXPECT_NEAR(p.Z, z, 1e-4);
    EXPECT_NEAR(p.X, q.x(), 1e-4);
    EXPECT_NEAR(p.Y, q.y(), 1e-4);
    const double e = Elevation(q, o.sensor_in_camera);
    const int ring = int(std::lround((2.0 * kDeg - e) / spacing));
    ASSERT_GE(ring, 0);
    ASSERT_LT(ring, 64);
    EXPECT_LE(std::abs(e - (2.0 * kDeg - ring * spacing)), tol + 1e-9);
    ++per_ring[ring];
  }
  // The wall spans elevations from the bottom-centre to the top-centre pixel (X = 0).
  const double top = Elevation({0, (0 - cam.cy) * z / cam.fy, z}, o.sensor_in_camera);
  const double bottom = Elevation({0, (h - 1 - cam.cy) * z / cam.fy, z}, o.sensor_in_camera);
  int expected_rings = 0;
  for (int i = 0; i < 64; ++i) {
    const double e = 2.0 * kDeg - i * spacing;
    if (e < top - tol && e > bottom + tol) {
      ++expected_rings;
      EXPECT_TRUE(per_ring.count(i)) << "ring " << i << " at " << e / kDeg << " deg missing";
    }
  }
  EXPECT_GE(expected_rings, 40);  // about 17.6 deg of the 26.8 deg fan
  EXPECT_LE(int(per_ring.size()), expected_rings + 2);
  // A ring in the middle spans the image width: azimuths atan2(X, Z + 0.27) from column 0 to
  // column 1241 cover about 79.9 deg, i.e. about 999 firings of 0.08 deg.
  const double az0 = std::atan2((0 - cam.cx) * z / cam.fx, z + 0.27);
  const double az1 = std::atan2((w - 1 - cam.cx) * z / cam.fx, z + 0.27);
  const double firings = (az1 - az0) / (0.08 * kDeg);
  const int mid = 30;  // -10.8 deg
  ASSERT_TRUE(per_ring.count(mid));
  EXPECT_NEAR(per_ring[mid], firings, 3.0);
}

TEST(SampleScanLinesTest, InvalidPixelsGiveNoReturns) {
  const CameraIntrinsics cam;
  cv::Mat plane(375, 1242, CV_32FC1, cv::Scalar(float(cam.DisparityFromDepth(15.0))));
  plane(cv::Rect(0, 0, 621, 375)).setTo(kInvalid);
  ScanLineOptions o;
  o.sensor_in_camera = Eigen::Vector3d::Zero();
  auto s = SampleScanLines(plane, cam, o);
  ASSERT_TRUE(s.ok());
  ASSERT_FALSE(s->points.empty());
  for (const auto& p : s->points) EXPECT_GE(p.x, 621.0f);
  // Deterministic.
  auto t = SampleScanLines(plane, cam, o);
  EXPECT_EQ(PixelSet(*s), PixelSet(*t));
  // With the sensor at the camera centre, ring 0 (+2 deg) is the curve
  // y = cy - fy tan(2 deg) hypot((x - cx) / fx, 1): 147.48 .. 147.44 for x = 695 .. 705, so the
  // only row within 0.5 px is 147; the next ring (+1.57 deg) lies near row 152.9.
  int on_ring0 = 0;
  for (const auto& p : s->points)
    if (p.x >= 695 && p.x <= 705 && p.y < 150) {
      EXPECT_EQ(p.y, 147.0f) << p.x;
      ++on_ring0;
    }
  EXPECT_GE(on_ring0, 9);  // about one firing (0.08 deg = 1.02 px) per column
}

TEST(SampleScanLinesTest, RealKittiDisparity) {
  DLF_REQUIRE_SHARED_DATA("kitti-2015-disparity");
  auto disp = ReadKittiDisparity(shared_dir + "/kitti-2015-disparity/disp_occ_0_000046_10.png");
  ASSERT_TRUE(disp.ok()) << disp.message();
  auto s = SampleScanLines(*disp, CameraIntrinsics{}, {});
  ASSERT_TRUE(s.ok());
  // 55068 valid pixels; a 64-beam scan of them keeps a few thousand, all on valid pixels.
  EXPECT_GT(s->points.size(), 2000u);
  EXPECT_LT(s->points.size(), 30000u);
  for (const auto& p : s->points) EXPECT_EQ(p.d, disp->at<float>(int(p.y), int(p.x)));
  auto u = SampleUniform(*disp, 5000, 1);
  ASSERT_TRUE(u.ok());
  EXPECT_EQ(u->points.size(), 5000u);
}

std::vector<LidarPoint> GridPoints(const CameraIntrinsics& cam, double z, int n) {
  std::vector<LidarPoint> pts;
  for (int i = 0; i < n; ++i) {
    LidarPoint p;
    p.x = float(i % 1000);
    p.y = float(100 + i / 1000);
    p.d = float(cam.DisparityFromDepth(z));
    pts.push_back(p);
  }
  return pts;
}

TEST(NoiseModelTest, RangeNoiseHasTheRequestedSigma) {
  const CameraIntrinsics cam;
  SparseDepth s;
  s.width = 1242;
  s.height = 375;
  s.points = GridPoints(cam, 20.0, 20000);
  const SparseDepth before = s;
  NoiseModel n;
  n.range_sigma_m = 0.05;
  n.seed = 4;
  ASSERT_TRUE(ApplyNoise(n, cam, &s).ok());
  ASSERT_EQ(s.points.size(), before.points.size());
  double sum = 0, sum2 = 0;
  for (size_t i = 0; i < s.points.size(); ++i) {
    const LidarPoint& a = before.points[i];
    const LidarPoint& b = s.points[i];
    EXPECT_EQ(a.x, b.x);
    EXPECT_EQ(a.y, b.y);
    const Eigen::Vector3d pa = cam.BackProject(a.x, a.y, a.d);
    const Eigen::Vector3d pb(b.X, b.Y, b.Z);
    EXPECT_NEAR(b.d, cam.DisparityFromDepth(b.Z), 1e-4);
    EXPECT_LT((pb.normalized() - pa.normalized()).norm(), 1e-6);  // stays on its ray
    const double dr = pb.norm() - pa.norm();
    sum += dr;
    sum2 += dr * dr;
  }
  const double mean = sum / 20000, sd = std::sqrt(sum2 / 20000 - mean * mean);
  EXPECT_NEAR(mean, 0.0, 0.002);
  EXPECT_NEAR(sd, 0.05, 0.0025);
  // Same seed, same result.
  SparseDepth again = before;
  ASSERT_TRUE(ApplyNoise(n, cam, &again).ok());
  for (size_t i = 0; i < s.points.size(); ++i) EXPECT_EQ(again.points[i].d, s.points[i].d);
}

TEST(NoiseModelTest, DisparityNoiseAndOutliers) {
  const CameraIntrinsics cam;
  SparseDepth s;
  s.width = 1242;
  s.height = 375;
  s.points = GridPoints(cam, 10.0, 10000);
  const float d0 = s.points[0].d;
  SparseDepth noisy = s;
  NoiseModel n;
  n.disparity_sigma_px = 0.3;
  ASSERT_TRUE(ApplyNoise(n, cam, &noisy).ok());
  double sum2 = 0;
  for (const auto& p : noisy.points) sum2 += (p.d - d0) * (p.d - d0);
  EXPECT_NEAR(std::sqrt(sum2 / noisy.points.size()), 0.3, 0.015);

  SparseDepth out = s;
  out.points.resize(1000);
  NoiseModel o;
  o.outlier_fraction = 0.1;
  o.outlier_min_disparity = 60;
  o.outlier_max_disparity = 70;
  o.seed = 11;
  ASSERT_TRUE(ApplyNoise(o, cam, &out).ok());
  ASSERT_EQ(out.points.size(), 1000u);
  int changed = 0;
  for (const auto& p : out.points)
    if (p.d != d0) {
      ++changed;
      EXPECT_GE(p.d, 60.0f);
      EXPECT_LT(p.d, 70.0f);
      EXPECT_NEAR(p.Z, cam.DepthFromDisparity(p.d), 1e-4);
    }
  EXPECT_EQ(changed, 100);
}

TEST(NoiseModelTest, ValidationAndNoChangeOnError) {
  EXPECT_TRUE(NoiseModel{}.Validate().ok());
  NoiseModel n;
  n.range_sigma_m = -1;
  EXPECT_FALSE(n.Validate().ok());
  n = {};
  n.outlier_fraction = 1.5;
  EXPECT_FALSE(n.Validate().ok());
  n = {};
  n.outlier_min_disparity = 10;
  n.outlier_max_disparity = 5;
  EXPECT_FALSE(n.Validate().ok());
  n = {};
  n.disparity_sigma_px = std::nan("");
  SparseDepth s;
  s.points = {{1.f, 2.f, 3.f}};
  EXPECT_FALSE(ApplyNoise(n, CameraIntrinsics{}, &s).ok());
  EXPECT_EQ(s.points.size(), 1u);
  EXPECT_EQ(s.points[0].d, 3.f);
  // A zero model changes nothing but fills X, Y, Z.
  ASSERT_TRUE(ApplyNoise(NoiseModel{}, CameraIntrinsics{}, &s).ok());
  EXPECT_EQ(s.points[0].d, 3.f);
  EXPECT_NEAR(s.points[0].Z, CameraIntrinsics{}.DepthFromDisparity(3.0), 1e-3);
}

}  // namespace
}  // namespace dlf::synth
