#include <dlf/densify/mono_lidar_flow.h>

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include <cmath>

namespace dlf::densify {
namespace {

constexpr int kH = 96, kW = 160;
constexpr float kTx = 4.0f;

cv::Mat Shift(const cv::Mat& img, float tx, int border) {
  const cv::Mat m = (cv::Mat_<double>(2, 3) << 1, 0, tx, 0, 1, 0);
  cv::Mat out;
  cv::warpAffine(img, out, m, img.size(), cv::INTER_LINEAR, border);
  return out;
}

cv::Mat Texture(int seed) {
  cv::Mat noise(kH, kW, CV_8UC3);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
  cv::Mat blurred;
  cv::GaussianBlur(noise, blurred, cv::Size(0, 0), 2.0);
  cv::normalize(blurred, blurred, 0, 255, cv::NORM_MINMAX);
  return blurred;
}

// Disparity at t+1 on frame t+1's grid: a horizontal ramp.
float D1OnGrid1(float x) { return 10.0f + 0.05f * x; }

SparseDepth Points(float (*d)(float)) {
  SparseDepth s;
  s.width = kW;
  s.height = kH;
  for (int r = 1; r < kH; r += 4)
    for (int c = 1; c < kW; c += 4) s.points.push_back({float(c), float(r), d(float(c))});
  return s;
}

// The content moves right by kTx (flow (4, 0)); D0 = 20 everywhere; D1 a ramp on grid t+1.
// Expected: d1(p) = D1(x + 4) on frame t's grid; at the right border x + 4 > W - 1 the sample
// is outside and filled with d0 + (d1 - d0) of the nearest sampled pixel.
TEST(MonoLidarFlowTest, SamplesD1AlongTheFlowAndFillsOutside) {
  const cv::Mat i0 = Texture(5);
  const cv::Mat i1 = Shift(i0, kTx, cv::BORDER_REFLECT);
  MonoLidarFlowOptions opt;
  opt.flow.method = FlowMethod::kDisMedium;
  opt.densify.see_through.enabled = false;
  auto res =
      EstimateMonoLidarFlow(i0, i1, Points([](float) { return 20.0f; }), Points(D1OnGrid1), opt);
  ASSERT_TRUE(res.ok()) << res.message();
  const SceneFlow& sf = res->scene_flow;
  ASSERT_EQ(sf.width(), kW);
  ASSERT_EQ(sf.height(), kH);
  double err_u = 0, err_d0 = 0, err_d1 = 0;
  int n = 0;
  for (int r = 12; r < kH - 12; ++r)
    for (int c = 12; c < kW - 16; ++c) {
      err_u += std::abs(sf.u.at<float>(r, c) - kTx) + std::abs(sf.v.at<float>(r, c));
      err_d0 += std::abs(sf.d0.at<float>(r, c) - 20.0f);
      err_d1 += std::abs(sf.d1.at<float>(r, c) - D1OnGrid1(c + kTx));
      ++n;
    }
  EXPECT_LT(err_u / n, 0.5);
  EXPECT_LT(err_d0 / n, 0.05);
  EXPECT_LT(err_d1 / n, 0.1);
  // Right border: flow leaves the image; those pixels are marked and filled.
  int outside = 0;
  for (int r = 12; r < kH - 12; ++r) {
    const int c = kW - 1;
    if (res->d1_status.at<uchar>(r, c) == kD1OutsideImage) {
      ++outside;
      EXPECT_NEAR(sf.d1.at<float>(r, c), D1OnGrid1(kW - 1), 0.5);
      EXPECT_EQ(res->confidence1.at<float>(r, c), 0.0f);
    }
  }
  EXPECT_GT(outside, (kH - 24) / 2);
  for (const cv::Mat* m : {&sf.u, &sf.v, &sf.d0, &sf.d1}) EXPECT_TRUE(cv::checkRange(*m));
  EXPECT_GT(res->timing.total_ms, 0.0);
  EXPECT_GE(res->timing.total_ms, res->timing.flow_ms);
}

TEST(MonoLidarFlowTest, ForwardBackwardCheckMarksOnlyTheBorder) {
  const cv::Mat i0 = Texture(9);
  const cv::Mat i1 = Shift(i0, kTx, cv::BORDER_CONSTANT);
  MonoLidarFlowOptions opt;
  opt.flow.method = FlowMethod::kDisMedium;
  opt.occlusion = OcclusionCheck::kForwardBackward;
  auto res =
      EstimateMonoLidarFlow(i0, i1, Points([](float) { return 20.0f; }), Points(D1OnGrid1), opt);
  ASSERT_TRUE(res.ok()) << res.message();
  // A pure translation has no occlusion inside the image (except the uncovered left strip).
  int occluded_inside = 0;
  for (int r = 12; r < kH - 12; ++r)
    for (int c = 16; c < kW - 16; ++c)
      occluded_inside += res->d1_status.at<uchar>(r, c) == kD1Occluded;
  EXPECT_LT(occluded_inside, (kH - 24) * (kW - 32) / 50);
}

TEST(MonoLidarFlowTest, BadInputs) {
  const cv::Mat i0 = Texture(1);
  const auto d = Points([](float) { return 20.0f; });
  cv::Mat small(kH, kW - 2, CV_8UC3, cv::Scalar(0));
  auto r = EstimateMonoLidarFlow(i0, small, d, d);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("differ in size"), std::string::npos) << r.message();

  SparseDepth empty;
  empty.width = kW;
  empty.height = kH;
  r = EstimateMonoLidarFlow(i0, i0, d, empty);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.message().rfind("D1: ", 0), 0u) << r.message();
  SparseDepth outside = empty;
  outside.points = {{-10.0f, -10.0f, 5.0f}};
  r = EstimateMonoLidarFlow(i0, i0, outside, d);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.message().rfind("D0: ", 0), 0u) << r.message();

  r = EstimateMonoLidarFlow(i0, i0, d.ToRaster(), cv::Mat(kH + 1, kW, CV_32FC1, cv::Scalar(0)));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("D1"), std::string::npos);

  MonoLidarFlowOptions bad;
  bad.forward_backward_threshold_px = 0;
  EXPECT_FALSE(bad.Validate().ok());
  bad = {};
  bad.flow.rlof_max_level = -1;
  EXPECT_FALSE(EstimateMonoLidarFlow(i0, i0, d, d, bad).ok());
}

}  // namespace
}  // namespace dlf::densify
