// KittiRawDrive on drive folders built here in the KITTI raw layout.
#include <dlf/core/kitti_raw.h>

#include <dlf/core/kitti_png.h>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "common/test_util.h"

namespace dlf {
namespace {
namespace fs = std::filesystem;

// DATE/calib_*.txt and DATE/DATE_drive_0001_sync with `n` images (frame k: grey level 10 k)
// and scans (frame k: one point at x = k m); returns the drive folder.
std::string MakeDrive(const std::string& name, int n, bool calib = true, int scans = -1) {
  const std::string date = dlf::testing::MakeTempDir(name) + "/2011_09_26";
  const std::string drive = date + "/2011_09_26_drive_0001_sync";
  fs::create_directories(drive + "/image_02/data");
  fs::create_directories(drive + "/velodyne_points/data");
  if (calib) {
    std::ofstream(date + "/calib_cam_to_cam.txt") << "P_rect_02: 700 0 600 0 0 700 180 0 0 0 1 0\n";
    std::ofstream(date + "/calib_velo_to_cam.txt") << "R: 1 0 0 0 1 0 0 0 1\nT: 0 0 0\n";
  }
  for (int k = 0; k < n; ++k) {
    char stem[16];
    std::snprintf(stem, sizeof stem, "%010d", k);
    cv::imwrite(drive + "/image_02/data/" + stem + ".png", cv::Mat(40, 64, CV_8UC3, cv::Scalar::all(10 * k)));
    if (scans < 0 || k < scans) {
      const float pt[4] = {static_cast<float>(k), 0.0f, 0.0f, 1.0f};
      std::ofstream(drive + "/velodyne_points/data/" + stem + ".bin", std::ios::binary)
          .write(reinterpret_cast<const char*>(pt), sizeof pt);
    }
  }
  return drive;
}

TEST(KittiRawDrive, PairsConsecutiveFramesWithBothScans) {
  const std::string drive = MakeDrive("raw_pairs", 4);
  auto d = KittiRawDrive::Open(drive);
  ASSERT_TRUE(d.ok()) << d.message();
  EXPECT_EQ(d->frame_ids(), (std::vector<std::string>{"0000000000", "0000000001", "0000000002"}));
  auto f = d->Load("0000000001");
  ASSERT_TRUE(f.ok()) << f.message();
  EXPECT_EQ(f->image0.at<cv::Vec3b>(0, 0)[0], 10);  // frame 1
  EXPECT_EQ(f->image1.at<cv::Vec3b>(0, 0)[0], 20);  // frame 2
  EXPECT_EQ(f->velodyne0_path, drive + "/velodyne_points/data/0000000001.bin");
  EXPECT_EQ(f->velodyne1_path, drive + "/velodyne_points/data/0000000002.bin");
  EXPECT_EQ(f->calib_cam_to_cam_path, fs::path(drive).parent_path().string() + "/calib_cam_to_cam.txt");
  EXPECT_EQ(f->calib_velo_to_cam_path, fs::path(drive).parent_path().string() + "/calib_velo_to_cam.txt");
  EXPECT_FALSE(f->gt.has_value());
  EXPECT_FALSE(d->Load("0000000003").ok());  // the last image starts no pair
}

TEST(KittiRawDrive, SelectsIdsAndRanges) {
  auto d = KittiRawDrive::Open(MakeDrive("raw_select", 6));
  ASSERT_TRUE(d.ok()) << d.message();
  EXPECT_EQ(d->Select({})->size(), 5u);
  EXPECT_EQ(*d->Select({"1-3"}), (std::vector<std::string>{"0000000001", "0000000002", "0000000003"}));
  EXPECT_EQ(*d->Select({"0000000004", "0-0"}), (std::vector<std::string>{"0000000004", "0000000000"}));
  EXPECT_FALSE(d->Select({"3-1"}).ok());
  EXPECT_FALSE(d->Select({"7-9"}).ok());
  EXPECT_FALSE(d->Select({"1-2", "0000000002"}).ok());  // twice
  EXPECT_FALSE(d->Select({"0000000005"}).ok());         // the last image
  EXPECT_FALSE(d->Select({"a-b"}).ok());
}

TEST(KittiRawDrive, BadLayoutsNameTheProblem) {
  auto no_calib = KittiRawDrive::Open(MakeDrive("raw_nocalib", 3, /*calib=*/false));
  ASSERT_FALSE(no_calib.ok());
  EXPECT_NE(no_calib.message().find("calib_cam_to_cam.txt"), std::string::npos) << no_calib.message();
  auto few_scans = KittiRawDrive::Open(MakeDrive("raw_fewscans", 3, true, /*scans=*/2));
  ASSERT_FALSE(few_scans.ok());
  EXPECT_NE(few_scans.message().find("0000000002.bin"), std::string::npos) << few_scans.message();
  auto one = KittiRawDrive::Open(MakeDrive("raw_one", 1));
  ASSERT_FALSE(one.ok());
  EXPECT_NE(one.message().find("needs two"), std::string::npos) << one.message();
  EXPECT_FALSE(KittiRawDrive::Open("/nonexistent/drive").ok());
  const std::string drive = MakeDrive("raw_noscans_dir", 2);
  fs::remove_all(drive + "/velodyne_points");
  auto no_dir = KittiRawDrive::Open(drive);
  ASSERT_FALSE(no_dir.ok());
  EXPECT_NE(no_dir.message().find("velodyne_points/data"), std::string::npos);
  // Images of two sizes.
  const std::string sizes = MakeDrive("raw_sizes", 2);
  cv::imwrite(sizes + "/image_02/data/0000000001.png", cv::Mat(41, 64, CV_8UC3, cv::Scalar::all(0)));
  auto d = KittiRawDrive::Open(sizes);
  ASSERT_TRUE(d.ok());
  auto f = d->Load("0000000000");
  ASSERT_FALSE(f.ok());
  EXPECT_NE(f.message().find("differs"), std::string::npos) << f.message();
}

}  // namespace
}  // namespace dlf
