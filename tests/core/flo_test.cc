#include <dlf/core/flo.h>

#include "common/test_util.h"

#include <opencv2/video/tracking.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

namespace dlf {
namespace {

namespace fs = std::filesystem;
using Bytes = std::vector<unsigned char>;
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

using testing::Contains;

using testing::ReadBytes;

using testing::WriteBytes;

// Hand-encoded 3x1 file: "PIEH", width 3, height 1, then (1.0, -0.5), (1e10, 0.0), (2.0, 3.0).
// IEEE-754 little endian: 1.0 = 00 00 80 3F, -0.5 = 00 00 00 BF, 1e10 = F9 02 15 50,
// 0.0 = 00 00 00 00, 2.0 = 00 00 00 40, 3.0 = 00 00 40 40.
const Bytes kHand = {'P',  'I',  'E',  'H',  0x03, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00,  //
                     0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x00, 0xBF,                          //
                     0xF9, 0x02, 0x15, 0x50, 0x00, 0x00, 0x00, 0x00,                          //
                     0x00, 0x00, 0x00, 0x40, 0x00, 0x00, 0x40, 0x40};

TEST(FloTest, ReadsHandEncodedFile) {
  const std::string dir = testing::MakeTempDir("flo");
  WriteBytes(dir + "/h.flo", kHand);
  auto f = ReadFlo(dir + "/h.flo");
  ASSERT_TRUE(f.ok()) << f.message();
  ASSERT_EQ(f->u.size(), cv::Size(3, 1));
  EXPECT_EQ(f->u.at<float>(0, 0), 1.0f);
  EXPECT_EQ(f->v.at<float>(0, 0), -0.5f);
  EXPECT_TRUE(std::isnan(f->u.at<float>(0, 1)));  // |u| > 1e9: unknown, both NaN
  EXPECT_TRUE(std::isnan(f->v.at<float>(0, 1)));
  EXPECT_EQ(f->u.at<float>(0, 2), 2.0f);
  EXPECT_EQ(f->v.at<float>(0, 2), 3.0f);
}

TEST(FloTest, WritesTheHandEncodedBytes) {
  const std::string dir = testing::MakeTempDir("flo");
  cv::Mat u = (cv::Mat_<float>(1, 3) << 1.0f, kNaN, 2.0f);
  cv::Mat v = (cv::Mat_<float>(1, 3) << -0.5f, 7.0f, 3.0f);  // pixel 1 invalid via u
  ASSERT_TRUE(WriteFlo(dir + "/w.flo", u, v).ok());
  Bytes expected = kHand;
  // The writer puts 1e10 in both components of an unknown vector.
  expected[24] = 0xF9, expected[25] = 0x02, expected[26] = 0x15, expected[27] = 0x50;
  EXPECT_EQ(ReadBytes(dir + "/w.flo"), expected);
}

TEST(FloTest, AgreesWithOpenCvReaderAndWriter) {
  const std::string dir = testing::MakeTempDir("flo");
  cv::Mat flow(11, 13, CV_32FC2);
  cv::randu(flow, -50.0f, 50.0f);
  ASSERT_TRUE(cv::writeOpticalFlow(dir + "/cv.flo", flow));
  auto ours = ReadFlo(dir + "/cv.flo");
  ASSERT_TRUE(ours.ok()) << ours.message();
  cv::Mat planes[2];
  cv::split(flow, planes);
  EXPECT_EQ(cv::norm(ours->u, planes[0], cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(ours->v, planes[1], cv::NORM_INF), 0.0);

  ASSERT_TRUE(WriteFlo(dir + "/ours.flo", planes[0], planes[1]).ok());
  const cv::Mat back = cv::readOpticalFlow(dir + "/ours.flo");
  ASSERT_EQ(back.type(), CV_32FC2);
  EXPECT_EQ(cv::norm(back, flow, cv::NORM_INF), 0.0);
  EXPECT_EQ(ReadBytes(dir + "/ours.flo"), ReadBytes(dir + "/cv.flo"));
}

// Why .flo reading stays hand-written (docs/architecture.md, "Hand-written readers"): OpenCV's
// readOpticalFlow allocates what the header claims before reading the data, so a 20-byte file
// claiming 100000 x 100000 pixels makes it ask for 80 GB (OpenCV 4.6, checked with its Python
// binding: "Failed to allocate 80000000000 bytes"), and it accepts trailing bytes.
// ReadFlo checks the size against the file first and refuses both.
TEST(FloTest, OpenCvTrustsTheHeaderAndIgnoresTrailingBytes) {
  const std::string dir = testing::MakeTempDir("flo");
  cv::Mat flow(3, 4, CV_32FC2, cv::Scalar(1.0f, -2.0f));
  ASSERT_TRUE(cv::writeOpticalFlow(dir + "/ok.flo", flow));
  Bytes b = ReadBytes(dir + "/ok.flo");
  b.push_back('x');
  WriteBytes(dir + "/trailing.flo", b);
  EXPECT_FALSE(ReadFlo(dir + "/trailing.flo").ok());
  EXPECT_FALSE(cv::readOpticalFlow(dir + "/trailing.flo").empty());  // OpenCV: accepted
  Bytes huge(b.begin(), b.begin() + 4);
  for (int k = 0; k < 2; ++k)
    for (const unsigned char c : {0xA0, 0x86, 0x01, 0x00}) huge.push_back(c);  // 100000 LE
  huge.resize(20, 0);
  WriteBytes(dir + "/huge.flo", huge);
  auto ours = ReadFlo(dir + "/huge.flo");
  ASSERT_FALSE(ours.ok());
  EXPECT_NE(ours.message().find("huge.flo"), std::string::npos) << ours.message();
  // (OpenCV is not called on huge.flo here: on a machine with enough memory, or under ASan,
  // its 80 GB request would be granted or abort the test.)
}

TEST(FloTest, RoundTripWithInvalidPixels) {
  const std::string dir = testing::MakeTempDir("flo");
  cv::Mat u(4, 5, CV_32FC1), v(4, 5, CV_32FC1);
  cv::randu(u, -10.0f, 10.0f);
  cv::randu(v, -10.0f, 10.0f);
  u.at<float>(1, 1) = kNaN;
  v.at<float>(2, 3) = std::numeric_limits<float>::infinity();
  ASSERT_TRUE(WriteFlo(dir + "/r.flo", u, v).ok());
  EXPECT_EQ(fs::file_size(dir + "/r.flo"), 12u + 4 * 5 * 8);
  auto f = ReadFlo(dir + "/r.flo");
  ASSERT_TRUE(f.ok()) << f.message();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 5; ++c) {
      const bool invalid = (r == 1 && c == 1) || (r == 2 && c == 3);
      if (invalid) {
        EXPECT_TRUE(std::isnan(f->u.at<float>(r, c)) && std::isnan(f->v.at<float>(r, c)));
      } else {
        EXPECT_EQ(f->u.at<float>(r, c), u.at<float>(r, c));
        EXPECT_EQ(f->v.at<float>(r, c), v.at<float>(r, c));
      }
    }
}

TEST(FloBadInputTest, WrongMagic) {
  const std::string dir = testing::MakeTempDir("flo");
  Bytes b = kHand;
  b[3] = 'X';
  WriteBytes(dir + "/m.flo", b);
  auto f = ReadFlo(dir + "/m.flo");
  ASSERT_FALSE(f.ok());
  EXPECT_TRUE(Contains(f.message(), "m.flo")) << f.message();
  EXPECT_TRUE(Contains(f.message(), "magic")) << f.message();
}

TEST(FloBadInputTest, TruncatedTrailingAndBadSizes) {
  const std::string dir = testing::MakeTempDir("flo");
  Bytes b = kHand;
  b.pop_back();
  WriteBytes(dir + "/t.flo", b);
  auto t = ReadFlo(dir + "/t.flo");
  ASSERT_FALSE(t.ok());
  EXPECT_TRUE(Contains(t.message(), "t.flo")) << t.message();
  EXPECT_TRUE(Contains(t.message(), "truncated")) << t.message();
  WriteBytes(dir + "/hdr.flo", Bytes(kHand.begin(), kHand.begin() + 6));
  EXPECT_FALSE(ReadFlo(dir + "/hdr.flo").ok());

  b = kHand;
  b.push_back(0);
  WriteBytes(dir + "/x.flo", b);
  auto x = ReadFlo(dir + "/x.flo");
  ASSERT_FALSE(x.ok());
  EXPECT_TRUE(Contains(x.message(), "trailing")) << x.message();

  b = kHand;
  b[4] = 0x00;  // width 0
  WriteBytes(dir + "/w0.flo", b);
  auto w0 = ReadFlo(dir + "/w0.flo");
  ASSERT_FALSE(w0.ok());
  EXPECT_TRUE(Contains(w0.message(), "0x1")) << w0.message();
  b = kHand;
  b[8] = 0xFF, b[9] = 0xFF, b[10] = 0xFF, b[11] = 0xFF;  // height -1
  WriteBytes(dir + "/hneg.flo", b);
  EXPECT_FALSE(ReadFlo(dir + "/hneg.flo").ok());
  b = kHand;
  b[7] = 0x7F;  // width ~2e9: must not try to allocate
  WriteBytes(dir + "/huge.flo", b);
  EXPECT_FALSE(ReadFlo(dir + "/huge.flo").ok());
}

TEST(FloBadInputTest, MissingFileAndBadWrites) {
  auto f = ReadFlo("/nonexistent/dlf/a.flo");
  ASSERT_FALSE(f.ok());
  EXPECT_TRUE(Contains(f.message(), "/nonexistent/dlf/a.flo")) << f.message();
  const std::string dir = testing::MakeTempDir("flo");
  const cv::Mat a(2, 2, CV_32FC1, cv::Scalar(1)), b(2, 3, CV_32FC1, cv::Scalar(1));
  const Status s = WriteFlo(dir + "/s.flo", a, b);
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(Contains(s.message(), "s.flo")) << s.message();
  EXPECT_FALSE(WriteFlo(dir + "/e.flo", cv::Mat(), cv::Mat()).ok());
  EXPECT_FALSE(WriteFlo(dir + "/d.flo", cv::Mat(2, 2, CV_64FC1), cv::Mat(2, 2, CV_64FC1)).ok());
  EXPECT_FALSE(WriteFlo(dir + "/missing/m.flo", a, a).ok());
  EXPECT_TRUE(fs::is_empty(dir));
}

}  // namespace
}  // namespace dlf
