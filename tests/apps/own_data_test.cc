// Your own data end to end: a rig folder (rig file + images + .pcd / .ply scans), undistorted
// and distorted, a KITTI raw drive through dlf-batch, and the same metrics from dlf-run,
// dlf-batch and dlf-eval for the same estimates.
#include <dlf/calib/kitti_calib.h>
#include <dlf/calib/rig.h>
#include <dlf/core/kitti_png.h>
#include <dlf/core/ply.h>
#include <dlf/core/velodyne.h>

#include "apps/tool_fixture.h"

#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cstring>

namespace dlf::tooltest {
namespace {

using json = nlohmann::json;

void WriteBinaryPcd(const std::string& path, const std::vector<VelodynePoint>& pts) {
  std::ofstream f(path, std::ios::binary);
  f << "# written by own_data_test\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F "
       "F\n"
       "COUNT 1 1 1 1\nWIDTH "
    << pts.size() << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << pts.size()
    << "\nDATA binary\n";
  f.write(reinterpret_cast<const char*>(pts.data()),
          static_cast<std::streamsize>(pts.size() * sizeof(VelodynePoint)));
}

class OwnDataTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new std::string(MakeDataset("own_data", 1));
    const std::string d = data();
    auto kc = calib::ReadKittiCalibration(d + "/calib_cam_to_cam/000000.txt",
                                          d + "/calib_velo_to_cam/000000.txt");
    ASSERT_TRUE(kc.ok()) << kc.message();
    rig_ = new calib::Rig;
    rig_->width = 320;
    rig_->height = 96;
    rig_->camera = kc->camera;
    rig_->camera_from_lidar = kc->camera_from_velodyne;
  }
  static void TearDownTestSuite() {
    delete dir_;
    delete rig_;
  }
  static const std::string& dir() { return *dir_; }
  static std::string data() { return *dir_ + "/data"; }

  // A rig folder from frame 000000: images/a.png, b.png; scans/a.pcd, b.ply (the same points
  // as the dataset's velodyne scans); rig.json. `images` replaces the two images when given.
  static std::string MakeRigFolder(const std::string& name, const calib::Rig& rig,
                                   const cv::Mat& image0 = {}, const cv::Mat& image1 = {}) {
    const std::string root = dir() + "/" + name;
    fs::create_directories(root + "/images");
    fs::create_directories(root + "/scans");
    if (image0.empty()) {
      fs::copy_file(data() + "/image_2/000000_10.png", root + "/images/a.png");
      fs::copy_file(data() + "/image_2/000000_11.png", root + "/images/b.png");
    } else {
      EXPECT_TRUE(cv::imwrite(root + "/images/a.png", image0));
      EXPECT_TRUE(cv::imwrite(root + "/images/b.png", image1));
    }
    auto s0 = ReadVelodyneBin(data() + "/velodyne/000000_10.bin");
    auto s1 = ReadVelodyneBin(data() + "/velodyne/000000_11.bin");
    EXPECT_TRUE(s0.ok() && s1.ok());
    WriteBinaryPcd(root + "/scans/a.pcd", *s0);
    std::vector<PlyPoint> ply;
    for (const VelodynePoint& p : *s1) {
      PlyPoint q;
      q.x = p.x;
      q.y = p.y;
      q.z = p.z;
      ply.push_back(q);
    }
    PlyWriteOptions po;
    po.write_motion = po.write_colour = false;
    EXPECT_TRUE(WritePly(root + "/scans/b.ply", ply, po).ok());
    EXPECT_TRUE(calib::WriteRigFile(root + "/rig.json", rig).ok());
    return root;
  }
  static std::string RigArgs(const std::string& root) {
    return "--rig " + root + "/rig.json --images " + root + "/images --scans " + root + "/scans";
  }
  // Dense metrics of an estimate folder against the dataset's ground truth, by dlf-eval.
  static json Eval(const std::string& est, const std::string& id_from, const std::string& tag) {
    // dlf-eval matches frames by name: copy the estimate under the ground truth's id.
    const std::string renamed = dir() + "/eval_" + tag;
    for (const char* sub : {"flow", "disp_0", "disp_1"}) {
      fs::create_directories(renamed + "/" + sub);
      fs::copy_file(est + "/" + sub + "/" + id_from + "_10.png",
                    renamed + "/" + sub + "/000000_10.png", fs::copy_options::overwrite_existing);
    }
    const ToolRun r = RunTool(
        "dlf-eval", "--gt " + data() + " --est " + renamed + " --json " + renamed + ".json --quiet",
        dir());
    EXPECT_EQ(r.rc, 0) << r.err;
    return json::parse(ReadText(renamed + ".json"));
  }
  static std::string* dir_;
  static calib::Rig* rig_;
};
std::string* OwnDataTest::dir_ = nullptr;
calib::Rig* OwnDataTest::rig_ = nullptr;

const char* kFast =
    " --methods conventional,conventional_refined --pfm=false --ply=false --pictures=false "
    "--panel=false";

TEST_F(OwnDataTest, RigFolderGivesTheVelodyneDatasetResult) {
  // The same pair as a dataset root with velodyne scans and as a rig folder with .pcd / .ply
  // scans and the same calibration: the same estimates, byte for byte.
  const std::string root = dir() + "/velo_only";
  CopyTree(data(), root);
  fs::remove_all(root + "/lidar_0");
  fs::remove_all(root + "/lidar_1");
  const std::string fast = FastFlags(dir()) + kFast;
  ToolRun r = RunTool("dlf-run", "--root " + root + " --out " + dir() + "/out_velo " + fast, dir());
  ASSERT_EQ(r.rc, 0) << r.err;
  const std::string rig = MakeRigFolder("rig_plain", *rig_);
  r = RunTool("dlf-run", RigArgs(rig) + " --out " + dir() + "/out_rig " + fast, dir());
  ASSERT_EQ(r.rc, 0) << r.err;
  for (const char* m : {"conventional", "conventional_refined"})
    for (const char* sub : {"disp_0", "disp_1", "flow"}) {
      const std::string a = ReadText(dir() + "/out_velo/" + m + "/" + sub + "/000000_10.png");
      const std::string b = ReadText(dir() + "/out_rig/" + m + "/" + sub + "/a_10.png");
      EXPECT_FALSE(a.empty());
      EXPECT_EQ(a, b) << m << "/" << sub << " differs between the rig folder and the dataset root";
    }
  // dlf-batch runs the rig folder too (sequence mode), and resumes.
  r = RunTool("dlf-batch",
              RigArgs(rig) + " --out " + dir() + "/out_rig_batch --progress=false " + fast, dir());
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_EQ(ReadText(dir() + "/out_rig/conventional/flow/a_10.png"),
            ReadText(dir() + "/out_rig_batch/conventional/flow/a_10.png"));
  r = RunTool("dlf-batch", RigArgs(rig) + " --out " + dir() + "/out_rig_batch --progress " + fast,
              dir());
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.err.find("(1 skipped)"), std::string::npos) << r.err;
}

TEST_F(OwnDataTest, DistortedImagesAreUndistortedWithTheRigsModel) {
  // Distort the generated (pinhole) images with a strong radial model: each distorted pixel
  // takes the undistorted image at the point cv::undistortPoints gives for it.
  calib::Rig distorted = *rig_;
  distorted.distortion = {-0.25, 0.08, 0.0, 0.0, 0.0};
  const cv::Mat k = (cv::Mat_<double>(3, 3) << distorted.camera.fx, 0, distorted.camera.cx, 0,
                     distorted.camera.fy, distorted.camera.cy, 0, 0, 1);
  std::vector<cv::Point2f> pd, pu;
  for (int y = 0; y < 96; ++y)
    for (int x = 0; x < 320; ++x) pd.emplace_back(static_cast<float>(x), static_cast<float>(y));
  cv::undistortPoints(pd, pu, k, cv::Mat(distorted.distortion), cv::noArray(), k);
  cv::Mat map_x(96, 320, CV_32FC1), map_y(96, 320, CV_32FC1);
  for (int i = 0; i < 96 * 320; ++i) {
    map_x.at<float>(i / 320, i % 320) = pu[i].x;
    map_y.at<float>(i / 320, i % 320) = pu[i].y;
  }
  cv::Mat img[2], warped[2];
  double max_shift = 0;
  for (int i = 0; i < 96 * 320; ++i) max_shift = std::max(max_shift, cv::norm(pu[i] - pd[i]));
  EXPECT_GT(max_shift, 4.0);  // the distortion moves the corners by pixels, not sub-pixels
  for (int t = 0; t < 2; ++t) {
    img[t] =
        cv::imread(data() + "/image_2/000000_1" + std::to_string(t) + ".png", cv::IMREAD_COLOR);
    cv::remap(img[t], warped[t], map_x, map_y, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  }
  const std::string fast = FastFlags(dir()) + kFast;
  const std::string good = MakeRigFolder("rig_distorted", distorted, warped[0], warped[1]);
  ToolRun r = RunTool("dlf-run", RigArgs(good) + " --out " + dir() + "/out_dist " + fast, dir());
  ASSERT_EQ(r.rc, 0) << r.err;
  const std::string ignored = MakeRigFolder("rig_distortion_ignored", *rig_, warped[0], warped[1]);
  r = RunTool("dlf-run", RigArgs(ignored) + " --out " + dir() + "/out_dist_ignored " + fast, dir());
  ASSERT_EQ(r.rc, 0) << r.err;
  const std::string plain = MakeRigFolder("rig_plain_ref", *rig_);
  r = RunTool("dlf-run", RigArgs(plain) + " --out " + dir() + "/out_plain_ref " + fast, dir());
  ASSERT_EQ(r.rc, 0) << r.err;
  // Against the ground truth of the pinhole frame: undistorting gives (nearly) the pinhole
  // result; ignoring the distortion misplaces the LiDAR against the image and costs far more.
  const json ref = Eval(dir() + "/out_plain_ref/conventional", "a", "ref");
  const json und = Eval(dir() + "/out_dist/conventional", "a", "und");
  const json ign = Eval(dir() + "/out_dist_ignored/conventional", "a", "ign");
  // (Measured when written: SF 5.7 % pinhole, 7.4 % undistorted, 16.4 % distortion ignored.)
  const double sf_ref = ref["SF"].get<double>(), sf_und = und["SF"].get<double>(),
               sf_ign = ign["SF"].get<double>();
  EXPECT_LT(sf_und, sf_ref + 3.0) << "undistorted SF " << sf_und << " vs pinhole " << sf_ref;
  EXPECT_GT(sf_ign, sf_und + 5.0) << "ignoring the distortion: SF " << sf_ign << " vs " << sf_und;
  EXPECT_GT(ign["Fl"].get<double>(), 3 * und["Fl"].get<double>());
}

TEST_F(OwnDataTest, ImagesOfAnotherSizeThanTheRigAreRefusedBeforeWriting) {
  calib::Rig wrong = *rig_;
  wrong.width = 640;
  const std::string root = MakeRigFolder("rig_wrong_size", wrong);
  const std::string out = dir() + "/out_wrong_size";
  const ToolRun r =
      RunTool("dlf-run", RigArgs(root) + " --out " + out + " " + FastFlags(dir()) + kFast, dir());
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("images/a.png"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("rig.json"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("640x96"), std::string::npos) << r.err;
  EXPECT_EQ(CountFiles(out), 0);
  // A rig file with a non-numeric field: the file and the field are named.
  std::ofstream(root + "/rig.json")
      << R"({"camera": {"width": 320, "height": 96, "fx": "a lot", "fy": 1, "cx": 0,
                                         "cy": 0}, "camera_from_lidar": [[1,0,0,0],[0,1,0,0],[0,0,1,0]]})";
  const ToolRun bad =
      RunTool("dlf-run", RigArgs(root) + " --out " + out + " " + FastFlags(dir()) + kFast, dir());
  EXPECT_EQ(bad.rc, 1);
  EXPECT_NE(bad.err.find("rig.json: camera.fx: expected a number"), std::string::npos) << bad.err;
  EXPECT_EQ(CountFiles(out), 0);
  // Fewer scans than images.
  fs::remove(root + "/scans/b.ply");
  const ToolRun few =
      RunTool("dlf-batch", RigArgs(root) + " --out " + out + " " + FastFlags(dir()) + kFast, dir());
  EXPECT_EQ(few.rc, 1);
  EXPECT_NE(few.err.find("1 scans for 2 images"), std::string::npos) << few.err;
  EXPECT_EQ(CountFiles(out), 0);
}

TEST_F(OwnDataTest, RunBatchAndEvalReportTheSameMetrics) {
  const std::string out = dir() + "/out_same";
  const std::string fast = FastFlags(dir()) + " --methods conventional --pfm=false --ply=false";
  ToolRun r = RunTool("dlf-run", "--root " + data() + " --out " + out + " " + fast, dir());
  ASSERT_EQ(r.rc, 0) << r.err;
  const json run = json::parse(ReadText(out + "/metrics.json"));
  const json summary = json::parse(ReadText(out + "/summary/000000.json"));
  r = RunTool("dlf-batch", "--root " + data() + " --out " + out + " --evaluate_only " + fast,
              dir());
  ASSERT_EQ(r.rc, 0) << r.err;
  const json batch = json::parse(ReadText(out + "/metrics.json"));
  const json eval = Eval(out + "/conventional", "000000", "same");
  for (const char* k : {"D1", "D2", "Fl", "SF", "SF_EPE"}) {
    const double a = run["conventional"]["dense"][k].get<double>();
    EXPECT_EQ(a, batch["conventional"]["dense"][k].get<double>()) << k << ": dlf-run vs dlf-batch";
    EXPECT_EQ(a, eval[k].get<double>()) << k << ": dlf-run vs dlf-eval";
    EXPECT_EQ(a, summary["methods"]["conventional"]["metrics"][k].get<double>())
        << k << ": table vs summary";
  }
  for (const char* k : {"SF_EPE_3D", "SF_3D", "Fl"})
    EXPECT_EQ(run["conventional"]["sparse"][k], batch["conventional"]["sparse"][k])
        << "sparse " << k;
}

TEST_F(OwnDataTest, KittiRawDriveInSequenceMode) {
  const std::string date = dir() + "/2011_09_28", drive = date + "/2011_09_28_drive_0002_sync";
  fs::create_directories(drive + "/image_02/data");
  fs::create_directories(drive + "/velodyne_points/data");
  fs::copy_file(data() + "/calib_cam_to_cam/000000.txt", date + "/calib_cam_to_cam.txt");
  fs::copy_file(data() + "/calib_velo_to_cam/000000.txt", date + "/calib_velo_to_cam.txt");
  for (int k = 0; k < 3; ++k) {
    const std::string t = k == 1 ? "11" : "10";
    const std::string stem = "000000000" + std::to_string(k);
    fs::copy_file(data() + "/image_2/000000_" + t + ".png",
                  drive + "/image_02/data/" + stem + ".png");
    fs::copy_file(data() + "/velodyne/000000_" + t + ".bin",
                  drive + "/velodyne_points/data/" + stem + ".bin");
  }
  const std::string out = dir() + "/out_raw_batch";
  const std::string fast = FastFlags(dir()) + kFast;
  ToolRun r = RunTool(
      "dlf-batch", "--kitti_raw " + drive + " --out " + out + " --progress=false " + fast, dir());
  ASSERT_EQ(r.rc, 0) << r.err;
  for (const char* id : {"0000000000", "0000000001"})
    EXPECT_TRUE(
        fs::is_regular_file(out + "/conventional_refined/flow/" + std::string(id) + "_10.png"))
        << id;
  EXPECT_NE(r.out.find("none with ground truth"), std::string::npos) << r.out;
  // Shards of the drive: the second shard takes the second pair.
  r = RunTool("dlf-batch",
              "--kitti_raw " + drive + " --frames 0-1 --shard 1 --num_shards 2 --out " + out +
                  "_shard --progress=false " + fast,
              dir());
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_TRUE(fs::is_regular_file(out + "_shard/conventional/flow/0000000001_10.png"));
  EXPECT_FALSE(fs::exists(out + "_shard/conventional/flow/0000000000_10.png"));
  // dlf-batch's default outputs are the light ones: KITTI PNGs, pictures, panel, summary; PFM
  // and PLY on request.
  const std::string light =
      FastFlags(dir()) + " --methods conventional --frames 0-0 --progress=false";
  r = RunTool("dlf-batch", "--kitti_raw " + drive + " --out " + out + "_light " + light, dir());
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_TRUE(fs::is_regular_file(out + "_light/conventional/vis/0000000000_flow.png"));
  EXPECT_TRUE(fs::is_regular_file(out + "_light/panel/0000000000.png"));
  EXPECT_FALSE(fs::exists(out + "_light/conventional/pfm"));
  EXPECT_FALSE(fs::exists(out + "_light/conventional/ply"));
  r = RunTool("dlf-batch", "--kitti_raw " + drive + " --out " + out + "_heavy --ply --pfm " + light,
              dir());
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_TRUE(fs::is_regular_file(out + "_heavy/conventional/ply/0000000000.ply"));
  EXPECT_TRUE(fs::is_regular_file(out + "_heavy/conventional/pfm/0000000000_flow.pfm"));
}

}  // namespace
}  // namespace dlf::tooltest
