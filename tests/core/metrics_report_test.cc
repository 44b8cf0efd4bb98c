// The reporting of the KITTI metrics (metrics_report.h) on hand-made frames: the JSON objects
// the pipeline builds summaries from agree with the JSON texts written to files and with the
// hand-computed numbers.
#include <dlf/core/metrics_report.h>

#include <gtest/gtest.h>

#include <cmath>
#include <string>

namespace dlf {
namespace {

// One row of 4 pixels: ground truth d0 = d1 = 10, flow 0; the estimate has a D1 outlier at
// pixel 3 (d0 20: 10 px and 100 %) and a flow outlier at pixel 0 (u = 4 px).
EvaluationReport HandMadeReport() {
  GroundTruth g;
  g.occ = SceneFlow::Create(1, 4, 10.0f);
  g.occ.u.setTo(0.0f);
  g.occ.v.setTo(0.0f);
  SceneFlow est = g.occ.Clone();
  est.d0.at<float>(0, 3) = 20;
  est.u.at<float>(0, 0) = 4;
  SceneFlowEvaluator ev;
  EXPECT_TRUE(ev.AddFrame("000001", est, g).ok());
  return ev.Report();
}

TEST(MetricsReportTest, HeadlineAndReportJsonAgreeWithTheText) {
  const EvaluationReport rep = HandMadeReport();
  const nlohmann::json head = HeadlineJson(rep.occ);
  EXPECT_DOUBLE_EQ(head["D1"].get<double>(), 25.0);
  EXPECT_DOUBLE_EQ(head["Fl"].get<double>(), 25.0);
  EXPECT_DOUBLE_EQ(head["SF"].get<double>(), 50.0);
  EXPECT_DOUBLE_EQ(head["D2"].get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(head["D1_EPE"].get<double>(), 2.5);  // 10 px at one of four pixels
  EXPECT_DOUBLE_EQ(head["SF_EPE"].get<double>(), 3.5);  // (4 + 10) / 4
  EXPECT_EQ(head.size(), 8u);                           // four metrics and their EPEs
  const nlohmann::json text = nlohmann::json::parse(ToJson(rep));
  EXPECT_EQ(ReportJson(rep), text);
  for (const auto& [k, v] : head.items()) EXPECT_EQ(text[k], v) << k;
}

TEST(MetricsReportTest, SparseJsonAgreesWithTheTextAndWritesNaNAsNull) {
  SparseCounts sc;
  sc.points = 7;
  sc.points_outside = 2;
  sc.metric[static_cast<int>(Metric::kD1)].pixels = 4;
  sc.metric[static_cast<int>(Metric::kD1)].outliers = 1;
  const nlohmann::json j = SparseJson(sc);
  EXPECT_EQ(j["points"].get<int>(), 7);
  EXPECT_EQ(j["points_outside"].get<int>(), 2);
  EXPECT_DOUBLE_EQ(j["D1"].get<double>(), 25.0);
  EXPECT_TRUE(j["SF_3D"].is_null());  // no point evaluated
  EXPECT_EQ(nlohmann::json::parse(SparseToJson(sc)), j);
}

}  // namespace
}  // namespace dlf
