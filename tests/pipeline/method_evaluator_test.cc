// MethodEvaluator: dense and sparse metrics per method, the Markdown tables and the JSON.
#include <dlf/pipeline/method_evaluator.h>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>

#include "pipeline/scene_fixture.h"

namespace dlf::pipeline {
namespace {

using testing::MakeResult;
using testing::TruthGt;

TEST(MethodEvaluatorTest, TablesMatchHandCounts) {
  const int h = 24, w = 40;
  const FrameInput in = testing::MakeScene(h, w, 60);
  const FrameResult r = MakeResult(in);
  MethodEvaluator ev({Method::kConventional, Method::kNetwork});
  const GroundTruth gt = TruthGt(h, w);
  for (const char* id : {"a", "b"})
    for (const MethodEstimate& e : r.estimates) {
      ASSERT_TRUE(ev.Add(e.method, id, e.flow, gt, in.lidar0, in.camera).ok());
      ev.AddTime(e.method, e.seconds);
    }
  EXPECT_FALSE(
      ev.Add(Method::kNetworkRefined, "a", r.estimates[0].flow, gt, in.lidar0, in.camera).ok());
  EXPECT_DOUBLE_EQ(ev.Report(Method::kNetwork).occ[Metric::kD1][Region::kAll].OutlierPercent(),
                   50.0);
  EXPECT_DOUBLE_EQ(ev.MeanSeconds(Method::kNetwork), 0.25);
  const std::string t = ev.DenseTable();
  EXPECT_NE(t.find("| conventional | 0.00 | 0.00 | 0.00 | 0.00 | 0.000 | 0.50 |"),
            std::string::npos)
      << t;
  // network: D1 50 %, SF 50 %, SF-EPE = mean 4D error = 10 px on half the pixels = 5 px.
  EXPECT_NE(t.find("| network | 50.00 | 0.00 | 0.00 | 50.00 | 5.000 | 0.25 |"), std::string::npos)
      << t;
  // Sparse: the 3D motion is exact for conventional; for network the points in the left half
  // have a wrong d0 (and so a wrong P0).
  const SparseCounts& sc = ev.Sparse(Method::kConventional);
  EXPECT_EQ(sc.sf3d.pixels, 120);
  EXPECT_NEAR(sc.sf3d.Epe(), 0.0, 1e-5);
  const std::string st = ev.SparseTable();
  EXPECT_NE(st.find("| conventional | 0.000 | 0.00 | 0.000 | 0.00 | 120 |"), std::string::npos)
      << st;
  const auto j = nlohmann::json::parse(ev.ToJsonText());
  EXPECT_DOUBLE_EQ(j["network"]["dense"]["D1"].get<double>(), 50.0);
  EXPECT_DOUBLE_EQ(j["network"]["seconds"].get<double>(), 0.25);
  EXPECT_EQ(FormatNumber(std::nan(""), 2), "-");
  EXPECT_EQ(FormatNumber(1.005, 1), "1.0");
}

TEST(MethodEvaluatorTest, ScoresTheEstimateAsItsPngsStoreIt) {
  // A flow of 0.3 / 64 px is stored as 0 in the KITTI flow PNG (1/64 px steps, truncating):
  // against a ground truth of exactly 0 its EPE is 0, not 0.3 / 64.
  const int h = 24, w = 40;
  const FrameInput in = testing::MakeScene(h, w, 0);
  GroundTruth gt = TruthGt(h, w);
  SceneFlow est = gt.occ.Clone();
  gt.occ.u.setTo(0.0f);
  est.u.setTo(0.3f / 64);
  MethodEvaluator ev({Method::kNetwork});
  ASSERT_TRUE(ev.Add(Method::kNetwork, "a", est, gt, in.lidar0, in.camera).ok());
  EXPECT_DOUBLE_EQ(ev.Report(Method::kNetwork).occ[Metric::kFl][Region::kAll].Epe(), 0.0);
}

}  // namespace
}  // namespace dlf::pipeline
