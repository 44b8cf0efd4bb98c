#include <dlf/core/velodyne.h>

#include "common/test_util.h"

#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

namespace dlf {
namespace {

namespace fs = std::filesystem;

using testing::Contains;

using testing::WriteBytes;

std::vector<unsigned char> ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// IEEE-754 little-endian encodings written out by hand:
// 1.0f = 0x3F800000, -2.5f = 0xC0200000, 0.5f = 0x3F000000, 10.0f = 0x41200000, 0.25f = 0x3E800000.
const std::vector<unsigned char> kTwoPoints = {
    0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x20, 0xC0, 0x00, 0x00, 0x00, 0x3F, 0x00, 0x00, 0x80, 0x3E,
    0x00, 0x00, 0x20, 0x41, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x00, 0x3F,
};

TEST(VelodyneTest, ReadsHandEncodedFile) {
  const std::string dir = testing::MakeTempDir("velodyne");
  WriteBytes(dir + "/s.bin", kTwoPoints);
  auto pts = ReadVelodyneBin(dir + "/s.bin");
  ASSERT_TRUE(pts.ok()) << pts.message();
  ASSERT_EQ(pts->size(), 2u);
  EXPECT_EQ((*pts)[0].x, 1.0f);
  EXPECT_EQ((*pts)[0].y, -2.5f);
  EXPECT_EQ((*pts)[0].z, 0.5f);
  EXPECT_EQ((*pts)[0].reflectance, 0.25f);
  EXPECT_EQ((*pts)[1].x, 10.0f);
  EXPECT_EQ((*pts)[1].y, 0.0f);
  EXPECT_EQ((*pts)[1].z, 1.0f);
  EXPECT_EQ((*pts)[1].reflectance, 0.5f);
}

TEST(VelodyneTest, WritesTheSameBytesAndRoundTrips) {
  const std::string dir = testing::MakeTempDir("velodyne");
  const std::vector<VelodynePoint> pts = {{1.0f, -2.5f, 0.5f, 0.25f}, {10.0f, 0.0f, 1.0f, 0.5f}};
  ASSERT_TRUE(WriteVelodyneBin(dir + "/s.bin", pts).ok());
  EXPECT_EQ(ReadBytes(dir + "/s.bin"), kTwoPoints);

  std::vector<VelodynePoint> many;
  for (int i = 0; i < 1000; ++i)
    many.push_back({i * 0.1f, -i * 0.03f, 1.7f - i * 1e-3f, (i % 100) / 100.0f});
  ASSERT_TRUE(WriteVelodyneBin(dir + "/m.bin", many).ok());
  EXPECT_EQ(fs::file_size(dir + "/m.bin"), 16000u);
  auto back = ReadVelodyneBin(dir + "/m.bin");
  ASSERT_TRUE(back.ok()) << back.message();
  ASSERT_EQ(back->size(), many.size());
  for (size_t i = 0; i < many.size(); ++i) {
    EXPECT_EQ((*back)[i].x, many[i].x);
    EXPECT_EQ((*back)[i].y, many[i].y);
    EXPECT_EQ((*back)[i].z, many[i].z);
    EXPECT_EQ((*back)[i].reflectance, many[i].reflectance);
  }
}

TEST(VelodyneTest, EmptyFileIsAnEmptyScan) {
  const std::string dir = testing::MakeTempDir("velodyne");
  WriteBytes(dir + "/e.bin", {});
  auto pts = ReadVelodyneBin(dir + "/e.bin");
  ASSERT_TRUE(pts.ok()) << pts.message();
  EXPECT_TRUE(pts->empty());
}

TEST(VelodyneBadInputTest, SizeNotAMultipleOf16) {
  const std::string dir = testing::MakeTempDir("velodyne");
  std::vector<unsigned char> b = kTwoPoints;
  b.resize(b.size() - 3);  // truncated last record: 29 bytes
  WriteBytes(dir + "/t.bin", b);
  auto pts = ReadVelodyneBin(dir + "/t.bin");
  ASSERT_FALSE(pts.ok());
  EXPECT_TRUE(Contains(pts.message(), "t.bin")) << pts.message();
  EXPECT_TRUE(Contains(pts.message(), "29")) << pts.message();
  EXPECT_TRUE(Contains(pts.message(), "multiple of 16")) << pts.message();
}

TEST(VelodyneBadInputTest, NaNAndInfInFile) {
  const std::string dir = testing::MakeTempDir("velodyne");
  std::vector<unsigned char> b = kTwoPoints;
  // Record 1, z := quiet NaN (0x7FC00000).
  b[24] = 0x00, b[25] = 0x00, b[26] = 0xC0, b[27] = 0x7F;
  WriteBytes(dir + "/n.bin", b);
  auto pts = ReadVelodyneBin(dir + "/n.bin");
  ASSERT_FALSE(pts.ok());
  EXPECT_TRUE(Contains(pts.message(), "n.bin")) << pts.message();
  EXPECT_TRUE(Contains(pts.message(), "point 1")) << pts.message();
  EXPECT_TRUE(Contains(pts.message(), "non-finite")) << pts.message();
  // Record 0, x := +Inf (0x7F800000).
  b = kTwoPoints;
  b[0] = 0x00, b[1] = 0x00, b[2] = 0x80, b[3] = 0x7F;
  WriteBytes(dir + "/i.bin", b);
  auto inf = ReadVelodyneBin(dir + "/i.bin");
  ASSERT_FALSE(inf.ok());
  EXPECT_TRUE(Contains(inf.message(), "point 0")) << inf.message();
}

TEST(VelodyneBadInputTest, MissingFile) {
  auto pts = ReadVelodyneBin("/nonexistent/dlf/000000_10.bin");
  ASSERT_FALSE(pts.ok());
  EXPECT_TRUE(Contains(pts.message(), "/nonexistent/dlf/000000_10.bin")) << pts.message();
  const std::string dir = testing::MakeTempDir("velodyne");
  auto folder = ReadVelodyneBin(dir);  // a folder is not a scan
  EXPECT_FALSE(folder.ok());
}

TEST(VelodyneBadInputTest, WriterRefusesNaNAndKeepsTheOldFile) {
  const std::string dir = testing::MakeTempDir("velodyne");
  ASSERT_TRUE(WriteVelodyneBin(dir + "/s.bin", {{1, 2, 3, 0.5f}}).ok());
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const Status s = WriteVelodyneBin(dir + "/s.bin", {{1, 2, 3, 0.5f}, {nan, 0, 0, 0}});
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(Contains(s.message(), "s.bin")) << s.message();
  EXPECT_EQ(fs::file_size(dir + "/s.bin"), 16u);  // old content intact
  EXPECT_FALSE(WriteVelodyneBin(dir + "/missing/s.bin", {{1, 2, 3, 0}}).ok());
  int n = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    (void)e;
    ++n;
  }
  EXPECT_EQ(n, 1);  // no temporaries
}

}  // namespace
}  // namespace dlf
