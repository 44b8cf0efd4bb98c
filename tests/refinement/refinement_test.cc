#include <dlf/refinement/refinement.h>

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include <cmath>
#include <random>
#include <thread>
#include <utility>

namespace dlf::refinement {
namespace {

// Procedural texture (several sinusoid scales), grey levels in about [20, 235].
double Texture(double x, double y) {
  return 128 + 40 * std::sin(0.37 * x + 0.11 * y) + 30 * std::sin(0.13 * x - 0.41 * y + 1.0) +
         20 * std::sin(0.91 * x + 0.77 * y + 2.0) + 15 * std::cos(0.05 * x + 0.07 * y);
}

struct Scene {
  RefinementInput input;
  SceneFlow gt;
};

// A fronto-parallel-ish plane translating by (du, dv) px with disparity d0 = 20 + 0.02 x,
// d1 = d0 + 0.6. I1 is I0 moved by the flow, so I1(p + w) = I0(p) exactly (up to 8-bit rounding).
Scene MakeScene(int h, int w, double du, double dv) {
  Scene s;
  s.input.image0 = cv::Mat(h, w, CV_8UC3);
  s.input.image1 = cv::Mat(h, w, CV_8UC3);
  s.gt = SceneFlow::Create(h, w);
  s.input.lidar1_dense = cv::Mat(h, w, CV_32FC1);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      const auto g0 = cv::saturate_cast<uchar>(Texture(c, r));
      const auto g1 = cv::saturate_cast<uchar>(Texture(c - du, r - dv));
      s.input.image0.at<cv::Vec3b>(r, c) = {g0, g0, g0};
      s.input.image1.at<cv::Vec3b>(r, c) = {g1, g1, g1};
      s.gt.u.at<float>(r, c) = static_cast<float>(du);
      s.gt.v.at<float>(r, c) = static_cast<float>(dv);
      s.gt.d0.at<float>(r, c) = static_cast<float>(20 + 0.02 * c);
      s.gt.d1.at<float>(r, c) = static_cast<float>(20.6 + 0.02 * c);
      // Frame t+1 grid: the point seen at q came from p = q - w.
      s.input.lidar1_dense.at<float>(r, c) = static_cast<float>(20.6 + 0.02 * (c - du));
    }
  std::mt19937 rng(7);
  s.input.lidar0.width = w;
  s.input.lidar0.height = h;
  for (int i = 0; i < h * w / 20; ++i) {
    const int r = static_cast<int>(rng() % h), c = static_cast<int>(rng() % w);
    s.input.lidar0.points.push_back({float(c), float(r), static_cast<float>(20 + 0.02 * c)});
  }
  return s;
}

double MeanAbsDiff(const cv::Mat& a, const cv::Mat& b) { return cv::mean(cv::abs(a - b))[0]; }

TEST(RefinementTest, PerturbedGroundTruthConvergesBack) {
  Scene s = MakeScene(64, 128, 2.3, -1.2);
  s.input.init = s.gt.Clone();
  cv::Mat noise(64, 128, CV_32FC1);
  cv::randn(noise, 0, 0.3);
  s.input.init.u += 0.8f;
  s.input.init.u += noise;
  s.input.init.v -= 0.6f;
  s.input.init.d0 += 1.5f;
  s.input.init.d1 -= 1.2f;
  RefinementOptions o;
  o.use_ego_motion =
      false;           // the test scene is an image-plane translation, not a rigid camera motion
  o.finest_level = 0;  // per-pixel noise is only removed by solving at full resolution
  o.levels = 2;
  o.iterations = {20, 20};
  // No illumination change in this scene: a small zeta gives the photometric term its full
  // strength in the low-contrast texture (the default 0.1 guards against brightness changes).
  o.photometric_zeta = 0.01;
  o.num_threads = 2;
  Summary sum;
  auto out = Refine(s.input, o, &sum);
  ASSERT_TRUE(out.ok()) << out.message();
  const double eu0 = MeanAbsDiff(s.input.init.u, s.gt.u), eu = MeanAbsDiff(out->u, s.gt.u);
  const double ev = MeanAbsDiff(out->v, s.gt.v);
  const double ed0 = MeanAbsDiff(out->d0, s.gt.d0), ed1 = MeanAbsDiff(out->d1, s.gt.d1);
  EXPECT_LT(eu, 0.15) << sum.BriefReport();
  EXPECT_LT(eu, eu0 / 4);
  EXPECT_LT(ev, 0.15);
  // Sparse points alone (5 % of the pixels) cannot fully remove a global 1.5 px bias against the
  // prior: the membrane sags between anchors. See DenseLidarAnchorsRemoveTheBias.
  EXPECT_LT(ed0, 0.5) << sum.BriefReport();
  EXPECT_LT(ed1, 0.25);
  ASSERT_EQ(sum.levels.size(), 2u);
  for (const auto& l : sum.levels) EXPECT_LE(l.final_cost, l.initial_cost);
  // The time accounts: every step is timed once, and the parts fit in the total.
  double parts = sum.stage_seconds.prepare + sum.stage_seconds.ego_motion +
                 sum.stage_seconds.pyramid + sum.stage_seconds.scene_model +
                 sum.stage_seconds.finish;
  for (const auto& l : sum.levels) {
    EXPECT_GT(l.seconds, 0);
    EXPECT_GE(l.build_seconds, 0);
    EXPECT_GT(l.solve_seconds, 0);
    EXPECT_LE(l.build_seconds + l.solve_seconds, l.seconds);
    parts += l.seconds;
  }
  EXPECT_GT(sum.stage_seconds.pyramid, 0);
  EXPECT_LE(parts, sum.total_seconds);
}

TEST(RefinementTest, DenseLidarAnchorsRemoveTheBias) {
  Scene s = MakeScene(64, 128, 2.3, -1.2);
  s.input.init = s.gt.Clone();
  s.input.init.d0 += 1.5f;
  s.input.init.d1 -= 1.2f;
  s.input.lidar0_dense = s.gt.d0.clone();
  s.input.lidar0_confidence = cv::Mat(64, 128, CV_32FC1, cv::Scalar(0.5f));
  RefinementOptions o;
  o.use_ego_motion =
      false;  // the test scene is an image-plane translation, not a rigid camera motion
  o.levels = 2;
  o.iterations = {20, 20};
  Summary sum;
  auto out = Refine(s.input, o, &sum);
  ASSERT_TRUE(out.ok()) << out.message();
  EXPECT_LT(MeanAbsDiff(out->d0, s.gt.d0), 0.1) << sum.BriefReport();
  EXPECT_LT(MeanAbsDiff(out->d1, s.gt.d1), 0.1);
  EXPECT_LT(MeanAbsDiff(out->u, s.gt.u), 0.1);
}

TEST(RefinementTest, InvalidInitialPixelsAreFilledNotPropagated) {
  Scene s = MakeScene(48, 96, 1.0, 0.5);
  s.input.init = s.gt.Clone();
  s.input.init.u(cv::Rect(10, 10, 8, 8)).setTo(kInvalid);
  s.input.init.d1(cv::Rect(40, 20, 5, 5)).setTo(kInvalid);
  RefinementOptions o;
  o.use_ego_motion =
      false;  // the test scene is an image-plane translation, not a rigid camera motion
  o.levels = 1;
  o.iterations = {10};
  Summary sum;
  auto out = Refine(s.input, o, &sum);
  ASSERT_TRUE(out.ok()) << out.message();
  EXPECT_EQ(sum.filled_invalid_init_pixels, 64 + 25);
  EXPECT_EQ(cv::countNonZero(out->u != out->u), 0);  // no NaN anywhere
  EXPECT_LT(MeanAbsDiff(out->u, s.gt.u), 0.1);
}

TEST(RefinementTest, WorksWithoutLidar) {
  Scene s = MakeScene(48, 96, 1.5, 0.0);
  s.input.init = s.gt.Clone();
  s.input.init.u += 0.5f;
  s.input.lidar0.points.clear();
  s.input.lidar1_dense.release();
  RefinementOptions o;
  o.use_ego_motion =
      false;  // the test scene is an image-plane translation, not a rigid camera motion
  o.levels = 1;
  o.iterations = {15};
  auto out = Refine(s.input, o);
  ASSERT_TRUE(out.ok()) << out.message();
  EXPECT_LT(MeanAbsDiff(out->u, s.gt.u), 0.2);
}

TEST(RefinementTest, SolverReportsOnRequest) {
  Scene s = MakeScene(32, 64, 1.5, 0.0);
  s.input.init = s.gt.Clone();
  RefinementOptions o;
  o.use_ego_motion = false;
  o.levels = 2;
  o.finest_level = 0;
  o.iterations = {2, 2};
  Summary sum;
  ASSERT_TRUE(Refine(s.input, o, &sum).ok());
  ASSERT_EQ(sum.levels.size(), 2u);
  for (const auto& l : sum.levels) EXPECT_TRUE(l.solver_report.empty());
  o.keep_solver_reports = true;
  ASSERT_TRUE(Refine(s.input, o, &sum).ok());
  ASSERT_EQ(sum.levels.size(), 2u);
  for (const auto& l : sum.levels) {
    // Ceres' full report names the solver and the residual blocks of that level.
    EXPECT_NE(l.solver_report.find("Solver Summary"), std::string::npos);
    EXPECT_NE(l.solver_report.find(std::to_string(l.residual_blocks)), std::string::npos);
  }
}

// Two motions split at x = w/2 (left +2 px, right -2 px, the right half in front), exact
// initial flow, and a refinement that over-smooths on purpose (no edge awareness, strong flow
// smoothness): it drags the flow across the motion boundary. Flow selection must give the
// exact initial flow back where the images disagree with the smeared one.
TEST(RefinementTest, FlowSelectionKeepsTheInitialFlowWhereItExplainsTheImagesBetter) {
  const int h = 48, w = 96;
  Scene s = MakeScene(h, w, 0, 0);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      const float du = c < w / 2 ? 2.0f : -2.0f;
      s.gt.u.at<float>(r, c) = du;
      const auto g1 =
          cv::saturate_cast<uchar>(c >= w / 2 - 2 ? Texture(c + 2, r) : Texture(c - 2, r));
      s.input.image1.at<cv::Vec3b>(r, c) = {g1, g1, g1};
    }
  s.input.init = s.gt.Clone();
  s.input.lidar1_dense.release();
  RefinementOptions o;
  o.use_ego_motion = false;
  o.photometric_weight = 0.05;
  o.smooth_flow_weight = 200;
  o.smooth_alpha = 0;
  o.prior_weight = 0.001;
  o.levels = 1;
  o.iterations = {20};
  o.flow_selection = false;
  o.photometric_guard = false;  // this test is about the per-pixel selection alone
  auto smeared = Refine(s.input, o);
  ASSERT_TRUE(smeared.ok()) << smeared.message();
  o.flow_selection = true;
  Summary sum;
  auto selected = Refine(s.input, o, &sum);
  ASSERT_TRUE(selected.ok()) << selected.message();
  // Away from the occlusion strip (left pixels whose target is hidden: x in [w/2 - 4, w/2)).
  cv::Mat keep(h, w, CV_8UC1, cv::Scalar(255));
  keep(cv::Rect(w / 2 - 4, 0, 4, h)).setTo(0);
  const double e_smeared = cv::mean(cv::abs(smeared->u - s.gt.u), keep)[0];
  const double e_selected = cv::mean(cv::abs(selected->u - s.gt.u), keep)[0];
  EXPECT_GT(e_smeared, 0.2) << "the test set-up no longer smears the flow";
  EXPECT_LT(e_selected, e_smeared / 4) << sum.BriefReport();
  EXPECT_GT(sum.flow_kept_initial_pixels, 0);
  // Only the flow is selected: d0 and d1 are the refined values in both runs.
  EXPECT_LT(MeanAbsDiff(selected->d0, smeared->d0), 1e-6);
  EXPECT_LT(MeanAbsDiff(selected->d1, smeared->d1), 1e-6);
}

// Refine may run in several threads at once (the pipeline's two refinements do): each call
// reads only its arguments, and each calling thread has its own Ceres thread pool. Two
// different problems solved at the same time give what they give one after the other.
TEST(RefinementTest, ConcurrentCallsGiveTheSameResults) {
  Scene a = MakeScene(48, 96, 2.3, -1.2), b = MakeScene(48, 96, -1.0, 0.7);
  for (Scene* s : {&a, &b}) {
    s->input.init = s->gt.Clone();
    s->input.init.u += 0.8f;
    s->input.init.d0 += 1.0f;
  }
  RefinementOptions o;
  o.use_ego_motion = false;  // image-plane translations, not rigid camera motions
  o.levels = 2;
  o.finest_level = 0;
  o.num_threads = 2;
  auto solve = [&](const Scene& s) {
    auto r = Refine(s.input, o);
    EXPECT_TRUE(r.ok()) << r.message();
    return r.ok() ? *r : SceneFlow{};
  };
  const SceneFlow seq_a = solve(a), seq_b = solve(b);
  for (int round = 0; round < 3; ++round) {  // the second thread's pool is kept across calls
    SceneFlow par_b;
    std::thread t([&] { par_b = solve(b); });
    const SceneFlow par_a = solve(a);
    t.join();
    using Pair = std::pair<const SceneFlow*, const SceneFlow*>;
    for (auto [x, y] : {Pair{&seq_a, &par_a}, Pair{&seq_b, &par_b}}) {
      ASSERT_FALSE(y->u.empty());
      EXPECT_EQ(cv::norm(x->u, y->u, cv::NORM_INF), 0.0);
      EXPECT_EQ(cv::norm(x->v, y->v, cv::NORM_INF), 0.0);
      EXPECT_EQ(cv::norm(x->d0, y->d0, cv::NORM_INF), 0.0);
      EXPECT_EQ(cv::norm(x->d1, y->d1, cv::NORM_INF), 0.0);
    }
  }
  EXPECT_GT(cv::norm(seq_a.u, seq_b.u, cv::NORM_INF), 1.0);  // two different problems
}

TEST(RefinementTest, RejectsBadInput) {
  Scene s = MakeScene(32, 64, 1, 1);
  s.input.init = s.gt.Clone();
  RefinementOptions o;
  o.use_ego_motion = false;
  {
    RefinementInput in = s.input;
    cv::resize(s.input.image1, in.image1, cv::Size(60, 32));
    auto r = Refine(in, o);
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.message().find("image1"), std::string::npos) << r.message();
  }
  {
    RefinementInput in = s.input;
    in.init = SceneFlow::Create(32, 64);  // all NaN
    auto r = Refine(in, o);
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.message().find("no finite value"), std::string::npos) << r.message();
  }
  {
    RefinementInput in = s.input;
    in.lidar1_dense = cv::Mat(10, 10, CV_32FC1, cv::Scalar(1));
    auto r = Refine(in, o);
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.message().find("lidar1_dense"), std::string::npos);
  }
  {
    RefinementOptions bad;
    bad.smooth_beta = 0;
    auto r = Refine(s.input, bad);
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.message().find("smooth_beta"), std::string::npos);
    bad = RefinementOptions();
    bad.levels = 0;
    EXPECT_FALSE(bad.Validate().ok());
    bad = RefinementOptions();
    bad.flow_selection_radius = -1;
    EXPECT_FALSE(bad.Validate().ok());
    bad = RefinementOptions();
    bad.photometric_weight = std::nan("");
    EXPECT_FALSE(bad.Validate().ok());
  }
}

}  // namespace
}  // namespace dlf::refinement
