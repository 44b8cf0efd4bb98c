// Runs build/bin/dlf-eval on generated KITTI-layout folders and checks the numbers it reports
// against counts worked out by hand for the placed errors.
#include <dlf/core/kitti_png.h>
#include <dlf/core/types.h>

#include "common/test_util.h"

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace dlf {
namespace {

namespace fs = std::filesystem;

std::string Binary() { return testing::BinDir() + "/dlf-eval"; }

using testing::ReadText;
using EvalRun = testing::ToolRun;

EvalRun RunEval(const std::string& args, const std::string& dir) {
  return testing::RunTool("dlf-eval", args, dir);
}

void Mk(const std::string& d) { fs::create_directories(d); }

constexpr int W = 20, H = 10;

// Frame A ground truth: d0 = 30 except column 0 (invalid, 190 valid), d1 = 28 everywhere (200),
// flow (10, 0) except row 0 (invalid, 180 valid); obj_map: columns >= 10 foreground.
// Frame B: everything valid (200 pixels each).
struct Gt {
  cv::Mat d0, d1, u, v, obj;
};

Gt FrameGt(bool frame_a) {
  Gt g;
  g.d0 = cv::Mat(H, W, CV_32FC1, cv::Scalar(30));
  g.d1 = cv::Mat(H, W, CV_32FC1, cv::Scalar(28));
  g.u = cv::Mat(H, W, CV_32FC1, cv::Scalar(10));
  g.v = cv::Mat(H, W, CV_32FC1, cv::Scalar(0));
  g.obj = cv::Mat(H, W, CV_8UC1, cv::Scalar(0));
  g.obj(cv::Rect(10, 0, 10, H)).setTo(1);
  if (frame_a) {
    g.d0.col(0).setTo(kInvalid);
    g.u.row(0).setTo(kInvalid);
    g.v.row(0).setTo(kInvalid);
  }
  return g;
}

void WriteGt(const std::string& root, const std::string& id, const Gt& g) {
  for (const char* s : {"disp_occ_0", "disp_occ_1", "flow_occ", "obj_map"}) Mk(root + "/" + s);
  ASSERT_TRUE(WriteKittiDisparity(root + "/disp_occ_0/" + id + "_10.png", g.d0).ok());
  ASSERT_TRUE(WriteKittiDisparity(root + "/disp_occ_1/" + id + "_10.png", g.d1).ok());
  ASSERT_TRUE(WriteKittiFlow(root + "/flow_occ/" + id + "_10.png", g.u, g.v).ok());
  ASSERT_TRUE(WriteRgbImage(root + "/obj_map/" + id + "_10.png", g.obj).ok());
}

// Estimate = ground truth with the invalid pixels filled (so it is dense).
Gt DenseEstimate(const Gt& g) {
  Gt e;
  e.d0 = cv::Mat(H, W, CV_32FC1, cv::Scalar(30));
  e.d1 = g.d1.clone();
  e.u = cv::Mat(H, W, CV_32FC1, cv::Scalar(10));
  e.v = cv::Mat(H, W, CV_32FC1, cv::Scalar(0));
  return e;
}

void WriteEst(const std::string& root, const std::string& id, const Gt& e, bool d0 = true,
              bool d1 = true, bool fl = true) {
  if (d0) {
    Mk(root + "/disp_0");
    ASSERT_TRUE(WriteKittiDisparity(root + "/disp_0/" + id + "_10.png", e.d0).ok());
  }
  if (d1) {
    Mk(root + "/disp_1");
    ASSERT_TRUE(WriteKittiDisparity(root + "/disp_1/" + id + "_10.png", e.d1).ok());
  }
  if (fl) {
    Mk(root + "/flow");
    ASSERT_TRUE(WriteKittiFlow(root + "/flow/" + id + "_10.png", e.u, e.v).ok());
  }
}

class DlfEvalTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(fs::exists(Binary())) << "dlf-eval not built next to the test: " << Binary();
    dir_ = testing::MakeTempDir("dlf_eval");
    gt_ = dir_ + "/gt";
    est_ = dir_ + "/est";
    WriteGt(gt_, "000000", FrameGt(true));
    WriteGt(gt_, "000001", FrameGt(false));
  }
  std::string dir_, gt_, est_;
};

TEST_F(DlfEvalTest, EstimateEqualToGroundTruthHasNoOutliers) {
  WriteEst(est_, "000000", DenseEstimate(FrameGt(true)));
  WriteEst(est_, "000001", DenseEstimate(FrameGt(false)));
  const EvalRun r = RunEval(
      "--gt " + gt_ + " --est " + est_ + " --json " + dir_ + "/m.json --csv " + dir_ + "/m.csv",
      dir_);
  ASSERT_EQ(r.rc, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(ReadText(dir_ + "/m.json"));
  for (const char* k : {"D1", "D2", "Fl", "SF", "SF_EPE", "Fl_EPE"}) {
    ASSERT_TRUE(j.contains(k)) << k;
    EXPECT_DOUBLE_EQ(j[k].get<double>(), 0.0) << k;
  }
  EXPECT_EQ(j["num_frames"].get<int>(), 2);
  EXPECT_EQ(j["frames"].size(), 2u);
  EXPECT_EQ(j["occ"]["D1"]["all"]["pixels"].get<int>(), 390);
  EXPECT_EQ(j["occ"]["SF"]["all"]["pixels"].get<int>(), 171 + 200);
  EXPECT_NE(r.out.find("D1"), std::string::npos) << r.out;
  EXPECT_EQ(ReadText(dir_ + "/m.csv").rfind("frame,gt,metric,region,", 0), 0u);
}

TEST_F(DlfEvalTest, HandPlacedErrorsGiveExactPercentages) {
  Gt a = DenseEstimate(FrameGt(true));
  a.d0.at<float>(5, 5) += 4;     // D1 outlier (4 px, 13 %)
  a.d0.at<float>(5, 6) += 4;     // D1 outlier
  a.d0.at<float>(5, 7) += 4;     // D1 outlier
  a.d0.at<float>(0, 3) += 4;     // D1 outlier; row 0 has no flow GT -> not in SF
  a.d0.at<float>(4, 0) += 4;     // column 0 has no d0 GT -> not counted
  a.d1.at<float>(2, 2) += 3;     // exactly 3 px: not an outlier
  a.d1.at<float>(3, 3) += 3.5f;  // D2 outlier (12.5 %)
  a.v.at<float>(5, 5) = 4;       // Fl outlier (4 px on |10|: 40 %)
  a.v.at<float>(7, 17) = 4;      // Fl outlier, foreground
  a.u.at<float>(8, 8) = 13;      // exactly 3 px: not an outlier
  WriteEst(est_, "000000", a);
  WriteEst(est_, "000001", DenseEstimate(FrameGt(false)));
  const EvalRun r = RunEval("--gt " + gt_ + " --est " + est_ + " --json " + dir_ + "/m.json", dir_);
  ASSERT_EQ(r.rc, 0) << r.err;
  std::printf("%s", r.out.c_str());
  const nlohmann::json j = nlohmann::json::parse(ReadText(dir_ + "/m.json"));
  EXPECT_DOUBLE_EQ(j["D1"].get<double>(), 100.0 * 4 / 390);
  EXPECT_DOUBLE_EQ(j["D2"].get<double>(), 100.0 * 1 / 400);
  EXPECT_DOUBLE_EQ(j["Fl"].get<double>(), 100.0 * 2 / 380);
  // SF outliers in frame A: (5,5), (5,6), (5,7), (3,3), (7,17) of 171 pixels; frame B none of 200.
  EXPECT_DOUBLE_EQ(j["SF"].get<double>(), 100.0 * 5 / 371);
  // per frame
  EXPECT_DOUBLE_EQ(j["frames"][0]["D1"].get<double>(), 100.0 * 4 / 190);
  EXPECT_DOUBLE_EQ(j["frames"][1]["D1"].get<double>(), 0.0);
  // regions: all D1 outliers are in the background (columns < 10); one Fl outlier in each
  EXPECT_EQ(j["occ"]["D1"]["fg"]["outliers"].get<int>(), 0);
  EXPECT_EQ(j["occ"]["D1"]["bg"]["outliers"].get<int>(), 4);
  EXPECT_EQ(j["occ"]["Fl"]["fg"]["outliers"].get<int>(), 1);
  EXPECT_EQ(j["occ"]["Fl"]["bg"]["pixels"].get<int>(), 90 + 100);
  // Fl-EPE: 4 + 4 + 3 px over 380 pixels
  EXPECT_NEAR(j["Fl_EPE"].get<double>(), 11.0 / 380, 1e-12);
}

TEST_F(DlfEvalTest, MissingDisp1FolderReportsNoD2AndNoSF) {
  WriteEst(est_, "000000", DenseEstimate(FrameGt(true)), true, false, true);
  WriteEst(est_, "000001", DenseEstimate(FrameGt(false)), true, false, true);
  const EvalRun r = RunEval("--gt " + gt_ + " --est " + est_ + " --json " + dir_ + "/m.json", dir_);
  ASSERT_EQ(r.rc, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(ReadText(dir_ + "/m.json"));
  EXPECT_TRUE(j.contains("D1"));
  EXPECT_TRUE(j.contains("Fl"));
  EXPECT_FALSE(j.contains("D2"));
  EXPECT_FALSE(j.contains("SF"));
  EXPECT_FALSE(j.contains("SF_EPE"));
  EXPECT_NE(r.out.find("D2     |   (not evaluated)"), std::string::npos) << r.out;
}

TEST_F(DlfEvalTest, SizeMismatchIsAnErrorNamingTheFile) {
  WriteEst(est_, "000000", DenseEstimate(FrameGt(true)));
  WriteEst(est_, "000001", DenseEstimate(FrameGt(false)));
  const cv::Mat small(H, W - 1, CV_32FC1, cv::Scalar(1));
  ASSERT_TRUE(WriteKittiFlow(est_ + "/flow/000001_10.png", small, small).ok());
  const EvalRun r = RunEval("--gt " + gt_ + " --est " + est_ + " --json " + dir_ + "/m.json", dir_);
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.err.find("flow/000001_10.png"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("19x10"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir_ + "/m.json"));  // no partial output
}

TEST_F(DlfEvalTest, MissingOrCorruptEstimateFileIsAnError) {
  WriteEst(est_, "000000", DenseEstimate(FrameGt(true)));  // frame 000001 missing in disp_0, ...
  EvalRun r = RunEval("--gt " + gt_ + " --est " + est_, dir_);
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.err.find("000001_10.png"), std::string::npos) << r.err;
  // --frames restricts the evaluation to the frame that exists
  r = RunEval("--gt " + gt_ + " --est " + est_ + " --frames 000000", dir_);
  EXPECT_EQ(r.rc, 0) << r.err;
  // a truncated PNG
  WriteEst(est_, "000001", DenseEstimate(FrameGt(false)));
  const std::string p = est_ + "/disp_1/000001_10.png";
  const std::string bytes = ReadText(p);
  std::ofstream(p, std::ios::binary | std::ios::trunc) << bytes.substr(0, bytes.size() / 2);
  r = RunEval("--gt " + gt_ + " --est " + est_, dir_);
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.err.find("disp_1/000001_10.png"), std::string::npos) << r.err;
  // unknown frame, missing folders
  EXPECT_NE(RunEval("--gt " + gt_ + " --est " + est_ + " --frames 999999", dir_).rc, 0);
  EXPECT_NE(RunEval("--gt " + dir_ + "/nope --est " + est_, dir_).rc, 0);
  EXPECT_NE(RunEval("--gt " + gt_ + " --est " + dir_ + "/empty_nope", dir_).rc, 0);
}

// Real KITTI ground truth (frame 000046, 55068 valid pixels, about 4.87 ... 65.74 px).
TEST(DlfEvalRealTest, KittiDisparityWithPerturbedPixels) {
  DLF_REQUIRE_SHARED_DATA("kitti-2015-disparity");
  const std::string dir = testing::MakeTempDir("dlf_eval_real");
  Mk(dir + "/gt/disp_occ_0");
  Mk(dir + "/est/disp_0");
  fs::copy_file(shared_dir + "/kitti-2015-disparity/disp_occ_0_000046_10.png",
                dir + "/gt/disp_occ_0/000046_10.png");
  Result<cv::Mat> gt = ReadKittiDisparity(dir + "/gt/disp_occ_0/000046_10.png");
  ASSERT_TRUE(gt.ok()) << gt.message();
  // Estimate: GT + 4 px where (row + col) % 7 == 0 (4 px is > 5 % of every d < 80: all outliers);
  // GT + 3.25 px where (row + col) % 7 == 1 (an outlier only where d < 65); GT + 3 px where
  // (row + col) % 7 == 2 (never); the GT elsewhere; invalid where the GT is invalid.
  cv::Mat est = gt->clone();
  int valid = 0, plus4 = 0, plus325_out = 0, plus325_in = 0;
  for (int r = 0; r < est.rows; ++r)
    for (int c = 0; c < est.cols; ++c) {
      const float d = gt->at<float>(r, c);
      if (!(d == d)) continue;
      ++valid;
      const int k = (r + c) % 7;
      if (k == 0) {
        est.at<float>(r, c) = d + 4.0f;
        ++plus4;
      } else if (k == 1) {
        est.at<float>(r, c) = d + 3.25f;
        (3.25 / d > 0.05 ? plus325_out : plus325_in)++;
      } else if (k == 2) {
        est.at<float>(r, c) = d + 3.0f;
      }
    }
  ASSERT_EQ(valid, 55068);
  ASSERT_TRUE(WriteKittiDisparity(dir + "/est/disp_0/000046_10.png", est).ok());
  const EvalRun r =
      RunEval("--gt " + dir + "/gt --est " + dir + "/est --json " + dir + "/m.json", dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  std::printf("%s+4 px: %d pixels, +3.25 px: %d outliers (d < 65) and %d not (d >= 65)\n",
              r.out.c_str(), plus4, plus325_out, plus325_in);
  const nlohmann::json j = nlohmann::json::parse(ReadText(dir + "/m.json"));
  EXPECT_DOUBLE_EQ(j["D1"].get<double>(), 100.0 * (plus4 + plus325_out) / 55068);
  EXPECT_EQ(j["occ"]["D1"]["all"]["outliers"].get<int>(), plus4 + plus325_out);
  EXPECT_FALSE(j.contains("Fl"));
  EXPECT_FALSE(j.contains("D2"));
}

}  // namespace
}  // namespace dlf
