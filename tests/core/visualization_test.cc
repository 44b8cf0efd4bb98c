#include <dlf/core/visualization.h>

#include "common/test_util.h"

#include <opencv2/imgcodecs.hpp>

#include <cmath>

namespace dlf {
namespace {

const float N = kInvalid;

cv::Mat Row(std::initializer_list<float> values) {
  cv::Mat m(1, static_cast<int>(values.size()), CV_32FC1);
  int i = 0;
  for (float v : values) m.at<float>(0, i++) = v;
  return m;
}

#define EXPECT_RGB(img, r, c, R, G, B)                     \
  EXPECT_EQ((img).at<cv::Vec3b>(r, c), cv::Vec3b(R, G, B)) \
      << "pixel (row " << (r) << ", col " << (c) << ")"

TEST(FlowToColorKittiTest, DevkitHsvScheme) {
  // max_flow 16 -> saturation 1 from |flow| = 2 on.
  const cv::Mat u = Row({2, 0, 1, 0, -2, N, 100});
  const cv::Mat v = Row({0, 2, 0, 0, 0, 1, 0});
  const cv::Mat img = FlowToColorKitti(u, v, 16.0f);
  ASSERT_EQ(img.type(), CV_8UC3);
  EXPECT_RGB(img, 0, 0, 255, 0, 0);    // right: hue 0, red
  EXPECT_RGB(img, 0, 1, 127, 255, 0);  // down: hue 0.25 -> (0.5, 1, 0)
  EXPECT_RGB(img, 0, 2, 127, 0, 0);    // half saturation: chroma 0.5
  EXPECT_RGB(img, 0, 3, 0, 0, 0);      // zero flow is black in the devkit scheme
  EXPECT_RGB(img, 0, 4, 0, 255, 255);  // left: hue 0.5, cyan
  EXPECT_RGB(img, 0, 5, 0, 0, 0);      // invalid
  EXPECT_RGB(img, 0, 6, 255, 0, 0);    // saturates
}

TEST(FlowToColorKittiTest, DefaultMaxFlowIsLargestValidMagnitude) {
  // largest |flow| = 16 -> |flow| 1 gives saturation 8 * 1 / 16 = 0.5
  const cv::Mat img = FlowToColorKitti(Row({1, 16, 1000}), Row({0, 0, N}));
  EXPECT_RGB(img, 0, 0, 127, 0, 0);
}

TEST(FlowToColorMiddleburyTest, WheelColours) {
  const cv::Mat u = Row({1, -1, 0, 0.5f, 2, N});
  const cv::Mat v = Row({0, 0, 0, 0, 0, 0});
  const cv::Mat img = FlowToColorMiddlebury(u, v, 1.0f);
  EXPECT_RGB(img, 0, 0, 255, 0, 0);  // right: wheel entry 0 (red)
  EXPECT_RGB(img, 0, 1, 0, 209,
             255);  // left: entry 27 = cyan-blue ramp step 2: 255 - 255*2/11 = 209
  EXPECT_RGB(img, 0, 2, 255, 255, 255);  // zero flow: white
  EXPECT_RGB(img, 0, 3, 255, 127, 127);  // radius 0.5: halfway to white
  EXPECT_RGB(img, 0, 4, 191, 0, 0);      // radius 2: darkened by 0.75
  EXPECT_RGB(img, 0, 5, 0, 0, 0);        // invalid
}

TEST(DisparityToColorKittiTest, EightNodeMap) {
  EXPECT_EQ(KittiDisparityColor(0.0f), cv::Vec3b(0, 0, 0));
  // The top of the map is white; the devkit's float arithmetic (w = 1 - (t - 0.886) * 1000 / 114)
  // leaves the blue channel at 254 or 255 there.
  const cv::Vec3b top = KittiDisparityColor(1.0f);
  EXPECT_EQ(top[0], 255);
  EXPECT_EQ(top[1], 255);
  EXPECT_GE(top[2], 254);
  // node weights 114, 185, ... sum 1000: t = 0.114 + 0.185 / 4 lies a quarter into blue -> red
  EXPECT_EQ(KittiDisparityColor(0.16025f), cv::Vec3b(63, 0, 191));
  // a quarter into the first segment (black -> blue): blue 0.25
  EXPECT_EQ(KittiDisparityColor(0.0285f), cv::Vec3b(0, 0, 63));
  const cv::Mat img = DisparityToColorKitti(Row({0, 10, N, 20, 1.6025f}), 10.0f);
  EXPECT_RGB(img, 0, 0, 0, 0, 0);
  EXPECT_EQ(img.at<cv::Vec3b>(0, 1), top);  // d = max_disp
  EXPECT_RGB(img, 0, 2, 0, 0, 0);
  EXPECT_EQ(img.at<cv::Vec3b>(0, 3), top);  // d > max_disp saturates
  EXPECT_RGB(img, 0, 4, 63, 0, 191);
}

TEST(KittiErrorColorTest, LogTableBins) {
  EXPECT_EQ(KittiErrorColor(0.0f), cv::Vec3b(49, 54, 149));
  EXPECT_EQ(KittiErrorColor(0.0625f), cv::Vec3b(69, 117, 180));
  EXPECT_EQ(KittiErrorColor(0.99f), cv::Vec3b(224, 243, 248));
  EXPECT_EQ(KittiErrorColor(1.0f), cv::Vec3b(254, 224, 144));  // outliers start at 1
  EXPECT_EQ(KittiErrorColor(3.0f), cv::Vec3b(253, 174, 97));
  EXPECT_EQ(KittiErrorColor(20.0f), cv::Vec3b(165, 0, 38));
  EXPECT_EQ(KittiErrorColor(std::nanf("")), cv::Vec3b(165, 0, 38));
}

TEST(DisparityErrorImageTest, BlocksAroundGroundTruthPixelsAndHalvedWhenOccluded) {
  cv::Mat gt(7, 7, CV_32FC1, cv::Scalar(N));
  gt.at<float>(2, 2) = 10;   // est 20: err 10 -> n = min(10/3, 20) -> bin [2, 4)
  gt.at<float>(4, 5) = 100;  // est 103: err 3 on 100 -> n = min(1, 0.6) = 0.6 -> bin [0.5, 1)
  gt.at<float>(0, 6) = 10;   // on the border: not drawn
  cv::Mat est(7, 7, CV_32FC1, cv::Scalar(20));
  est.at<float>(4, 5) = 103;
  cv::Mat noc = gt.clone();
  noc.at<float>(2, 2) = N;  // occluded
  const cv::Mat img = DisparityErrorImage(est, gt, noc);
  for (int r = 1; r <= 3; ++r)
    for (int c = 1; c <= 3; ++c) EXPECT_RGB(img, r, c, 126, 87, 48);  // (253, 174, 97) halved
  for (int r = 3; r <= 5; ++r)
    for (int c = 4; c <= 6; ++c) EXPECT_RGB(img, r, c, 224, 243, 248);
  EXPECT_RGB(img, 0, 6, 0, 0, 0);
  EXPECT_RGB(img, 0, 0, 0, 0, 0);
  EXPECT_RGB(img, 6, 0, 0, 0, 0);
}

TEST(FlowErrorImageTest, EndPointErrorColours) {
  cv::Mat gu(5, 5, CV_32FC1, cv::Scalar(N)), gv(5, 5, CV_32FC1, cv::Scalar(N));
  gu.at<float>(2, 2) = 30;
  gv.at<float>(2, 2) = 40;  // |gt| 50
  cv::Mat eu(5, 5, CV_32FC1, cv::Scalar(30)),
      ev(5, 5, CV_32FC1, cv::Scalar(43));  // err 3: n = min(1, 1.2) = 1
  const cv::Mat img = FlowErrorImage(eu, ev, gu, gv);
  EXPECT_RGB(img, 2, 2, 254, 224, 144);
  EXPECT_RGB(img, 1, 3, 254, 224, 144);
  EXPECT_RGB(img, 0, 0, 0, 0, 0);
}

TEST(SceneFlowErrorImageTest, WorstOfTheThreeErrors) {
  SceneFlow gt = SceneFlow::Create(3, 3, N);
  gt.u.at<float>(1, 1) = 0;
  gt.v.at<float>(1, 1) = 0;
  gt.d0.at<float>(1, 1) = 100;
  gt.d1.at<float>(1, 1) = 10;
  SceneFlow est = SceneFlow::Create(3, 3, 0.0f);
  est.d0.setTo(100);    // n 0
  est.d1.setTo(11.5f);  // err 1.5: n = min(0.5, 3) = 0.5 -> bin [0.5, 1)
  const cv::Mat img = SceneFlowErrorImage(est, gt);
  EXPECT_RGB(img, 1, 1, 224, 243, 248);
}

TEST(DrawLidarPointsTest, PointsAtRoundedPixelsColouredByDisparity) {
  const cv::Mat grey(10, 10, CV_8UC1, cv::Scalar(100));
  SparseDepth pts;
  pts.width = 10;
  pts.height = 10;
  pts.points.push_back({4.4f, 5.6f, 20.0f});  // -> (row 6, col 4), d / max = 1: white
  pts.points.push_back({8.0f, 2.0f, 10.0f});
  pts.points.push_back({50.0f, 2.0f, 10.0f});  // outside: skipped
  const cv::Mat img = DrawLidarPoints(grey, pts, 20.0f, 0);
  ASSERT_EQ(img.type(), CV_8UC3);
  const cv::Vec3b top = KittiDisparityColor(1.0f);
  EXPECT_EQ(img.at<cv::Vec3b>(6, 4), top);
  EXPECT_GE(top[2], 254);
  EXPECT_EQ(img.at<cv::Vec3b>(2, 8), KittiDisparityColor(0.5f));
  EXPECT_RGB(img, 0, 0, 100, 100, 100);  // background kept, grey replicated
  EXPECT_RGB(img, 5, 4, 100, 100, 100);
  // radius 2: a filled disc
  const cv::Mat disc = DrawLidarPoints(grey, pts, 20.0f, 2);
  EXPECT_EQ(disc.at<cv::Vec3b>(6, 6), top);  // 2 px right of the centre
  EXPECT_RGB(disc, 6, 7, 100, 100, 100);     // 3 px right
}

TEST(MakePanelTest, GridLayoutLabelsAndRgbToBgrOnWrite) {
  const cv::Mat red(2, 4, CV_8UC3, cv::Scalar(255, 0, 0));  // R, G, B
  const cv::Mat blue_big(4, 8, CV_8UC3, cv::Scalar(0, 0, 255));
  const cv::Mat grey(2, 4, CV_8UC1, cv::Scalar(77));
  PanelOptions opt;
  opt.columns = 2;
  opt.gap = 4;
  opt.label_height = 22;
  Result<cv::Mat> p = MakePanel({{"abc", red}, {"", blue_big}, {"grey", grey}}, opt);
  ASSERT_TRUE(p.ok()) << p.message();
  // width 2 * 4 + 3 * 4 = 20, height 2 * (22 + 2) + 3 * 4 = 60
  ASSERT_EQ(p->cols, 20);
  ASSERT_EQ(p->rows, 60);
  EXPECT_RGB(*p, 26, 4, 255, 0, 0);  // tile 0 image origin (x 4, y 4 + 22)
  EXPECT_RGB(*p, 27, 7, 255, 0, 0);
  EXPECT_RGB(*p, 26, 12, 0, 0, 255);  // tile 1 resized to 4 x 2 (x 4 + 4 + 4)
  EXPECT_RGB(*p, 54, 4, 77, 77, 77);  // tile 2 in row 1: y = 4 + 28 + 22
  EXPECT_RGB(*p, 0, 0, 40, 40, 40);   // background
  // the label band of tile 0 holds some bright text pixels
  int bright = 0;
  for (int r = 4; r < 26; ++r)
    for (int c = 4; c < 8; ++c) bright += (*p).at<cv::Vec3b>(r, c)[0] > 150;
  EXPECT_GT(bright, 0);

  const std::string dir = testing::MakeTempDir("visualization");
  const std::string path = dir + "/panel.png";
  ASSERT_TRUE(WritePanel(path, *p).ok());
  const cv::Mat back = cv::imread(path, cv::IMREAD_UNCHANGED);  // OpenCV reads B, G, R
  ASSERT_EQ(back.type(), CV_8UC3);
  EXPECT_EQ(back.at<cv::Vec3b>(26, 4), cv::Vec3b(0, 0, 255));
  EXPECT_EQ(back.at<cv::Vec3b>(26, 12), cv::Vec3b(255, 0, 0));
}

TEST(MakePanelTest, BadInputsAreErrors) {
  EXPECT_FALSE(MakePanel({}).ok());
  EXPECT_FALSE(MakePanel({{"empty", cv::Mat()}}).ok());
  Result<cv::Mat> r = MakePanel({{"deep", cv::Mat(2, 2, CV_16UC1, cv::Scalar(1))}});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("deep"), std::string::npos) << r.message();
  PanelOptions bad;
  bad.columns = 0;
  EXPECT_FALSE(MakePanel({{"a", cv::Mat(2, 2, CV_8UC3, cv::Scalar(0))}}, bad).ok());
  const Status s =
      WritePanel("/nonexistent_dlf_folder/x.png", cv::Mat(2, 2, CV_8UC3, cv::Scalar(0)));
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("/nonexistent_dlf_folder/x.png"), std::string::npos) << s.message();
  EXPECT_FALSE(WritePanel("/tmp/x.png", cv::Mat()).ok());
}

TEST(PanelLegendTest, DiscShowsTheFlowCodingAndBarTheDisparityCoding) {
  const int w = 640, h = 193;
  const float max_flow = 80, max_disp = 64;
  const cv::Mat img = PanelLegend(w, h, max_flow, max_disp);
  ASSERT_EQ(img.size(), cv::Size(w, h));
  ASSERT_EQ(img.type(), CV_8UC3);
  // The disc: radius (h - 20) / 2 = 86 centred at (94, 90); its rim to the right is the
  // colour of flow (max_flow / 8, 0): fully saturated red; its rim below is flow (0, 10).
  const int radius = 86, cx = 94, cy = 90;
  auto coded = [&](float fu, float fv) {
    const cv::Mat u(1, 1, CV_32FC1, cv::Scalar(fu)), v(1, 1, CV_32FC1, cv::Scalar(fv));
    return FlowToColorKitti(u, v, max_flow).at<cv::Vec3b>(0, 0);
  };
  EXPECT_EQ(img.at<cv::Vec3b>(cy, cx + radius), coded(10, 0));
  EXPECT_EQ(img.at<cv::Vec3b>(cy, cx + radius), cv::Vec3b(255, 0, 0));
  EXPECT_EQ(img.at<cv::Vec3b>(cy + radius, cx), coded(0, 10));
  EXPECT_EQ(img.at<cv::Vec3b>(cy, cx - radius / 2), coded(-5, 0));
  EXPECT_EQ(img.at<cv::Vec3b>(cy, cx), cv::Vec3b(0, 0, 0));  // zero flow is black
  // The bar: from x0 = 2 * 86 + 24 = 196 to x1 = 628, at rows 86 .. 101, the disparity map from
  // 0 to 1.
  EXPECT_EQ(img.at<cv::Vec3b>(90, 196), KittiDisparityColor(0.0f));
  EXPECT_EQ(img.at<cv::Vec3b>(90, 628), KittiDisparityColor(1.0f));
  EXPECT_EQ(img.at<cv::Vec3b>(90, 412), KittiDisparityColor(0.5f));
  // Too small or without a range: black, no crash.
  EXPECT_EQ(cv::countNonZero(PanelLegend(50, 30, 10, 10).reshape(1)), 0);
  EXPECT_EQ(cv::countNonZero(PanelLegend(640, 193, 0, 10).reshape(1)), 0);
}

}  // namespace
}  // namespace dlf
