#include <dlf/core/kitti_png.h>
#include <dlf/densify/densify.h>

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <random>

#include "common/test_util.h"

namespace dlf::densify {
namespace {

constexpr int kH = 96, kW = 160, kEdge = 80;  // image edge and depth edge at column 80
constexpr float kLeftDisp = 40.0f, kRightDisp = 10.0f;

// Two flat regions: dark mildly textured left half, bright right half.
cv::Mat TwoRegionImage() {
  cv::Mat img(kH, kW, CV_8UC3);
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> noise(-4, 4);
  for (int r = 0; r < kH; ++r)
    for (int c = 0; c < kW; ++c) {
      const int base = c < kEdge ? 40 : 200;
      const uchar v = cv::saturate_cast<uchar>(base + noise(rng));
      img.at<cv::Vec3b>(r, c) = {v, v, v};
    }
  return img;
}

float TwoPlaneTruth(int c) { return c < kEdge ? kLeftDisp : kRightDisp; }

// Points on a regular grid (step 7, offset so that none lies on the edge column).
SparseDepth GridPoints(int step, float (*truth)(int, int)) {
  SparseDepth s;
  s.width = kW;
  s.height = kH;
  for (int r = 2; r < kH; r += step)
    for (int c = 3; c < kW; c += step) s.points.push_back({float(c), float(r), truth(c, r)});
  return s;
}

// Method and the band (pixels each side of the edge) where it may deviate: the Euclidean
// nearest fill of kNearestJointBilateral is not edge-aware, so its band is the grid step.
struct TwoPlaneCase {
  DensifyMethod method;
  int max_blur_px;
};
class TwoPlaneTest : public ::testing::TestWithParam<TwoPlaneCase> {};

TEST_P(TwoPlaneTest, EachSideMatchesItsPlaneAndEdgeIsSharp) {
  DensifyOptions opt;
  opt.method = GetParam().method;
  const auto sparse = GridPoints(7, [](int c, int) { return TwoPlaneTruth(c); });
  auto res = Densify(TwoRegionImage(), sparse, opt);
  ASSERT_TRUE(res.ok()) << res.message();
  ASSERT_EQ(res->disparity.type(), CV_32FC1);
  ASSERT_EQ(res->disparity.size(), cv::Size(kW, kH));
  // Outside a band of kMaxBlurPx columns on each side of the edge every value is its plane's
  // (within 0.5 px): the depth edge is not blurred beyond the band.
  const int kMaxBlurPx = GetParam().max_blur_px;
  int bad = 0;
  for (int r = 0; r < kH; ++r)
    for (int c = 0; c < kW; ++c) {
      if (c >= kEdge - kMaxBlurPx && c < kEdge + kMaxBlurPx) continue;
      bad += std::abs(res->disparity.at<float>(r, c) - TwoPlaneTruth(c)) > 0.5f;
    }
  EXPECT_EQ(bad, 0) << "pixels off their plane, method " << DensifyMethodName(GetParam().method);
}

INSTANTIATE_TEST_SUITE_P(Methods, TwoPlaneTest,
                         ::testing::Values(TwoPlaneCase{DensifyMethod::kEpic, 2},
                                           TwoPlaneCase{DensifyMethod::kDomainTransformNc, 2},
                                           TwoPlaneCase{DensifyMethod::kNearestJointBilateral, 7},
                                           TwoPlaneCase{DensifyMethod::kGeodesicNearest, 2},
                                           TwoPlaneCase{DensifyMethod::kBilateralSolver, 2}),
                         [](const auto& info) { return DensifyMethodName(info.param.method); });

TEST(DensifyTest, EpicReproducesSlantedPlanes) {
  // d = 30 + 0.1 x - 0.05 y on the left, 8 + 0.02 x on the right: locally affine, which the
  // EPIC affine fits reproduce exactly away from the edge.
  auto truth = [](int c, int r) {
    return c < kEdge ? 30.0f + 0.1f * c - 0.05f * r : 8.0f + 0.02f * c;
  };
  SparseDepth s;
  s.width = kW;
  s.height = kH;
  for (int r = 2; r < kH; r += 6)
    for (int c = 3; c < kW; c += 6) s.points.push_back({float(c), float(r), truth(c, r)});
  auto res = Densify(TwoRegionImage(), s);
  ASSERT_TRUE(res.ok()) << res.message();
  double err = 0;
  int n = 0;
  for (int r = 4; r < kH - 4; ++r)
    for (int c = 4; c < kW - 4; ++c) {
      if (std::abs(c - kEdge) <= 3) continue;
      err += std::abs(res->disparity.at<float>(r, c) - truth(c, r));
      ++n;
    }
  EXPECT_LT(err / n, 0.1);
}

// Regression: 32767 or more matches made OpenCV's interpolator throw (match_num < SHRT_MAX),
// which aborted every tool on dense LiDAR. 100 ... 100,000 points on a 400x320 slanted plane
// pair must all densify, as exactly as sparse input does.
TEST(DensifyTest, EpicTakesAnyPointCountUpToDenseLidar) {
  constexpr int h = 320, w = 400, edge = 200;
  cv::Mat img(h, w, CV_8UC3);
  std::mt19937 rng(3);
  std::uniform_int_distribution<int> noise(-4, 4);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      const uchar v = cv::saturate_cast<uchar>((c < edge ? 40 : 200) + noise(rng));
      img.at<cv::Vec3b>(r, c) = {v, v, v};
    }
  auto truth = [&](int c, int r) {
    return c < edge ? 30.0f + 0.05f * c - 0.02f * r : 8.0f + 0.01f * c;
  };
  std::vector<int> all(h * w);
  for (int i = 0; i < h * w; ++i) all[i] = i;
  std::shuffle(all.begin(), all.end(), std::mt19937(5));
  for (int n : {100, 5000, 32767, 40000, 100000}) {
    SparseDepth s;
    s.width = w;
    s.height = h;
    for (int i = 0; i < n; ++i)
      s.points.push_back({float(all[i] % w), float(all[i] / w), truth(all[i] % w, all[i] / w)});
    auto res = Densify(img, s);
    ASSERT_TRUE(res.ok()) << n << " points: " << res.message();
    double err = 0;
    int m = 0;
    for (int r = 8; r < h - 8; ++r)
      for (int c = 8; c < w - 8; ++c) {
        if (std::abs(c - edge) <= 4) continue;
        err += std::abs(res->disparity.at<float>(r, c) - truth(c, r));
        ++m;
      }
    EXPECT_LT(err / m, n >= 5000 ? 0.05 : 0.3) << n << " points";
  }
}

TEST(DensifyTest, ConfidenceIsOneAtPointsAndFallsFasterAcrossEdges) {
  // One point on each side, each 10 px from the edge.
  SparseDepth s;
  s.width = kW;
  s.height = kH;
  s.points = {{float(kEdge - 10), 48.0f, kLeftDisp}, {float(kEdge + 30), 48.0f, kRightDisp}};
  DensifyOptions opt;
  opt.method = DensifyMethod::kGeodesicNearest;
  auto res = Densify(TwoRegionImage(), s, opt);
  ASSERT_TRUE(res.ok()) << res.message();
  const cv::Mat& conf = res->confidence;
  double lo, hi;
  cv::minMaxLoc(conf, &lo, &hi);
  EXPECT_GE(lo, 0.0);
  EXPECT_LE(hi, 1.0);
  EXPECT_FLOAT_EQ(conf.at<float>(48, kEdge - 10), 1.0f);
  // 5 px from the left point on the same side vs. 5 px towards... the right side at the same
  // Euclidean distance from the nearest point but behind the image edge.
  const float same_side = conf.at<float>(48, kEdge - 15);
  const float across =
      conf.at<float>(48, kEdge + 1);  // 11 px from the left point, 29 from the right
  const float right_side = conf.at<float>(48, kEdge + 19);  // 11 px from the right point, same side
  EXPECT_GT(same_side, across);
  EXPECT_GT(right_side, across);
  // Flat image: confidence follows exp(-distance / scale) with the 1-px step cost plus the
  // texture term; at 5 px it lies within [exp(-5 * 1.5 / 8), exp(-5 / 8)].
  EXPECT_LE(same_side, std::exp(-5.0f / 8.0f) + 1e-4f);
  EXPECT_GE(same_side, std::exp(-5.0f * 1.5f / 8.0f));
  // The value across the edge is the nearest point's by geodesic distance: the right one.
  EXPECT_FLOAT_EQ(res->disparity.at<float>(48, kEdge + 1), kRightDisp);
}

// Foreground square (d = 40) in [40, 80) x [30, 70) of a background (d = 10), image edges at the
// square's border, points every 3 px; background points injected inside the square.
struct SeeThroughScene {
  cv::Mat image;
  SparseDepth sparse;
  std::vector<bool> injected;
};

SeeThroughScene MakeSeeThroughScene() {
  SeeThroughScene s;
  s.image = cv::Mat(kH, kW, CV_8UC3, cv::Scalar(60, 60, 60));
  cv::rectangle(s.image, cv::Rect(40, 30, 40, 40), cv::Scalar(210, 200, 190), cv::FILLED);
  s.sparse.width = kW;
  s.sparse.height = kH;
  auto fg = [](int c, int r) { return c >= 40 && c < 80 && r >= 30 && r < 70; };
  for (int r = 1; r < kH; r += 3)
    for (int c = 1; c < kW; c += 3) {
      // Inside the square, a band 4..12 px from its left border sees through to the background.
      const bool see_through = fg(c, r) && c >= 44 && c < 52 && r >= 36 && r < 64;
      s.sparse.points.push_back({float(c), float(r), (fg(c, r) && !see_through) ? 40.0f : 10.0f});
      s.injected.push_back(see_through);
    }
  return s;
}

// Two points: every pixel takes the value of the nearer one (Euclidean), hand-checked at
// pixels well away from the bisector; no point gives zeros; a wrong type is an error.
TEST(NearestFillTest, EveryPixelTakesItsEuclideanNearestPoint) {
  cv::Mat raster(20, 30, CV_32FC1, cv::Scalar(0.0f));
  raster.at<float>(5, 4) = 10.0f;
  raster.at<float>(15, 25) = 40.0f;
  raster.at<float>(0, 0) = std::nanf("");  // not a point
  auto f = NearestFill(raster);
  ASSERT_TRUE(f.ok()) << f.message();
  for (int r = 0; r < 20; ++r)
    for (int c = 0; c < 30; ++c) {
      const double d1 = std::hypot(r - 5, c - 4), d2 = std::hypot(r - 15, c - 25);
      if (std::abs(d1 - d2) < 1.5) continue;  // the 5x5 mask approximates L2 near the bisector
      EXPECT_EQ(f->at<float>(r, c), d1 < d2 ? 10.0f : 40.0f) << r << "," << c;
    }
  auto empty = NearestFill(cv::Mat(4, 4, CV_32FC1, cv::Scalar(0.0f)));
  ASSERT_TRUE(empty.ok());
  EXPECT_EQ(cv::countNonZero(*empty), 0);
  auto bad = NearestFill(cv::Mat(4, 4, CV_8UC1, cv::Scalar(1)));
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.message().find("CV_32FC1"), std::string::npos) << bad.message();
}

TEST(SeeThroughTest, FlagsBackgroundPointsInsideForeground) {
  const auto scene = MakeSeeThroughScene();
  SeeThroughOptions opt;
  const auto flags = DetectSeeThrough(scene.sparse.points, kW, kH, opt);
  ASSERT_EQ(flags.size(), scene.sparse.points.size());
  int injected = 0, hit = 0, false_alarm = 0;
  for (size_t i = 0; i < flags.size(); ++i) {
    injected += scene.injected[i];
    hit += scene.injected[i] && flags[i];
    false_alarm += !scene.injected[i] && flags[i];
  }
  ASSERT_GE(injected, 15);
  EXPECT_EQ(hit, injected);
  EXPECT_EQ(false_alarm, 0);  // genuine background points next to the square are kept
}

TEST(SeeThroughTest, DroppingFlaggedPointsRestoresTheForeground) {
  const auto scene = MakeSeeThroughScene();
  // Geodesic nearest fill: each injected point would otherwise own its cell. (EPIC's robust
  // affine fits already shrug these 18 points off on this scene.)
  DensifyOptions with, without;
  with.method = without.method = DensifyMethod::kGeodesicNearest;
  without.see_through.enabled = false;
  auto a = Densify(scene.image, scene.sparse, with);
  auto b = Densify(scene.image, scene.sparse, without);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_GE(a->diagnostics.see_through, 15);
  EXPECT_EQ(b->diagnostics.see_through, 0);
  // Mean error over the square's interior.
  double ea = 0, eb = 0;
  int n = 0;
  for (int r = 33; r < 67; ++r)
    for (int c = 43; c < 77; ++c) {
      ea += std::abs(a->disparity.at<float>(r, c) - 40.0f);
      eb += std::abs(b->disparity.at<float>(r, c) - 40.0f);
      ++n;
    }
  EXPECT_LT(ea / n, 0.5);
  EXPECT_GT(eb / n, 2.0);
  EXPECT_EQ(cv::countNonZero(a->see_through_mask), a->diagnostics.see_through);
}

TEST(DensifyBadInputTest, Errors) {
  const cv::Mat img = TwoRegionImage();
  SparseDepth none;
  none.width = kW;
  none.height = kH;
  auto r = Densify(img, none);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("no LiDAR points"), std::string::npos) << r.message();

  SparseDepth outside = none;
  outside.points = {{-5.0f, 3.0f, 10.0f}, {float(kW) + 2, 3.0f, 10.0f}, {3.0f, float(kH), 10.0f}};
  r = Densify(img, outside);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("3 outside"), std::string::npos) << r.message();

  SparseDepth wrong_size = none;
  wrong_size.width = kW + 1;
  wrong_size.points = {{3.0f, 3.0f, 10.0f}};
  r = Densify(img, wrong_size);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("161x96"), std::string::npos) << r.message();

  cv::Mat grey(kH, kW, CV_8UC1, cv::Scalar(0));
  r = Densify(grey, wrong_size);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("CV_8UC3"), std::string::npos);
  r = Densify(cv::Mat(), wrong_size);
  ASSERT_FALSE(r.ok());

  cv::Mat raster64(kH, kW, CV_64FC1, cv::Scalar(0));
  r = Densify(img, raster64);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("CV_32FC1"), std::string::npos);
  r = Densify(img, cv::Mat(kH - 1, kW, CV_32FC1, cv::Scalar(1)));
  ASSERT_FALSE(r.ok());
  r = Densify(img, cv::Mat(kH, kW, CV_32FC1, cv::Scalar(0)));  // empty raster
  ASSERT_FALSE(r.ok());

  DensifyOptions bad;
  bad.epic_k = 0;
  EXPECT_FALSE(bad.Validate().ok());
  bad = {};
  bad.see_through.min_quadrants = 5;
  EXPECT_FALSE(bad.Validate().ok());
  bad = {};
  bad.confidence_scale = NAN;
  EXPECT_FALSE(bad.Validate().ok());
  SparseDepth one = none;
  one.points = {{3.0f, 3.0f, 10.0f}};
  EXPECT_FALSE(Densify(img, one, bad).ok());
  EXPECT_FALSE(ParseDensifyMethod("bogus").ok());
}

TEST(DensifyBadInputTest, InvalidPointsAreDroppedAndFewPointsFallBack) {
  const cv::Mat img = TwoRegionImage();
  SparseDepth s;
  s.width = kW;
  s.height = kH;
  s.points = {
      {10.0f, 10.0f, 12.5f}, {20.0f, 20.0f, NAN}, {30.0f, 30.0f, -1.0f}, {-3.0f, 5.0f, 9.0f}};
  auto r = Densify(img, s);  // kEpic with one usable point
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_EQ(r->diagnostics.rejected_invalid, 2);
  EXPECT_EQ(r->diagnostics.rejected_outside, 1);
  EXPECT_EQ(r->diagnostics.used_points, 1);
  EXPECT_NE(r->diagnostics.fallback.find("geonn"), std::string::npos);
  double lo, hi;
  cv::minMaxLoc(r->disparity, &lo, &hi);
  EXPECT_FLOAT_EQ(float(lo), 12.5f);
  EXPECT_FLOAT_EQ(float(hi), 12.5f);
  // Two points on one pixel: the closer (larger disparity) wins.
  s.points = {{10.2f, 10.0f, 12.5f}, {9.8f, 10.1f, 20.0f}};
  r = Densify(img, s);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->diagnostics.merged_duplicates, 1);
  EXPECT_FLOAT_EQ(r->disparity.at<float>(10, 10), 20.0f);
}

// Real KITTI 2015 frame 000046: its disparity GT sampled to N points, densified, D1 over every
// valid GT pixel. Thresholds: measured values (README) plus margin.
SparseDepth SampleGt(const cv::Mat& gt, int n, uint64_t seed) {
  std::vector<int> idx;
  for (int r = 0; r < gt.rows; ++r)
    for (int c = 0; c < gt.cols; ++c)
      if (std::isfinite(gt.at<float>(r, c)) && gt.at<float>(r, c) > 0)
        idx.push_back(r * gt.cols + c);
  std::mt19937_64 rng(seed);
  std::shuffle(idx.begin(), idx.end(), rng);
  idx.resize(std::min<size_t>(idx.size(), n));
  SparseDepth s;
  s.width = gt.cols;
  s.height = gt.rows;
  for (int i : idx)
    s.points.push_back(
        {float(i % gt.cols), float(i / gt.cols), gt.at<float>(i / gt.cols, i % gt.cols)});
  return s;
}

double D1Percent(const cv::Mat& est, const cv::Mat& gt) {
  double out = 0, n = 0;
  for (int r = 0; r < gt.rows; ++r)
    for (int c = 0; c < gt.cols; ++c) {
      const float g = gt.at<float>(r, c);
      if (!std::isfinite(g) || g <= 0) continue;
      const float e = std::abs(est.at<float>(r, c) - g);
      out += e > 3.0f && e > 0.05f * g;
      n += 1;
    }
  return 100.0 * out / n;
}

TEST(DensifyRealTest, Kitti000046D1) {
  DLF_REQUIRE_SHARED_DATA("kitti-2015-disparity");
  auto img = ReadRgbImage(shared_dir + "/kitti-2015-disparity/image_2_000046_10.png");
  auto gt = ReadKittiDisparity(shared_dir + "/kitti-2015-disparity/disp_occ_0_000046_10.png");
  ASSERT_TRUE(img.ok()) << img.message();
  ASSERT_TRUE(gt.ok()) << gt.message();
  struct Case {
    DensifyMethod method;
    int n;
    double max_d1;
  };
  for (const Case& k :
       {Case{DensifyMethod::kEpic, 5000, 3.5}, Case{DensifyMethod::kEpic, 1000, 8.0},
        Case{DensifyMethod::kGeodesicNearest, 5000, 3.0},
        Case{DensifyMethod::kNearestJointBilateral, 5000, 2.7},
        // The bilateral solver with OpenCV's lambda on the paper's scale (128) gave D1 about 65 %.
        Case{DensifyMethod::kBilateralSolver, 5000, 2.7},
        Case{DensifyMethod::kBilateralSolver, 1000, 9.0}}) {
    DensifyOptions opt;
    opt.method = k.method;
    auto res = Densify(*img, SampleGt(*gt, k.n, 1), opt);
    ASSERT_TRUE(res.ok()) << res.message();
    const double d1 = D1Percent(res->disparity, *gt);
    EXPECT_LT(d1, k.max_d1) << DensifyMethodName(k.method) << " at " << k.n << " points";
    // GT-sampled points are see-through free: the detector must not fire on (almost) any.
    EXPECT_LE(res->diagnostics.see_through, k.n / 500);
  }
}

// LidarScaleCorrection: an estimate with a smooth multiplicative bias (6 % to 18 % too far) is
// brought back to the LiDAR everywhere, not only at the points.
TEST(LidarScaleCorrectionTest, RemovesASmoothBias) {
  const int w = 320, h = 96;
  cv::Mat truth(h, w, CV_32FC1), est(h, w, CV_32FC1);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      truth.at<float>(r, c) = 10.0f + 30.0f * r / h;  // a road-like ramp
      est.at<float>(r, c) = truth.at<float>(r, c) * (0.82f + 0.12f * c / w);
    }
  SparseDepth lidar;
  lidar.width = w;
  lidar.height = h;
  for (int r = 3; r < h; r += 7)
    for (int c = 5; c < w; c += 9)
      lidar.points.push_back({float(c), float(r), truth.at<float>(r, c)});
  auto scale = LidarScaleCorrection(est, lidar);
  ASSERT_TRUE(scale.ok()) << scale.message();
  const cv::Mat corrected = est.mul(*scale);
  double worst = 0;
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c)
      worst = std::max(worst, std::abs(corrected.at<float>(r, c) / truth.at<float>(r, c) - 1.0));
  EXPECT_LT(worst, 0.02);
  // Invalid estimate pixels and far-away areas take the median factor; too few points: all 1.
  SparseDepth two = lidar;
  two.points.resize(2);
  auto ones = LidarScaleCorrection(est, two);
  ASSERT_TRUE(ones.ok());
  EXPECT_EQ(cv::countNonZero(*ones != 1.0f), 0);
  EXPECT_FALSE(LidarScaleCorrection(cv::Mat(), lidar).ok());
  EXPECT_FALSE(LidarScaleCorrection(est, lidar, -1).ok());
}

}  // namespace
}  // namespace dlf::densify
