// Frame outputs (layout, contents, completeness, roll-back on failure).
#include <dlf/pipeline/output.h>

#include <dlf/core/kitti_png.h>
#include <dlf/core/pfm.h>
#include <dlf/core/ply.h>
#include <dlf/core/visualization.h>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "common/test_util.h"
#include "pipeline/scene_fixture.h"

namespace dlf::pipeline {
namespace {

namespace fs = std::filesystem;

using testing::MakeResult;
using testing::TruthGt;

std::string Read(const std::string& p) {
  std::ifstream f(p);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

TEST(OutputTest, WritesTheLayoutAndTheSummary) {
  const int h = 24, w = 40;
  const FrameInput in = testing::MakeScene(h, w, 60);
  FrameResult r = MakeResult(in);
  r.estimates[1].lidar_agreement = {60, 15};  // the network's: a quarter of its points missed
  const GroundTruth gt = TruthGt(h, w);
  const std::string out = dlf::testing::MakeTempDir("output_layout") + "/out";
  ASSERT_TRUE(CheckOutputFolder(out).ok());
  const std::vector<Method> methods{Method::kConventional, Method::kNetwork};
  EXPECT_FALSE(FrameOutputsComplete(out, "000003", methods));
  auto text = WriteFrameOutputs(out, "000003", in, r, &gt, OutputOptions{},
                                R"({"model": "m.safetensors"})");
  ASSERT_TRUE(text.ok()) << text.message();
  EXPECT_TRUE(FrameOutputsComplete(out, "000003", methods));
  EXPECT_FALSE(FrameOutputsComplete(out, "000003", {Method::kNetworkRefined}));
  for (const char* m : {"conventional", "network"}) {
    const std::string d = out + "/" + m;
    for (const char* f :
         {"/vis/000003_flow.png", "/vis/000003_disp_0.png", "/vis/000003_disp_1.png",
          "/vis/000003_sf_error.png", "/pfm/000003_flow.pfm", "/ply/000003.ply"})
      EXPECT_TRUE(fs::is_regular_file(d + f)) << d + f;
  }
  EXPECT_TRUE(fs::is_regular_file(out + "/panel/000003.png"));
  // KITTI PNG and PFM contents.
  auto d0 = ReadKittiDisparity(out + "/network/disp_0/000003_10.png");
  ASSERT_TRUE(d0.ok());
  EXPECT_FLOAT_EQ(d0->at<float>(5, 3), 30.0f);
  EXPECT_FLOAT_EQ(d0->at<float>(5, w - 1), 20.0f);
  auto flow = ReadKittiFlow(out + "/conventional/flow/000003_10.png");
  ASSERT_TRUE(flow.ok());
  EXPECT_FLOAT_EQ(flow->u.at<float>(2, 2), 3.0f);
  auto pfm = ReadPfm(out + "/conventional/pfm/000003_flow.pfm");
  ASSERT_TRUE(pfm.ok());
  ASSERT_EQ(pfm->type(), CV_32FC3);
  EXPECT_EQ(pfm->at<cv::Vec3f>(1, 1), cv::Vec3f(3, 0, 0));
  auto pfm1 = ReadPfm(out + "/conventional/pfm/000003_disp_1.pfm");
  ASSERT_TRUE(pfm1.ok());
  EXPECT_FLOAT_EQ(pfm1->at<float>(0, 0), 21.0f);
  // PLY: every pixel, the analytic 3D point and motion, the colour of I0.
  auto ply = ReadPly(out + "/conventional/ply/000003.ply");
  ASSERT_TRUE(ply.ok()) << ply.message();
  ASSERT_EQ(ply->points.size(), size_t(h * w));
  EXPECT_TRUE(ply->has_motion);
  const PlyPoint& p = ply->points[0];  // pixel (0, 0)
  const Eigen::Vector3d p0 = in.camera.BackProject(0, 0, 20), p1 = in.camera.BackProject(3, 0, 21);
  EXPECT_NEAR(p.x, p0.x(), 1e-4);
  EXPECT_NEAR(p.z, p0.z(), 1e-4);
  EXPECT_NEAR(p.mz, (p1 - p0).z(), 1e-4);
  EXPECT_EQ(p.r, in.image0.at<cv::Vec3b>(0, 0)[0]);
  // Summary: extra keys, stage times, metrics (truth -> 0 %, half the d0 off by 10 px -> 50 %).
  const auto j = nlohmann::json::parse(Read(SummaryPath(out, "000003")));
  EXPECT_EQ(j.dump(2) + "\n", *text);
  EXPECT_EQ(j["model"], "m.safetensors");
  EXPECT_EQ(j["frame"], "000003");
  EXPECT_DOUBLE_EQ(j["stage_seconds"]["network"].get<double>(), 0.25);
  EXPECT_DOUBLE_EQ(j["methods"]["conventional"]["metrics"]["D1"].get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(j["methods"]["network"]["metrics"]["D1"].get<double>(), 50.0);
  EXPECT_DOUBLE_EQ(j["methods"]["network"]["metrics"]["SF"].get<double>(), 50.0);
  EXPECT_DOUBLE_EQ(j["methods"]["network"]["metrics"]["Fl"].get<double>(), 0.0);
  EXPECT_EQ(j["methods"]["network"]["metrics"]["sparse"]["points"].get<int>(), 60);
  const auto& agreement = j["methods"]["network"]["lidar_agreement"];
  EXPECT_EQ(agreement["points"].get<int>(), 60);
  EXPECT_EQ(agreement["disagreeing"].get<int>(), 15);
  EXPECT_DOUBLE_EQ(agreement["disagreeing_percent"].get<double>(), 25.0);
  EXPECT_TRUE(j["methods"]["conventional"]["lidar_agreement"]["disagreeing_percent"].is_null());
}

TEST(OutputTest, OptionsTurnFilesOff) {
  const FrameInput in = testing::MakeScene(16, 24, 20);
  const std::string out = dlf::testing::MakeTempDir("output_off");
  OutputOptions o;
  o.write_pfm = o.write_pictures = o.write_panel = o.write_ply = false;
  ASSERT_TRUE(WriteFrameOutputs(out, "000000", in, MakeResult(in), nullptr, o).ok());
  EXPECT_FALSE(fs::exists(out + "/network/pfm"));
  EXPECT_FALSE(fs::exists(out + "/network/vis"));
  EXPECT_FALSE(fs::exists(out + "/panel"));
  EXPECT_TRUE(fs::is_regular_file(out + "/network/flow/000000_10.png"));
  const auto j = nlohmann::json::parse(Read(SummaryPath(out, "000000")));
  EXPECT_FALSE(j["methods"]["network"].contains("metrics"));  // no ground truth
  o.ply_stride = 0;
  EXPECT_FALSE(WriteFrameOutputs(out, "000001", in, MakeResult(in), nullptr, o).ok());
}

TEST(OutputTest, PlyKeepsTheDepthRange) {
  const int h = 16, w = 24;
  const FrameInput in = testing::MakeScene(h, w, 20);
  // One estimate: the truth with the left half twice as near (d0 40, d1 42).
  SceneFlow est = testing::TruthOf(h, w);
  est.d0(cv::Rect(0, 0, w / 2, h)).setTo(2 * testing::kD0);
  est.d1(cv::Rect(0, 0, w / 2, h)).setTo(2 * testing::kD1);
  FrameResult r;
  MethodEstimate e;
  e.method = Method::kConventional;
  e.flow = est;
  e.motion = *calib::SceneFlowTo3D(est, in.camera);
  r.estimates = {e};
  // The threshold halfway between the two depths at t; the t+1 points are nearer still.
  const double z_near = in.camera.BackProject(0, 0, 2 * testing::kD0).z();
  const double z_far = in.camera.BackProject(0, 0, testing::kD0).z();
  OutputOptions o;
  o.write_pfm = o.write_pictures = o.write_panel = false;
  o.max_depth_m = 0.5 * (z_near + z_far);
  const std::string out = dlf::testing::MakeTempDir("output_depth_range");
  ASSERT_TRUE(WriteFrameOutputs(out, "000000", in, r, nullptr, o).ok());
  auto ply = ReadPly(out + "/conventional/ply/000000.ply");
  ASSERT_TRUE(ply.ok()) << ply.message();
  EXPECT_EQ(ply->points.size(), size_t(h * (w / 2)));
  for (const PlyPoint& p : ply->points) EXPECT_NEAR(p.z, z_near, 1e-4);
  o.max_depth_m = 1.01 * z_far;
  ASSERT_TRUE(WriteFrameOutputs(out, "000001", in, r, nullptr, o).ok());
  ply = ReadPly(out + "/conventional/ply/000001.ply");
  ASSERT_TRUE(ply.ok()) << ply.message();
  EXPECT_EQ(ply->points.size(), size_t(h * w));
  EXPECT_FALSE(ply->has_own_motion);  // no camera motion: no own motion
  // With an own motion it is written beside the motion, pixel for pixel.
  r.estimates[0].own_motion = cv::Mat(h, w, CV_32FC3, cv::Scalar(0.25f, -0.5f, 1.0f));
  ASSERT_TRUE(WriteFrameOutputs(out, "000003", in, r, nullptr, o).ok());
  ply = ReadPly(out + "/conventional/ply/000003.ply");
  ASSERT_TRUE(ply.ok()) << ply.message();
  EXPECT_TRUE(ply->has_own_motion);
  ASSERT_EQ(ply->points.size(), size_t(h * w));
  EXPECT_EQ(ply->points[5].ox, 0.25f);
  EXPECT_EQ(ply->points[5].oz, 1.0f);
  o.max_depth_m = 0;
  EXPECT_FALSE(WriteFrameOutputs(out, "000002", in, r, nullptr, o).ok());
}

TEST(OutputTest, FailedWriteRemovesTheFrame) {
  const FrameInput in = testing::MakeScene(16, 24, 20);
  const std::string out = dlf::testing::MakeTempDir("output_rollback");
  // A folder where the panel file should go: the panel write fails after the estimates.
  fs::create_directories(out + "/panel/000004.png");
  auto r = WriteFrameOutputs(out, "000004", in, MakeResult(in), nullptr, OutputOptions{});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("panel/000004.png"), std::string::npos);
  for (const auto& e : fs::recursive_directory_iterator(out))
    EXPECT_FALSE(e.is_regular_file()) << "left behind: " << e.path();
  EXPECT_FALSE(FrameOutputsComplete(out, "000004", {Method::kNetwork}));
}

TEST(OutputTest, OutputFolderChecks) {
  const std::string dir = dlf::testing::MakeTempDir("output_check");
  std::ofstream(dir + "/file") << "x";
  auto s = CheckOutputFolder(dir + "/file/sub");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find(dir + "/file/sub"), std::string::npos);
  EXPECT_FALSE(CheckOutputFolder("").ok());
  EXPECT_TRUE(CheckOutputFolder(dir + "/a/b").ok());
  EXPECT_TRUE(fs::is_empty(dir + "/a/b"));  // the probe file is removed
}

// Contains a pixel of colour `rgb` in rows [row0, rows) of `image` (R, G, B).
bool HasColour(const cv::Mat& image, int row0, cv::Vec3b rgb) {
  for (int r = row0; r < image.rows; ++r)
    for (int c = 0; c < image.cols; ++c)
      if (image.at<cv::Vec3b>(r, c) == rgb) return true;
  return false;
}

// User-frictions issue, item 6: the error picture had no colour key, and the panel showed no
// ground-truth disparity.
TEST(OutputTest, PicturesCarryTheirKeysAndThePanelTheGroundTruthDisparity) {
  const int h = 64, w = 256;
  const FrameInput in = testing::MakeScene(h, w, 300);
  const FrameResult r = MakeResult(in);
  GroundTruth gt = TruthGt(h, w);
  // A ground-truth d0 of 40 px in the bottom half, which no estimate has: its colour (the top
  // of the per-frame scale) can only come from the panel's ground-truth d0 tile.
  gt.occ.d0(cv::Rect(0, h / 2, w, h / 2)).setTo(40.0f);
  const std::string out = dlf::testing::MakeTempDir("output_keys") + "/out";
  OutputOptions o;
  o.write_pfm = o.write_ply = false;
  ASSERT_TRUE(WriteFrameOutputs(out, "000001", in, r, &gt, o).ok());
  ASSERT_TRUE(WriteFrameOutputs(out, "000002", in, r, nullptr, o).ok());
  auto err = ReadRgbImage(out + "/network/vis/000001_sf_error.png");
  ASSERT_TRUE(err.ok()) << err.message();
  ASSERT_EQ(err->cols, w);
  ASSERT_GT(err->rows, h);  // the key strip below the picture
  // The strip below the picture shows the first (inlier) and the last (largest outlier)
  // error colours.
  EXPECT_TRUE(HasColour(*err, h, KittiErrorColor(0.0f)));
  EXPECT_TRUE(HasColour(*err, h, KittiErrorColor(20.0f)));
  // With ground truth the panel has four columns (I0, LiDAR, ground-truth flow, ground-truth
  // d0; per method flow, d0, d1, error), without it three.
  auto with_gt = ReadRgbImage(out + "/panel/000001.png");
  auto without = ReadRgbImage(out + "/panel/000002.png");
  ASSERT_TRUE(with_gt.ok() && without.ok());
  EXPECT_NEAR(static_cast<double>(with_gt->cols) / without->cols, 4.0 / 3.0, 0.02);
  EXPECT_TRUE(HasColour(*with_gt, 0, KittiDisparityColor(1.0f)));
}

// User-frictions issue, item 6: the disparity colour scale was fitted to each frame, so panels
// of two frames could not be compared. A fixed scale gives one colour per disparity.
TEST(OutputTest, FixedPictureScalesGiveOneColourPerDisparity) {
  const int h = 24, w = 40;
  const FrameInput in = testing::MakeScene(h, w, 60);
  const FrameResult r = MakeResult(in);
  GroundTruth near = TruthGt(h, w), far = TruthGt(h, w);
  near.occ.d0.setTo(60.0f);  // another frame whose ground truth reaches 60 px
  const std::string out = dlf::testing::MakeTempDir("output_scales") + "/out";
  auto d0_colour = [&](const std::string& id) {
    auto pic = ReadRgbImage(out + "/conventional/vis/" + id + "_disp_0.png");
    EXPECT_TRUE(pic.ok()) << pic.message();
    return pic.ok() ? pic->at<cv::Vec3b>(5, 5) : cv::Vec3b();
  };
  OutputOptions o;
  o.write_pfm = o.write_ply = o.write_panel = false;
  ASSERT_TRUE(WriteFrameOutputs(out, "000001", in, r, &far, o).ok());
  ASSERT_TRUE(WriteFrameOutputs(out, "000002", in, r, &near, o).ok());
  EXPECT_NE(d0_colour("000001"), d0_colour("000002"));  // per frame: d0 = 20 px differs
  o.picture_max_disparity_px = kFixedPictureMaxDisparityPx;
  ASSERT_TRUE(WriteFrameOutputs(out, "000001", in, r, &far, o).ok());
  ASSERT_TRUE(WriteFrameOutputs(out, "000002", in, r, &near, o).ok());
  EXPECT_EQ(d0_colour("000001"), d0_colour("000002"));
  EXPECT_EQ(d0_colour("000001"),
            KittiDisparityColor(testing::kD0 / static_cast<float>(kFixedPictureMaxDisparityPx)));
  o.picture_max_flow_px = -1;
  EXPECT_NE(WriteFrameOutputs(out, "000003", in, r, &far, o).message().find("picture_max_flow_px"),
            std::string::npos);
}

}  // namespace
}  // namespace dlf::pipeline
