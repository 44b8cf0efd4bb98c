#include <dlf/core/ply.h>

#include "common/test_util.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <vector>

namespace dlf {
namespace {

namespace fs = std::filesystem;
using Bytes = std::vector<unsigned char>;
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

using testing::Contains;

using testing::ReadBytes;

std::string ReadText(const std::string& path) {
  const Bytes b = ReadBytes(path);
  return std::string(b.begin(), b.end());
}

void WriteText(const std::string& path, const std::string& s) {
  std::ofstream(path, std::ios::binary) << s;
}

const char kHeaderFull[] =
    "ply\nformat binary_little_endian 1.0\nelement vertex 1\n"
    "property float x\nproperty float y\nproperty float z\n"
    "property float motion_x\nproperty float motion_y\nproperty float motion_z\n"
    "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n";

TEST(PlyTest, BinaryBytesAreHandChecked) {
  const std::string dir = testing::MakeTempDir("ply");
  PlyPoint p;
  p.x = 1.0f, p.y = -2.5f, p.z = 0.5f, p.mx = 2.0f, p.my = 0.0f, p.mz = 3.0f, p.r = 255, p.g = 7,
  p.b = 0;
  ASSERT_TRUE(WritePly(dir + "/p.ply", {p}).ok());
  Bytes expected(kHeaderFull, kHeaderFull + sizeof(kHeaderFull) - 1);
  // IEEE-754 little endian: 1.0, -2.5, 0.5, 2.0, 0.0, 3.0; then colour bytes.
  const Bytes data = {0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x20, 0xC0, 0x00,
                      0x00, 0x00, 0x3F, 0x00, 0x00, 0x00, 0x40, 0x00, 0x00,
                      0x00, 0x00, 0x00, 0x00, 0x40, 0x40, 0xFF, 0x07, 0x00};
  expected.insert(expected.end(), data.begin(), data.end());
  EXPECT_EQ(ReadBytes(dir + "/p.ply"), expected);
}

TEST(PlyTest, AsciiTextIsHandChecked) {
  const std::string dir = testing::MakeTempDir("ply");
  PlyPoint a, b;
  a.x = 1.0f, a.y = -2.5f, a.z = 0.1f, a.mx = 0.0f, a.my = 1e-3f, a.mz = 12.25f, a.r = 1, a.g = 2,
  a.b = 3;
  b.x = 3.0f;
  PlyWriteOptions o;
  o.format = PlyFormat::kAscii;
  o.comment = "scene flow of frame 000046";
  ASSERT_TRUE(WritePly(dir + "/a.ply", {a, b}, o).ok());
  EXPECT_EQ(ReadText(dir + "/a.ply"),
            "ply\nformat ascii 1.0\ncomment scene flow of frame 000046\nelement vertex 2\n"
            "property float x\nproperty float y\nproperty float z\n"
            "property float motion_x\nproperty float motion_y\nproperty float motion_z\n"
            "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
            "1 -2.5 0.1 0 0.001 12.25 1 2 3\n3 0 0 0 0 0 0 0 0\n");
  // Without motion and colour.
  o.write_motion = false;
  o.write_colour = false;
  o.comment.clear();
  ASSERT_TRUE(WritePly(dir + "/b.ply", {a}, o).ok());
  EXPECT_EQ(ReadText(dir + "/b.ply"),
            "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty "
            "float z\n"
            "end_header\n1 -2.5 0.1\n");
}

// The own motion (the scene-flow outputs' motion without the camera's) as a second optional
// vector, hand-checked in ascii and read back from both encodings.
TEST(PlyTest, OwnMotionIsASecondOptionalVector) {
  const std::string dir = testing::MakeTempDir("ply_own");
  PlyPoint a;
  a.x = 1.0f, a.y = 2.0f, a.z = 3.0f, a.mx = 0.5f, a.my = 0.0f, a.mz = -1.25f;
  a.ox = 0.0f, a.oy = -0.5f, a.oz = 0.125f, a.r = 9, a.g = 8, a.b = 7;
  PlyWriteOptions o;
  o.format = PlyFormat::kAscii;
  o.write_own_motion = true;
  ASSERT_TRUE(WritePly(dir + "/a.ply", {a}, o).ok());
  EXPECT_EQ(ReadText(dir + "/a.ply"),
            "ply\nformat ascii 1.0\nelement vertex 1\n"
            "property float x\nproperty float y\nproperty float z\n"
            "property float motion_x\nproperty float motion_y\nproperty float motion_z\n"
            "property float own_motion_x\nproperty float own_motion_y\nproperty float own_motion_z\n"
            "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
            "1 2 3 0.5 0 -1.25 0 -0.5 0.125 9 8 7\n");
  for (PlyFormat f : {PlyFormat::kAscii, PlyFormat::kBinaryLittleEndian}) {
    o.format = f;
    o.write_motion = f == PlyFormat::kAscii;  // own motion also without the motion
    ASSERT_TRUE(WritePly(dir + "/b.ply", {a}, o).ok());
    auto c = ReadPly(dir + "/b.ply");
    ASSERT_TRUE(c.ok()) << c.message();
    EXPECT_TRUE(c->has_own_motion);
    EXPECT_EQ(c->has_motion, o.write_motion);
    EXPECT_EQ(c->points[0].oy, -0.5f);
    EXPECT_EQ(c->points[0].oz, 0.125f);
    EXPECT_EQ(c->points[0].b, 7);
  }
  // Off by default; a non-finite own motion is dropped like a non-finite position.
  ASSERT_TRUE(WritePly(dir + "/c.ply", {a}).ok());
  EXPECT_FALSE(ReadPly(dir + "/c.ply")->has_own_motion);
  PlyPoint bad = a;
  bad.ox = std::numeric_limits<float>::quiet_NaN();
  o.drop_non_finite = true;
  ASSERT_TRUE(WritePly(dir + "/d.ply", {a, bad}, o).ok());
  EXPECT_EQ(ReadPly(dir + "/d.ply")->points.size(), 1u);
}

TEST(PlyTest, RoundTripsBitForBitInBothFormats) {
  const std::string dir = testing::MakeTempDir("ply");
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> pos(-80.0f, 80.0f);
  std::uniform_int_distribution<int> col(0, 255);
  std::vector<PlyPoint> pts(500);
  for (auto& p : pts) {
    p.x = pos(rng), p.y = pos(rng), p.z = pos(rng), p.mx = pos(rng) * 1e-3f, p.my = pos(rng),
    p.mz = pos(rng) * 1e5f;
    p.r = static_cast<uint8_t>(col(rng)), p.g = static_cast<uint8_t>(col(rng)),
    p.b = static_cast<uint8_t>(col(rng));
  }
  for (PlyFormat f : {PlyFormat::kBinaryLittleEndian, PlyFormat::kAscii}) {
    PlyWriteOptions o;
    o.format = f;
    ASSERT_TRUE(WritePly(dir + "/r.ply", pts, o).ok());
    auto back = ReadPly(dir + "/r.ply");
    ASSERT_TRUE(back.ok()) << back.message();
    EXPECT_TRUE(back->has_motion);
    EXPECT_TRUE(back->has_colour);
    ASSERT_EQ(back->points.size(), pts.size());
    for (size_t i = 0; i < pts.size(); ++i) {
      const PlyPoint &a = pts[i], &b = back->points[i];
      ASSERT_EQ(a.x, b.x);
      ASSERT_EQ(a.y, b.y);
      ASSERT_EQ(a.z, b.z);
      ASSERT_EQ(a.mx, b.mx);
      ASSERT_EQ(a.my, b.my);
      ASSERT_EQ(a.mz, b.mz);
      ASSERT_EQ(a.r, b.r);
      ASSERT_EQ(a.g, b.g);
      ASSERT_EQ(a.b, b.b);
    }
  }
}

TEST(PlyTest, ReadsForeignLayouts) {
  const std::string dir = testing::MakeTempDir("ply");
  // Other property order, an extra property, CRLF lines, double coordinates, no motion.
  WriteText(dir + "/f.ply",
            "ply\r\nformat ascii 1.0\r\ncomment made by hand\r\nelement vertex 2\r\nproperty uchar "
            "red\r\n"
            "property uchar green\r\nproperty uchar blue\r\nproperty double z\r\nproperty float "
            "intensity\r\n"
            "property double x\r\nproperty double y\r\nend_header\r\n"
            "10 20 30 5.5 0.7 1 2\r\n0 0 255 -1 0 3e2 4\r\n");
  auto c = ReadPly(dir + "/f.ply");
  ASSERT_TRUE(c.ok()) << c.message();
  EXPECT_FALSE(c->has_motion);
  EXPECT_TRUE(c->has_colour);
  ASSERT_EQ(c->points.size(), 2u);
  EXPECT_EQ(c->points[0].x, 1.0f);
  EXPECT_EQ(c->points[0].y, 2.0f);
  EXPECT_EQ(c->points[0].z, 5.5f);
  EXPECT_EQ(c->points[0].r, 10);
  EXPECT_EQ(c->points[0].b, 30);
  EXPECT_EQ(c->points[1].x, 300.0f);
  EXPECT_EQ(c->points[1].z, -1.0f);
  EXPECT_EQ(c->points[1].b, 255);
  // Big-endian binary, x y z only: (1, 2, 3).
  std::string be =
      "ply\nformat binary_big_endian 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
      "property float z\nend_header\n";
  be += std::string("\x3F\x80\x00\x00\x40\x00\x00\x00\x40\x40\x00\x00", 12);
  WriteText(dir + "/be.ply", be);
  auto d = ReadPly(dir + "/be.ply");
  ASSERT_TRUE(d.ok()) << d.message();
  ASSERT_EQ(d->points.size(), 1u);
  EXPECT_EQ(d->points[0].x, 1.0f);
  EXPECT_EQ(d->points[0].y, 2.0f);
  EXPECT_EQ(d->points[0].z, 3.0f);
  EXPECT_FALSE(d->has_colour);
}

TEST(PlyTest, NonFinitePointsAreAnErrorOrDropped) {
  const std::string dir = testing::MakeTempDir("ply");
  PlyPoint good, bad_pos, bad_motion;
  good.x = 1;
  bad_pos.y = kNaN;
  bad_motion.mz = std::numeric_limits<float>::infinity();
  const Status s = WritePly(dir + "/n.ply", {good, bad_pos});
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(Contains(s.message(), "n.ply")) << s.message();
  EXPECT_TRUE(Contains(s.message(), "point 1")) << s.message();
  EXPECT_FALSE(fs::exists(dir + "/n.ply"));
  // Motion is checked only when written.
  PlyWriteOptions no_motion;
  no_motion.write_motion = false;
  EXPECT_TRUE(WritePly(dir + "/m.ply", {good, bad_motion}, no_motion).ok());
  PlyWriteOptions drop;
  drop.drop_non_finite = true;
  ASSERT_TRUE(WritePly(dir + "/d.ply", {good, bad_pos, bad_motion, good}, drop).ok());
  auto c = ReadPly(dir + "/d.ply");
  ASSERT_TRUE(c.ok()) << c.message();
  EXPECT_EQ(c->points.size(), 2u);
}

TEST(PlyTest, OptionsValidate) {
  PlyWriteOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.comment = "two\nlines";
  EXPECT_FALSE(o.Validate().ok());
  const std::string dir = testing::MakeTempDir("ply");
  const Status s = WritePly(dir + "/c.ply", {PlyPoint{}}, o);
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(Contains(s.message(), "c.ply")) << s.message();
  EXPECT_TRUE(fs::is_empty(dir));
}

TEST(PlyBadInputTest, TruncatedAndTrailingData) {
  const std::string dir = testing::MakeTempDir("ply");
  std::vector<PlyPoint> pts(3);
  ASSERT_TRUE(WritePly(dir + "/p.ply", pts).ok());
  Bytes b = ReadBytes(dir + "/p.ply");
  const std::string full(b.begin(), b.end());
  WriteText(dir + "/t.ply", full.substr(0, full.size() - 5));
  auto t = ReadPly(dir + "/t.ply");
  ASSERT_FALSE(t.ok());
  EXPECT_TRUE(Contains(t.message(), "t.ply")) << t.message();
  EXPECT_TRUE(Contains(t.message(), "truncated")) << t.message();
  WriteText(dir + "/x.ply", full + "zz");
  auto x = ReadPly(dir + "/x.ply");
  ASSERT_FALSE(x.ok());
  EXPECT_TRUE(Contains(x.message(), "unexpected")) << x.message();

  PlyWriteOptions ascii;
  ascii.format = PlyFormat::kAscii;
  ASSERT_TRUE(WritePly(dir + "/a.ply", pts, ascii).ok());
  const std::string text = ReadText(dir + "/a.ply");
  WriteText(dir + "/ta.ply", text.substr(0, text.size() - 6));  // last vertex incomplete
  auto ta = ReadPly(dir + "/ta.ply");
  ASSERT_FALSE(ta.ok());
  EXPECT_TRUE(Contains(ta.message(), "ta.ply")) << ta.message();
  std::string garbled = text;
  garbled[garbled.size() - 4] = 'q';
  WriteText(dir + "/g.ply", garbled);
  auto g = ReadPly(dir + "/g.ply");
  ASSERT_FALSE(g.ok());
  EXPECT_TRUE(Contains(g.message(), "g.ply")) << g.message();
}

TEST(PlyBadInputTest, BadHeaders) {
  const std::string dir = testing::MakeTempDir("ply");
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"plx\nformat ascii 1.0\nelement vertex 0\nproperty float x\nend_header\n", "not a PLY"},
      {"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n", "end_header"},
      {"ply\nformat weird 1.0\nelement vertex 0\nend_header\n", "format"},
      {"ply\nformat ascii 1.0\nelement vertex -3\nend_header\n", "vertex count"},
      {"ply\nformat ascii 1.0\nelement vertex 0\nproperty list uchar int idx\nend_header\n",
       "list"},
      {"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nelement face 0\nend_header\n",
       "element"},
      {"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nend_header\n",
       "x, y, z"},
      {"ply\nformat ascii 1.0\nelement vertex 0\nproperty float128 x\nend_header\n", "type"},
      {"ply\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
       "format"},
      {"ply\nformat binary_little_endian 1.0\nelement vertex 99999999\nproperty float x\nproperty "
       "float y\n"
       "property float z\nend_header\n",
       "truncated"},
  };
  for (size_t i = 0; i < cases.size(); ++i) {
    const std::string p = dir + "/h" + std::to_string(i) + ".ply";
    WriteText(p, cases[i].first);
    auto r = ReadPly(p);
    ASSERT_FALSE(r.ok()) << "case " << i;
    EXPECT_TRUE(Contains(r.message(), p)) << r.message();
    EXPECT_TRUE(Contains(r.message(), cases[i].second)) << "case " << i << ": " << r.message();
  }
  auto m = ReadPly("/nonexistent/dlf/p.ply");
  ASSERT_FALSE(m.ok());
  EXPECT_TRUE(Contains(m.message(), "/nonexistent/dlf/p.ply")) << m.message();
}

}  // namespace
}  // namespace dlf
