// dlf-run end to end on a tiny generated dataset: every output of every method, the explicit-
// files and velodyne modes, and one-line errors with nothing written for bad input.
#include <dlf/core/flo.h>
#include <dlf/core/kitti_png.h>
#include <dlf/core/ply.h>

#include "apps/tool_fixture.h"

#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

namespace dlf::tooltest {
namespace {

class DlfRunTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { dir_ = new std::string(MakeDataset("dlf_run", 1)); }
  static void TearDownTestSuite() { delete dir_; }
  static const std::string& dir() { return *dir_; }
  static std::string data() { return *dir_ + "/data"; }
  // Expects a failed run: exit 1, exactly one line "dlf-run: error: ..." containing `needle`,
  // and no file under `out`.
  static void ExpectError(const std::string& args, const std::string& needle,
                          const std::string& out) {
    const ToolRun r = RunTool("dlf-run", args + " --out " + out, dir());
    EXPECT_EQ(r.rc, 1) << args;
    EXPECT_EQ(r.err.rfind("dlf-run: error: ", 0), 0u) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_NE(r.err.find(needle), std::string::npos) << "expected '" << needle << "' in: " << r.err;
    EXPECT_EQ(CountFiles(out), 0) << out;
  }
  static std::string* dir_;
};
std::string* DlfRunTest::dir_ = nullptr;

TEST_F(DlfRunTest, AllMethodsWriteEveryOutput) {
  const std::string out = dir() + "/out_all";
  const ToolRun r = RunTool(
      "dlf-run",
      "--root " + data() + " --out " + out + " " + FastFlags(dir()) + " --pfm --ply --ply_stride 2",
      dir());
  ASSERT_EQ(r.rc, 0) << r.err;
  for (const char* m : {"network", "network_refined", "conventional", "conventional_refined"}) {
    const std::string d = out + "/" + m;
    for (const char* f : {"/flow/000000_10.png", "/disp_0/000000_10.png", "/disp_1/000000_10.png",
                          "/pfm/000000_flow.pfm", "/pfm/000000_disp_0.pfm",
                          "/pfm/000000_disp_1.pfm", "/vis/000000_flow.png",
                          "/vis/000000_disp_0.png", "/vis/000000_sf_error.png", "/ply/000000.ply"})
      EXPECT_TRUE(fs::is_regular_file(d + f)) << d + f;
    EXPECT_FALSE(fs::exists(d + "/flo")) << "no .flo unless --flo";
    auto d0 = ReadKittiDisparity(d + "/disp_0/000000_10.png");
    ASSERT_TRUE(d0.ok());
    EXPECT_EQ(d0->size(), cv::Size(320, 96));
  }
  EXPECT_TRUE(fs::is_regular_file(out + "/panel/000000.png"));
  // PLY at stride 2: at most 160 x 48 points, each with motion and colour.
  auto ply = ReadPly(out + "/conventional/ply/000000.ply");
  ASSERT_TRUE(ply.ok()) << ply.message();
  EXPECT_LE(ply->points.size(), 160u * 48u);
  EXPECT_GT(ply->points.size(), 160u * 48u * 8 / 10);
  EXPECT_TRUE(ply->has_motion && ply->has_colour);
  // Summary: stage times, refinement summaries (one level, as asked), per-method metrics.
  const auto j = nlohmann::json::parse(ReadText(out + "/summary/000000.json"));
  for (const char* k : {"network", "conventional", "densify_anchors", "network_refined",
                        "conventional_refined", "total"})
    EXPECT_TRUE(j["stage_seconds"].contains(k)) << k;
  EXPECT_EQ(j["methods"]["network_refined"]["refinement"]["levels"].size(), 1u);
  EXPECT_EQ(
      j["methods"]["network_refined"]["refinement"]["levels"][0]["iterations"].get<int>() <= 2,
      true);
  EXPECT_EQ(j["lidar_points"][0].get<int>(), 1500);
  EXPECT_EQ(j["model"], dir() + "/demo.safetensors");
  // Provenance: the model file's SHA-256 (as sha256sum prints it), the version, the options.
  ASSERT_EQ(
      std::system(("sha256sum " + dir() + "/demo.safetensors > " + dir() + "/sha256.txt").c_str()),
      0);
  EXPECT_EQ(j["model_sha256"].get<std::string>(), ReadText(dir() + "/sha256.txt").substr(0, 64));
  const ToolRun version = RunTool("dlf-run", "--version", dir());
  EXPECT_NE(version.out.find(j["version"].get<std::string>()), std::string::npos) << version.out;
  EXPECT_EQ(j["options"]["methods"].size(), 4u);
  EXPECT_EQ(j["options"]["refinement"]["levels"].get<int>(), 1);
  EXPECT_EQ(j["options"]["conventional"]["densify"].get<std::string>(), "epic");
  // The conventional baseline on exact LiDAR: few disparity outliers against the ground truth.
  EXPECT_LT(j["methods"]["conventional"]["metrics"]["D1"].get<double>(), 20.0);
  // The table: one row per method, also printed.
  const std::string md = ReadText(out + "/metrics.md");
  for (const char* row :
       {"| network |", "| network + refined |", "| conventional |", "| conventional + refined |"}) {
    EXPECT_NE(md.find(row), std::string::npos) << row;
    EXPECT_NE(r.out.find(row), std::string::npos) << row;
  }
  const auto mj = nlohmann::json::parse(ReadText(out + "/metrics.json"));
  EXPECT_DOUBLE_EQ(mj["conventional"]["dense"]["D1"].get<double>(),
                   j["methods"]["conventional"]["metrics"]["D1"].get<double>());
}

// Regression (own-data issue, item 5): dlf-run wrote PFM and PLY by default (about 99 MB per
// KITTI frame for four methods); now, as dlf-batch, on request. Without arguments it prints its
// usage instead of "--out is required"; --help names no source path.
TEST_F(DlfRunTest, LightOutputsByDefaultAndUsageWithoutArguments) {
  const std::string out = dir() + "/out_light";
  ToolRun r = RunTool(
      "dlf-run",
      "--root " + data() + " --out " + out + " " + FastFlags(dir()) + " --methods conventional",
      dir());
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_TRUE(fs::is_regular_file(out + "/conventional/flow/000000_10.png"));
  EXPECT_TRUE(fs::is_regular_file(out + "/conventional/vis/000000_flow.png"));
  EXPECT_FALSE(fs::exists(out + "/conventional/pfm"));
  EXPECT_FALSE(fs::exists(out + "/conventional/ply"));
  r = RunTool("dlf-run", "", dir());
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("dlf-run --root DIR"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("-out ("), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("is required"), std::string::npos) << r.err;
  r = RunTool("dlf-run", "--help", dir());
  EXPECT_EQ(r.rc, 0);
  EXPECT_EQ(r.out.find("Flags from"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("/apps/"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("about 12 MB per method and frame"), std::string::npos) << r.out;
  for (const char* form : {"--helpshort", "-helpfull", "-help"}) {
    r = RunTool("dlf-run", form, dir());
    EXPECT_EQ(r.rc, 0) << form;
    EXPECT_EQ(r.out.find("Flags from"), std::string::npos) << form << ": " << r.out;
    EXPECT_NE(r.out.find("-out ("), std::string::npos) << form << ": " << r.out;
  }
}

// The free pixels' fall-back to the static background (RefinementOptions::free_to_static)
// applies to conventional + refined; network + refined keeps its free pixels unless
// --network_free_to_static (docs/defaults.md). Read off the summaries' scene-model counts.
TEST_F(DlfRunTest, FreePixelsGoStaticForTheConventionalStartOnly) {
  auto free_pixels = [&](const std::string& flags, const char* method) {
    const std::string out = dir() + "/out_free" + std::to_string(std::hash<std::string>{}(flags));
    // The default model: the demo weights' flow gives no camera motion, so no scene model.
    const ToolRun r = RunTool("dlf-run",
                              "--root " + data() + " --out " + out +
                                  " --levels 1 --iterations 2 --threads 1 --pictures=false "
                                  "--panel=false --methods conventional_refined,network_refined " +
                                  flags,
                              dir());
    EXPECT_EQ(r.rc, 0) << r.err;
    const nlohmann::json j =
        nlohmann::json::parse(ReadText(out + "/summary/000000.json"), nullptr, false);
    const nlohmann::json& rs = j["methods"][method]["refinement"];
    EXPECT_TRUE(rs.value("scene_model_used", false)) << rs.dump();
    EXPECT_EQ(j["options"]["network_free_to_static"],
              flags.find("network_free") != std::string::npos);
    // The motion-stereo gate is the network start's only, by default (docs/defaults.md).
    EXPECT_EQ(j["options"]["conventional_motion_stereo_gate"], false);
    return rs.value("free_pixels", -1);
  };
  const int conv_default = free_pixels("", "conventional_refined");
  const int conv_off = free_pixels("--refine free_to_static=false", "conventional_refined");
  // The default model's flow fits the camera motion on every pixel of this frame (no free
  // pixel to count), so a sceptical static prior makes some pixels move for both runs.
  const std::string sceptical = "--refine static_prior_logodds=-3";
  const int net_default = free_pixels(sceptical, "network_refined");
  const int net_on = free_pixels(sceptical + " --network_free_to_static", "network_refined");
  EXPECT_LT(conv_default, conv_off);  // free pixels near the LiDAR went static
  EXPECT_LT(net_on, net_default);
  EXPECT_GT(net_default, 0);
}

TEST_F(DlfRunTest, FloOnRequestHoldsTheKittiFlow) {
  const std::string out = dir() + "/out_flo";
  const ToolRun r =
      RunTool("dlf-run",
              "--root " + data() + " --out " + out + " " + FastFlags(dir()) +
                  " --methods conventional --flo --pfm=false --ply=false --pictures=false",
              dir());
  ASSERT_EQ(r.rc, 0) << r.err;
  // The .flo holds the estimate in float; the KITTI PNG the same to 1/64 px.
  auto flo = ReadFlo(out + "/conventional/flo/000000_10.flo");
  auto png = ReadKittiFlow(out + "/conventional/flow/000000_10.png");
  ASSERT_TRUE(flo.ok() && png.ok()) << flo.message() << png.message();
  int compared = 0;
  for (int y = 0; y < png->u.rows; ++y)
    for (int x = 0; x < png->u.cols; ++x) {
      const float a = flo->u.at<float>(y, x), b = png->u.at<float>(y, x);
      EXPECT_EQ(std::isnan(a), std::isnan(b));
      if (!std::isnan(a)) {
        EXPECT_NEAR(a, b, 1.0 / 64 + 1e-4);
        ++compared;
      }
    }
  EXPECT_GT(compared, 320 * 96 / 2);
}

TEST_F(DlfRunTest, ExplicitFilesGiveTheDatasetResult) {
  const std::string ds_out = dir() + "/out_ds", ex_out = dir() + "/out_explicit";
  const std::string fast =
      FastFlags(dir()) + " --methods conventional --pfm=false --ply=false --pictures=false";
  ASSERT_EQ(RunTool("dlf-run", "--root " + data() + " --out " + ds_out + " " + fast, dir()).rc, 0);
  const std::string d = data();
  const ToolRun r =
      RunTool("dlf-run",
              "--image0 " + d + "/image_2/000000_10.png --image1 " + d +
                  "/image_2/000000_11.png --lidar0 " + d + "/lidar_0/000000_10.png --lidar1 " + d +
                  "/lidar_1/000000_10.png --calib_cam_to_cam " + d +
                  "/calib_cam_to_cam/000000.txt --calib_velo_to_cam " + d +
                  "/calib_velo_to_cam/000000.txt --id 000123 --out " + ex_out + " " + fast,
              dir());
  ASSERT_EQ(r.rc, 0) << r.err;
  auto a = ReadKittiDisparity(ds_out + "/conventional/disp_0/000000_10.png");
  auto b = ReadKittiDisparity(ex_out + "/conventional/disp_0/000123_10.png");
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_LT(cv::norm(*a, *b, cv::NORM_INF), 1e-3);
  EXPECT_FALSE(fs::exists(ex_out + "/metrics.md"));  // no ground truth in this mode
}

TEST_F(DlfRunTest, VelodyneScansWithCalibration) {
  const std::string root = dir() + "/velo";
  CopyTree(data(), root);
  fs::remove_all(root + "/lidar_0");
  fs::remove_all(root + "/lidar_1");
  const std::string out = dir() + "/out_velo";
  const ToolRun r = RunTool("dlf-run",
                            "--root " + root + " --out " + out + " " + FastFlags(dir()) +
                                " --methods conventional --ply=false",
                            dir());
  ASSERT_EQ(r.rc, 0) << r.err;
  const auto j = nlohmann::json::parse(ReadText(out + "/summary/000000.json"));
  // The scans hold the same 1500 points; projected back, (nearly) all land in the image.
  EXPECT_GT(j["lidar_points"][0].get<int>(), 1400);
  EXPECT_LE(j["lidar_points"][0].get<int>(), 1500);
  EXPECT_EQ(j["lidar_sources"][0].get<std::string>(), root + "/velodyne/000000_10.bin");
  EXPECT_EQ(r.err.find("raster and a velodyne scan"), std::string::npos) << r.err;
}

// Regression (own-data issue, item 3): with rasters and scans under --root the rasters won
// silently and the summary did not say which LiDAR was used.
TEST_F(DlfRunTest, RastersAndScansTogetherAreNamedAndWarnedAbout) {
  const std::string out = dir() + "/out_both";
  ASSERT_TRUE(fs::exists(data() + "/velodyne/000000_10.bin"));
  const ToolRun r = RunTool("dlf-run",
                            "--root " + data() + " --out " + out + " " + FastFlags(dir()) +
                                " --methods conventional --ply=false --pfm=false",
                            dir());
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.err.find("time t has a LiDAR raster and a velodyne scan; using the raster"),
            std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("time t+1 has a LiDAR raster"), std::string::npos) << r.err;
  const auto j = nlohmann::json::parse(ReadText(out + "/summary/000000.json"));
  EXPECT_EQ(j["lidar_sources"][1].get<std::string>(), data() + "/lidar_1/000000_10.png");
}

TEST_F(DlfRunTest, KittiRawDriveGivesTheVelodyneDatasetResult) {
  // The same frame pair as a KITTI raw drive (date-level calibration, image_02/data and
  // velodyne_points/data) and as a dataset root with velodyne scans only.
  const std::string root = dir() + "/velo_only";
  CopyTree(data(), root);
  fs::remove_all(root + "/lidar_0");
  fs::remove_all(root + "/lidar_1");
  const std::string date = dir() + "/2011_09_26", drive = date + "/2011_09_26_drive_0001_sync";
  fs::create_directories(drive + "/image_02/data");
  fs::create_directories(drive + "/velodyne_points/data");
  fs::copy_file(root + "/calib_cam_to_cam/000000.txt", date + "/calib_cam_to_cam.txt");
  fs::copy_file(root + "/calib_velo_to_cam/000000.txt", date + "/calib_velo_to_cam.txt");
  fs::copy_file(root + "/image_2/000000_10.png", drive + "/image_02/data/0000000000.png");
  fs::copy_file(root + "/image_2/000000_11.png", drive + "/image_02/data/0000000001.png");
  fs::copy_file(root + "/velodyne/000000_10.bin", drive + "/velodyne_points/data/0000000000.bin");
  fs::copy_file(root + "/velodyne/000000_11.bin", drive + "/velodyne_points/data/0000000001.bin");
  const std::string fast =
      FastFlags(dir()) + " --methods conventional,conventional_refined --pfm=false --ply=false";
  const std::string ds_out = dir() + "/out_velo_ds", raw_out = dir() + "/out_raw";
  ToolRun r =
      RunTool("dlf-run", "--root " + root + " --frames 000000 --out " + ds_out + " " + fast, dir());
  ASSERT_EQ(r.rc, 0) << r.err;
  r = RunTool("dlf-run", "--kitti_raw " + drive + " --frames 0-0 --out " + raw_out + " " + fast,
              dir());
  ASSERT_EQ(r.rc, 0) << r.err;
  for (const char* m : {"conventional", "conventional_refined"})
    for (const char* sub : {"disp_0", "disp_1", "flow"}) {
      const std::string a = ReadText(ds_out + "/" + m + "/" + sub + "/000000_10.png");
      const std::string b = ReadText(raw_out + "/" + m + "/" + sub + "/0000000000_10.png");
      EXPECT_FALSE(a.empty());
      EXPECT_EQ(a, b) << m << "/" << sub << " differs between the raw drive and the dataset root";
    }
  // A drive whose last image has no scan is refused before anything is written.
  fs::copy_file(root + "/image_2/000000_11.png", drive + "/image_02/data/0000000002.png");
  r = RunTool("dlf-run", "--kitti_raw " + drive + " --out " + dir() + "/out_raw_bad " + fast,
              dir());
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("0000000002.bin"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir() + "/out_raw_bad"));
}

// Own-data issue, item 2: with several frames dlf-run pools their scans into one calibration
// check, as dlf-batch does (a rig folder of box scenes, the rig 1 degree off); one frame is
// checked alone only.
TEST_F(DlfRunTest, SeveralFramesPoolTheCalibrationCheck) {
  const std::string tmp = dlf::testing::MakeTempDir("dlf_run_calib");
  const std::string root = MakeBoxRigFolder(tmp, 3, 1.0);
  const std::string flags = RigFolderArgs(root) + " " + FastFlags(dir()) +
                            " --methods conventional --pictures=false --panel=false";
  ToolRun r = RunTool("dlf-run", flags + " --out " + tmp + "/out", tmp);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.err.find("dlf-run: warning: calibration check (2 frame(s) pooled)"),
            std::string::npos)
      << r.err;
  const auto j = nlohmann::json::parse(ReadText(tmp + "/out/lidar_alignment.json"));
  EXPECT_TRUE(j["looks_wrong"].get<bool>()) << j.dump();
  r = RunTool("dlf-run", flags + " --frames 0000 --out " + tmp + "/out_one", tmp);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_EQ(r.err.find("calibration check ("), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(tmp + "/out_one/lidar_alignment.json"));
  EXPECT_EQ(r.err.find("is not checked"), std::string::npos) << r.err;  // the dense scan is
  // A single pair whose scan is too sparse in depth edges to judge alone gets a note saying
  // so (here every 41st point of the box scene's scan: no neighbours within 8 px).
  const std::string sparse = tmp + "/sparse";
  fs::create_directories(sparse + "/scans");
  fs::copy(root + "/images", sparse + "/images");
  fs::copy_file(root + "/rig.json", sparse + "/rig.json");
  for (const char* name : {"0000", "0001"}) {
    auto scan = ReadVelodyneBin(root + "/scans/" + name + ".bin");
    ASSERT_TRUE(scan.ok());
    std::vector<VelodynePoint> thin;
    for (size_t i = 0; i < scan->size(); i += 41) thin.push_back((*scan)[i]);
    ASSERT_TRUE(WriteVelodyneBin(sparse + "/scans/" + name + ".bin", thin).ok());
  }
  fs::remove(sparse + "/images/0002.png");
  r = RunTool("dlf-run",
              RigFolderArgs(sparse) + " " + FastFlags(dir()) +
                  " --methods conventional --pictures=false --panel=false --out " + tmp +
                  "/out_sparse",
              tmp);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.err.find("dlf-run: note: frame 0000: the LiDAR -> camera calibration is not "
                       "checked"),
            std::string::npos)
      << r.err;
  r = RunTool("dlf-run", flags + " --calibration_check_frames=-2 --out " + tmp + "/out_bad", tmp);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("--calibration_check_frames must be >= 0 (got -2)"), std::string::npos)
      << r.err;
}

TEST_F(DlfRunTest, BadInputIsOneLineAndWritesNothing) {
  const std::string conv = FastFlags(dir()) + " --methods conventional";
  ExpectError("--root " + dir() + "/nope " + conv, dir() + "/nope", dir() + "/e_root");
  ExpectError("--image0 " + data() + "/image_2/000000_10.png --image1 " + dir() +
                  "/missing.png --lidar0 " + data() + "/lidar_0/000000_10.png --lidar1 " + data() +
                  "/lidar_1/000000_10.png " + conv,
              "missing.png", dir() + "/e_missing");
  ExpectError("--root " + data() + " --frames 000009 " + conv, "000009", dir() + "/e_frame");
  ExpectError("--root " + data() + " --methods netwerk", "netwerk", dir() + "/e_methods");
  ExpectError("--root " + data() + " " + FastFlags(dir()) + " --methods network --model " + dir() +
                  "/none.safetensors",
              dir() + "/none.safetensors", dir() + "/e_model");

  // Mismatched sizes: a LiDAR raster of another size.
  const std::string sizes = dir() + "/sizes";
  CopyTree(data(), sizes);
  ASSERT_TRUE(WriteKittiDisparity(sizes + "/lidar_0/000000_10.png",
                                  cv::Mat(48, 160, CV_32FC1, cv::Scalar(10)))
                  .ok());
  ExpectError("--root " + sizes + " " + conv, "lidar_0/000000_10.png", dir() + "/e_sizes");

  // Empty LiDAR: a raster without a single point.
  const std::string empty = dir() + "/empty";
  CopyTree(data(), empty);
  ASSERT_TRUE(WriteKittiDisparity(empty + "/lidar_1/000000_10.png",
                                  cv::Mat(96, 320, CV_32FC1, cv::Scalar(kInvalid)))
                  .ok());
  ExpectError("--root " + empty + " " + conv, "empty LiDAR", dir() + "/e_empty");

  // Unreadable calibration (velodyne mode needs it).
  const std::string calib = dir() + "/calib";
  CopyTree(data(), calib);
  fs::remove_all(calib + "/lidar_0");
  fs::remove_all(calib + "/lidar_1");
  std::ofstream(calib + "/calib_cam_to_cam/000000.txt") << "P_rect_02: 1 2 three\n";
  ExpectError("--root " + calib + " " + conv, "calib_cam_to_cam/000000.txt", dir() + "/e_calib");

  // An output folder that cannot be created (its parent is a file).
  std::ofstream(dir() + "/a_file") << "x";
  const ToolRun r = RunTool(
      "dlf-run", "--root " + data() + " " + conv + " --out " + dir() + "/a_file/out", dir());
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("output folder cannot be"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
}

}  // namespace
}  // namespace dlf::tooltest
