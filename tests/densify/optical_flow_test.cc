#include <dlf/core/kitti_png.h>
#include <dlf/densify/optical_flow.h>

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <vector>

#include "common/test_util.h"

namespace dlf::densify {
namespace {

// Smooth random texture (blurred uniform noise), RGB.
cv::Mat Texture(int h, int w, int seed) {
  cv::Mat noise(h, w, CV_8UC3);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
  cv::Mat blurred;
  cv::GaussianBlur(noise, blurred, cv::Size(0, 0), 2.0);
  cv::normalize(blurred, blurred, 0, 255, cv::NORM_MINMAX);
  return blurred;
}

// I1(x, y) = I0(x - tx, y - ty): the content moves by (tx, ty), so the flow I0 -> I1 is (tx, ty).
cv::Mat Translate(const cv::Mat& img, float tx, float ty) {
  cv::Mat m = (cv::Mat_<double>(2, 3) << 1, 0, tx, 0, 1, ty);
  cv::Mat out;
  cv::warpAffine(img, out, m, img.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
  return out;
}

class TranslationTest : public ::testing::TestWithParam<FlowMethod> {};

TEST_P(TranslationTest, RecoversTheTranslation) {
  constexpr float kTx = 3.0f, kTy = -2.0f;
  const cv::Mat i0 = Texture(128, 192, 3);
  const cv::Mat i1 = Translate(i0, kTx, kTy);
  FlowOptions opt;
  opt.method = GetParam();
  auto res = ComputeOpticalFlow(i0, i1, opt);
  ASSERT_TRUE(res.ok()) << res.message();
  ASSERT_EQ(res->u.type(), CV_32FC1);
  ASSERT_EQ(res->u.size(), i0.size());
  std::vector<float> us, vs;
  double epe = 0;
  int n = 0;
  for (int r = 16; r < 112; ++r)
    for (int c = 16; c < 176; ++c) {
      const float u = res->u.at<float>(r, c), v = res->v.at<float>(r, c);
      us.push_back(u);
      vs.push_back(v);
      epe += std::hypot(u - kTx, v - kTy);
      ++n;
    }
  std::nth_element(us.begin(), us.begin() + n / 2, us.end());
  std::nth_element(vs.begin(), vs.begin() + n / 2, vs.end());
  EXPECT_NEAR(us[n / 2], kTx, 0.25) << FlowMethodName(GetParam());
  EXPECT_NEAR(vs[n / 2], kTy, 0.25) << FlowMethodName(GetParam());
  EXPECT_LT(epe / n, 0.6) << FlowMethodName(GetParam());
  EXPECT_GE(res->time_ms, 0.0);
}

INSTANTIATE_TEST_SUITE_P(Methods, TranslationTest,
                         ::testing::Values(FlowMethod::kDisFast, FlowMethod::kDisMedium,
                                           FlowMethod::kDeepFlow, FlowMethod::kRlofEpic,
                                           FlowMethod::kFarneback, FlowMethod::kPcaFlow),
                         [](const auto& info) { return FlowMethodName(info.param); });

TEST(OpticalFlowTest, BadInputs) {
  const cv::Mat a = Texture(64, 96, 1);
  auto r = ComputeOpticalFlow(a, Texture(64, 97, 2));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("96x64 vs 97x64"), std::string::npos) << r.message();
  EXPECT_FALSE(ComputeOpticalFlow(a, cv::Mat()).ok());
  cv::Mat grey;
  cv::cvtColor(a, grey, cv::COLOR_RGB2GRAY);
  r = ComputeOpticalFlow(grey, grey);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("CV_8UC3"), std::string::npos);
  FlowOptions bad;
  bad.rlof_grid_step = 0;
  r = ComputeOpticalFlow(a, a, bad);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("rlof_grid_step"), std::string::npos);
  EXPECT_FALSE(ParseFlowMethod("nope").ok());
  for (auto m : {FlowMethod::kDisFast, FlowMethod::kDisMedium, FlowMethod::kDeepFlow,
                 FlowMethod::kRlofEpic, FlowMethod::kFarneback, FlowMethod::kPcaFlow}) {
    auto p = ParseFlowMethod(FlowMethodName(m));
    ASSERT_TRUE(p.ok());
    EXPECT_EQ(*p, m);
  }
}

// Real KITTI flow pair (large forward motion: the zero flow has an EPE of 51 px there).
// Thresholds: measured Fl (README) plus margin.
TEST(OpticalFlowRealTest, KittiFlowPairFl) {
  DLF_REQUIRE_SHARED_DATA("kitti-flow");
  auto i0 = ReadRgbImage(shared_dir + "/kitti-flow/frame1.png");
  auto i1 = ReadRgbImage(shared_dir + "/kitti-flow/frame2.png");
  auto gt = ReadKittiFlow(shared_dir + "/kitti-flow/flow_gt.png");
  ASSERT_TRUE(i0.ok() && i1.ok() && gt.ok());
  FlowOptions opt;
  opt.method = FlowMethod::kDisMedium;
  auto res = ComputeOpticalFlow(*i0, *i1, opt);
  ASSERT_TRUE(res.ok()) << res.message();
  double out = 0, epe = 0, zero_epe = 0, n = 0;
  for (int r = 0; r < gt->u.rows; ++r)
    for (int c = 0; c < gt->u.cols; ++c) {
      const float gu = gt->u.at<float>(r, c), gv = gt->v.at<float>(r, c);
      if (!std::isfinite(gu)) continue;
      const float e = std::hypot(res->u.at<float>(r, c) - gu, res->v.at<float>(r, c) - gv);
      out += e > 3.0f && e > 0.05f * std::hypot(gu, gv);
      epe += e;
      zero_epe += std::hypot(gu, gv);
      n += 1;
    }
  EXPECT_LT(100.0 * out / n, 60.0);
  EXPECT_LT(epe / n, 0.8 * zero_epe / n);  // clearly better than no motion
}

}  // namespace
}  // namespace dlf::densify
