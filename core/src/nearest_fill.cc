#include <dlf/core/nearest_fill.h>

#include <opencv2/imgproc.hpp>

#include <vector>

namespace dlf {

int FillFromNearestKept(const cv::Mat& keep, cv::Mat* values) {
  if (values == nullptr || values->empty() || values->type() != CV_32FC1 ||
      keep.type() != CV_8UC1 || keep.size() != values->size())
    return -1;
  const int kept = cv::countNonZero(keep);
  if (kept == 0) return -1;
  const int replace = static_cast<int>(keep.total()) - kept;
  if (replace == 0) return 0;
  cv::Mat not_kept = keep == 0;  // distanceTransform measures the distance to the zeros
  cv::Mat dist, labels;
  cv::distanceTransform(not_kept, dist, labels, cv::DIST_L2, cv::DIST_MASK_5,
                        cv::DIST_LABEL_PIXEL);
  double max_label = 0;
  cv::minMaxLoc(labels, nullptr, &max_label);
  std::vector<float> label_value(static_cast<size_t>(max_label) + 1, 0.0f);
  for (int r = 0; r < keep.rows; ++r) {
    const uchar* k = keep.ptr<uchar>(r);
    const int* l = labels.ptr<int>(r);
    const float* v = values->ptr<float>(r);
    for (int c = 0; c < keep.cols; ++c)
      if (k[c]) label_value[l[c]] = v[c];
  }
  for (int r = 0; r < keep.rows; ++r) {
    const uchar* k = keep.ptr<uchar>(r);
    const int* l = labels.ptr<int>(r);
    float* v = values->ptr<float>(r);
    for (int c = 0; c < keep.cols; ++c)
      if (!k[c]) v[c] = label_value[l[c]];
  }
  return replace;
}

}  // namespace dlf
