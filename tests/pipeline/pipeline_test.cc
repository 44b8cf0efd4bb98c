// Pipeline: method lists, the default-model rule, input checks, and the four methods on a frame
// pair whose scene flow is known (a translated texture on a fronto-parallel surface).
#include <dlf/pipeline/pipeline.h>

#include <dlf/calib/kitti_calib.h>
#include <dlf/calib/rig.h>
#include <dlf/core/velodyne.h>
#include <dlf/pipeline/demo_weights.h>

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "common/test_util.h"
#include "pipeline/scene_fixture.h"

namespace dlf::pipeline {
namespace {

using testing::kD0;
using testing::kD1;
using testing::kShift;

// Mean |a - b| over finite pixels of `a` and the fraction of finite pixels.
std::pair<double, double> MeanAbsDiff(const cv::Mat& a, float b) {
  double sum = 0;
  int n = 0;
  for (int r = 0; r < a.rows; ++r)
    for (int c = 0; c < a.cols; ++c) {
      const float v = a.at<float>(r, c);
      if (!std::isfinite(v)) continue;
      sum += std::abs(v - b);
      ++n;
    }
  return {n ? sum / n : 1e9, double(n) / a.total()};
}

PipelineOptions FastOptions() {
  PipelineOptions o;
  o.refinement.levels = 1;
  o.refinement.finest_level = 0;
  o.refinement.iterations = {3};
  o.refinement.num_threads = 1;
  o.network.num_threads = 1;
  return o;
}

TEST(MethodsTest, NamesAndParsing) {
  EXPECT_STREQ(MethodName(Method::kConventionalRefined), "conventional_refined");
  EXPECT_STREQ(MethodLabel(Method::kNetworkRefined), "network + refined");
  auto all = ParseMethods("all");
  ASSERT_TRUE(all.ok());
  EXPECT_EQ(all->size(), 4u);
  auto two = ParseMethods("conventional,network");
  ASSERT_TRUE(two.ok());
  EXPECT_EQ(*two, (std::vector<Method>{Method::kConventional, Method::kNetwork}));
  for (const char* bad : {"", "network,", ",network", "netwerk", "network,network"}) {
    auto r = ParseMethods(bad);
    EXPECT_FALSE(r.ok()) << bad;
  }
  EXPECT_NE(ParseMethods("netwerk").message().find("netwerk"), std::string::npos);
  EXPECT_NE(ParseMethods("network,network").message().find("twice"), std::string::npos);
}

TEST(ModelPathTest, ExplicitEnvironmentAndMissing) {
  const std::string dir = dlf::testing::MakeTempDir("model_path");
  const std::string model = dir + "/m.safetensors";
  ASSERT_TRUE(WriteDemoWeights(model).ok());
  auto r = ResolveModelPath(model);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(*r, model);
  auto missing = ResolveModelPath(dir + "/nope.safetensors");
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.message().find("nope.safetensors"), std::string::npos);

  setenv("DLF_MODEL", model.c_str(), 1);
  auto env = ResolveModelPath();
  ASSERT_TRUE(env.ok());
  EXPECT_EQ(*env, model);
  EXPECT_EQ(DefaultModelCandidates().front(), model);
  setenv("DLF_MODEL", (dir + "/gone.safetensors").c_str(), 1);
  auto env_missing = ResolveModelPath();
  EXPECT_FALSE(env_missing.ok());
  EXPECT_NE(env_missing.message().find("DLF_MODEL"), std::string::npos);
  unsetenv("DLF_MODEL");
  // Without the variable: the folders relative to the binary holding the library (this test
  // program, or libdlf_pipeline.so in build/lib) and to this program, never the source tree.
  const auto c = DefaultModelCandidates();
  ASSERT_GE(c.size(), 4u);
  std::error_code ec;
  const std::string exe_dir =
      std::filesystem::read_symlink("/proc/self/exe", ec).parent_path().string();
  ASSERT_FALSE(ec);
  const std::string build_models =
      std::filesystem::path(exe_dir).parent_path().string() + "/share/deeplidarflow/models/";
  auto listed = [&](const std::string& p) { return std::find(c.begin(), c.end(), p) != c.end(); };
  EXPECT_TRUE(listed(exe_dir + "/share/deeplidarflow/models/default.safetensors"));
  EXPECT_TRUE(listed(build_models + "default.safetensors"));
  EXPECT_TRUE(listed(build_models + "deeplidarflow-default.safetensors"));
  if (const char* src = std::getenv("DLF_SOURCE_DIR")) {
    for (const std::string& p : c) EXPECT_NE(p.rfind(std::string(src) + "/models/", 0), 0u) << p;
  }
  // The build tree's copy is what a run from build/bin finds.
  unsetenv("DLF_MODEL");
  auto found = ResolveModelPath();
  ASSERT_TRUE(found.ok()) << found.message();
  EXPECT_EQ(found->rfind(build_models, 0), 0u) << *found;
}

TEST(PipelineTest, CreateChecksOptionsAndModel) {
  PipelineOptions o = FastOptions();
  o.methods = {};
  EXPECT_FALSE(Pipeline::Create(o).ok());
  o.methods = {Method::kConventional, Method::kConventional};
  EXPECT_FALSE(Pipeline::Create(o).ok());
  o.methods = {Method::kConventional};
  o.refinement.levels = 0;
  auto bad_refine = Pipeline::Create(o);
  ASSERT_FALSE(bad_refine.ok());
  EXPECT_NE(bad_refine.message().find("refinement"), std::string::npos);
  // Conventional only: no model is needed even when none can be found.
  o = FastOptions();
  o.methods = {Method::kConventional};
  o.model_path = "/nonexistent/model.safetensors";
  auto conv = Pipeline::Create(o);
  ASSERT_TRUE(conv.ok()) << conv.message();
  EXPECT_TRUE((*conv)->model_path().empty());
  o.methods = {Method::kNetwork};
  auto net = Pipeline::Create(o);
  ASSERT_FALSE(net.ok());
  EXPECT_NE(net.message().find("/nonexistent/model.safetensors"), std::string::npos);
}

TEST(FrameInputTest, Validate) {
  FrameInput in = testing::MakeScene(32, 48, 50);
  EXPECT_TRUE(in.Validate().ok());
  FrameInput empty = in;
  empty.lidar1.points.clear();
  auto s = empty.Validate();
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("lidar1: empty LiDAR"), std::string::npos);
  FrameInput outside = in;
  for (LidarPoint& p : outside.lidar0.points) p.x = 500;  // all outside the image
  EXPECT_FALSE(outside.Validate().ok());
  FrameInput sizes = in;
  cv::resize(in.image1, sizes.image1, cv::Size(40, 32));
  s = sizes.Validate();
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("48x32"), std::string::npos);
  EXPECT_NE(s.message().find("40x32"), std::string::npos);
  FrameInput grid = in;
  grid.lidar0.width = 47;
  EXPECT_NE(grid.Validate().message().find("lidar0"), std::string::npos);
  FrameInput grey = in;
  cv::cvtColor(in.image0, grey.image0, cv::COLOR_RGB2GRAY);
  EXPECT_FALSE(grey.Validate().ok());
}

TEST(PipelineTest, AllMethodsOnKnownSceneFlow) {
  const int h = 64, w = 96;
  const FrameInput in = testing::MakeScene(h, w, 400);
  const std::string dir = dlf::testing::MakeTempDir("pipeline_all");
  PipelineOptions o = FastOptions();
  // The scene is a constant image-plane shift with a constant change of disparity, which no
  // rigid motion produces: the scene model (a rigid camera motion for the background) does
  // not apply to it.
  o.refinement.scene_model = false;
  o.model_path = dir + "/demo.safetensors";
  ASSERT_TRUE(WriteDemoWeights(o.model_path).ok());
  auto pipe = Pipeline::Create(o);
  ASSERT_TRUE(pipe.ok()) << pipe.message();
  auto r = (*pipe)->Process(in);
  ASSERT_TRUE(r.ok()) << r.message();
  ASSERT_EQ(r->estimates.size(), 4u);
  for (size_t i = 0; i < 4; ++i) EXPECT_EQ(r->estimates[i].method, AllMethods()[i]);
  for (const char* k : {"network", "conventional", "densify_anchors", "network_refined",
                        "conventional_refined", "motion_3d", "total"})
    EXPECT_TRUE(r->stage_seconds.count(k)) << k;
  EXPECT_GE(r->stage_seconds.at("total"), r->stage_seconds.at("conventional"));
  EXPECT_NEAR(r->MethodTotalSeconds(Method::kConventionalRefined),
              r->stage_seconds.at("conventional") + r->stage_seconds.at("densify_anchors") +
                  r->stage_seconds.at("conventional_refined"),
              1e-12);

  // The conventional baseline recovers the constant flow and both disparities (the LiDAR is exact).
  const MethodEstimate* conv = r->Find(Method::kConventional);
  ASSERT_NE(conv, nullptr);
  auto [du, fu] = MeanAbsDiff(conv->flow.u(cv::Rect(8, 8, w - 16, h - 16)), kShift);
  auto [dv, fv] = MeanAbsDiff(conv->flow.v(cv::Rect(8, 8, w - 16, h - 16)), 0.0f);
  auto [d0, f0] = MeanAbsDiff(conv->flow.d0, kD0);
  auto [d1, f1] = MeanAbsDiff(conv->flow.d1, kD1);
  EXPECT_LT(du, 0.3);
  EXPECT_LT(dv, 0.3);
  EXPECT_LT(d0, 0.05);
  EXPECT_LT(d1, 0.3);
  EXPECT_EQ(fu, 1.0);
  EXPECT_EQ(f0, 1.0);
  (void)fv;
  (void)f1;
  // Its refinement stays at the truth (the energy's minimum is there).
  const MethodEstimate* cref = r->Find(Method::kConventionalRefined);
  ASSERT_NE(cref, nullptr);
  ASSERT_TRUE(cref->refinement.has_value());
  EXPECT_EQ(cref->refinement->levels.size(), 1u);
  EXPECT_LT(MeanAbsDiff(cref->flow.d0, kD0).first, 0.3);
  EXPECT_LT(MeanAbsDiff(cref->flow.u(cv::Rect(8, 8, w - 16, h - 16)), kShift).first, 0.5);
  // The network (random weights) gives a full-size estimate.
  const MethodEstimate* net = r->Find(Method::kNetwork);
  ASSERT_NE(net, nullptr);
  EXPECT_EQ(net->flow.u.size(), cv::Size(w, h));
  EXPECT_FALSE(net->refinement.has_value());
  // Every estimate is scored against its own frame-t LiDAR: the conventional one keeps the
  // exact points; the network with random weights cannot, and is warned about.
  for (const MethodEstimate& e : r->estimates)
    EXPECT_EQ(e.lidar_agreement.points, static_cast<int64_t>(in.lidar0.points.size()))
        << MethodName(e.method);
  EXPECT_EQ(conv->lidar_agreement.disagreeing, 0);
  EXPECT_EQ(cref->lidar_agreement.disagreeing, 0);
  EXPECT_GT(net->lidar_agreement.Percent(), kMaxLidarDisagreementPercent);
  const std::vector<std::string> warnings = EstimateWarnings(*r);
  ASSERT_FALSE(warnings.empty());
  EXPECT_EQ(warnings[0].rfind("network: d0 is off its own LiDAR input at ", 0), 0u) << warnings[0];
  // 3D motion of the conventional estimate at the centre pixel against the analytic value:
  // P0 = BackProject(x, y, 20), P1 = BackProject(x + 3, y, 21).
  const int x = w / 2, y = h / 2;
  const Eigen::Vector3d p0 = in.camera.BackProject(x, y, kD0),
                        p1 = in.camera.BackProject(x + kShift, y, kD1);
  const cv::Vec3f m = conv->motion.motion.at<cv::Vec3f>(y, x);
  EXPECT_NEAR(m[0], (p1 - p0).x(), 0.05);
  EXPECT_NEAR(m[1], (p1 - p0).y(), 0.05);
  EXPECT_NEAR(m[2], (p1 - p0).z(), 0.15);  // dZ = fxB (1/21 - 1/20) = -0.238 m
}

TEST(EstimateWarningsTest, OnlyAboveTheThresholdWithTheNumbers) {
  FrameResult r;
  r.estimates.resize(3);
  r.estimates[0].method = Method::kConventional;
  r.estimates[0].lidar_agreement = {1000, 50};  // 5.0 %: not above
  r.estimates[1].method = Method::kNetwork;
  r.estimates[1].lidar_agreement = {8, 1};          // 12.5 %
  r.estimates[2].method = Method::kNetworkRefined;  // no points: nothing to judge
  const std::vector<std::string> w = EstimateWarnings(r);
  ASSERT_EQ(w.size(), 1u);
  EXPECT_NE(w[0].find("network: d0 is off its own LiDAR input at 12.5 % of the 8 points"),
            std::string::npos)
      << w[0];
  EXPECT_NE(w[0].find("network_refined anchors it"), std::string::npos) << w[0];
  r.estimates[0].lidar_agreement = {1000, 51};
  EXPECT_EQ(EstimateWarnings(r).size(), 2u);
}

// The two refinements run at the same time by default; each reads only its own inputs, so
// the estimates must equal those of one after the other, bit for bit.
TEST(PipelineTest, ParallelRefinementsGiveTheSameEstimates) {
  const FrameInput in = testing::MakeScene(64, 96, 400);
  const std::string dir = dlf::testing::MakeTempDir("pipeline_parallel");
  PipelineOptions o = FastOptions();
  o.methods = {Method::kNetworkRefined, Method::kConventionalRefined};
  o.model_path = dir + "/demo.safetensors";
  ASSERT_TRUE(WriteDemoWeights(o.model_path).ok());
  EXPECT_TRUE(PipelineOptions{}.parallel_refinements);
  auto run = [&](bool parallel) {
    PipelineOptions p = o;
    p.parallel_refinements = parallel;
    auto pipe = Pipeline::Create(p);
    EXPECT_TRUE(pipe.ok()) << pipe.message();
    auto r = (*pipe)->Process(in);
    EXPECT_TRUE(r.ok()) << r.message();
    return std::move(*r);
  };
  const FrameResult seq = run(false), par = run(true);
  ASSERT_EQ(seq.estimates.size(), 2u);
  ASSERT_EQ(par.estimates.size(), 2u);
  for (size_t k = 0; k < 2; ++k) {
    EXPECT_EQ(par.estimates[k].method, seq.estimates[k].method);
    const SceneFlow &fs = seq.estimates[k].flow, &fp = par.estimates[k].flow;
    const cv::Mat ms[4] = {fs.u, fs.v, fs.d0, fs.d1}, mp[4] = {fp.u, fp.v, fp.d0, fp.d1};
    for (int c = 0; c < 4; ++c) {
      const cv::Mat &a = ms[c], &b = mp[c];
      // The same pixels invalid (NaN), the valid ones equal.
      int differ = 0;
      for (int i = 0; i < a.rows * a.cols; ++i) {
        const float x = a.ptr<float>()[i], y = b.ptr<float>()[i];
        differ += !(x == y) && !(std::isnan(x) && std::isnan(y));
      }
      EXPECT_EQ(differ, 0) << MethodName(seq.estimates[k].method) << " channel " << c;
    }
    ASSERT_TRUE(par.estimates[k].refinement.has_value());
    EXPECT_EQ(par.estimates[k].refinement->levels.back().final_cost,
              seq.estimates[k].refinement->levels.back().final_cost);
    EXPECT_TRUE(par.stage_seconds.count(MethodName(par.estimates[k].method)));
  }
}

TEST(PipelineTest, SubsetAndRefinedWithoutItsBase) {
  const FrameInput in = testing::MakeScene(48, 64, 200);
  PipelineOptions o = FastOptions();
  o.methods = {Method::kConventionalRefined};
  o.compute_3d = false;
  auto pipe = Pipeline::Create(o);
  ASSERT_TRUE(pipe.ok());
  auto r = (*pipe)->Process(in);
  ASSERT_TRUE(r.ok()) << r.message();
  ASSERT_EQ(r->estimates.size(), 1u);
  EXPECT_EQ(r->estimates[0].method, Method::kConventionalRefined);
  EXPECT_TRUE(r->estimates[0].motion.motion.empty());
  EXPECT_EQ(r->Find(Method::kConventional), nullptr);
  EXPECT_TRUE(r->stage_seconds.count("conventional"));  // computed as the initial estimate
  EXPECT_FALSE(r->stage_seconds.count("network"));
  FrameInput bad = in;
  bad.lidar0.points.clear();
  auto e = (*pipe)->Process(bad);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.message().find("empty LiDAR"), std::string::npos);
}

TEST(MakeFrameInputTest, RastersScansAndErrors) {
  const int w = 64, h = 32;
  Frame f;
  f.id = "000007";
  f.image0 = cv::Mat(h, w, CV_8UC3, cv::Scalar(10, 20, 30));
  f.image1 = f.image0.clone();
  f.lidar0 = cv::Mat(h, w, CV_32FC1, cv::Scalar(kInvalid));
  f.lidar1 = f.lidar0.clone();
  f.lidar0.at<float>(3, 5) = 12.5f;
  f.lidar1.at<float>(4, 6) = 13.0f;
  f.lidar1.at<float>(7, 8) = 14.0f;
  auto in = MakeFrameInput(f);
  ASSERT_TRUE(in.ok()) << in.message();
  ASSERT_EQ(in->lidar0.points.size(), 1u);
  EXPECT_EQ(in->lidar1.points.size(), 2u);
  EXPECT_FLOAT_EQ(in->lidar0.points[0].d, 12.5f);
  // X, Y, Z filled with the default camera: Z = fx B / d.
  const calib::CameraIntrinsics cam;
  EXPECT_NEAR(in->lidar0.points[0].Z, cam.fx * cam.baseline / 12.5, 1e-3);

  Frame none = f;
  none.lidar1 = cv::Mat();
  auto e = MakeFrameInput(none);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.message().find("lidar_1/000007_10.png"), std::string::npos);
  Frame empty = f;
  empty.lidar0.setTo(kInvalid);
  e = MakeFrameInput(empty);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.message().find("empty LiDAR"), std::string::npos);

  // Velodyne scans with a calibration: a point 10 m ahead on the optical axis of camera 2.
  const std::string dir = dlf::testing::MakeTempDir("frame_input");
  calib::CameraIntrinsics c;
  c.fx = c.fy = 100;
  c.cx = 31;
  c.cy = 15;
  c.baseline = 0.5;
  Eigen::Matrix4d cam_from_velo = Eigen::Matrix4d::Zero();
  cam_from_velo(0, 1) = -1;  // camera x = -velo y
  cam_from_velo(1, 2) = -1;  // camera y = -velo z
  cam_from_velo(2, 0) = 1;   // camera z = velo x
  cam_from_velo(3, 3) = 1;
  ASSERT_TRUE(calib::WriteKittiCalibration(dir + "/c2c.txt", dir + "/v2c.txt", c, cam_from_velo,
                                           f.image0.cols, f.image0.rows)
                  .ok());
  ASSERT_TRUE(WriteVelodyneBin(dir + "/s0.bin", {{10, 0, 0, 1}, {-5, 0, 0, 1}}).ok());
  ASSERT_TRUE(WriteVelodyneBin(dir + "/s1.bin", {{8, 0, 0, 1}}).ok());
  Frame scans = f;
  scans.lidar0 = scans.lidar1 = cv::Mat();
  scans.velodyne0_path = dir + "/s0.bin";
  scans.velodyne1_path = dir + "/s1.bin";
  scans.calib_cam_to_cam_path = dir + "/c2c.txt";
  scans.calib_velo_to_cam_path = dir + "/v2c.txt";
  in = MakeFrameInput(scans);
  ASSERT_TRUE(in.ok()) << in.message();
  ASSERT_EQ(in->lidar0.points.size(), 1u);  // the point behind the camera is dropped
  EXPECT_NEAR(in->lidar0.points[0].x, 31, 1e-3);
  EXPECT_NEAR(in->lidar0.points[0].d, 100 * 0.5 / 10, 1e-4);
  EXPECT_NEAR(in->lidar1.points[0].d, 100 * 0.5 / 8, 1e-4);
  EXPECT_NEAR(in->camera.fx, 100, 1e-9);
  // Regression (reliability issue, item 7): a calibration for other images (S_rect_02 1242x375
  // for these small frames) and an absurd focal length passed with rc 0.
  ASSERT_TRUE(calib::WriteKittiCalibration(dir + "/c2c_big.txt", dir + "/v2c.txt", c, cam_from_velo,
                                           1242, 375)
                  .ok());
  scans.calib_cam_to_cam_path = dir + "/c2c_big.txt";
  e = MakeFrameInput(scans);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.message().find("differs from S_rect_02 1242x375"), std::string::npos) << e.message();
  calib::CameraIntrinsics tiny = c;
  tiny.fx = tiny.fy = 1e-9;
  ASSERT_TRUE(calib::WriteKittiCalibration(dir + "/c2c_tiny.txt", dir + "/v2c.txt", tiny,
                                           cam_from_velo, f.image0.cols, f.image0.rows)
                  .ok());
  scans.calib_cam_to_cam_path = dir + "/c2c_tiny.txt";
  e = MakeFrameInput(scans);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.message().find("c2c_tiny.txt"), std::string::npos) << e.message();
  EXPECT_NE(e.message().find("field of view"), std::string::npos) << e.message();
  // A broken calibration file is named.
  ASSERT_TRUE(WriteVelodyneBin(dir + "/c2c_bad.txt", {}).ok());
  scans.calib_cam_to_cam_path = dir + "/c2c_bad.txt";
  e = MakeFrameInput(scans);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.message().find("c2c_bad.txt"), std::string::npos);
}

// Regression (reliability issue, item 7): a rig with k1 = 1e10 undistorted to an all-black image
// and ran with rc 0. A mild distortion still runs.
TEST(MakeFrameInputTest, AnUndistortionThatLeavesTheImageIsRefused) {
  const int w = 64, h = 32;
  const std::string dir = dlf::testing::MakeTempDir("frame_input_rig");
  Frame f;
  f.id = "000000";
  f.image0 = cv::Mat(h, w, CV_8UC3, cv::Scalar(10, 20, 30));
  f.image1 = f.image0.clone();
  f.lidar0 = cv::Mat(h, w, CV_32FC1, cv::Scalar(kInvalid));
  f.lidar0.at<float>(3, 5) = 12.5f;
  f.lidar1 = f.lidar0.clone();
  calib::Rig rig;
  rig.width = w;
  rig.height = h;
  rig.camera.fx = rig.camera.fy = 50;
  rig.camera.cx = 31.5;
  rig.camera.cy = 15.5;
  for (double k1 : {-0.05, 1e10}) {
    rig.distortion = {k1, 0, 0, 0, 0};
    f.rig_path = dir + "/rig" + std::to_string(k1 > 1) + ".json";
    ASSERT_TRUE(calib::WriteRigFile(f.rig_path, rig).ok());
    auto in = MakeFrameInput(f);
    if (k1 < 1) {
      EXPECT_TRUE(in.ok()) << in.message();
    } else {
      ASSERT_FALSE(in.ok());
      EXPECT_NE(in.message().find(f.rig_path), std::string::npos) << in.message();
      EXPECT_NE(in.message().find("inside the image"), std::string::npos) << in.message();
    }
  }
}

// Reliability issue, item 7 / user-frictions issue, item 2: a camera_from_lidar with the wrong
// axes ran without a word. The share of scan points in the image is recorded and warned about.
TEST(MakeFrameInputTest, AScanMostlyOutsideTheImageIsWarnedAbout) {
  const int w = 64, h = 32;
  const std::string dir = dlf::testing::MakeTempDir("frame_input_share");
  // A wall of points 8-12 m ahead of the LiDAR (x forward, y left, z up), within the camera's
  // view once the axes are right.
  std::vector<VelodynePoint> scan;
  for (int i = 0; i < 400; ++i)
    scan.push_back({8.0f + (i % 5), -2.0f + 0.2f * static_cast<float>((i / 5) % 20),
                    -0.6f + 0.3f * static_cast<float>(i / 100), 0.0f});
  // Two points 2 m above the sensor, beside it: behind the camera with the right axes, inside
  // the image with the wrong ones (so that the wrong rig still loads).
  scan.push_back({0.1f, 0.0f, 2.0f, 0.0f});
  scan.push_back({-0.1f, 0.0f, 2.0f, 0.0f});
  ASSERT_TRUE(WriteVelodyneBin(dir + "/s0.bin", scan).ok());
  ASSERT_TRUE(WriteVelodyneBin(dir + "/s1.bin", scan).ok());
  Frame f;
  f.id = "000000";
  f.image0 = cv::Mat(h, w, CV_8UC3, cv::Scalar(10, 20, 30));
  f.image1 = f.image0.clone();
  f.velodyne0_path = dir + "/s0.bin";
  f.velodyne1_path = dir + "/s1.bin";
  calib::Rig rig;
  rig.width = w;
  rig.height = h;
  rig.camera.fx = rig.camera.fy = 30;
  rig.camera.cx = 31.5;
  rig.camera.cy = 15.5;
  auto load = [&](const Eigen::Matrix4d& camera_from_lidar) {
    rig.camera_from_lidar = camera_from_lidar;
    f.rig_path = dir + "/rig.json";
    EXPECT_TRUE(calib::WriteRigFile(f.rig_path, rig).ok());
    return MakeFrameInput(f);
  };
  Eigen::Matrix4d right = Eigen::Matrix4d::Identity();
  right.topLeftCorner<3, 3>() << 0, -1, 0, 0, 0, -1, 1, 0, 0;
  auto good = load(right);
  ASSERT_TRUE(good.ok()) << good.message();
  EXPECT_EQ(good->lidar_scan_points[0], 402);
  EXPECT_GT(good->lidar_scan_in_image[0], 300);
  EXPECT_TRUE(FrameInputWarnings(*good).empty());
  // The LiDAR frame taken as the camera frame: only the points above the sensor are in front
  // of the camera, and all but the two project far outside the image.
  auto bad = load(Eigen::Matrix4d::Identity());
  ASSERT_TRUE(bad.ok()) << bad.message();
  EXPECT_EQ(bad->lidar_scan_in_image[0], 2);
  const std::vector<std::string> warnings = FrameInputWarnings(*bad);
  ASSERT_EQ(warnings.size(), 2u);
  EXPECT_NE(warnings[0].find("only 2 of 402 scan points (0.50 %)"), std::string::npos)
      << warnings[0];
  EXPECT_NE(warnings[0].find("camera_from_lidar"), std::string::npos) << warnings[0];
}

// Own-data issue, item 2: a rig off by a degree ran without a word. A box scene scanned in the
// LiDAR frame (x forward, y left, z up) through a right rig and one rotated by 1 degree: the
// first loads quietly, the second is warned about with the rotation that would fix it.
TEST(MakeFrameInputTest, AMisalignedScanIsWarnedAbout) {
  const int w = 640, h = 320;
  const std::string dir = dlf::testing::MakeTempDir("frame_input_alignment");
  calib::Rig rig;
  rig.width = w;
  rig.height = h;
  rig.camera.fx = rig.camera.fy = 500;
  rig.camera.cx = 319.5;
  rig.camera.cy = 159.5;
  Eigen::Matrix4d right = Eigen::Matrix4d::Identity();
  right.topLeftCorner<3, 3>() << 0, -1, 0, 0, 0, -1, 1, 0, 0;
  // A wall at 20 m, three brighter boxes at 6-9 m; one point per pixel of every second row.
  cv::Mat image(h, w, CV_8UC3, cv::Scalar(60, 60, 60));
  cv::Mat depth(h, w, CV_64F, cv::Scalar(20.0));
  const cv::Rect boxes[3] = {{80, 60, 120, 150}, {300, 120, 90, 160}, {470, 40, 110, 110}};
  for (int i = 0; i < 3; ++i) {
    image(boxes[i]).setTo(cv::Scalar::all(160 + 30 * i));
    depth(boxes[i]).setTo(6.0 + 1.5 * i);
  }
  cv::GaussianBlur(image, image, cv::Size(), 0.8);
  const Eigen::Matrix4d lidar_from_camera = right.inverse();
  std::vector<VelodynePoint> scan;
  for (int r = 0; r < h; r += 2)
    for (int c = 0; c < w; ++c) {
      const double z = depth.at<double>(r, c);
      const Eigen::Vector4d pc((c - rig.camera.cx) * z / rig.camera.fx,
                               (r - rig.camera.cy) * z / rig.camera.fy, z, 1.0);
      const Eigen::Vector4d pl = lidar_from_camera * pc;
      scan.push_back({static_cast<float>(pl.x()), static_cast<float>(pl.y()),
                      static_cast<float>(pl.z()), 0.0f});
    }
  ASSERT_TRUE(WriteVelodyneBin(dir + "/s0.bin", scan).ok());
  ASSERT_TRUE(WriteVelodyneBin(dir + "/s1.bin", scan).ok());
  Frame f;
  f.id = "000000";
  f.image0 = image;
  f.image1 = image.clone();
  f.velodyne0_path = dir + "/s0.bin";
  f.velodyne1_path = dir + "/s1.bin";
  f.rig_path = dir + "/rig.json";
  auto load = [&](const Eigen::Matrix4d& camera_from_lidar) {
    rig.camera_from_lidar = camera_from_lidar;
    EXPECT_TRUE(calib::WriteRigFile(f.rig_path, rig).ok());
    return MakeFrameInput(f);
  };
  auto good = load(right);
  ASSERT_TRUE(good.ok()) << good.message();
  ASSERT_TRUE(good->lidar_alignment.has_value());
  EXPECT_TRUE(good->lidar_alignment->checked);
  EXPECT_FALSE(good->lidar_alignment->looks_wrong) << good->lidar_alignment->gain;
  EXPECT_TRUE(FrameInputWarnings(*good).empty());
  // 1 degree about the camera's y axis, applied after the right transform.
  Eigen::Matrix4d tilt = Eigen::Matrix4d::Identity();
  tilt.topLeftCorner<3, 3>() =
      Eigen::AngleAxisd(3.14159265358979323846 / 180, Eigen::Vector3d::UnitY()).toRotationMatrix();
  auto bad = load(tilt * right);
  ASSERT_TRUE(bad.ok()) << bad.message();
  ASSERT_TRUE(bad->lidar_alignment.has_value());
  EXPECT_TRUE(bad->lidar_alignment->looks_wrong);
  const std::vector<std::string> warnings = FrameInputWarnings(*bad);
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_NE(warnings[0].find(dir + "/s0.bin: the scan's depth edges match the image's edges"),
            std::string::npos)
      << warnings[0];
  EXPECT_NE(warnings[0].find("-1.00 degrees about the camera's y axis"), std::string::npos)
      << warnings[0];
  // A ring scan (every 6th row) tilted 1 degree about the camera's x axis: its depth edges
  // along the rings are too few to judge, the contours between its rings tell.
  std::vector<VelodynePoint> rings;
  for (int r = 0; r < h; r += 6)
    for (int c = 0; c < w; ++c) {
      const double z = depth.at<double>(r, c);
      const Eigen::Vector4d pl =
          lidar_from_camera * Eigen::Vector4d((c - rig.camera.cx) * z / rig.camera.fx,
                                              (r - rig.camera.cy) * z / rig.camera.fy, z, 1.0);
      rings.push_back({static_cast<float>(pl.x()), static_cast<float>(pl.y()),
                       static_cast<float>(pl.z()), 0.0f});
    }
  ASSERT_TRUE(WriteVelodyneBin(dir + "/s0.bin", rings).ok());
  Eigen::Matrix4d pitch = Eigen::Matrix4d::Identity();
  pitch.topLeftCorner<3, 3>() =
      Eigen::AngleAxisd(3.14159265358979323846 / 180, Eigen::Vector3d::UnitX()).toRotationMatrix();
  auto ring_good = load(right);
  ASSERT_TRUE(ring_good.ok()) << ring_good.message();
  EXPECT_FALSE(ring_good->lidar_alignment->edges_checked);
  EXPECT_TRUE(ring_good->lidar_alignment->gaps.checked);
  EXPECT_TRUE(FrameInputWarnings(*ring_good).empty());
  auto ring_bad = load(pitch * right);
  ASSERT_TRUE(ring_bad.ok()) << ring_bad.message();
  const std::vector<std::string> ring_warnings = FrameInputWarnings(*ring_bad);
  ASSERT_EQ(ring_warnings.size(), 1u);
  EXPECT_NE(ring_warnings[0].find(dir + "/s0.bin: the scan's contours between its rings match "
                                        "the image's horizontal edges"),
            std::string::npos)
      << ring_warnings[0];
  EXPECT_NE(ring_warnings[0].find("gap contours; below"), std::string::npos) << ring_warnings[0];
  // A raster frame has no scan to check.
  Frame raster;
  raster.id = "000000";
  raster.image0 = image;
  raster.image1 = image.clone();
  raster.lidar0 = cv::Mat(h, w, CV_32FC1, cv::Scalar(0));
  raster.lidar0.at<float>(10, 10) = 20.0f;
  raster.lidar1 = raster.lidar0.clone();
  auto in = MakeFrameInput(raster);
  ASSERT_TRUE(in.ok()) << in.message();
  EXPECT_FALSE(in->lidar_alignment.has_value());
}

}  // namespace
}  // namespace dlf::pipeline
