// dlf-kitti2015-scans on a generated dataset root and a raw drive made from it: the scans of
// both times land byte for byte under velodyne/, the root then runs on them, and a mapping line
// that points at the wrong raw frame is refused with the image difference.
#include "apps/tool_fixture.h"

#include <gtest/gtest.h>

#include <string>

namespace dlf::tooltest {
namespace {

struct RawFixture {
  std::string dir, root, raw, mapping;
};

// Frame 000000 of a generated root is raw frame 5 of drive 2011_09_26_drive_0001_sync (raw
// frames 4 and 7 are other images); frame 000001 has an empty mapping line.
RawFixture MakeRaw(const std::string& tag) {
  RawFixture f;
  f.dir = MakeDataset(tag, 2);
  f.root = f.dir + "/data";
  f.raw = f.dir + "/raw";
  const std::string drive = f.raw + "/2011_09_26/2011_09_26_drive_0001_sync";
  fs::create_directories(drive + "/image_02/data");
  fs::create_directories(drive + "/velodyne_points/data");
  const std::pair<int, std::string> frames[] = {{4, "000001_11"}, {5, "000000_10"},
                                                {6, "000000_11"}, {7, "000001_10"}};
  for (const auto& [n, name] : frames) {
    const std::string raw_name = std::string(10 - std::to_string(n).size(), '0') + std::to_string(n);
    fs::copy_file(f.root + "/image_2/" + name + ".png", drive + "/image_02/data/" + raw_name + ".png");
    fs::copy_file(f.root + "/velodyne/" + name + ".bin",
                  drive + "/velodyne_points/data/" + raw_name + ".bin");
  }
  fs::rename(f.root + "/velodyne", f.dir + "/velodyne_original");
  f.mapping = f.dir + "/train_mapping.txt";
  std::ofstream(f.mapping) << "2011_09_26 2011_09_26_drive_0001_sync 0000000005\n\n";
  return f;
}

TEST(DlfKitti2015ScansTest, ScansOfBothTimesLandUnderVelodyne) {
  const RawFixture f = MakeRaw("dlf_kitti2015_scans");
  const std::string args = "--root " + f.root + " --mapping " + f.mapping + " --raw " + f.raw;
  ToolRun r = RunTool("dlf-kitti2015-scans", args, f.dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("1 frame(s) laid out, 0 failed, 1 line(s) without raw data"),
            std::string::npos)
      << r.out;
  for (const char* t : {"_10", "_11"})
    EXPECT_EQ(ReadText(f.root + "/velodyne/000000" + t + ".bin"),
              ReadText(f.dir + "/velodyne_original/000000" + t + ".bin"))
        << t;
  EXPECT_FALSE(fs::exists(f.root + "/velodyne/000001_10.bin"));
  // The root runs on the scans (rasters removed so that the scans are used).
  fs::remove_all(f.root + "/lidar_0");
  fs::remove_all(f.root + "/lidar_1");
  r = RunTool("dlf-run",
              "--root " + f.root + " --frames 000000 --out " + f.dir + "/out " + FastFlags(f.dir) +
                  " --methods conventional",
              f.dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(ReadText(f.dir + "/out/summary/000000.json").find("velodyne/000000_11.bin"),
            std::string::npos);
  // A frame named on the command line without raw data is a warning and exit 1.
  r = RunTool("dlf-kitti2015-scans", args + " --frames 000001", f.dir);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("frame 000001 has no mapping line with raw data"), std::string::npos)
      << r.err;
}

TEST(DlfKitti2015ScansTest, AMappingToOtherImagesIsRefused) {
  const RawFixture f = MakeRaw("dlf_kitti2015_scans_bad");
  // Off by one: raw frame 6 is image _11, raw frame 7 another frame's _10.
  std::ofstream(f.mapping) << "2011_09_26 2011_09_26_drive_0001_sync 0000000006\n";
  ToolRun r = RunTool("dlf-kitti2015-scans",
                      "--root " + f.root + " --mapping " + f.mapping + " --raw " + f.raw, f.dir);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("0000000006.png differs from " + f.root + "/image_2/000000_10.png by"),
            std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("the mapping line does not match this frame"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(f.root + "/velodyne/000000_10.bin"));
  // A malformed line and a missing drive name the problem.
  std::ofstream(f.mapping) << "2011_09_26 2011_09_26_drive_0001_sync\n";
  r = RunTool("dlf-kitti2015-scans",
              "--root " + f.root + " --mapping " + f.mapping + " --raw " + f.raw, f.dir);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("line 1"), std::string::npos) << r.err;
  std::ofstream(f.mapping) << "2011_09_26 2011_09_26_drive_0099_sync 0000000005\n";
  r = RunTool("dlf-kitti2015-scans",
              "--root " + f.root + " --mapping " + f.mapping + " --raw " + f.raw, f.dir);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("drive_0099_sync/image_02/data/0000000005.png does not exist"),
            std::string::npos)
      << r.err;
}

}  // namespace
}  // namespace dlf::tooltest
