#include <dlf/core/metrics.h>
#include <dlf/core/metrics_report.h>

#include "common/test_util.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <limits>
#include <sstream>
#include <string>

namespace dlf {
namespace {

const float N = kInvalid;

cv::Mat Row(std::initializer_list<float> values) {
  cv::Mat m(1, static_cast<int>(values.size()), CV_32FC1);
  int i = 0;
  for (float v : values) m.at<float>(0, i++) = v;
  return m;
}

SceneFlow DispOnly(const cv::Mat& d0) {
  SceneFlow s;
  s.d0 = d0;
  return s;
}

// ---- outlier rule: the edges of both thresholds ----------------------------------------------

TEST(OutlierRuleTest, KittiThresholdEdges) {
  const OutlierRule& k = kKittiOutlierRule;
  EXPECT_FALSE(k.IsOutlier(3.0, 50.0));    // exactly 3 px: not an outlier
  EXPECT_TRUE(k.IsOutlier(3.0001, 50.0));  // > 3 px and 6 % of 50
  EXPECT_FALSE(k.IsOutlier(4.0, 100.0));   // > 3 px but only 4 %
  EXPECT_FALSE(k.IsOutlier(5.0, 100.0));   // exactly 5 %: not an outlier
  EXPECT_TRUE(k.IsOutlier(5.001, 100.0));  // just over 5 %
  EXPECT_FALSE(k.IsOutlier(2.9, 1.0));     // 290 % but under 3 px
  EXPECT_TRUE(k.IsOutlier(3.5, 0.0));      // zero ground truth magnitude
  EXPECT_FALSE(k.IsOutlier(0.0, 0.0));
  EXPECT_TRUE(k.IsOutlier(std::nan(""), 10.0));  // missing estimate
}

TEST(OutlierRuleTest, SceneFlow3dThresholdEdges) {
  const OutlierRule& k = kSceneFlow3dOutlierRule;
  EXPECT_FALSE(k.IsOutlier(0.3, 1.0));   // exactly 0.3 m
  EXPECT_TRUE(k.IsOutlier(0.31, 1.0));   // 31 %
  EXPECT_FALSE(k.IsOutlier(0.31, 4.0));  // 7.75 %
  EXPECT_FALSE(k.IsOutlier(0.5, 5.0));   // exactly 10 %
  EXPECT_TRUE(k.IsOutlier(0.51, 5.0));
}

TEST(OutlierRuleTest, ValidateRejectsNegativeOrNaN) {
  EXPECT_TRUE(kKittiOutlierRule.Validate().ok());
  EXPECT_FALSE((OutlierRule{-1.0, 0.05}).Validate().ok());
  EXPECT_FALSE((OutlierRule{3.0, std::nan("")}).Validate().ok());
  EvaluationOptions o;
  o.rule.abs_threshold = -2;
  EXPECT_FALSE(o.Validate().ok());
}

// ---- background interpolation ----------------------------------------------------------------

TEST(InterpolateBackgroundTest, DisparityRowGapsTakeSmallerNeighbourAndEdgesExtrapolate) {
  const cv::Mat in = Row({N, 5, N, N, 8, -1, 3, N});
  const cv::Mat out = InterpolateDisparityBackground(in);
  const float expected[] = {5, 5, 5, 5, 8, 3, 3, 3};
  for (int c = 0; c < 8; ++c) EXPECT_FLOAT_EQ(out.at<float>(0, c), expected[c]) << "column " << c;
}

TEST(InterpolateBackgroundTest, EmptyTopAndBottomRowsFilledInteriorEmptyRowStays) {
  // rows: empty, valid, empty (interior), valid, empty
  cv::Mat in(5, 3, CV_32FC1, cv::Scalar(N));
  in.at<float>(1, 0) = 4;  // row 1 -> 4 4 4
  in.at<float>(3, 2) = 9;  // row 3 -> 9 9 9
  const cv::Mat out = InterpolateDisparityBackground(in);
  for (int c = 0; c < 3; ++c) {
    EXPECT_FLOAT_EQ(out.at<float>(0, c), 4);  // extrapolated up from row 1
    EXPECT_FLOAT_EQ(out.at<float>(1, c), 4);
    EXPECT_TRUE(std::isnan(out.at<float>(2, c)))
        << "interior empty row stays invalid, column " << c;
    EXPECT_FLOAT_EQ(out.at<float>(3, c), 9);
    EXPECT_FLOAT_EQ(out.at<float>(4, c), 9);  // extrapolated down from row 3
  }
  // input untouched
  EXPECT_TRUE(std::isnan(in.at<float>(0, 0)));
}

TEST(InterpolateBackgroundTest, AllInvalidStaysInvalid) {
  const cv::Mat out = InterpolateDisparityBackground(cv::Mat(2, 2, CV_32FC1, cv::Scalar(N)));
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(std::isnan(out.at<float>(i / 2, i % 2)));
}

TEST(InterpolateBackgroundTest, FlowGapTakesComponentwiseMinimum) {
  const cv::Mat u = Row({1, N, N, 4, N}), v = Row({9, N, 7, 2, N});  // (N, 7) is invalid: u missing
  cv::Mat uo, vo;
  InterpolateFlowBackground(u, v, &uo, &vo);
  const float eu[] = {1, 1, 1, 4, 4}, ev[] = {9, 2, 2, 2, 2};
  for (int c = 0; c < 5; ++c) {
    EXPECT_FLOAT_EQ(uo.at<float>(0, c), eu[c]) << c;
    EXPECT_FLOAT_EQ(vo.at<float>(0, c), ev[c]) << c;
  }
}

// ---- dense counts ----------------------------------------------------------------------------

TEST(CountFrameErrorsTest, D1HandComputedWithRegions) {
  // px: 0: err 3 (no), 1: err 3.0001 on 50 (yes), 2: 4 % (no), 3: no GT, 4: err 3.5 on 10 (yes),
  //     5: missing estimate (yes, no background interpolation here)
  const cv::Mat gt = Row({50, 50, 100, N, 10, 60});
  const cv::Mat est = Row({53, 53.0001f, 104, 7, 13.5f, N});
  cv::Mat obj(1, 6, CV_8UC1);
  const uint8_t o[] = {0, 0, 0, 1, 1, 1};
  for (int c = 0; c < 6; ++c) obj.at<uint8_t>(0, c) = o[c];
  Result<FrameCounts> r = CountFrameErrors(DispOnly(est), DispOnly(est), DispOnly(gt), obj);
  ASSERT_TRUE(r.ok()) << r.message();
  const MetricCounts& d1 = (*r)[Metric::kD1];
  ASSERT_TRUE(d1.evaluated);
  EXPECT_FALSE((*r)[Metric::kD2].evaluated);
  EXPECT_FALSE((*r)[Metric::kFl].evaluated);
  EXPECT_FALSE((*r)[Metric::kSF].evaluated);
  EXPECT_TRUE(d1.has_regions());
  EXPECT_EQ(d1[Region::kAll].pixels, 5);
  EXPECT_EQ(d1[Region::kAll].outliers, 3);
  EXPECT_DOUBLE_EQ(d1[Region::kAll].OutlierPercent(), 60.0);
  EXPECT_EQ(d1[Region::kAll].pixels_est, 4);
  EXPECT_EQ(d1[Region::kAll].outliers_est, 2);
  EXPECT_DOUBLE_EQ(d1[Region::kAll].DensityPercent(), 80.0);
  EXPECT_EQ(d1[Region::kAll].epe_pixels, 4);
  EXPECT_NEAR(d1[Region::kAll].Epe(), (3 + 3.0001 + 4 + 3.5) / 4, 1e-5);
  EXPECT_EQ(d1[Region::kBackground].pixels, 3);
  EXPECT_EQ(d1[Region::kBackground].outliers, 1);
  EXPECT_EQ(d1[Region::kForeground].pixels, 2);
  EXPECT_EQ(d1[Region::kForeground].outliers, 2);
}

TEST(CountFrameErrorsTest, NoObjectMapCountsOnlyAll) {
  Result<FrameCounts> r =
      CountFrameErrors(DispOnly(Row({10})), DispOnly(Row({10})), DispOnly(Row({10})), cv::Mat());
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE((*r)[Metric::kD1].has_regions());
  EXPECT_EQ((*r)[Metric::kD1][Region::kAll].pixels, 1);
  EXPECT_EQ((*r)[Metric::kD1][Region::kBackground].pixels, 0);
}

TEST(CountFrameErrorsTest, FlowEndPointErrorEdges) {
  SceneFlow gt, est;
  // GT (3,4)|5, err 3 -> no; GT (30,40)|50, err 3.5 (7 %) -> yes; GT (60,80)|100, err 5 (5 %) ->
  // no; GT (0,0), err 3.1 -> yes; GT invalid -> not counted.
  gt.u = Row({3, 30, 60, 0, N});
  gt.v = Row({4, 40, 80, 0, 1});
  est.u = Row({6, 30, 63, 3.1f, 0});
  est.v = Row({4, 43.5f, 84, 0, 0});
  Result<FrameCounts> r = CountFrameErrors(est, est, gt, cv::Mat());
  ASSERT_TRUE(r.ok()) << r.message();
  const ErrorCounts& fl = (*r)[Metric::kFl][Region::kAll];
  EXPECT_EQ(fl.pixels, 4);
  EXPECT_EQ(fl.outliers, 2);
  EXPECT_DOUBLE_EQ(fl.OutlierPercent(), 50.0);
  EXPECT_NEAR(fl.Epe(), (3 + 3.5 + 5 + 3.1) / 4, 1e-6);
}

TEST(CountFrameErrorsTest, SceneFlowNeedsAllThreeGroundTruthsAndAnyOutlier) {
  SceneFlow gt, est;
  // px0: all fine; px1: only d1 wrong by 4 px on 20 (20 %) -> D2 and SF outlier;
  // px2: no d1 GT -> in D1 and Fl but not in SF or D2; px3: flow wrong (err 5 on |gt| 0) -> SF
  // outlier.
  gt.d0 = Row({20, 20, 20, 20});
  gt.d1 = Row({18, 20, N, 20});
  gt.u = Row({1, 1, 1, 0});
  gt.v = Row({0, 0, 0, 0});
  est.d0 = Row({20, 20, 20, 21});
  est.d1 = Row({18, 24, 50, 20});
  est.u = Row({1, 1, 1, 3});
  est.v = Row({0, 0, 0, 4});
  Result<FrameCounts> r = CountFrameErrors(est, est, gt, cv::Mat());
  ASSERT_TRUE(r.ok()) << r.message();
  const FrameCounts& f = *r;
  EXPECT_EQ(f[Metric::kD1][Region::kAll].pixels, 4);
  EXPECT_EQ(f[Metric::kD1][Region::kAll].outliers, 0);
  EXPECT_EQ(f[Metric::kD2][Region::kAll].pixels, 3);
  EXPECT_EQ(f[Metric::kD2][Region::kAll].outliers, 1);
  EXPECT_EQ(f[Metric::kFl][Region::kAll].pixels, 4);
  EXPECT_EQ(f[Metric::kFl][Region::kAll].outliers, 1);
  EXPECT_EQ(f[Metric::kSF][Region::kAll].pixels, 3);
  EXPECT_EQ(f[Metric::kSF][Region::kAll].outliers, 2);
  // SF-EPE: px0 0, px1 sqrt(16) = 4, px3 sqrt(3^2 + 4^2 + 1^2) = sqrt(26)
  EXPECT_NEAR(f[Metric::kSF][Region::kAll].Epe(), (0 + 4 + std::sqrt(26.0)) / 3, 1e-9);
}

TEST(CountFrameErrorsTest, SizeAndTypeMismatchesAreErrors) {
  const cv::Mat a = Row({1, 2, 3}), b = Row({1, 2});
  Result<FrameCounts> r = CountFrameErrors(DispOnly(b), DispOnly(b), DispOnly(a), cv::Mat());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("estimate d0 is 2x1"), std::string::npos) << r.message();
  EXPECT_NE(r.message().find("3x1"), std::string::npos) << r.message();

  cv::Mat wrong_type(1, 3, CV_64FC1, cv::Scalar(1));
  r = CountFrameErrors(DispOnly(wrong_type), DispOnly(wrong_type), DispOnly(a), cv::Mat());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("CV_32FC1"), std::string::npos) << r.message();

  r = CountFrameErrors(DispOnly(a), DispOnly(a), DispOnly(a),
                       cv::Mat(2, 3, CV_8UC1, cv::Scalar(0)));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("object map"), std::string::npos) << r.message();

  SceneFlow half;
  half.u = a;  // v missing
  r = CountFrameErrors(half, half, half, cv::Mat());
  EXPECT_FALSE(r.ok());
}

// ---- evaluator: interpolation, summation over frames, writers ----------------------------------

TEST(SceneFlowEvaluatorTest, CountsAreSummedOverFramesBeforeDividing) {
  SceneFlowEvaluator ev(EvaluationOptions{false, kKittiOutlierRule});
  GroundTruth g1, g2;
  g1.occ = DispOnly(Row({10, 10}));
  g2.occ = DispOnly(Row({10, 10, 10, 10, 10, 10, 10, 10}));
  ASSERT_TRUE(ev.AddFrame("000000", DispOnly(Row({10, 20})), g1).ok());  // 1 / 2 outliers
  ASSERT_TRUE(
      ev.AddFrame("000001", DispOnly(Row({10, 10, 10, 10, 10, 10, 10, 10})), g2).ok());  // 0 / 8
  const EvaluationReport rep = ev.Report();
  ASSERT_EQ(rep.frames.size(), 2u);
  EXPECT_DOUBLE_EQ(rep.occ[Metric::kD1][Region::kAll].OutlierPercent(), 10.0);  // not (50 + 0) / 2
  EXPECT_EQ(rep.occ[Metric::kD1].frames, 2);
  EXPECT_FALSE(rep.noc.has_value());
}

TEST(SceneFlowEvaluatorTest, BackgroundInterpolationOnScoresFilledPixelsAndKeepsDensity) {
  // GT 20 everywhere; estimate valid at both ends only: [20, N, N, 30].
  // With interpolation the gap gets min(20, 30) = 20 -> only px3 is an outlier (10 px, 50 %).
  // Without it the two missing pixels are outliers as well.
  GroundTruth g;
  g.occ = DispOnly(Row({20, 20, 20, 20}));
  const SceneFlow est = DispOnly(Row({20, N, N, 30}));
  SceneFlowEvaluator on(EvaluationOptions{true, kKittiOutlierRule});
  SceneFlowEvaluator off(EvaluationOptions{false, kKittiOutlierRule});
  ASSERT_TRUE(on.AddFrame("a", est, g).ok());
  ASSERT_TRUE(off.AddFrame("a", est, g).ok());
  const ErrorCounts c_on = on.Report().occ[Metric::kD1][Region::kAll];
  const ErrorCounts c_off = off.Report().occ[Metric::kD1][Region::kAll];
  EXPECT_EQ(c_on.outliers, 1);
  EXPECT_EQ(c_off.outliers, 3);
  EXPECT_DOUBLE_EQ(c_on.DensityPercent(), 50.0);
  EXPECT_DOUBLE_EQ(c_off.DensityPercent(), 50.0);
  EXPECT_EQ(c_on.outliers_est, 1);
  EXPECT_EQ(c_on.epe_pixels, 4);
  EXPECT_EQ(c_off.epe_pixels, 2);
}

TEST(SceneFlowEvaluatorTest, NocAndJsonCsvTable) {
  GroundTruth g;
  g.occ = SceneFlow::Create(1, 4, 10.0f);
  g.occ.u = Row({0, 0, 0, 0});
  g.occ.v = Row({0, 0, 0, 0});
  g.noc = g.occ.Clone();
  g.noc->d0.at<float>(0, 3) = N;  // px3 occluded
  g.obj_map = cv::Mat(1, 4, CV_8UC1, cv::Scalar(0));
  g.obj_map.at<uint8_t>(0, 0) = 1;
  SceneFlow est = g.occ.Clone();
  est.d0.at<float>(0, 3) = 20;  // D1 outlier only in occ
  est.u.at<float>(0, 0) = 4;    // Fl outlier, foreground pixel
  SceneFlowEvaluator ev;
  ASSERT_TRUE(ev.AddFrame("000007", est, g).ok());
  const EvaluationReport rep = ev.Report();
  ASSERT_TRUE(rep.noc.has_value());
  EXPECT_DOUBLE_EQ(rep.occ[Metric::kD1][Region::kAll].OutlierPercent(), 25.0);
  EXPECT_DOUBLE_EQ((*rep.noc)[Metric::kD1][Region::kAll].OutlierPercent(), 0.0);
  EXPECT_DOUBLE_EQ(rep.occ[Metric::kFl][Region::kForeground].OutlierPercent(), 100.0);
  EXPECT_DOUBLE_EQ(rep.occ[Metric::kFl][Region::kBackground].OutlierPercent(), 0.0);
  EXPECT_DOUBLE_EQ(rep.occ[Metric::kSF][Region::kAll].OutlierPercent(), 50.0);  // px0 and px3
  EXPECT_DOUBLE_EQ((*rep.noc)[Metric::kSF][Region::kAll].OutlierPercent(), 100.0 / 3.0);

  const nlohmann::json j = nlohmann::json::parse(ToJson(rep));
  EXPECT_DOUBLE_EQ(j["D1"].get<double>(), 25.0);
  EXPECT_DOUBLE_EQ(j["Fl"].get<double>(), 25.0);
  EXPECT_DOUBLE_EQ(j["SF"].get<double>(), 50.0);
  EXPECT_DOUBLE_EQ(j["D2"].get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(j["Fl_EPE"].get<double>(), 1.0);                 // 4 px at one of four pixels
  EXPECT_DOUBLE_EQ(j["SF_EPE"].get<double>(), (4.0 + 10.0) / 4.0);  // px0 4, px3 10
  EXPECT_EQ(j["num_frames"].get<int>(), 1);
  ASSERT_EQ(j["frames"].size(), 1u);
  EXPECT_EQ(j["frames"][0]["id"].get<std::string>(), "000007");
  EXPECT_DOUBLE_EQ(j["frames"][0]["D1"].get<double>(), 25.0);
  EXPECT_EQ(j["noc"]["D1"]["all"]["pixels"].get<int>(), 3);
  EXPECT_EQ(j["occ"]["Fl"]["fg"]["outliers"].get<int>(), 1);

  const std::string csv = ToCsv(rep);
  EXPECT_EQ(csv.rfind("frame,gt,metric,region,outliers,pixels,outlier_percent,", 0), 0u);
  EXPECT_NE(csv.find("000007,occ,D1,all,1,4,25,"), std::string::npos) << csv;
  EXPECT_NE(csv.find("total,noc,SF,all,1,3,33.3333,"), std::string::npos) << csv;

  const std::string table = FormatKittiTable(rep);
  EXPECT_NE(table.find("D1"), std::string::npos);
  EXPECT_NE(table.find("25.00"), std::string::npos) << table;
}

TEST(SceneFlowEvaluatorTest, MissingEstimatePlanesAreNotReported) {
  GroundTruth g;
  g.occ = SceneFlow::Create(1, 2, 10.0f);
  SceneFlow est;
  est.d0 = Row({10, 10});
  est.u = Row({10, 10});
  est.v = Row({10, 10});
  SceneFlowEvaluator ev;
  ASSERT_TRUE(ev.AddFrame("x", est, g).ok());
  const nlohmann::json j = nlohmann::json::parse(ToJson(ev.Report()));
  EXPECT_TRUE(j.contains("D1"));
  EXPECT_TRUE(j.contains("Fl"));
  EXPECT_FALSE(j.contains("D2"));
  EXPECT_FALSE(j.contains("SF"));
  EXPECT_FALSE(j.contains("SF_EPE"));
}

TEST(SceneFlowEvaluatorTest, ErrorNamesFrameAndAddsNothing) {
  GroundTruth g;
  g.occ = DispOnly(Row({1, 2, 3}));
  SceneFlowEvaluator ev;
  const Status s = ev.AddFrame("000042", DispOnly(Row({1, 2})), g);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("frame 000042"), std::string::npos) << s.message();
  EXPECT_EQ(ev.num_frames(), 0);
}

// ---- sparse metrics at LiDAR points -----------------------------------------------------------

TEST(CountSparseErrorsTest, ThreeDMotionErrorsHandComputed) {
  // Camera: fx = fy = 100, cx = cy = 0, B = 1 m -> Z = 100 / d, X = x Z / 100, Y = y Z / 100.
  const CameraIntrinsics cam{100, 100, 0, 0, 1.0};
  const int H = 2, W = 4;
  SceneFlow gt = SceneFlow::Create(H, W, 0.0f);
  gt.d0.setTo(10.0f);
  gt.d1.setTo(20.0f);  // Z 10 -> 5 with zero flow
  SceneFlow est = gt.Clone();
  // Points all at row 1: columns 0..3; the GT motion at (c, 1): (c*(5-10)/100, (5-10)/100, -5).
  est.d1.at<float>(1, 0) = 19.0f;  // Z 100/19
  est.d1.at<float>(1, 1) = 18.0f;  // Z 100/18
  est.d1.at<float>(1, 2) = 18.5f;  // Z 100/18.5
  est.d0.at<float>(1, 3) = N;      // missing estimate: SF-3D outlier, not in EPE
  SparseDepth pts;
  pts.width = W;
  pts.height = H;
  for (int c = 0; c < 4; ++c) pts.points.push_back({float(c), 1.0f, 10.0f});
  pts.points.push_back({7.0f, 1.0f, 10.0f});  // outside
  Result<SparseCounts> r = CountSparseErrors(est, est, gt, pts, cam);
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_EQ(r->points, 5);
  EXPECT_EQ(r->points_outside, 1);
  // 3D error at (c, 1) with estimated Z1: the motion difference is (c, 1, 100) * (Z1 - 5) / 100.
  auto err = [](int c, double z1) {
    return std::fabs(z1 - 5.0) * std::sqrt(c * c + 1.0 + 1e4) / 100.0;
  };
  auto gt_norm = [](int c) { return 5.0 * std::sqrt(c * c + 1.0 + 1e4) / 100.0; };
  const double e0 = err(0, 100.0 / 19), e1 = err(1, 100.0 / 18), e2 = err(2, 100.0 / 18.5);
  ASSERT_LT(e0, 0.3);  // 0.263 m: not an outlier
  ASSERT_GT(e1, 0.3);
  ASSERT_GT(e1 / gt_norm(1), 0.10);  // 0.556 m, 11 %: outlier
  ASSERT_GT(e2, 0.3);
  ASSERT_LT(e2 / gt_norm(2), 0.10);  // 0.405 m, 8.1 %: not an outlier
  EXPECT_EQ(r->sf3d.pixels, 4);
  EXPECT_EQ(r->sf3d.outliers, 2);  // px1 and the missing px3
  EXPECT_EQ(r->sf3d.epe_pixels, 3);
  EXPECT_NEAR(r->sf3d.Epe(), (e0 + e1 + e2) / 3, 1e-6);
  // pixel metrics: D2 errors 1, 2, 1.5 px: no outliers; D1 missing at px3 -> 1 outlier of 4.
  EXPECT_EQ((*r)[Metric::kD2].outliers, 0);
  EXPECT_EQ((*r)[Metric::kD1].outliers, 1);
  EXPECT_EQ((*r)[Metric::kSF].outliers, 1);
  EXPECT_NEAR((*r)[Metric::kSF].Epe(), (1 + 2 + 1.5) / 3, 1e-6);

  const nlohmann::json j = nlohmann::json::parse(SparseToJson(*r));
  EXPECT_DOUBLE_EQ(j["SF_3D"].get<double>(), 50.0);
  EXPECT_EQ(j["evaluated_points"].get<int>(), 4);
}

TEST(CountSparseErrorsTest, DepthRangeOfThe3dMetric) {
  // fx = 100, B = 1 m: Z = 100 / d. max_depth 80 m <=> d >= 1.25 px.
  const CameraIntrinsics cam{100, 100, 0, 0, 1.0};
  SceneFlow gt = SceneFlow::Create(1, 3, 0.0f);
  gt.d0.setTo(2.0f);  // Z 50 m
  gt.d1.setTo(2.0f);
  gt.d0.at<float>(0, 2) = 1.0f;  // Z 100 m: beyond the range, not evaluated in 3D
  gt.d1.at<float>(0, 2) = 1.0f;
  SceneFlow est = gt.Clone();
  est.d1.at<float>(0, 1) = 1.0f;  // estimate at 100 m at t+1: counts as invalid
  SparseDepth pts;
  pts.width = 3;
  pts.height = 1;
  for (int c = 0; c < 3; ++c) pts.points.push_back({float(c), 0.0f, 2.0f});
  Result<SparseCounts> r = CountSparseErrors(est, est, gt, pts, cam);
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_EQ(r->sf3d.pixels, 2);
  EXPECT_EQ(r->sf3d.outliers, 1);
  EXPECT_EQ(r->sf3d.epe_pixels, 1);
  EXPECT_NEAR(r->sf3d.Epe(), 0.0, 1e-9);
  // A wider range takes every point, and the far estimate is scored: at pixel (1, 0) its
  // t+1 point is at Z 100 instead of 50 m, X 1 instead of 0.5 m.
  r = CountSparseErrors(est, est, gt, pts, cam, kKittiOutlierRule, kSceneFlow3dOutlierRule, 200.0);
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_EQ(r->sf3d.pixels, 3);
  EXPECT_EQ(r->sf3d.epe_pixels, 3);
  EXPECT_NEAR(r->sf3d.Epe(), std::hypot(50.0, 0.5) / 3, 1e-6);
  EXPECT_FALSE(
      CountSparseErrors(est, est, gt, pts, cam, kKittiOutlierRule, kSceneFlow3dOutlierRule, 0.0)
          .ok());
}

TEST(CountSparseErrorsTest, BadInputsAreErrors) {
  SceneFlow gt = SceneFlow::Create(2, 2, 1.0f);
  SparseDepth pts;
  pts.width = 3;
  pts.height = 2;
  EXPECT_FALSE(CountSparseErrors(gt, gt, gt, pts, {100, 100, 0, 0, 1}).ok());  // size
  pts.width = 2;
  EXPECT_FALSE(CountSparseErrors(gt, gt, gt, pts, {100, 100, 0, 0, 0}).ok());  // baseline 0
  EXPECT_TRUE(CountSparseErrors(gt, gt, gt, pts, {100, 100, 0, 0, 1}).ok());
  SceneFlow no_d1 = gt.Clone();
  no_d1.d1 = cv::Mat();
  EXPECT_FALSE(CountSparseErrors(no_d1, no_d1, gt, pts, {100, 100, 0, 0, 1}).ok());
}

TEST(CountLidarAgreementTest, KittiRuleAgainstEachPointsOwnDisparity) {
  // A 2x4 estimate of 20 px; points chosen on both sides of the 3 px and 5 % thresholds.
  cv::Mat d(2, 4, CV_32FC1, cv::Scalar(20.0f));
  d.at<float>(1, 3) = N;  // no estimate at this point's pixel: disagrees
  SparseDepth pts;
  pts.width = 4;
  pts.height = 2;
  pts.points = {{0.2f, 0.0f, 23.5f},   // 3.5 px, 15 %: disagrees
                {1.0f, 0.4f, 22.5f},   // 2.5 px: agrees
                {2.0f, 0.0f, 100.0f},  // 80 px: disagrees
                {3.0f, 0.0f, 80.0f},   // pixel (3, 0): 60 px, disagrees
                {2.6f, 1.0f, 10.0f},   // rounds to (3, 1), the NaN: disagrees
                {0.0f, 1.0f, 17.0f},   // 3 px exactly: agrees
                {-0.6f, 0.0f, 20.0f},  // outside (rounds to -1): not counted
                {1.0f, 1.0f, 0.0f},    // no disparity: not counted
                {1.0f, 1.0f, std::numeric_limits<float>::quiet_NaN()}};
  auto a = CountLidarAgreement(d, pts);
  ASSERT_TRUE(a.ok()) << a.message();
  EXPECT_EQ(a->points, 6);
  EXPECT_EQ(a->disagreeing, 4);
  EXPECT_DOUBLE_EQ(a->Percent(), 100.0 * 4 / 6);
  // With a relative threshold of 100 % only the missing estimate disagrees.
  auto loose = CountLidarAgreement(d, pts, OutlierRule{3.0, 1.0});
  ASSERT_TRUE(loose.ok());
  EXPECT_EQ(loose->disagreeing, 1);
  EXPECT_TRUE(std::isnan(LidarAgreement{}.Percent()));
}

TEST(CountLidarAgreementTest, BadInputsAreErrors) {
  SparseDepth pts;
  pts.width = 3;
  pts.height = 2;
  const auto size = CountLidarAgreement(cv::Mat(2, 2, CV_32FC1, cv::Scalar(1.0f)), pts);
  ASSERT_FALSE(size.ok());
  EXPECT_NE(size.message().find("3x2"), std::string::npos) << size.message();
  EXPECT_FALSE(CountLidarAgreement(cv::Mat(2, 3, CV_8UC1, cv::Scalar(1)), pts).ok());
  EXPECT_FALSE(
      CountLidarAgreement(cv::Mat(2, 3, CV_32FC1, cv::Scalar(1.0f)), pts, {-1.0, 0.05}).ok());
}

}  // namespace
}  // namespace dlf
