#include <dlf/core/kitti_png.h>

#include "common/test_util.h"

#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

namespace dlf {
namespace {

namespace fs = std::filesystem;
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr float kInf = std::numeric_limits<float>::infinity();
using Vec3u16 = cv::Vec<uint16_t, 3>;

// Raw decode by OpenCV, independent of the code under test.
cv::Mat RawDecode(const std::string& path) { return cv::imread(path, cv::IMREAD_UNCHANGED); }

using testing::Contains;

int CountFiles(const std::string& dir) {
  int n = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    (void)e;
    ++n;
  }
  return n;
}

void CopyPrefix(const std::string& from, const std::string& to, double fraction) {
  std::ifstream in(from, std::ios::binary);
  std::vector<char> b((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::ofstream out(to, std::ios::binary);
  out.write(b.data(), static_cast<std::streamsize>(b.size() * fraction));
}

// ---------------------------------------------------------------- disparity encoding

TEST(KittiDisparityTest, HandComputedEncodings) {
  const std::string dir = testing::MakeTempDir("kitti_png");
  // d, expected stored uint16 (devkit: (uint16)max(d*256, 1) for valid d, 0 = invalid; clamp at
  // 65535). Zero is invalid here (a point at infinity; stored as 1 it read back as ~100 km).
  const std::vector<std::pair<float, int>> cases = {
      {0.0f, 0},                                // zero disparity: invalid
      {0.001f, 1},                              // 0.256 -> max(., 1) = 1
      {1.0f, 256},         {1.00390625f, 257},  // exactly 257/256
      {1.0039f, 256},                           // 256.998 truncates to 256
      {1.5f, 384},         {65.74f, 16829},     // 16829.44 truncates
      {255.99998f, 65535},                      // 65535.99... truncates to 65535
      {300.0f, 65535},                          // clamp
      {kNaN, 0},           {kInf, 0},          {-kInf, 0}, {-1.0f, 0},
  };
  cv::Mat d(1, static_cast<int>(cases.size()), CV_32FC1);
  for (size_t i = 0; i < cases.size(); ++i) d.at<float>(0, static_cast<int>(i)) = cases[i].first;
  const std::string path = dir + "/d.png";
  ASSERT_TRUE(WriteKittiDisparity(path, d).ok());
  const cv::Mat raw = RawDecode(path);
  ASSERT_EQ(raw.type(), CV_16UC1);
  for (size_t i = 0; i < cases.size(); ++i)
    EXPECT_EQ(raw.at<uint16_t>(0, static_cast<int>(i)), cases[i].second)
        << "d = " << cases[i].first;
  EXPECT_EQ(CountFiles(dir), 1);  // no temporary file left
}

TEST(KittiDisparityTest, HandComputedDecoding) {
  const std::string dir = testing::MakeTempDir("kitti_png");
  cv::Mat raw = (cv::Mat_<uint16_t>(1, 5) << 0, 1, 256, 257, 65535);
  ASSERT_TRUE(cv::imwrite(dir + "/r.png", raw));
  auto d = ReadKittiDisparity(dir + "/r.png");
  ASSERT_TRUE(d.ok()) << d.message();
  ASSERT_EQ(d->type(), CV_32FC1);
  EXPECT_TRUE(std::isnan(d->at<float>(0, 0)));
  EXPECT_EQ(d->at<float>(0, 1), 1.0f / 256.0f);
  EXPECT_EQ(d->at<float>(0, 2), 1.0f);
  EXPECT_EQ(d->at<float>(0, 3), 1.00390625f);
  EXPECT_EQ(d->at<float>(0, 4), 65535.0f / 256.0f);
}

TEST(KittiDisparityTest, RoundTripOfRepresentableValues) {
  const std::string dir = testing::MakeTempDir("kitti_png");
  cv::Mat d(7, 9, CV_32FC1);
  for (int r = 0; r < d.rows; ++r)
    for (int c = 0; c < d.cols; ++c)
      d.at<float>(r, c) = (r * 9 + c) % 5 == 0 ? kNaN : (1 + r * 97 + c * 13) / 256.0f;
  ASSERT_TRUE(WriteKittiDisparity(dir + "/d.png", d).ok());
  auto back = ReadKittiDisparity(dir + "/d.png");
  ASSERT_TRUE(back.ok()) << back.message();
  for (int r = 0; r < d.rows; ++r)
    for (int c = 0; c < d.cols; ++c) {
      const float a = d.at<float>(r, c), b = back->at<float>(r, c);
      if (std::isnan(a))
        EXPECT_TRUE(std::isnan(b));
      else
        EXPECT_EQ(a, b);
    }
}

TEST(KittiDisparityTest, RealFileCountRangeAndBitExactRoundTrip) {
  DLF_REQUIRE_SHARED_DATA("kitti-2015-disparity");
  const std::string path = shared_dir + "/kitti-2015-disparity/disp_occ_0_000046_10.png";
  auto d = ReadKittiDisparity(path);
  ASSERT_TRUE(d.ok()) << d.message();
  EXPECT_EQ(d->cols, 1242);
  EXPECT_EQ(d->rows, 375);
  int valid = 0;
  float lo = 1e9f, hi = -1e9f;
  for (int r = 0; r < d->rows; ++r)
    for (int c = 0; c < d->cols; ++c) {
      const float v = d->at<float>(r, c);
      if (std::isnan(v)) continue;
      ++valid;
      lo = std::min(lo, v);
      hi = std::max(hi, v);
    }
  EXPECT_EQ(valid, 55068);  // shared/data/README.md
  EXPECT_NEAR(lo, 4.87f, 0.01f);
  EXPECT_NEAR(hi, 65.74f, 0.01f);

  const std::string dir = testing::MakeTempDir("kitti_png");
  ASSERT_TRUE(WriteKittiDisparity(dir + "/copy.png", *d).ok());
  const cv::Mat a = RawDecode(path), b = RawDecode(dir + "/copy.png");
  ASSERT_EQ(a.type(), CV_16UC1);
  ASSERT_EQ(b.type(), CV_16UC1);
  ASSERT_EQ(a.size(), b.size());
  int differing = 0;
  for (int r = 0; r < a.rows; ++r)
    for (int c = 0; c < a.cols; ++c) differing += a.at<uint16_t>(r, c) != b.at<uint16_t>(r, c);
  EXPECT_EQ(differing, 0);
}

// ---------------------------------------------------------------- flow encoding

TEST(KittiFlowTest, HandComputedEncodings) {
  const std::string dir = testing::MakeTempDir("kitti_png");
  // f, expected stored value: (uint16)max(min(f*64 + 32768, 65535), 0).
  const std::vector<std::pair<float, int>> cases =
      {
          {0.0f, 32768},        {-0.5f, 32736},    {1.0f / 64, 32769},
          {0.01f, 32768},   // 32768.64 truncates
          {-0.01f, 32767},  // 32767.36 truncates
          {511.984375f, 65535}, {600.0f, 65535},   {-512.0f, 0},
          {-600.0f, 0},         {-184.25f, 20976},
      };
  const int n = static_cast<int>(cases.size());
  cv::Mat u(1, n + 2, CV_32FC1), v(1, n + 2, CV_32FC1);
  for (int i = 0; i < n; ++i) {
    u.at<float>(0, i) = cases[i].first;
    v.at<float>(0, n - 1 - i) = cases[i].first;
  }
  u.at<float>(0, n) = kNaN;  // invalid: u not finite
  v.at<float>(0, n) = 1.0f;
  u.at<float>(0, n + 1) = 2.0f;  // invalid: v infinite
  v.at<float>(0, n + 1) = kInf;
  ASSERT_TRUE(WriteKittiFlow(dir + "/f.png", u, v).ok());
  const cv::Mat raw = RawDecode(dir + "/f.png");
  ASSERT_EQ(raw.type(), CV_16UC3);
  for (int i = 0; i < n; ++i) {
    const auto px = raw.at<Vec3u16>(0, i);  // OpenCV order: B, G, R
    EXPECT_EQ(px[2], cases[i].second) << "u = " << cases[i].first;
    EXPECT_EQ(px[1], cases[n - 1 - i].second) << "v = " << cases[n - 1 - i].first;
    EXPECT_EQ(px[0], 1);
  }
  const Vec3u16 zero(0, 0, 0);
  for (int i = n; i < n + 2; ++i) EXPECT_EQ(raw.at<Vec3u16>(0, i), zero);
}

TEST(KittiFlowTest, HandComputedDecoding) {
  const std::string dir = testing::MakeTempDir("kitti_png");
  cv::Mat raw(1, 3, CV_16UC3);
  raw.at<Vec3u16>(0, 0) = {1, 32768 + 64, 32736};  // B=valid, G=v=+1, R=u=-0.5
  raw.at<Vec3u16>(0, 1) = {0, 40000, 40000};       // invalid
  raw.at<Vec3u16>(0, 2) = {7, 0, 65535};           // any B > 0 is valid
  ASSERT_TRUE(cv::imwrite(dir + "/f.png", raw));
  auto f = ReadKittiFlow(dir + "/f.png");
  ASSERT_TRUE(f.ok()) << f.message();
  EXPECT_EQ(f->u.at<float>(0, 0), -0.5f);
  EXPECT_EQ(f->v.at<float>(0, 0), 1.0f);
  EXPECT_TRUE(std::isnan(f->u.at<float>(0, 1)));
  EXPECT_TRUE(std::isnan(f->v.at<float>(0, 1)));
  EXPECT_EQ(f->u.at<float>(0, 2), 32767.0f / 64.0f);
  EXPECT_EQ(f->v.at<float>(0, 2), -512.0f);
}

TEST(KittiFlowTest, RealFileStatisticsAndBitExactRoundTrip) {
  DLF_REQUIRE_SHARED_DATA("kitti-flow");
  const std::string path = shared_dir + "/kitti-flow/flow_gt.png";
  auto f = ReadKittiFlow(path);
  ASSERT_TRUE(f.ok()) << f.message();
  EXPECT_EQ(f->u.cols, 1242);
  EXPECT_EQ(f->u.rows, 375);
  int valid = 0;
  float ulo = 1e9f, uhi = -1e9f, vlo = 1e9f, vhi = -1e9f;
  for (int r = 0; r < f->u.rows; ++r)
    for (int c = 0; c < f->u.cols; ++c) {
      const float u = f->u.at<float>(r, c), v = f->v.at<float>(r, c);
      ASSERT_EQ(std::isnan(u), std::isnan(v));
      if (std::isnan(u)) continue;
      ++valid;
      ulo = std::min(ulo, u), uhi = std::max(uhi, u), vlo = std::min(vlo, v),
      vhi = std::max(vhi, v);
    }
  const double fraction = double(valid) / (1242.0 * 375.0);
  EXPECT_GT(fraction, 0.15);
  EXPECT_LT(fraction, 0.17);
  EXPECT_NEAR(ulo, -184.25f, 0.01f);
  EXPECT_NEAR(uhi, 74.61f, 0.01f);
  EXPECT_NEAR(vlo, -7.17f, 0.01f);
  EXPECT_NEAR(vhi, 53.27f, 0.01f);

  const std::string dir = testing::MakeTempDir("kitti_png");
  ASSERT_TRUE(WriteKittiFlow(dir + "/copy.png", f->u, f->v).ok());
  const cv::Mat a = RawDecode(path), b = RawDecode(dir + "/copy.png");
  ASSERT_EQ(a.type(), CV_16UC3);
  ASSERT_EQ(b.type(), CV_16UC3);
  int differing = 0;
  for (int r = 0; r < a.rows; ++r)
    for (int c = 0; c < a.cols; ++c) {
      const auto pa = a.at<Vec3u16>(r, c), pb = b.at<Vec3u16>(r, c);
      if (pa[0] == 0)
        differing += pb != Vec3u16(0, 0, 0);  // invalid -> written as zeros
      else
        differing += pa[1] != pb[1] || pa[2] != pb[2] || pb[0] != 1;  // valid -> identical u, v
    }
  // (The real file holds R = G = 32768 at invalid pixels; the devkit writer, like ours, writes
  // zeros there, so only the valid pixels can be compared value by value.)
  EXPECT_EQ(differing, 0);
}

// ---------------------------------------------------------------- colour images, object maps

TEST(RgbImageTest, RealFilesAreConvertedToRgb) {
  DLF_REQUIRE_SHARED_DATA("ft3d-disparity");
  const std::string ft3d = shared_dir + "/ft3d-disparity/cleanpass_left_A-0032-0006.png";
  const cv::Mat raw = RawDecode(ft3d);
  ASSERT_EQ(raw.type(), CV_8UC4);  // the file is RGBA
  auto rgb = ReadRgbImage(ft3d);
  ASSERT_TRUE(rgb.ok()) << rgb.message();
  ASSERT_EQ(rgb->type(), CV_8UC3);
  EXPECT_EQ(rgb->cols, 960);
  EXPECT_EQ(rgb->rows, 540);
  for (int r = 0; r < raw.rows; r += 37)
    for (int c = 0; c < raw.cols; c += 41) {
      const auto b = raw.at<cv::Vec4b>(r, c);
      const auto o = rgb->at<cv::Vec3b>(r, c);
      ASSERT_EQ(o, cv::Vec3b(b[2], b[1], b[0])) << r << "," << c;
    }
  if (fs::exists(shared_dir + "/kitti-2015-disparity")) {
    auto k = ReadRgbImage(shared_dir + "/kitti-2015-disparity/image_2_000046_10.png");
    ASSERT_TRUE(k.ok()) << k.message();
    EXPECT_EQ(k->type(), CV_8UC3);
    EXPECT_EQ(k->cols, 1242);
    EXPECT_EQ(k->rows, 375);
  }
}

TEST(RgbImageTest, RoundTripKeepsChannelOrder) {
  const std::string dir = testing::MakeTempDir("kitti_png");
  cv::Mat rgb(2, 2, CV_8UC3, cv::Scalar(0, 0, 0));
  rgb.at<cv::Vec3b>(0, 0) = {255, 0, 0};  // pure red
  rgb.at<cv::Vec3b>(1, 1) = {10, 20, 30};
  ASSERT_TRUE(WriteRgbImage(dir + "/c.png", rgb).ok());
  EXPECT_EQ(RawDecode(dir + "/c.png").at<cv::Vec3b>(0, 0),
            cv::Vec3b(0, 0, 255));  // BGR on disk side
  auto back = ReadRgbImage(dir + "/c.png");
  ASSERT_TRUE(back.ok()) << back.message();
  EXPECT_EQ(cv::norm(*back, rgb, cv::NORM_INF), 0.0);
  // Grey input is replicated.
  cv::Mat grey(1, 1, CV_8UC1, cv::Scalar(77));
  ASSERT_TRUE(WriteRgbImage(dir + "/g.png", grey).ok());
  auto g = ReadRgbImage(dir + "/g.png");
  ASSERT_TRUE(g.ok());
  EXPECT_EQ(g->at<cv::Vec3b>(0, 0), cv::Vec3b(77, 77, 77));
  // Wrong type is refused without output.
  EXPECT_FALSE(WriteRgbImage(dir + "/bad.png", cv::Mat(2, 2, CV_32FC3)).ok());
  EXPECT_FALSE(fs::exists(dir + "/bad.png"));
}

TEST(ObjectMapTest, ReadsGreyAndRejectsOthers) {
  const std::string dir = testing::MakeTempDir("kitti_png");
  cv::Mat m = (cv::Mat_<uint8_t>(2, 3) << 0, 1, 2, 0, 5, 255);
  ASSERT_TRUE(cv::imwrite(dir + "/o.png", m));
  auto o = ReadObjectMap(dir + "/o.png");
  ASSERT_TRUE(o.ok()) << o.message();
  EXPECT_EQ(o->type(), CV_8UC1);
  EXPECT_EQ(cv::norm(*o, m, cv::NORM_INF), 0.0);
  ASSERT_TRUE(cv::imwrite(dir + "/o16.png", cv::Mat(2, 3, CV_16UC1, cv::Scalar(3))));
  auto bad = ReadObjectMap(dir + "/o16.png");
  ASSERT_FALSE(bad.ok());
  EXPECT_TRUE(Contains(bad.message(), "o16.png")) << bad.message();
  EXPECT_TRUE(Contains(bad.message(), "16-bit")) << bad.message();
}

// ---------------------------------------------------------------- bad input

TEST(KittiPngBadInputTest, MissingFileNamesThePath) {
  auto d = ReadKittiDisparity("/nonexistent/dlf/disp.png");
  ASSERT_FALSE(d.ok());
  EXPECT_TRUE(Contains(d.message(), "/nonexistent/dlf/disp.png")) << d.message();
  EXPECT_TRUE(Contains(d.message(), "not found")) << d.message();
  EXPECT_FALSE(ReadKittiFlow("/nonexistent/dlf/flow.png").ok());
  EXPECT_FALSE(ReadRgbImage("/nonexistent/dlf/img.png").ok());
  EXPECT_FALSE(ReadObjectMap("/nonexistent/dlf/obj.png").ok());
}

TEST(KittiPngBadInputTest, TruncatedRealPng) {
  DLF_REQUIRE_SHARED_DATA("kitti-2015-disparity");
  const std::string dir = testing::MakeTempDir("kitti_png");
  const std::string src = shared_dir + "/kitti-2015-disparity/disp_occ_0_000046_10.png";
  for (double fraction : {0.5, 0.05, 0.001}) {
    const std::string t = dir + "/trunc.png";
    CopyPrefix(src, t, fraction);
    auto d = ReadKittiDisparity(t);
    ASSERT_FALSE(d.ok()) << "fraction " << fraction;
    EXPECT_TRUE(Contains(d.message(), t)) << d.message();
  }
  if (fs::exists(shared_dir + "/kitti-flow")) {
    const std::string t = dir + "/trunc_flow.png";
    CopyPrefix(shared_dir + "/kitti-flow/flow_gt.png", t, 0.5);
    auto f = ReadKittiFlow(t);
    ASSERT_FALSE(f.ok());
    EXPECT_TRUE(Contains(f.message(), t)) << f.message();
  }
}

TEST(KittiPngBadInputTest, CorruptAndEmptyFiles) {
  const std::string dir = testing::MakeTempDir("kitti_png");
  { std::ofstream(dir + "/empty.png"); }
  { std::ofstream(dir + "/text.png") << "this is not a png"; }
  auto e = ReadKittiDisparity(dir + "/empty.png");
  ASSERT_FALSE(e.ok());
  EXPECT_TRUE(Contains(e.message(), "empty.png")) << e.message();
  auto t = ReadKittiDisparity(dir + "/text.png");
  ASSERT_FALSE(t.ok());
  EXPECT_TRUE(Contains(t.message(), "text.png")) << t.message();
  EXPECT_TRUE(Contains(t.message(), "not a PNG")) << t.message();
  auto r = ReadRgbImage(dir + "/text.png");
  ASSERT_FALSE(r.ok());
  EXPECT_TRUE(Contains(r.message(), "text.png")) << r.message();
  // PNG signature followed by garbage.
  {
    std::ofstream f(dir + "/garbage.png", std::ios::binary);
    f.write("\x89PNG\r\n\x1a\n", 8);
    f << "garbage garbage garbage garbage";
  }
  auto g = ReadKittiDisparity(dir + "/garbage.png");
  ASSERT_FALSE(g.ok());
  EXPECT_TRUE(Contains(g.message(), "garbage.png")) << g.message();
}

TEST(KittiPngBadInputTest, WrongBitDepthOrChannelCount) {
  const std::string dir = testing::MakeTempDir("kitti_png");
  ASSERT_TRUE(cv::imwrite(dir + "/grey8.png", cv::Mat(4, 5, CV_8UC1, cv::Scalar(9))));
  ASSERT_TRUE(cv::imwrite(dir + "/rgb16.png", cv::Mat(4, 5, CV_16UC3, cv::Scalar(1, 2, 3))));
  ASSERT_TRUE(cv::imwrite(dir + "/grey16.png", cv::Mat(4, 5, CV_16UC1, cv::Scalar(9))));
  ASSERT_TRUE(cv::imwrite(dir + "/rgb8.png", cv::Mat(4, 5, CV_8UC3, cv::Scalar(1, 2, 3))));

  auto a = ReadKittiDisparity(dir + "/grey8.png");
  ASSERT_FALSE(a.ok());
  EXPECT_TRUE(Contains(a.message(), "grey8.png")) << a.message();
  EXPECT_TRUE(Contains(a.message(), "8-bit")) << a.message();
  auto b = ReadKittiDisparity(dir + "/rgb16.png");
  ASSERT_FALSE(b.ok());
  EXPECT_TRUE(Contains(b.message(), "3-channel")) << b.message();
  auto c = ReadKittiFlow(dir + "/grey16.png");
  ASSERT_FALSE(c.ok());
  EXPECT_TRUE(Contains(c.message(), "grey16.png")) << c.message();
  EXPECT_TRUE(Contains(c.message(), "1-channel")) << c.message();
  auto d = ReadKittiFlow(dir + "/rgb8.png");
  ASSERT_FALSE(d.ok());
  EXPECT_TRUE(Contains(d.message(), "8-bit")) << d.message();
  auto e = ReadRgbImage(dir + "/rgb16.png");
  ASSERT_FALSE(e.ok());
  EXPECT_TRUE(Contains(e.message(), "16-bit")) << e.message();
}

TEST(KittiPngBadInputTest, WritersRefuseBadInputAndLeaveNoPartialOutput) {
  const std::string dir = testing::MakeTempDir("kitti_png");
  // An existing good file must survive a failed overwrite.
  cv::Mat good(2, 2, CV_32FC1, cv::Scalar(3.0f));
  ASSERT_TRUE(WriteKittiDisparity(dir + "/d.png", good).ok());
  const auto before = fs::file_size(dir + "/d.png");
  const Status s1 = WriteKittiDisparity(dir + "/d.png", cv::Mat(2, 2, CV_64FC1, cv::Scalar(1.0)));
  ASSERT_FALSE(s1.ok());
  EXPECT_TRUE(Contains(s1.message(), "d.png")) << s1.message();
  EXPECT_EQ(fs::file_size(dir + "/d.png"), before);
  EXPECT_FALSE(WriteKittiDisparity(dir + "/e.png", cv::Mat()).ok());
  EXPECT_FALSE(WriteKittiDisparity(dir + "/d.jpg", good).ok());  // lossy/other format refused
  // Mismatched flow planes.
  const Status s2 = WriteKittiFlow(dir + "/f.png", cv::Mat(2, 2, CV_32FC1, cv::Scalar(0)),
                                   cv::Mat(3, 2, CV_32FC1, cv::Scalar(0)));
  ASSERT_FALSE(s2.ok());
  EXPECT_TRUE(Contains(s2.message(), "2x2")) << s2.message();
  EXPECT_TRUE(Contains(s2.message(), "2x3")) << s2.message();
  // Missing output folder.
  const Status s3 = WriteKittiDisparity(dir + "/no_such_folder/d.png", good);
  ASSERT_FALSE(s3.ok());
  EXPECT_TRUE(Contains(s3.message(), "no_such_folder/d.png")) << s3.message();
  EXPECT_EQ(CountFiles(dir), 1);  // only d.png, no temporaries
}

}  // namespace
}  // namespace dlf
