// Frame sources: KITTI raw drives and rig folders built here, and OpenFrameSource.
#include <dlf/core/frame_source.h>

#include <dlf/core/kitti_png.h>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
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
    cv::imwrite(drive + "/image_02/data/" + stem + ".png",
                cv::Mat(40, 64, CV_8UC3, cv::Scalar::all(10 * k)));
    if (scans < 0 || k < scans) {
      const float pt[4] = {static_cast<float>(k), 0.0f, 0.0f, 1.0f};
      std::ofstream(drive + "/velodyne_points/data/" + stem + ".bin", std::ios::binary)
          .write(reinterpret_cast<const char*>(pt), sizeof pt);
    }
  }
  return drive;
}

TEST(FrameSourceTest, KittiRawPairsConsecutiveFramesWithBothScans) {
  const std::string drive = MakeDrive("raw_pairs", 4);
  auto d = ImageScanSequence::OpenKittiRaw(drive);
  ASSERT_TRUE(d.ok()) << d.message();
  EXPECT_EQ(d->frame_ids(), (std::vector<std::string>{"0000000000", "0000000001", "0000000002"}));
  auto f = d->Load("0000000001");
  ASSERT_TRUE(f.ok()) << f.message();
  EXPECT_EQ(f->image0.at<cv::Vec3b>(0, 0)[0], 10);  // frame 1
  EXPECT_EQ(f->image1.at<cv::Vec3b>(0, 0)[0], 20);  // frame 2
  EXPECT_EQ(f->velodyne0_path, drive + "/velodyne_points/data/0000000001.bin");
  EXPECT_EQ(f->velodyne1_path, drive + "/velodyne_points/data/0000000002.bin");
  EXPECT_EQ(f->calib_cam_to_cam_path,
            fs::path(drive).parent_path().string() + "/calib_cam_to_cam.txt");
  EXPECT_EQ(f->calib_velo_to_cam_path,
            fs::path(drive).parent_path().string() + "/calib_velo_to_cam.txt");
  EXPECT_FALSE(f->gt.has_value());
  EXPECT_FALSE(d->Load("0000000003").ok());  // the last image starts no pair
}

// Regression (reliability issue, item 9): one symlink loop in a data folder ("filesystem error")
// aborted the whole drive. Entries that are not regular files are skipped with a warning.
TEST(FrameSourceTest, SymlinkLoopsAndOtherEntriesAreSkippedWithAWarning) {
  const std::string drive = MakeDrive("raw_loop", 3);
  const std::string images = drive + "/image_02/data";
  fs::create_symlink("loop_b", images + "/loop_a");
  fs::create_symlink("loop_a", images + "/loop_b");
  fs::create_symlink("self.png", images + "/self.png");        // a loop with an image name
  fs::create_symlink("missing.bin", drive + "/velodyne_points/data/0000000009.bin");  // broken
  fs::create_directories(images + "/sub.png");                 // a folder with an image name
  auto d = ImageScanSequence::OpenKittiRaw(drive);
  ASSERT_TRUE(d.ok()) << d.message();
  EXPECT_EQ(d->frame_ids(), (std::vector<std::string>{"0000000000", "0000000001"}));
  const std::vector<std::string> w = d->Warnings();
  auto mentions = [&](const std::string& name) {
    return std::any_of(w.begin(), w.end(), [&](const std::string& m) {
      return dlf::testing::Contains(m, name) && dlf::testing::Contains(m, "skipped");
    });
  };
  EXPECT_TRUE(mentions("/loop_a")) << w.size();
  EXPECT_TRUE(mentions("/self.png"));
  EXPECT_TRUE(mentions("/0000000009.bin"));
  EXPECT_FALSE(mentions("/sub.png"));  // a folder is not worth a warning
  EXPECT_TRUE(d->Load("0000000001").ok());
}

TEST(FrameSourceTest, KittiRawSelectsIdsAndRanges) {
  auto d = ImageScanSequence::OpenKittiRaw(MakeDrive("raw_select", 6));
  ASSERT_TRUE(d.ok()) << d.message();
  EXPECT_EQ(d->Select({})->size(), 5u);
  EXPECT_EQ(*d->Select({"1-3"}),
            (std::vector<std::string>{"0000000001", "0000000002", "0000000003"}));
  EXPECT_EQ(*d->Select({"0000000004", "0-0"}),
            (std::vector<std::string>{"0000000004", "0000000000"}));
  EXPECT_FALSE(d->Select({"3-1"}).ok());
  EXPECT_FALSE(d->Select({"7-9"}).ok());
  EXPECT_FALSE(d->Select({"1-2", "0000000002"}).ok());  // twice
  EXPECT_FALSE(d->Select({"0000000005"}).ok());         // the last image
  EXPECT_FALSE(d->Select({"a-b"}).ok());
  // Regression (own-data issue, item 8): a range reaching past the drive ran fewer frames
  // without a word; now Warnings() says so (and the in-range ones still run).
  EXPECT_TRUE(d->Warnings().empty());
  EXPECT_EQ(d->Select({"3-9"})->size(), 2u);
  ASSERT_EQ(d->Warnings().size(), 1u);
  EXPECT_NE(d->Warnings()[0].find("frame range '3-9' asks for 7 frame pairs, the source has 2 of "
                                  "them (0000000003 to 0000000004)"),
            std::string::npos)
      << d->Warnings()[0];
}

TEST(FrameSourceTest, KittiRawBadLayoutsNameTheProblem) {
  auto no_calib = ImageScanSequence::OpenKittiRaw(MakeDrive("raw_nocalib", 3, /*calib=*/false));
  ASSERT_FALSE(no_calib.ok());
  EXPECT_NE(no_calib.message().find("calib_cam_to_cam.txt"), std::string::npos)
      << no_calib.message();
  auto few_scans = ImageScanSequence::OpenKittiRaw(MakeDrive("raw_fewscans", 3, true, /*scans=*/2));
  ASSERT_FALSE(few_scans.ok());
  EXPECT_NE(few_scans.message().find("0000000002.bin"), std::string::npos) << few_scans.message();
  auto one = ImageScanSequence::OpenKittiRaw(MakeDrive("raw_one", 1));
  ASSERT_FALSE(one.ok());
  EXPECT_NE(one.message().find("needs two"), std::string::npos) << one.message();
  EXPECT_FALSE(ImageScanSequence::OpenKittiRaw("/nonexistent/drive").ok());
  const std::string drive = MakeDrive("raw_noscans_dir", 2);
  fs::remove_all(drive + "/velodyne_points");
  auto no_dir = ImageScanSequence::OpenKittiRaw(drive);
  ASSERT_FALSE(no_dir.ok());
  EXPECT_NE(no_dir.message().find("velodyne_points/data"), std::string::npos);
  // Images of two sizes.
  const std::string sizes = MakeDrive("raw_sizes", 2);
  cv::imwrite(sizes + "/image_02/data/0000000001.png",
              cv::Mat(41, 64, CV_8UC3, cv::Scalar::all(0)));
  auto d = ImageScanSequence::OpenKittiRaw(sizes);
  ASSERT_TRUE(d.ok());
  auto f = d->Load("0000000000");
  ASSERT_FALSE(f.ok());
  EXPECT_NE(f.message().find("differs"), std::string::npos) << f.message();
}

// A rig folder: rig.json (not parsed here), images/ with `n` images, scans/ with `scans` of
// them in the formats given in turn.
std::string MakeRigFolder(const std::string& name, int n, int scans = -1) {
  const std::string dir = dlf::testing::MakeTempDir(name);
  fs::create_directories(dir + "/images");
  fs::create_directories(dir + "/scans");
  std::ofstream(dir + "/rig.json") << "{}";
  const char* ext[3] = {".bin", ".ply", ".pcd"};
  for (int k = 0; k < n; ++k) {
    const std::string stem = "f" + std::to_string(100 + k);
    cv::imwrite(dir + "/images/" + stem + (k % 2 ? ".jpg" : ".png"),
                cv::Mat(40, 64, CV_8UC3, cv::Scalar::all(10 * k)));
    if (scans < 0 || k < scans) std::ofstream(dir + "/scans/" + stem + ext[k % 3]) << "x";
  }
  return dir;
}

TEST(FrameSourceTest, RigFolderPairsImagesWithScansOfTheSameStem) {
  const std::string dir = MakeRigFolder("rig_pairs", 4);
  auto s = ImageScanSequence::OpenRigFolder(dir + "/rig.json", dir + "/images", dir + "/scans");
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(s->frame_ids(), (std::vector<std::string>{"f100", "f101", "f102"}));
  auto f = s->Load("f101");
  ASSERT_TRUE(f.ok()) << f.message();
  EXPECT_EQ(f->image0.at<cv::Vec3b>(0, 0)[0], 10);
  EXPECT_NEAR(f->image1.at<cv::Vec3b>(0, 0)[0], 20, 1);  // a PNG; frame 1 was a JPEG
  EXPECT_EQ(f->velodyne0_path, dir + "/scans/f101.ply");
  EXPECT_EQ(f->velodyne1_path, dir + "/scans/f102.pcd");
  EXPECT_EQ(f->rig_path, dir + "/rig.json");
  EXPECT_EQ(f->image0_path, dir + "/images/f101.jpg");
  EXPECT_TRUE(f->calib_cam_to_cam_path.empty());
  EXPECT_EQ(*s->Select({"f102", "f100"}), (std::vector<std::string>{"f102", "f100"}));
  EXPECT_FALSE(s->Select({"f103"}).ok());
}

TEST(FrameSourceTest, RigFolderWithFewerScansThanImagesNamesTheImage) {
  const std::string dir = MakeRigFolder("rig_few", 4, /*scans=*/3);
  auto s = ImageScanSequence::OpenRigFolder(dir + "/rig.json", dir + "/images", dir + "/scans");
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(dlf::testing::Contains(s.message(), "f103")) << s.message();
  EXPECT_TRUE(dlf::testing::Contains(s.message(), "3 scans for 4 images")) << s.message();
  // Two scans of one stem are ambiguous.
  const std::string two = MakeRigFolder("rig_two", 2);
  std::ofstream(two + "/scans/f100.pcd") << "x";
  auto t = ImageScanSequence::OpenRigFolder(two + "/rig.json", two + "/images", two + "/scans");
  ASSERT_FALSE(t.ok());
  EXPECT_TRUE(dlf::testing::Contains(t.message(), "two files of stem 'f100'")) << t.message();
  EXPECT_FALSE(
      ImageScanSequence::OpenRigFolder(dir + "/none.json", dir + "/images", dir + "/scans").ok());
  EXPECT_FALSE(
      ImageScanSequence::OpenRigFolder(dir + "/rig.json", dir + "/nothing", dir + "/scans").ok());
}

TEST(FrameSourceTest, OpenFrameSourceTakesExactlyOneSource) {
  const std::string dir = MakeRigFolder("rig_spec", 3);
  FrameSourceSpec rig;
  rig.rig = dir + "/rig.json";
  rig.images = dir + "/images";
  rig.scans = dir + "/scans";
  auto s = OpenFrameSource(rig);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ((*s)->frame_ids().size(), 2u);
  EXPECT_TRUE(dlf::testing::Contains((*s)->Describe(), "rig folder")) << (*s)->Describe();
  FrameSourceSpec none;
  EXPECT_FALSE(OpenFrameSource(none).ok());
  FrameSourceSpec two = rig;
  two.kitti_raw = MakeDrive("raw_spec", 3);
  EXPECT_FALSE(OpenFrameSource(two).ok());
  FrameSourceSpec partial;
  partial.rig = rig.rig;
  auto p = OpenFrameSource(partial);
  ASSERT_FALSE(p.ok());
  EXPECT_TRUE(dlf::testing::Contains(p.message(), "images and scans")) << p.message();
  FrameSourceSpec raw;
  raw.kitti_raw = two.kitti_raw;
  auto r = OpenFrameSource(raw);
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_EQ((*r)->frame_ids().size(), 2u);
  EXPECT_TRUE(dlf::testing::Contains((*r)->Describe(), "KITTI raw drive")) << (*r)->Describe();
}

}  // namespace
}  // namespace dlf
