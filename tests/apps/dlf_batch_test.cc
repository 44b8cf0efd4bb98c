// dlf-batch: shards split the frames, finished frames are skipped, an interrupted frame is redone,
// the final table equals an independent evaluation of the written PNGs.
#include <dlf/core/dataset.h>
#include <dlf/core/kitti_png.h>
#include <dlf/core/metrics.h>

#include "apps/tool_fixture.h"

#include <nlohmann/json.hpp>

namespace dlf::tooltest {
namespace {

bool Complete(const std::string& out, const std::string& id) {
  return fs::is_regular_file(out + "/summary/" + id + ".json") &&
         fs::is_regular_file(out + "/conventional/flow/" + id + "_10.png") &&
         fs::is_regular_file(out + "/network/disp_1/" + id + "_10.png");
}

TEST(DlfBatchTest, ShardsResumeAndTable) {
  const std::string dir = MakeDataset("dlf_batch", 3);
  const std::string data = dir + "/data", out = dir + "/out";
  const std::string flags =
      "--root " + data + " --out " + out + " " + FastFlags(dir) +
      " --methods conventional,network --pfm=false --ply=false --pictures=false --panel=false";
  // Shard 0 of 2 takes positions 0 and 2.
  ToolRun r = RunTool("dlf-batch", flags + " --shard 0 --num-shards 2", dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_TRUE(Complete(out, "000000"));
  EXPECT_FALSE(Complete(out, "000001"));
  EXPECT_TRUE(Complete(out, "000002"));
  EXPECT_NE(r.err.find("2/2 frames"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("ETA"), std::string::npos) << r.err;
  EXPECT_TRUE(fs::is_regular_file(out + "/metrics_shard0of2.md"));
  r = RunTool("dlf-batch", flags + " --shard 1 --num_shards 2", dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_TRUE(Complete(out, "000001"));

  // Everything done: a full run skips all three and only evaluates.
  const auto t0 = fs::last_write_time(out + "/summary/000000.json");
  r = RunTool("dlf-batch", flags, dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.err.find("3/3 frames (3 skipped)"), std::string::npos) << r.err;
  EXPECT_EQ(fs::last_write_time(out + "/summary/000000.json"), t0);

  // The table: sums over the three frames of the written PNGs, evaluated here with core's
  // evaluator directly.
  auto ds = Dataset::Open(data);
  ASSERT_TRUE(ds.ok());
  SceneFlowEvaluator ev;
  for (const char* id : {"000000", "000001", "000002"}) {
    auto f = ds->Load(id);
    ASSERT_TRUE(f.ok() && f->gt);
    const std::string n = std::string("/") + id + "_10.png";
    auto flow = ReadKittiFlow(out + "/conventional/flow" + n);
    auto d0 = ReadKittiDisparity(out + "/conventional/disp_0" + n);
    auto d1 = ReadKittiDisparity(out + "/conventional/disp_1" + n);
    ASSERT_TRUE(flow.ok() && d0.ok() && d1.ok());
    ASSERT_TRUE(ev.AddFrame(id, SceneFlow{flow->u, flow->v, *d0, *d1}, *f->gt).ok());
  }
  const auto expected = ev.Report().occ;
  const auto mj = nlohmann::json::parse(ReadText(out + "/metrics.json"));
  EXPECT_DOUBLE_EQ(mj["conventional"]["dense"]["D1"].get<double>(),
                   expected[Metric::kD1][Region::kAll].OutlierPercent());
  EXPECT_DOUBLE_EQ(mj["conventional"]["dense"]["SF"].get<double>(),
                   expected[Metric::kSF][Region::kAll].OutlierPercent());
  EXPECT_EQ(mj["conventional"]["dense"]["num_frames"].get<int>(), 3);
  EXPECT_TRUE(mj["network"]["seconds"].is_number());
  const std::string md = ReadText(out + "/metrics.md");
  EXPECT_NE(md.find("over 3 frames"), std::string::npos);
  EXPECT_NE(md.find("| conventional |"), std::string::npos);
  EXPECT_NE(md.find("SF-EPE-3D"), std::string::npos);

  // An interrupted frame (a missing output) is redone; the others are not touched.
  fs::remove(out + "/network/flow/000001_10.png");
  const auto t1 = fs::last_write_time(out + "/summary/000001.json");
  r = RunTool("dlf-batch", flags, dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.err.find("3/3 frames (2 skipped)"), std::string::npos) << r.err;
  EXPECT_TRUE(Complete(out, "000001"));
  EXPECT_NE(fs::last_write_time(out + "/summary/000001.json"), t1);
  EXPECT_EQ(fs::last_write_time(out + "/summary/000000.json"), t0);

  r = RunTool("dlf-batch", flags + " --evaluate_only", dir);
  EXPECT_EQ(r.rc, 0) << r.err;
  r = RunTool("dlf-batch",
              "--root " + data + " --out " + dir + "/fresh --methods conventional --evaluate_only",
              dir);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("incomplete"), std::string::npos) << r.err;
  r = RunTool("dlf-batch", flags + " --shard 2 --num_shards 2", dir);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("--shard"), std::string::npos) << r.err;
}

// Regression (reliability issue, item 6): resuming with other options kept the frames made with
// the old ones. A finished frame is kept only when its summary records the same options (and
// model); otherwise it is redone, and the tool says why.
TEST(DlfBatchTest, ResumeRedoesFramesMadeWithOtherOptions) {
  const std::string dir = MakeDataset("dlf_batch_options", 2);
  const std::string base = "--root " + dir + "/data --out " + dir + "/out --model " + dir +
                           "/demo.safetensors --iterations 2 --methods conventional_refined,network"
                           " --pfm=false --ply=false --pictures=false --panel=false";
  ToolRun r = RunTool("dlf-batch", base + " --levels 1 --threads 1", dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  auto levels = [&](const char* id) {
    const auto j = nlohmann::json::parse(ReadText(dir + "/out/summary/" + id + ".json"));
    return j["options"]["refinement"]["levels"].get<int>();
  };
  EXPECT_EQ(levels("000000"), 1);
  // Threads do not change the estimates: the frames are kept.
  r = RunTool("dlf-batch", base + " --levels 1 --threads 2", dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.err.find("2/2 frames (2 skipped)"), std::string::npos) << r.err;
  // Other levels: both frames are recomputed, and the reason is printed.
  r = RunTool("dlf-batch", base + " --levels 2 --threads 1", dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.err.find("2/2 frames (0 skipped)"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("frame 000000: outputs made with other options ("), std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("refinement.levels: 1 -> 2"), std::string::npos) << r.err;
  EXPECT_EQ(levels("000000"), 2);
  EXPECT_EQ(levels("000001"), 2);
  // Another model file (same path, other bytes): the network frames are redone.
  ASSERT_TRUE(pipeline::WriteDemoWeights(dir + "/demo.safetensors", /*seed=*/7).ok());
  r = RunTool("dlf-batch", base + " --levels 2 --threads 1", dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.err.find("model SHA-256"), std::string::npos) << r.err;
}

TEST(DlfBatchTest, KeepGoingSkipsABadFrame) {
  const std::string dir = MakeDataset("dlf_batch_bad", 3, 500);
  const std::string data = dir + "/data", out = dir + "/out";
  ASSERT_TRUE(WriteKittiDisparity(data + "/lidar_0/000001_10.png",
                                  cv::Mat(96, 320, CV_32FC1, cv::Scalar(kInvalid)))
                  .ok());
  const std::string flags =
      "--root " + data + " --out " + out + " " + FastFlags(dir) +
      " --methods conventional --pfm=false --ply=false --pictures=false --panel=false";
  ToolRun r = RunTool("dlf-batch", flags, dir);  // stops at the bad frame
  EXPECT_EQ(r.rc, 1);
  // The message names the file by its full path (a root-relative one was ambiguous).
  EXPECT_NE(
      r.err.find("dlf-batch: error: frame 000001: " + data + "/lidar_0/000001_10.png: empty LiDAR"),
      std::string::npos)
      << r.err;
  EXPECT_TRUE(Complete(out, "000000") || fs::is_regular_file(out + "/summary/000000.json"));
  EXPECT_FALSE(fs::exists(out + "/summary/000001.json"));
  EXPECT_FALSE(fs::exists(out + "/summary/000002.json"));
  r = RunTool("dlf-batch", flags + " --keep_going", dir);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("1 frame(s) failed: 000001"), std::string::npos) << r.err;
  EXPECT_TRUE(fs::is_regular_file(out + "/summary/000002.json"));
  EXPECT_FALSE(fs::exists(out + "/conventional/flow/000001_10.png"));
  EXPECT_NE(r.out.find("over 2 frames"), std::string::npos) << r.out;
  // Regression (own-data issue, item 8): the failed frames were only on stderr. They are
  // counted in the progress line and written, with their errors, to the output folder.
  EXPECT_NE(r.err.find("(1 skipped, 1 failed)"), std::string::npos) << r.err;
  const auto j = nlohmann::json::parse(ReadText(out + "/failed_frames.json"));
  ASSERT_EQ(j["failed"].size(), 1u);
  EXPECT_EQ(j["failed"][0]["frame"], "000001");
  EXPECT_NE(j["failed"][0]["error"].get<std::string>().find("empty LiDAR"), std::string::npos);
  // Once the frame is repaired, the next run removes the stale list.
  fs::copy_file(data + "/lidar_0/000000_10.png", data + "/lidar_0/000001_10.png",
                fs::copy_options::overwrite_existing);
  r = RunTool("dlf-batch", flags + " --keep_going", dir);
  EXPECT_EQ(r.rc, 0) << r.err;
  EXPECT_FALSE(fs::exists(out + "/failed_frames.json"));
}

// Own-data issue, item 2: the calibration check pooled over a drive. A rig folder of three
// box scenes, dlf-batch with the right rig and with one rotated by 1 degree.
TEST(DlfBatchTest, PoolsTheCalibrationCheckOverTheDriveAndWarns) {
  const std::string dir = MakeDataset("dlf_batch_calib", 1, 500);
  auto run = [&](double tilt_deg, const std::string& out, const std::string& extra) {
    fs::remove_all(dir + "/rig");
    const std::string root = MakeBoxRigFolder(dir, 3, tilt_deg);
    return RunTool("dlf-batch",
                   RigFolderArgs(root) + " --out " + out +
                       " --progress=false --methods conventional --pfm=false --ply=false "
                       "--pictures=false --panel=false " +
                       extra,
                   dir);
  };
  ToolRun r = run(0.0, dir + "/out_right", "");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_EQ(r.err.find("calibration"), std::string::npos) << r.err;
  auto j = nlohmann::json::parse(ReadText(dir + "/out_right/lidar_alignment.json"));
  EXPECT_EQ(j["frames"], 2);  // two pairs: 0000-0001 and 0001-0002
  EXPECT_EQ(j["frame_ids"], nlohmann::json::array({"0000", "0001"}));
  EXPECT_TRUE(j["checked"].get<bool>());
  EXPECT_FALSE(j["looks_wrong"].get<bool>()) << j.dump();

  r = run(1.0, dir + "/out_tilted", "");
  ASSERT_EQ(r.rc, 0) << r.err;  // a warning, not a refusal
  EXPECT_NE(r.err.find("dlf-batch: warning: calibration check (2 frame(s) pooled): the scan's "
                       "depth edges match the image's edges"),
            std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("the LiDAR -> camera calibration looks wrong"), std::string::npos);
  j = nlohmann::json::parse(ReadText(dir + "/out_tilted/lidar_alignment.json"));
  EXPECT_TRUE(j["looks_wrong"].get<bool>()) << j.dump();
  EXPECT_GT(j["gain"].get<double>(), j["warn_threshold"].get<double>());

  r = run(1.0, dir + "/out_off", "--calibration_check_frames=0");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_FALSE(fs::exists(dir + "/out_off/lidar_alignment.json"));
  r = run(0.0, dir + "/out_bad", "--calibration_check_frames=-1");
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("--calibration_check_frames must be >= 0"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace dlf::tooltest
