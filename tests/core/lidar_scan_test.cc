// PCD reading and ReadLidarScan's dispatch, on files written here byte by byte.
#include <dlf/core/lidar_scan.h>

#include <dlf/core/ply.h>

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "common/test_util.h"

namespace dlf {
namespace {

using dlf::testing::Contains;

std::string Write(const std::string& name, const std::string& bytes) {
  const std::string path = dlf::testing::MakeTempDir("lidar_scan") + "/" + name;
  std::ofstream(path, std::ios::binary) << bytes;
  return path;
}

template <typename T>
void Append(std::string* s, T v) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  s->append(b, sizeof(T));
}

const char* kAsciiHeader =
    "# .PCD v0.7 - Point Cloud Data file format\n"
    "VERSION 0.7\n"
    "FIELDS x y z intensity\n"
    "SIZE 4 4 4 4\n"
    "TYPE F F F F\n"
    "COUNT 1 1 1 1\n"
    "WIDTH 3\n"
    "HEIGHT 1\n"
    "VIEWPOINT 0 0 0 1 0 0 0\n"
    "POINTS 3\n"
    "DATA ascii\n";

TEST(LidarScanTest, AsciiPcdGivesThePointsAndDropsMissingReturns) {
  const std::string path =
      Write("a.pcd", std::string(kAsciiHeader) + "1.5 -2 3 0.25\nnan nan nan 0\n10 20 30 1\n");
  auto scan = ReadPcd(path);
  ASSERT_TRUE(scan.ok()) << scan.message();
  ASSERT_EQ(scan->size(), 2u);
  EXPECT_EQ((*scan)[0].x, 1.5f);
  EXPECT_EQ((*scan)[0].y, -2.f);
  EXPECT_EQ((*scan)[0].z, 3.f);
  EXPECT_EQ((*scan)[0].reflectance, 0.25f);
  EXPECT_EQ((*scan)[1].z, 30.f);
  // Through the dispatch, with an upper-case extension.
  const std::string upper =
      Write("A.PCD", std::string(kAsciiHeader) + "1 2 3 4\n5 6 7 8\n9 10 11 12\n");
  auto u = ReadLidarScan(upper);
  ASSERT_TRUE(u.ok()) << u.message();
  EXPECT_EQ(u->size(), 3u);
}

TEST(LidarScanTest, BinaryPcdWithMixedTypesAndCounts) {
  // Fields: rgb (U4), x y z as doubles, ring (U2), normal (F4 x 3), intensity (U1).
  std::string s =
      "VERSION .7\nFIELDS rgb x y z ring normal intensity\nSIZE 4 8 8 8 2 4 1\nTYPE U F F F U F U\n"
      "COUNT 1 1 1 1 1 3 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA binary\n";
  const double xyz[2][3] = {{0.125, -7.5, 42.0}, {1e-3, 2e3, -3.0}};
  for (int i = 0; i < 2; ++i) {
    Append<std::uint32_t>(&s, 0xffffffu);
    for (double v : xyz[i]) Append(&s, v);
    Append<std::uint16_t>(&s, 17);
    for (int k = 0; k < 3; ++k) Append(&s, 0.5f);
    Append<std::uint8_t>(&s, static_cast<std::uint8_t>(100 + i));
  }
  auto scan = ReadPcd(Write("b.pcd", s));
  ASSERT_TRUE(scan.ok()) << scan.message();
  ASSERT_EQ(scan->size(), 2u);
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ((*scan)[i].x, static_cast<float>(xyz[i][0]));
    EXPECT_EQ((*scan)[i].y, static_cast<float>(xyz[i][1]));
    EXPECT_EQ((*scan)[i].z, static_cast<float>(xyz[i][2]));
    EXPECT_EQ((*scan)[i].reflectance, 100.f + i);
  }
  // One byte short, one byte too many.
  auto shorter = ReadPcd(Write("short.pcd", s.substr(0, s.size() - 1)));
  ASSERT_FALSE(shorter.ok());
  EXPECT_TRUE(Contains(shorter.message(), "truncated")) << shorter.message();
  EXPECT_FALSE(ReadPcd(Write("long.pcd", s + "x")).ok());
}

TEST(LidarScanTest, BadPcdHeadersNameTheProblem) {
  struct Case {
    std::string text, expect;
  };
  const std::string h = kAsciiHeader;
  auto replace = [&](const std::string& from, const std::string& to) {
    std::string t = h;
    t.replace(t.find(from), from.size(), to);
    return t + "1 2 3 4\n5 6 7 8\n9 10 11 12\n";
  };
  const std::vector<Case> cases = {
      {"", "DATA"},
      {"hello world\n", "unknown header key"},
      {replace("FIELDS x y z intensity", "FIELDS a y z intensity"), "no x, y and z"},
      {replace("SIZE 4 4 4 4", "SIZE 4 4 4"), "SIZE and TYPE"},
      {replace("TYPE F F F F", "TYPE F F F Q"), "TYPE 'Q'"},
      {replace("SIZE 4 4 4 4", "SIZE 4 4 4 3"), "SIZE 3"},
      {replace("WIDTH 3", "WIDTH 4"), "WIDTH * HEIGHT"},
      {replace("VIEWPOINT 0 0 0 1 0 0 0", "VIEWPOINT 1 0 0 1 0 0 0"), "VIEWPOINT"},
      {replace("DATA ascii", "DATA binary_compressed"), "binary_compressed"},
      {replace("DATA ascii", "DATA zip"), "unknown DATA"},
      {h + "1 2 3 4\n5 6 7 8\n", "truncated"},
      {h + "1 2 3 4\n5 6 7\n9 10 11 12\n", "point 1"},
      {h + "1 2 3 4\n5 6 x 8\n9 10 11 12\n", "'x' is not a number"},
      {h + "1 2 3 4\n5 6 7 8\n9 10 11 12\n13 14 15 16\n", "more data lines"},
  };
  for (const Case& c : cases) {
    auto r = ReadPcd(Write("bad.pcd", c.text));
    ASSERT_FALSE(r.ok()) << c.expect;
    EXPECT_TRUE(Contains(r.message(), "bad.pcd")) << r.message();
    EXPECT_TRUE(Contains(r.message(), c.expect))
        << r.message() << " (expected '" << c.expect << "')";
  }
  EXPECT_FALSE(ReadPcd("/nonexistent/scan.pcd").ok());
}

// A binary PCD header (no data) with `fields` fields x, y, z, p, p, ... of 8 x 4096 bytes each
// and WIDTH = POINTS = `points`.
std::string WideBinaryHeader(int fields, const std::string& points) {
  std::string names = "FIELDS x y z", sizes = "SIZE", types = "TYPE", counts = "COUNT";
  for (int i = 0; i < fields; ++i) {
    if (i >= 3) names += " p";
    sizes += " 8";
    types += " F";
    counts += " 4096";
  }
  return names + "\n" + sizes + "\n" + types + "\n" + counts + "\nWIDTH " + points +
         "\nHEIGHT 1\nPOINTS " + points + "\nDATA binary\n";
}

// Regression (reliability issue, items 1 and 2): header counts that overflow or promise far more
// data than the file holds are refused with the file's name, before memory is reserved.
TEST(LidarScanTest, PcdHeaderCountsThatOverflowOrExceedTheDataAreRefused) {
  // WIDTH * HEIGHT overflows a signed 64-bit product (3037000500^2 > 2^63).
  std::string h = kAsciiHeader;
  h.replace(h.find("WIDTH 3"), 7, "WIDTH 3037000500");
  h.replace(h.find("HEIGHT 1"), 8, "HEIGHT 3037000500");
  h.replace(h.find("POINTS 3"), 8, "POINTS 0");
  auto r = ReadPcd(Write("wide.pcd", h));
  ASSERT_FALSE(r.ok());
  EXPECT_TRUE(Contains(r.message(), "wide.pcd")) << r.message();
  EXPECT_TRUE(Contains(r.message(), "too large")) << r.message();

  // A 150-byte file that claims 2^31 points: an error naming the file, not an allocation.
  for (const char* kind : {"binary", "ascii"}) {
    std::string t = kAsciiHeader;
    t.replace(t.find("WIDTH 3"), 7, "WIDTH 2147483648");
    t.replace(t.find("POINTS 3"), 8, "POINTS 2147483648");
    t.replace(t.find("DATA ascii"), 10, std::string("DATA ") + kind);
    auto big = ReadPcd(Write("huge.pcd", t + "1 2 3 4\n"));
    ASSERT_FALSE(big.ok()) << kind;
    EXPECT_TRUE(Contains(big.message(), "huge.pcd")) << big.message();
    EXPECT_TRUE(Contains(big.message(), "truncated")) << big.message();
  }

  // record * POINTS wraps to exactly 0 in 64 bits: 2^19 fields of 8 x 4096 bytes (2^34 bytes a
  // record) times 2^30 points. Before the fix the size check passed and the decoder read past
  // the buffer.
  auto w = ReadPcd(Write("wrap.pcd", WideBinaryHeader(1 << 19, "1073741824")));
  ASSERT_FALSE(w.ok());
  EXPECT_TRUE(Contains(w.message(), "wrap.pcd")) << w.message();
  // (The fuzz campaign found the next overflow on this file: the values per point, 2^31, in an
  // int. It is refused first now.)
  EXPECT_TRUE(Contains(w.message(), "more than 2^20 values per point")) << w.message();
  // The largest record still accepted (256 fields of 8 x 4096 bytes, 2^23 bytes) times 2^31
  // points claims 2^54 bytes: refused as truncated, nothing reserved.
  auto w2 = ReadPcd(Write("wrap2.pcd", WideBinaryHeader(256, "2147483648")));
  ASSERT_FALSE(w2.ok());
  EXPECT_TRUE(Contains(w2.message(), "wrap2.pcd")) << w2.message();
  EXPECT_TRUE(Contains(w2.message(), "truncated binary data")) << w2.message();
}

TEST(LidarScanTest, DispatchReadsBinAndPlyAndRefusesOtherExtensions) {
  const std::string dir = dlf::testing::MakeTempDir("lidar_scan_dispatch");
  std::vector<VelodynePoint> pts = {{1, 2, 3, 0.5f}, {-4, 5, 6, 1}};
  ASSERT_TRUE(WriteVelodyneBin(dir + "/s.bin", pts).ok());
  auto bin = ReadLidarScan(dir + "/s.bin");
  ASSERT_TRUE(bin.ok()) << bin.message();
  ASSERT_EQ(bin->size(), 2u);
  EXPECT_EQ((*bin)[1].x, -4.f);
  EXPECT_EQ((*bin)[0].reflectance, 0.5f);
  std::vector<PlyPoint> ply(2);
  ply[0].x = 7;
  ply[0].y = 8;
  ply[0].z = 9;
  ply[1].z = 11;
  ASSERT_TRUE(WritePly(dir + "/s.ply", ply).ok());
  auto p = ReadLidarScan(dir + "/s.ply");
  ASSERT_TRUE(p.ok()) << p.message();
  ASSERT_EQ(p->size(), 2u);
  EXPECT_EQ((*p)[0].y, 8.f);
  EXPECT_EQ((*p)[1].z, 11.f);
  EXPECT_EQ((*p)[0].reflectance, 0.f);
  for (const std::string& bad : {dir + "/s.txt", dir + "/s", std::string("/tmp/x.d/scan")}) {
    auto r = ReadLidarScan(bad);
    ASSERT_FALSE(r.ok());
    EXPECT_TRUE(Contains(r.message(), "unknown scan format")) << r.message();
  }
}

}  // namespace
}  // namespace dlf
