#include <dlf/core/pfm.h>

#include "common/test_util.h"

#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

namespace dlf {
namespace {

namespace fs = std::filesystem;
using Bytes = std::vector<unsigned char>;

using testing::Contains;

using testing::ReadBytes;

using testing::WriteBytes;

Bytes Concat(const std::string& header, const Bytes& data) {
  Bytes b(header.begin(), header.end());
  b.insert(b.end(), data.begin(), data.end());
  return b;
}

float FromBits(uint32_t bits) {
  float f;
  std::memcpy(&f, &bits, 4);
  return f;
}

// IEEE-754: 1.0f = 0x3F800000, 2.0f = 0x40000000, 3.0f = 0x40400000, -0.5f = 0xBF000000.

TEST(PfmTest, WritesHandCheckedLittleEndianGrey) {
  const std::string dir = testing::MakeTempDir("pfm");
  // 2 wide, 2 high: top row (1, 2), bottom row (3, -0.5). File rows go bottom to top.
  cv::Mat m = (cv::Mat_<float>(2, 2) << 1.0f, 2.0f, 3.0f, -0.5f);
  ASSERT_TRUE(WritePfm(dir + "/a.pfm", m).ok());
  const Bytes expected =
      Concat("Pf\n2 2\n-1.0\n", {0x00, 0x00, 0x40, 0x40, 0x00, 0x00, 0x00, 0xBF,  //
                                 0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x00, 0x40});
  EXPECT_EQ(ReadBytes(dir + "/a.pfm"), expected);
}

TEST(PfmTest, WritesHandCheckedBigEndianColour) {
  const std::string dir = testing::MakeTempDir("pfm");
  cv::Mat m(1, 1, CV_32FC3);
  m.at<cv::Vec3f>(0, 0) = cv::Vec3f(1.0f, 2.0f, 3.0f);  // R, G, B
  ASSERT_TRUE(WritePfm(dir + "/c.pfm", m, PfmByteOrder::kBigEndian).ok());
  const Bytes expected =
      Concat("PF\n1 1\n1.0\n", {0x3F, 0x80, 0x00, 0x00, 0x40, 0x00, 0x00, 0x00,  //
                                0x40, 0x40, 0x00, 0x00});
  EXPECT_EQ(ReadBytes(dir + "/c.pfm"), expected);
}

TEST(PfmTest, ReadsHandWrittenFilesOfBothByteOrders) {
  const std::string dir = testing::MakeTempDir("pfm");
  // 1 wide, 2 high, big endian, odd whitespace in the header: bottom = 1.0, top = 2.0.
  WriteBytes(dir + "/be.pfm",
             Concat("Pf \n 1   2\r\n2.5 \n", {0x3F, 0x80, 0x00, 0x00, 0x40, 0x00, 0x00, 0x00}));
  auto be = ReadPfm(dir + "/be.pfm");
  ASSERT_TRUE(be.ok()) << be.message();
  ASSERT_EQ(be->type(), CV_32FC1);
  ASSERT_EQ(be->size(), cv::Size(1, 2));
  EXPECT_EQ(be->at<float>(0, 0), 2.0f);
  EXPECT_EQ(be->at<float>(1, 0), 1.0f);
  // Colour, little endian, 2x1: pixel 0 = (1, 2, 3), pixel 1 = (-0.5, +Inf, NaN).
  WriteBytes(dir + "/le.pfm",
             Concat("PF\n2 1\n-1\n",
                    {0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x00, 0x40, 0x00, 0x00, 0x40, 0x40,
                     0x00, 0x00, 0x00, 0xBF, 0x00, 0x00, 0x80, 0x7F, 0x00, 0x00, 0xC0, 0x7F}));
  auto le = ReadPfm(dir + "/le.pfm");
  ASSERT_TRUE(le.ok()) << le.message();
  ASSERT_EQ(le->type(), CV_32FC3);
  EXPECT_EQ(le->at<cv::Vec3f>(0, 0), cv::Vec3f(1.0f, 2.0f, 3.0f));
  EXPECT_EQ(le->at<cv::Vec3f>(0, 1)[0], -0.5f);
  EXPECT_TRUE(std::isnan(le->at<cv::Vec3f>(0, 1)[1]));  // +Inf -> NaN by default
  EXPECT_TRUE(std::isnan(le->at<cv::Vec3f>(0, 1)[2]));
  auto raw = ReadPfm(dir + "/le.pfm", /*infinite_to_nan=*/false);
  ASSERT_TRUE(raw.ok());
  EXPECT_EQ(raw->at<cv::Vec3f>(0, 1)[1], std::numeric_limits<float>::infinity());
}

TEST(PfmTest, RoundTripsBothByteOrdersAndChannelCounts) {
  const std::string dir = testing::MakeTempDir("pfm");
  cv::Mat grey(5, 7, CV_32FC1), colour(3, 4, CV_32FC3);
  cv::randu(grey, -100.0f, 100.0f);
  cv::randu(colour, 0.0f, 1.0f);
  grey.at<float>(2, 3) = std::numeric_limits<float>::quiet_NaN();
  for (auto order : {PfmByteOrder::kLittleEndian, PfmByteOrder::kBigEndian}) {
    for (const cv::Mat& m : {grey, colour}) {
      ASSERT_TRUE(WritePfm(dir + "/r.pfm", m, order).ok());
      auto back = ReadPfm(dir + "/r.pfm");
      ASSERT_TRUE(back.ok()) << back.message();
      ASSERT_EQ(back->type(), m.type());
      ASSERT_EQ(back->size(), m.size());
      EXPECT_EQ(std::memcmp(back->ptr(0), m.ptr(0), m.total() * m.elemSize()), 0);  // bit for bit
    }
  }
}

TEST(PfmTest, RealFlyingThings3DDisparity) {
  DLF_REQUIRE_SHARED_DATA("ft3d-disparity");
  const std::string path = shared_dir + "/ft3d-disparity/disparity_left_A-0032-0006.pfm";
  auto d = ReadPfm(path);
  ASSERT_TRUE(d.ok()) << d.message();
  ASSERT_EQ(d->type(), CV_32FC1);
  EXPECT_EQ(d->cols, 960);
  EXPECT_EQ(d->rows, 540);
  double lo = 0, hi = 0;
  cv::minMaxLoc(*d, &lo, &hi);
  EXPECT_NEAR(lo, 1.206, 0.001);
  EXPECT_NEAR(hi, 130.365, 0.001);
  EXPECT_EQ(cv::countNonZero(*d != *d), 0);  // no NaN
  // The file's first pixel bytes (offset 18) are 66 a4 8b 42 = 0x428BA466 little endian: it is
  // the bottom-left pixel of the image.
  EXPECT_EQ(d->at<float>(539, 0), FromBits(0x428BA466u));
  // Writing it again in the same byte order reproduces the pixel bytes exactly.
  const std::string dir = testing::MakeTempDir("pfm");
  ASSERT_TRUE(WritePfm(dir + "/copy.pfm", *d).ok());
  const Bytes a = ReadBytes(path), b = ReadBytes(dir + "/copy.pfm");
  const size_t n = 960 * 540 * 4;
  ASSERT_GE(a.size(), n);
  ASSERT_GE(b.size(), n);
  EXPECT_TRUE(std::equal(a.end() - n, a.end(), b.end() - n));
}

// Why PFM stays hand-written (docs/architecture.md, "Hand-written readers"): OpenCV 4.6's PFM
// codec refuses this real FlyingThings3D file (its header lines end in a space before the line
// break: "Pf \n960 540 \n"), which ReadPfm reads. Should a later OpenCV read it, its pixels
// must equal ours (then this reader could go through OpenCV).
TEST(PfmTest, OpenCvDiffersOnTheRealFlyingThings3DFile) {
  DLF_REQUIRE_SHARED_DATA("ft3d-disparity");
  const std::string path = shared_dir + "/ft3d-disparity/disparity_left_A-0032-0006.pfm";
  auto ours = ReadPfm(path);
  ASSERT_TRUE(ours.ok()) << ours.message();
  cv::Mat theirs;
  try {
    theirs = cv::imread(path, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception&) {
  }
  if (theirs.empty()) {
    std::printf("OpenCV %s cannot read %s; ReadPfm can\n", CV_VERSION, path.c_str());
    SUCCEED();
  } else {
    ASSERT_EQ(theirs.type(), CV_32FC1);
    EXPECT_EQ(cv::norm(theirs, *ours, cv::NORM_INF), 0.0);
  }
}

TEST(PfmBadInputTest, TruncatedBody) {
  const std::string dir = testing::MakeTempDir("pfm");
  WriteBytes(dir + "/t.pfm", Concat("Pf\n2 2\n-1.0\n", Bytes(15, 0)));  // needs 16 bytes
  auto r = ReadPfm(dir + "/t.pfm");
  ASSERT_FALSE(r.ok());
  EXPECT_TRUE(Contains(r.message(), "t.pfm")) << r.message();
  EXPECT_TRUE(Contains(r.message(), "truncated")) << r.message();
  WriteBytes(dir + "/h.pfm", Concat("Pf\n2 2\n-1.0\n", {}));  // header only
  EXPECT_FALSE(ReadPfm(dir + "/h.pfm").ok());
}

TEST(PfmBadInputTest, TruncatedRealFile) {
  DLF_REQUIRE_SHARED_DATA("ft3d-disparity");
  Bytes b = ReadBytes(shared_dir + "/ft3d-disparity/disparity_left_A-0032-0006.pfm");
  b.resize(b.size() - 1000);
  const std::string dir = testing::MakeTempDir("pfm");
  WriteBytes(dir + "/cut.pfm", b);
  auto r = ReadPfm(dir + "/cut.pfm");
  ASSERT_FALSE(r.ok());
  EXPECT_TRUE(Contains(r.message(), "cut.pfm")) << r.message();
}

TEST(PfmBadInputTest, BadHeaders) {
  const std::string dir = testing::MakeTempDir("pfm");
  const Bytes four(4, 0);
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"P5\n1 1\n-1.0\n", "magic"},        {"Pfx\n1 1\n-1.0\n", "magic"},
      {"Pf\nabc 1\n-1.0\n", "width"},      {"Pf\n0 1\n-1.0\n", "width"},
      {"Pf\n1 -1\n-1.0\n", "height"},      {"Pf\n1 1\n0.0\n", "scale"},
      {"Pf\n1 1\nbig\n", "scale"},         {"Pf\n99999999 99999999\n-1.0\n", "large"},
      {"Pf\n1 1\n-1.0\nXY", "unexpected"},
  };
  for (size_t i = 0; i < cases.size(); ++i) {
    const std::string p = dir + "/bad" + std::to_string(i) + ".pfm";
    WriteBytes(p, Concat(cases[i].first, four));
    auto r = ReadPfm(p);
    ASSERT_FALSE(r.ok()) << "case " << i;
    EXPECT_TRUE(Contains(r.message(), p)) << r.message();
    EXPECT_TRUE(Contains(r.message(), cases[i].second)) << "case " << i << ": " << r.message();
  }
  WriteBytes(dir + "/empty.pfm", {});
  EXPECT_FALSE(ReadPfm(dir + "/empty.pfm").ok());
}

TEST(PfmBadInputTest, MissingFileAndBadWrites) {
  auto r = ReadPfm("/nonexistent/dlf/x.pfm");
  ASSERT_FALSE(r.ok());
  EXPECT_TRUE(Contains(r.message(), "/nonexistent/dlf/x.pfm")) << r.message();
  const std::string dir = testing::MakeTempDir("pfm");
  EXPECT_FALSE(WritePfm(dir + "/e.pfm", cv::Mat()).ok());
  EXPECT_FALSE(WritePfm(dir + "/u8.pfm", cv::Mat(2, 2, CV_8UC1, cv::Scalar(1))).ok());
  EXPECT_FALSE(WritePfm(dir + "/c2.pfm", cv::Mat(2, 2, CV_32FC2, cv::Scalar(1, 2))).ok());
  EXPECT_FALSE(WritePfm(dir + "/missing/x.pfm", cv::Mat(2, 2, CV_32FC1, cv::Scalar(1))).ok());
  EXPECT_TRUE(fs::is_empty(dir));  // nothing written, no temporaries
}

}  // namespace
}  // namespace dlf
