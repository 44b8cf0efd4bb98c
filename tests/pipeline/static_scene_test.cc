// CompleteStaticScene against the exact ground truth of generated frames: on the static
// background the fitted camera motion, d1 and frame t+1's own-grid disparity must be the
// generator's.
#include <dlf/pipeline/static_scene.h>

#include <dlf/synth/generator.h>

#include <gtest/gtest.h>

#include <cmath>

#include "common/test_util.h"

namespace dlf::pipeline {
namespace {

// The generator's occ / noc ground truth restricted to the static background (obj_map 0).
struct Background {
  FrameGroundTruth occ, noc;
};

Background BackgroundOf(const synth::SyntheticFrame& f) {
  Background b;
  const SceneFlow noc = f.Noc();
  b.occ = {f.gt.d0.clone(), {f.gt.u.clone(), f.gt.v.clone()}};
  b.noc = {noc.d0.clone(), {noc.u.clone(), noc.v.clone()}};
  for (int r = 0; r < f.obj_map.rows; ++r)
    for (int c = 0; c < f.obj_map.cols; ++c)
      if (f.obj_map.at<uint8_t>(r, c) != 0)
        for (FrameGroundTruth* g : {&b.occ, &b.noc})
          for (cv::Mat* m : {&g->disparity, &g->flow.u, &g->flow.v}) m->at<float>(r, c) = kInvalid;
  return b;
}

TEST(StaticSceneTest, RecoversTheGeneratorsCameraMotionAndD1OnTheBackground) {
  synth::GeneratorOptions o;
  o.scene.width = 640;
  o.scene.height = 192;
  for (uint64_t seed : {3000000ull, 3000001ull}) {
    auto f = synth::GenerateFrame(seed, o);
    ASSERT_TRUE(f.ok()) << f.message();
    const Background b = BackgroundOf(*f);
    auto s = CompleteStaticScene(b.occ, b.noc, f->camera);
    ASSERT_TRUE(s.ok()) << s.message();
    const Eigen::Matrix4d& truth = f->camera_t1_from_camera_t;
    EXPECT_LT((s->motion.rotation - truth.topLeftCorner<3, 3>()).cwiseAbs().maxCoeff(), 1e-4);
    EXPECT_LT((s->motion.translation - truth.topRightCorner<3, 1>()).norm(), 2e-3)
        << s->motion.translation.transpose() << " vs " << truth.topRightCorner<3, 1>().transpose();
    EXPECT_LT(s->residual_median_px, 0.01);
    EXPECT_LT(s->rejected_share, 0.01);
    // d1 where the ground truth has one: the generator's value.
    int compared = 0, close = 0;
    for (int r = 0; r < f->gt.d1.rows; ++r)
      for (int c = 0; c < f->gt.d1.cols; ++c) {
        const float want = f->gt.d1.at<float>(r, c), got = s->gt.occ.d1.at<float>(r, c);
        if (f->obj_map.at<uint8_t>(r, c) != 0 || !std::isfinite(want)) continue;
        ++compared;
        close += std::isfinite(got) && std::abs(got - want) < 1e-3f * std::max(1.0f, want);
      }
    EXPECT_GT(compared, 10000);
    EXPECT_GT(close, 0.99 * compared) << close << " of " << compared;
    // u, v and d0 are passed through unchanged (NaN where they were NaN).
    auto same = [](const cv::Mat& a, const cv::Mat& e) {
      for (int r = 0; r < a.rows; ++r)
        for (int c = 0; c < a.cols; ++c) {
          const float x = a.at<float>(r, c), y = e.at<float>(r, c);
          if (std::isfinite(x) != std::isfinite(y) || (std::isfinite(x) && x != y)) return false;
        }
      return true;
    };
    EXPECT_TRUE(same(s->gt.occ.u, b.occ.flow.u));
    EXPECT_TRUE(same(s->gt.occ.v, b.occ.flow.v));
    EXPECT_TRUE(same(s->gt.occ.d0, b.occ.disparity));
    // Frame t+1's own-grid disparity agrees with the generator's dense one (each value comes
    // from a pixel up to half a pixel away: 3 % tolerance).
    int splat = 0, agree = 0;
    for (int r = 0; r < s->disparity1.rows; ++r)
      for (int c = 0; c < s->disparity1.cols; ++c) {
        const float got = s->disparity1.at<float>(r, c), want = f->disparity1.at<float>(r, c);
        if (!std::isfinite(got) || !std::isfinite(want)) continue;
        ++splat;
        agree += std::abs(got - want) <= 0.03f * want;
      }
    EXPECT_GT(splat, 10000);
    EXPECT_GT(agree, 0.95 * splat) << agree << " of " << splat;
    ASSERT_TRUE(s->gt.noc.has_value());
    EXPECT_GT(s->d1_occ_pixels, s->d1_noc_pixels);
    EXPECT_EQ(cv::countNonZero(s->gt.obj_map), 0);
  }
}

TEST(StaticSceneTest, MeasuredFlowThatContradictsTheStaticModelLeavesD1Invalid) {
  synth::GeneratorOptions o;
  o.scene.width = 320;
  o.scene.height = 96;
  auto f = synth::GenerateFrame(3000002, o);
  ASSERT_TRUE(f.ok());
  Background b = BackgroundOf(*f);
  // A block of pixels whose measured flow is 10 px off (a moving object the static model
  // cannot explain).
  int moved = 0;
  for (int r = 40; r < 60; ++r)
    for (int c = 100; c < 140; ++c)
      if (std::isfinite(b.occ.flow.u.at<float>(r, c))) {
        b.occ.flow.u.at<float>(r, c) += 10;
        ++moved;
      }
  ASSERT_GT(moved, 100);
  auto s = CompleteStaticScene(b.occ, b.noc, f->camera);
  ASSERT_TRUE(s.ok()) << s.message();
  for (int r = 40; r < 60; ++r)
    for (int c = 100; c < 140; ++c) EXPECT_FALSE(std::isfinite(s->gt.occ.d1.at<float>(r, c)));
  EXPECT_GT(s->rejected_share, 0.0);
}

TEST(StaticSceneTest, BadInputIsAnError) {
  const cv::Mat d(20, 30, CV_32FC1, cv::Scalar(10.0f));
  const cv::Mat z(20, 30, CV_32FC1, cv::Scalar(0.0f));
  const FrameGroundTruth ok{d, {z, z}};
  const CameraIntrinsics cam;
  const FrameGroundTruth small{d(cv::Rect(0, 0, 10, 10)).clone(), {z, z}};
  auto r = CompleteStaticScene(ok, small, cam);
  ASSERT_FALSE(r.ok());
  EXPECT_TRUE(dlf::testing::Contains(r.message(), "noc")) << r.message();
  const cv::Mat none(20, 30, CV_32FC1, cv::Scalar(kInvalid));
  r = CompleteStaticScene(ok, FrameGroundTruth{none, {z, z}}, cam);
  ASSERT_FALSE(r.ok());
  EXPECT_TRUE(dlf::testing::Contains(r.message(), "at least 6")) << r.message();
  StaticSceneOptions bad;
  bad.max_residual_px = 0;
  EXPECT_FALSE(CompleteStaticScene(ok, ok, cam, bad).ok());
  EXPECT_FALSE(CompleteStaticScene(FrameGroundTruth{}, ok, cam).ok());
}

}  // namespace
}  // namespace dlf::pipeline
