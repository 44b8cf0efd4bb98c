#include <dlf/core/dataset.h>

#include <dlf/core/file_util.h>
#include <dlf/core/kitti_png.h>
#include <dlf/core/velodyne.h>

#include "common/test_util.h"

#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

namespace dlf {
namespace {

namespace fs = std::filesystem;
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr int kW = 6, kH = 4;

using testing::Contains;

cv::Mat TestImage(int seed, int w = kW, int h = kH) {
  cv::Mat m(h, w, CV_8UC3);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) m.at<cv::Vec3b>(r, c) = cv::Vec3b(seed + r, 10 * c, 200 - seed);
  return m;
}

// Disparity with values exactly representable in the KITTI encoding (k / 256), NaN on a pattern.
cv::Mat TestDisparity(float base, int w = kW, int h = kH) {
  cv::Mat d(h, w, CV_32FC1);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c)
      d.at<float>(r, c) = (r + c) % 3 == 0 ? kNaN : base + (r * w + c) / 256.0f;
  return d;
}

cv::Mat TestFlow(float base) {
  cv::Mat f(kH, kW, CV_32FC1);
  for (int r = 0; r < kH; ++r)
    for (int c = 0; c < kW; ++c)
      f.at<float>(r, c) = (r * c) % 4 == 1 ? kNaN : base + (r - c) / 64.0f;
  return f;
}

void ExpectSamePlane(const cv::Mat& a, const cv::Mat& b) {
  ASSERT_EQ(a.size(), b.size());
  for (int r = 0; r < a.rows; ++r)
    for (int c = 0; c < a.cols; ++c) {
      const float x = a.at<float>(r, c), y = b.at<float>(r, c);
      if (std::isnan(x))
        EXPECT_TRUE(std::isnan(y)) << r << "," << c;
      else
        EXPECT_EQ(x, y) << r << "," << c;
    }
}

struct TinyDataset {
  std::string root;
  cv::Mat img0, img1, lidar0, lidar1, occ0, occ1, noc0, flow_u, flow_v, obj;
};

// Frames 000000 (everything) and 000001 (images only); 000002 lacks its _11 image.
TinyDataset MakeTinyDataset() {
  TinyDataset t;
  t.root = testing::MakeTempDir("dataset");
  for (const char* d :
       {"image_2", "lidar_0", "lidar_1", "velodyne", "calib_cam_to_cam", "calib_velo_to_cam",
        "disp_occ_0", "disp_occ_1", "flow_occ", "disp_noc_0", "obj_map"})
    EXPECT_TRUE(MakeDirectories(t.root + "/" + d).ok());
  t.img0 = TestImage(1);
  t.img1 = TestImage(2);
  EXPECT_TRUE(WriteRgbImage(t.root + "/image_2/000000_10.png", t.img0).ok());
  EXPECT_TRUE(WriteRgbImage(t.root + "/image_2/000000_11.png", t.img1).ok());
  EXPECT_TRUE(WriteRgbImage(t.root + "/image_2/000001_10.png", TestImage(3)).ok());
  EXPECT_TRUE(WriteRgbImage(t.root + "/image_2/000001_11.png", TestImage(4)).ok());
  EXPECT_TRUE(WriteRgbImage(t.root + "/image_2/000002_10.png", TestImage(5)).ok());
  { std::ofstream(t.root + "/image_2/notes.txt") << "not a frame"; }
  t.lidar0 = TestDisparity(10.0f);
  t.lidar1 = TestDisparity(11.0f);
  t.occ0 = TestDisparity(20.0f);
  t.occ1 = TestDisparity(21.0f);
  t.noc0 = TestDisparity(30.0f);
  t.flow_u = TestFlow(-3.0f);
  t.flow_v = TestFlow(2.5f);
  t.obj = cv::Mat(kH, kW, CV_8UC1, cv::Scalar(0));
  t.obj.at<uint8_t>(1, 2) = 3;
  EXPECT_TRUE(WriteKittiDisparity(t.root + "/lidar_0/000000_10.png", t.lidar0).ok());
  EXPECT_TRUE(WriteKittiDisparity(t.root + "/lidar_1/000000_10.png", t.lidar1).ok());
  EXPECT_TRUE(WriteKittiDisparity(t.root + "/disp_occ_0/000000_10.png", t.occ0).ok());
  EXPECT_TRUE(WriteKittiDisparity(t.root + "/disp_occ_1/000000_10.png", t.occ1).ok());
  EXPECT_TRUE(WriteKittiDisparity(t.root + "/disp_noc_0/000000_10.png", t.noc0).ok());
  EXPECT_TRUE(WriteKittiFlow(t.root + "/flow_occ/000000_10.png", t.flow_u, t.flow_v).ok());
  EXPECT_TRUE(WriteImageAtomically(t.root + "/obj_map/000000_10.png", t.obj).ok());
  EXPECT_TRUE(WriteVelodyneBin(t.root + "/velodyne/000000_10.bin", {{1, 2, 3, 0.5f}}).ok());
  EXPECT_TRUE(WriteVelodyneBin(t.root + "/velodyne/000000_11.bin", {{4, 5, 6, 0.5f}}).ok());
  { std::ofstream(t.root + "/calib_cam_to_cam/000000.txt") << "calib\n"; }
  { std::ofstream(t.root + "/calib_velo_to_cam/000000.txt") << "calib\n"; }
  return t;
}

TEST(DatasetTest, EnumeratesFramesWithBothImages) {
  const TinyDataset t = MakeTinyDataset();
  auto ds = Dataset::Open(t.root + "/");  // trailing slash is accepted
  ASSERT_TRUE(ds.ok()) << ds.message();
  EXPECT_EQ(ds->frame_ids(), (std::vector<std::string>{"000000", "000001"}));
  EXPECT_EQ(ds->Path("disp_occ_0", "000000"), t.root + "/disp_occ_0/000000_10.png");
  EXPECT_EQ(ds->Path("calib_cam_to_cam", "000000", ".txt"),
            t.root + "/calib_cam_to_cam/000000.txt");
}

TEST(DatasetTest, LoadsEverythingThatWasWritten) {
  const TinyDataset t = MakeTinyDataset();
  auto ds = Dataset::Open(t.root);
  ASSERT_TRUE(ds.ok()) << ds.message();
  auto f = ds->Load("000000");
  ASSERT_TRUE(f.ok()) << f.message();
  EXPECT_EQ(f->id, "000000");
  ASSERT_EQ(f->image0.type(), CV_8UC3);
  EXPECT_EQ(cv::norm(f->image0, t.img0, cv::NORM_INF), 0.0);  // R, G, B order preserved
  EXPECT_EQ(cv::norm(f->image1, t.img1, cv::NORM_INF), 0.0);
  ExpectSamePlane(f->lidar0, t.lidar0);
  ExpectSamePlane(f->lidar1, t.lidar1);
  EXPECT_EQ(f->velodyne0_path, t.root + "/velodyne/000000_10.bin");
  EXPECT_EQ(f->velodyne1_path, t.root + "/velodyne/000000_11.bin");
  EXPECT_EQ(f->calib_cam_to_cam_path, t.root + "/calib_cam_to_cam/000000.txt");
  EXPECT_EQ(f->calib_velo_to_cam_path, t.root + "/calib_velo_to_cam/000000.txt");
  ASSERT_TRUE(f->gt.has_value());
  ExpectSamePlane(f->gt->occ.d0, t.occ0);
  ExpectSamePlane(f->gt->occ.d1, t.occ1);
  ExpectSamePlane(f->gt->occ.u, t.flow_u);
  ExpectSamePlane(f->gt->occ.v, t.flow_v);
  ASSERT_TRUE(f->gt->noc.has_value());
  ExpectSamePlane(f->gt->noc->d0, t.noc0);
  EXPECT_TRUE(f->gt->noc->d1.empty());  // disp_noc_1 absent
  EXPECT_TRUE(f->gt->noc->u.empty());   // flow_noc absent
  EXPECT_EQ(cv::norm(f->gt->obj_map, t.obj, cv::NORM_INF), 0.0);

  auto no_gt = ds->Load("000000", /*load_ground_truth=*/false);
  ASSERT_TRUE(no_gt.ok()) << no_gt.message();
  EXPECT_FALSE(no_gt->gt.has_value());
  EXPECT_FALSE(no_gt->lidar0.empty());
}

TEST(DatasetTest, FrameWithoutOptionalFiles) {
  const TinyDataset t = MakeTinyDataset();
  auto ds = Dataset::Open(t.root);
  ASSERT_TRUE(ds.ok());
  auto f = ds->Load("000001");
  ASSERT_TRUE(f.ok()) << f.message();
  EXPECT_FALSE(f->image0.empty());
  EXPECT_TRUE(f->lidar0.empty());
  EXPECT_TRUE(f->lidar1.empty());
  EXPECT_TRUE(f->velodyne0_path.empty());
  EXPECT_TRUE(f->calib_cam_to_cam_path.empty());
  EXPECT_FALSE(f->gt.has_value());
}

TEST(DatasetTest, SelectValidatesIds) {
  const TinyDataset t = MakeTinyDataset();
  auto ds = Dataset::Open(t.root);
  ASSERT_TRUE(ds.ok());
  auto all = ds->Select({});
  ASSERT_TRUE(all.ok());
  EXPECT_EQ(all->size(), 2u);
  auto one = ds->Select({"000001"});
  ASSERT_TRUE(one.ok());
  EXPECT_EQ(*one, std::vector<std::string>{"000001"});
  auto missing = ds->Select({"000000", "000002"});  // 000002 has no _11 image
  ASSERT_FALSE(missing.ok());
  EXPECT_TRUE(Contains(missing.message(), "000002")) << missing.message();
  auto twice = ds->Select({"000000", "000000"});
  EXPECT_FALSE(twice.ok());
  auto load = ds->Load("123456");
  ASSERT_FALSE(load.ok());
  EXPECT_TRUE(Contains(load.message(), "123456")) << load.message();
}

TEST(DatasetBadInputTest, MissingOrInvalidRoot) {
  auto a = Dataset::Open("/nonexistent/dlf_dataset");
  ASSERT_FALSE(a.ok());
  EXPECT_TRUE(Contains(a.message(), "/nonexistent/dlf_dataset")) << a.message();
  const std::string dir = testing::MakeTempDir("dataset");
  auto b = Dataset::Open(dir);  // no image_2/
  ASSERT_FALSE(b.ok());
  EXPECT_TRUE(Contains(b.message(), "image_2")) << b.message();
  { std::ofstream(dir + "/file") << "x"; }
  EXPECT_FALSE(Dataset::Open(dir + "/file").ok());
}

TEST(DatasetBadInputTest, SizeMismatchNamesTheFileAndBothSizes) {
  const TinyDataset t = MakeTinyDataset();
  ASSERT_TRUE(
      WriteKittiDisparity(t.root + "/disp_occ_0/000000_10.png", TestDisparity(5.0f, kW - 1, kH))
          .ok());
  auto ds = Dataset::Open(t.root);
  ASSERT_TRUE(ds.ok());
  auto f = ds->Load("000000");
  ASSERT_FALSE(f.ok());
  EXPECT_TRUE(Contains(f.message(), "disp_occ_0/000000_10.png")) << f.message();
  EXPECT_TRUE(Contains(f.message(), "5x4")) << f.message();
  EXPECT_TRUE(Contains(f.message(), "6x4")) << f.message();
  // Without GT the frame still loads.
  EXPECT_TRUE(ds->Load("000000", false).ok());
}

TEST(DatasetBadInputTest, MismatchedLidarAndImages) {
  TinyDataset t = MakeTinyDataset();
  ASSERT_TRUE(
      WriteKittiDisparity(t.root + "/lidar_1/000000_10.png", TestDisparity(5.0f, kW, kH + 2)).ok());
  auto ds = Dataset::Open(t.root);
  ASSERT_TRUE(ds.ok());
  auto f = ds->Load("000000", false);
  ASSERT_FALSE(f.ok());
  EXPECT_TRUE(Contains(f.message(), "lidar_1/000000_10.png")) << f.message();
  EXPECT_TRUE(Contains(f.message(), "6x6")) << f.message();

  ASSERT_TRUE(WriteRgbImage(t.root + "/image_2/000001_11.png", TestImage(4, kW + 1, kH)).ok());
  auto g = ds->Load("000001");
  ASSERT_FALSE(g.ok());
  EXPECT_TRUE(Contains(g.message(), "image_2/000001_11.png")) << g.message();
  EXPECT_TRUE(Contains(g.message(), "7x4")) << g.message();
}

TEST(DatasetBadInputTest, CorruptFilesInAFrame) {
  const TinyDataset t = MakeTinyDataset();
  auto ds = Dataset::Open(t.root);
  ASSERT_TRUE(ds.ok());
  // flow_occ replaced by an 8-bit colour PNG.
  ASSERT_TRUE(cv::imwrite(t.root + "/flow_occ/000000_10.png",
                          cv::Mat(kH, kW, CV_8UC3, cv::Scalar(1, 2, 3))));
  auto f = ds->Load("000000");
  ASSERT_FALSE(f.ok());
  EXPECT_TRUE(Contains(f.message(), "flow_occ/000000_10.png")) << f.message();
  EXPECT_TRUE(Contains(f.message(), "8-bit")) << f.message();
  // A truncated image.
  {
    std::ofstream(t.root + "/image_2/000001_10.png", std::ios::binary)
        .write("\x89PNG\r\n\x1a\n", 8);
  }
  auto g = ds->Load("000001");
  ASSERT_FALSE(g.ok());
  EXPECT_TRUE(Contains(g.message(), "image_2/000001_10.png")) << g.message();
  // An image deleted after Open.
  fs::remove(t.root + "/image_2/000001_11.png");
  auto h = ds->Load("000001");
  ASSERT_FALSE(h.ok());
  EXPECT_TRUE(Contains(h.message(), "000001_1")) << h.message();
}

TEST(DatasetTest, RealKittiFrameInTheLayout) {
  DLF_REQUIRE_SHARED_DATA("kitti-2015-disparity");
  const std::string src = shared_dir + "/kitti-2015-disparity";
  const std::string root = testing::MakeTempDir("dataset_real");
  ASSERT_TRUE(MakeDirectories(root + "/image_2").ok());
  ASSERT_TRUE(MakeDirectories(root + "/disp_occ_0").ok());
  fs::copy_file(src + "/image_2_000046_10.png", root + "/image_2/000046_10.png");
  fs::copy_file(src + "/image_3_000046_10.png",
                root + "/image_2/000046_11.png");  // stands in for t+1
  fs::copy_file(src + "/disp_occ_0_000046_10.png", root + "/disp_occ_0/000046_10.png");
  auto ds = Dataset::Open(root);
  ASSERT_TRUE(ds.ok()) << ds.message();
  ASSERT_EQ(ds->frame_ids(), std::vector<std::string>{"000046"});
  auto f = ds->Load("000046");
  ASSERT_TRUE(f.ok()) << f.message();
  EXPECT_EQ(f->image0.size(), cv::Size(1242, 375));
  ASSERT_TRUE(f->gt.has_value());
  EXPECT_EQ(cv::countNonZero(f->gt->occ.d0 == f->gt->occ.d0), 55068);  // non-NaN pixels
  EXPECT_TRUE(f->gt->occ.u.empty());
  EXPECT_FALSE(f->gt->noc.has_value());
}

}  // namespace
}  // namespace dlf
