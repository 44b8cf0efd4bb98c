// Regression tests of the hardening issue: each case aborted, escaped its output folder, left
// debris or succeeded silently before the fix (docs/robustness.md lists them all).
#include <dlf/core/file_util.h>
#include <dlf/core/kitti_png.h>
#include <dlf/core/velodyne.h>

#include "apps/tool_fixture.h"

#include <nlohmann/json.hpp>

#include <unistd.h>

#include <cstdlib>

namespace dlf::tooltest {
namespace {

const std::string kConventional =
    " --methods conventional --pfm=false --ply=false --pictures=false --panel=false";

// 1. Dense LiDAR (the ground truth used as LiDAR: every pixel of a 640x192 frame, 122,880 points,
// above the 32,767 matches OpenCV's EPIC interpolator takes) made the baseline abort (rc 134).
TEST(RobustnessTest, DenseLidarRunsTheConventionalBaseline) {
  const std::string dir = testing::MakeTempDir("robust_dense");
  synth::GeneratorOptions o;
  o.scene.width = 640;
  o.scene.height = 192;
  o.lidar.num_points = 500;
  ASSERT_TRUE(synth::WriteSyntheticDataset(dir + "/data", synth::Split::kTest, 0, 1, o).ok());
  fs::copy_file(dir + "/data/disp_occ_0/000000_10.png", dir + "/data/lidar_0/000000_10.png",
                fs::copy_options::overwrite_existing);
  fs::copy_file(dir + "/data/disp_dense_1/000000_10.png", dir + "/data/lidar_1/000000_10.png",
                fs::copy_options::overwrite_existing);
  ToolRun r = RunTool(
      "dlf-run",
      "--root " + dir + "/data --out " + dir + "/out --levels 1 --iterations 1" + kConventional,
      dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  const auto j = nlohmann::json::parse(ReadText(dir + "/out/summary/000000.json"));
  EXPECT_GT(j["lidar_points"][0].get<int>(), 100000);
  EXPECT_LT(j["methods"]["conventional"]["metrics"]["D1"].get<double>(),
            10.0);  // dense exact LiDAR
  r = RunTool("dlf-densify", "--root " + dir + "/data --out " + dir + "/dens --quiet", dir);
  EXPECT_EQ(r.rc, 0) << r.err;
}

// 2. Uncaught exceptions and oversized input: exit 1 with a message naming the limit.
TEST(RobustnessTest, HugeAndTinyInputsAreRefusedWithTheLimit) {
  const std::string dir = MakeDataset("robust_sizes", 1, 500);
  ToolRun r =
      RunTool("dlf-project",
              "--velodyne " + dir + "/data/velodyne/000000_10.bin --calib_cam_to_cam " + dir +
                  "/data/calib_cam_to_cam/000000.txt --calib_velo_to_cam " + dir +
                  "/data/calib_velo_to_cam/000000.txt --width 2000000000 --height 2000000000"
                  " --out_disparity " +
                  dir + "/p.png",
              dir);
  EXPECT_EQ(r.rc, 1) << r.err;
  EXPECT_NE(r.err.find("exceeds the limit"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir + "/p.png"));

  auto explicit_run = [&](const cv::Size& size, const std::string& extra) {
    const cv::Mat img(size, CV_8UC3, cv::Scalar(90, 120, 60));
    cv::Mat lidar(size, CV_32FC1, cv::Scalar(kInvalid));
    lidar.at<float>(size.height / 2, size.width / 2) = 20.0f;
    EXPECT_TRUE(WriteRgbImage(dir + "/i0.png", img).ok());
    EXPECT_TRUE(WriteRgbImage(dir + "/i1.png", img).ok());
    EXPECT_TRUE(WriteKittiDisparity(dir + "/l.png", lidar).ok());
    return RunTool("dlf-run",
                   "--image0 " + dir + "/i0.png --image1 " + dir + "/i1.png --lidar0 " + dir +
                       "/l.png --lidar1 " + dir + "/l.png --out " + dir + "/o " + FastFlags(dir) +
                       extra,
                   dir);
  };
  r = explicit_run({500, 3}, "");  // aborted inside OpenCV's DIS flow
  EXPECT_EQ(r.rc, 1) << r.err;
  EXPECT_NE(r.err.find("below the minimum of 32"), std::string::npos) << r.err;
  r = explicit_run({8000, 3000}, "");  // std::bad_alloc at 9.5 GB resident
  EXPECT_EQ(r.rc, 1) << r.err;
  EXPECT_NE(r.err.find("above the limit of 16.00 GiB"), std::string::npos) << r.err;
  r = explicit_run({320, 96}, " --max_memory_gb 0.35");
  EXPECT_EQ(r.rc, 1) << r.err;
  EXPECT_NE(r.err.find("max_memory_gb"), std::string::npos) << r.err;
}

// 3. Path traversal through the frame id.
TEST(RobustnessTest, FrameIdCannotLeaveTheOutputFolder) {
  const std::string dir = MakeDataset("robust_id", 1, 500);
  const std::string d = dir + "/data";
  const ToolRun r =
      RunTool("dlf-run",
              "--image0 " + d + "/image_2/000000_10.png --image1 " + d +
                  "/image_2/000000_11.png --lidar0 " + d + "/lidar_0/000000_10.png --lidar1 " + d +
                  "/lidar_1/000000_10.png --id ../../escaped --out " + dir + "/a/b/out " +
                  FastFlags(dir) + kConventional,
              dir);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("path separator"), std::string::npos) << r.err;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    EXPECT_EQ(e.path().filename().string().find("escaped"), std::string::npos) << e.path();
}

// 4. A killed write leaves <name>.dlf-tmp.<owner>.<pid>.<n>; a resumed batch removes those of
// dead processes of this host and PID namespace, and keeps those of a live one (a concurrent
// shard), another namespace's fresh ones and a user's look-alike names.
TEST(RobustnessTest, ResumedBatchRemovesStaleTemporaries) {
  const std::string dir = MakeDataset("robust_tmp", 1, 500);
  const std::string out = dir + "/out";
  fs::create_directories(out + "/conventional/flow");
  const std::string own = TemporaryPathFor(out + "/conventional/flow/000000_10.png");
  const std::string prefix = own.substr(0, own.rfind('.', own.rfind('.') - 1));  // up to the pid
  const std::string stale = prefix + ".999999999.3";
  const std::string live = prefix + "." + std::to_string(::getpid()) + ".1";
  const std::string foreign =
      out + "/conventional/flow/000000_10.png.dlf-tmp.othernode-4026531836.999999999.3";
  const std::string user = out + "/thesis.tmp.2024.12";
  for (const std::string& p : {stale, live, foreign, user}) testing::WriteBytes(p, {1, 2, 3});
  const ToolRun r =
      RunTool("dlf-batch",
              "--root " + dir + "/data --out " + out + " " + FastFlags(dir) + kConventional, dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_FALSE(fs::exists(stale));
  EXPECT_TRUE(fs::exists(live));
  EXPECT_TRUE(fs::exists(foreign));
  EXPECT_TRUE(fs::exists(user));
}

// 4b. Shards in separate PID namespaces (as pods or Slurm tasks on several nodes) on one shared
// --out: a pid of one namespace means nothing in the other, and before the fix a shard's
// start-up clean-up deleted the other's in-flight temporaries ("cannot rename the temporary file
// into place"). tests/apps/scripts/pidns_shards.sh freezes shard 0 while a temporary of its is
// in flight and runs shard 1 in a new PID namespace meanwhile. Skips visibly where unshare is
// not allowed.
TEST(RobustnessTest, ShardsInSeparatePidNamespacesKeepEachOthersTemporaries) {
  if (std::system("unshare --pid --fork --mount-proc true >/dev/null 2>&1") != 0)
    GTEST_SKIP() << "SKIPPED: unshare --pid --fork is not permitted here";
  const std::string dir = MakeDataset("robust_pidns", 4, 500);
  const std::string script = testing::SourceDir() + "/tests/apps/scripts/pidns_shards.sh";
  int caught = 0;
  for (int round = 0; round < 6 && caught < 2; ++round) {
    const std::string out = dir + "/out" + std::to_string(round);
    // PFM and PLY make the writes long enough to be caught in flight.
    const std::string cmd = "bash " + script + " " + BinDir() + " " + dir + "/data " + out + " " +
                            FastFlags(dir) +
                            " --methods conventional --pfm --ply --pictures=false --panel=false > " +
                            out + ".result 2>&1";
    const int rc = std::system(cmd.c_str());
    const std::string result = ReadText(out + ".result");
    EXPECT_EQ(rc, 0) << "round " << round << ": " << result << ReadText(out + ".log0")
                     << ReadText(out + ".log1");
    caught += result.find("caught=1") != std::string::npos;
    int summaries = 0;
    for (const auto& e : fs::directory_iterator(out + "/summary")) summaries += e.is_regular_file();
    EXPECT_EQ(summaries, 4) << "round " << round;
  }
  EXPECT_GE(caught, 1) << "no round froze shard 0 with a temporary in flight";
}

// 5. Nothing to do is an error.
TEST(RobustnessTest, EmptyInputsFailLoudly) {
  const std::string dir = MakeDataset("robust_empty", 1, 500);
  fs::create_directories(dir + "/empty/image_2");
  for (const char* tool : {"dlf-run", "dlf-batch"}) {
    const ToolRun r = RunTool(
        tool, "--root " + dir + "/empty --out " + dir + "/o_" + tool + " " + FastFlags(dir), dir);
    EXPECT_EQ(r.rc, 1) << tool;
    EXPECT_NE(r.err.find("no frames found"), std::string::npos) << tool << ": " << r.err;
  }
  ASSERT_TRUE(WriteVelodyneBin(dir + "/empty.bin", {}).ok());
  const std::string calib = " --calib_cam_to_cam " + dir +
                            "/data/calib_cam_to_cam/000000.txt --calib_velo_to_cam " + dir +
                            "/data/calib_velo_to_cam/000000.txt --width 320 --height 96";
  ToolRun r = RunTool(
      "dlf-project",
      "--velodyne " + dir + "/empty.bin" + calib + " --out_disparity " + dir + "/e.png", dir);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("no point"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir + "/e.png"));
  r = RunTool("dlf-project",
              "--velodyne " + dir + "/empty.bin" + calib + " --out_disparity " + dir +
                  "/e.png --allow_empty",
              dir);
  EXPECT_EQ(r.rc, 0) << r.err;
}

// 6. Out-of-range LiDAR: counted and dropped with a warning; above half of the points an error.
TEST(RobustnessTest, OutOfRangeLidarIsDroppedWithAWarningOrRefused) {
  const std::string dir = MakeDataset("robust_range", 1, 500);
  const std::string l0 = dir + "/data/lidar_0/000000_10.png";
  auto raster = ReadKittiDisparity(l0);
  ASSERT_TRUE(raster.ok());
  cv::Mat m = raster->clone();
  m.at<float>(10, 10) = 255.9f;  // 0.39 m at this calibration (fx * B = 99 px m)
  m.at<float>(10, 12) = 250.0f;
  ASSERT_TRUE(WriteKittiDisparity(l0, m).ok());
  ToolRun r = RunTool(
      "dlf-run", "--root " + dir + "/data --out " + dir + "/o1 " + FastFlags(dir) + kConventional,
      dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.err.find("2 LiDAR point(s) of time t outside the plausible depth range dropped"),
            std::string::npos)
      << r.err;
  const auto j = nlohmann::json::parse(ReadText(dir + "/o1/summary/000000.json"));
  EXPECT_EQ(j["lidar_out_of_range"][0].get<int>(), 2);
  EXPECT_EQ(j["lidar_points"][0].get<int>(), 500);
  // Every point at 250 px: an error naming the file.
  m.setTo(cv::Scalar(250.0f), m == m);
  ASSERT_TRUE(WriteKittiDisparity(l0, m).ok());
  r = RunTool("dlf-run",
              "--root " + dir + "/data --out " + dir + "/o2 " + FastFlags(dir) + kConventional,
              dir);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find(l0), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("plausible depth range"), std::string::npos) << r.err;
}

// 7. One calibration rule: a calibration file that exists but cannot be read is an error in
// every tool (dlf-densify and dlf-infer ignored it).
TEST(RobustnessTest, BrokenCalibrationIsAnErrorInEveryTool) {
  const std::string dir = MakeDataset("robust_calib", 1, 500);
  const std::string calib = dir + "/data/calib_cam_to_cam/000000.txt";
  testing::WriteBytes(calib, {'P', '_', 'r', 'e', 'c', 't', '_', '0', '2', ':', ' ', 'x', '\n'});
  const std::string root = "--root " + dir + "/data";
  for (const auto& [tool, args] : std::vector<std::pair<std::string, std::string>>{
           {"dlf-densify", root + " --out " + dir + "/d --quiet"},
           {"dlf-infer", root + " --out " + dir + "/i --weights " + dir + "/demo.safetensors"},
           {"dlf-run", root + " --out " + dir + "/r " + FastFlags(dir) + kConventional}}) {
    const ToolRun r = RunTool(tool, args, dir);
    EXPECT_EQ(r.rc, 1) << tool << ": " << r.err;
    EXPECT_NE(r.err.find(calib), std::string::npos) << tool << ": " << r.err;
  }
}

}  // namespace
}  // namespace dlf::tooltest

namespace dlf::tooltest {
namespace {

// Disparities of exactly 0 written as 1/256 px (~100 km of depth) made the 3D metrics that
// dlf-batch --evaluate_only reads back from the PNGs differ from dlf-run's by orders of
// magnitude (SF-EPE-3D 319 m vs 0.40 m on a driving frame). Zero and negative disparities are
// invalid everywhere now: the two evaluations of the same estimate agree.
TEST(RobustnessTest, EvaluateOnlyAgreesWithTheRunOnTheSameEstimates) {
  // Full-size frame 0 of the driving test split at 5000 points: its conventional d0 holds
  // exact zeros (1121 pixels of the far background).
  const std::string dir = testing::MakeTempDir("robust_eval");
  synth::GeneratorOptions o;
  o.lidar.num_points = 5000;
  ASSERT_TRUE(synth::WriteSyntheticDataset(dir + "/data", synth::Split::kTest, 0, 1, o).ok());
  ASSERT_TRUE(pipeline::WriteDemoWeights(dir + "/demo.safetensors").ok());
  const std::string out = dir + "/out";
  ToolRun r =
      RunTool("dlf-run",
              "--root " + dir + "/data --out " + out + " " + FastFlags(dir) + kConventional, dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  const auto run = nlohmann::json::parse(ReadText(out + "/metrics.json"));
  r = RunTool(
      "dlf-batch",
      "--root " + dir + "/data --out " + out + " --evaluate_only " + FastFlags(dir) + kConventional,
      dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  const auto again = nlohmann::json::parse(ReadText(out + "/metrics.json"));
  for (const char* m : {"conventional"}) {
    const double a = run[m]["sparse"]["SF_EPE_3D"].get<double>(),
                 b = again[m]["sparse"]["SF_EPE_3D"].get<double>();
    EXPECT_NEAR(a, b, 0.02 * a + 1e-3)
        << m;  // PNG quantisation (1/256 px) only (was 0.40 vs 319 m)
    EXPECT_NEAR(run[m]["dense"]["SF"].get<double>(), again[m]["dense"]["SF"].get<double>(), 0.2)
        << m;
  }
  // No written disparity is 1/256 px (the old encoding of 0), and reading back gives only
  // positive values or NaN.
  auto d0 = ReadKittiDisparity(out + "/conventional/disp_0/000000_10.png");
  ASSERT_TRUE(d0.ok());
  double lo = 0;
  cv::minMaxLoc(*d0, &lo, nullptr, nullptr, nullptr, *d0 == *d0);
  EXPECT_GT(lo, 1.5 / 256);
}

}  // namespace
}  // namespace dlf::tooltest
