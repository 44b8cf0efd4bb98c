// FillFromNearestKept against hand-placed cases: nearest by Euclidean distance, kept pixels
// untouched, negative and zero values kept, and the error cases.
#include <dlf/core/nearest_fill.h>

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace dlf {
namespace {

TEST(NearestFillTest, EachPixelTakesTheNearestKeptValue) {
  cv::Mat v(5, 9, CV_32FC1, cv::Scalar(std::numeric_limits<float>::quiet_NaN()));
  cv::Mat keep(5, 9, CV_8UC1, cv::Scalar(0));
  v.at<float>(2, 0) = -3.5f;  // negative values are values (a flow component)
  keep.at<uchar>(2, 0) = 1;
  v.at<float>(2, 8) = 0.0f;
  keep.at<uchar>(2, 8) = 1;
  EXPECT_EQ(FillFromNearestKept(keep, &v), 5 * 9 - 2);
  for (int r = 0; r < 5; ++r)
    for (int c = 0; c < 9; ++c) {
      if (c == 4) continue;  // equidistant
      EXPECT_EQ(v.at<float>(r, c), c < 4 ? -3.5f : 0.0f) << r << "," << c;
    }
}

TEST(NearestFillTest, NothingToFillAndErrors) {
  cv::Mat v(3, 3, CV_32FC1, cv::Scalar(2.0f));
  cv::Mat all(3, 3, CV_8UC1, cv::Scalar(1)), none(3, 3, CV_8UC1, cv::Scalar(0));
  EXPECT_EQ(FillFromNearestKept(all, &v), 0);
  EXPECT_EQ(FillFromNearestKept(none, &v), -1);
  EXPECT_EQ(v.at<float>(1, 1), 2.0f);
  cv::Mat small(2, 3, CV_8UC1, cv::Scalar(1));
  EXPECT_EQ(FillFromNearestKept(small, &v), -1);
  cv::Mat d(3, 3, CV_64FC1, cv::Scalar(0));
  EXPECT_EQ(FillFromNearestKept(all, &d), -1);
  EXPECT_EQ(FillFromNearestKept(all, nullptr), -1);
}

}  // namespace
}  // namespace dlf
