// Nearest-pixel filling of a CV_32FC1 map: the one implementation behind the densifiers'
// nearest-point fill and the refinement's filling of invalid initial pixels.
#pragma once

#include <opencv2/core.hpp>

namespace dlf {

/// Replaces every pixel of `values` (CV_32FC1) where `keep` (CV_8UC1, same size) is 0 by the
/// value of the Euclidean-nearest pixel where `keep` is non-zero (cv::distanceTransform with
/// DIST_LABEL_PIXEL, 5x5 mask; ties as OpenCV breaks them). Returns the number of pixels
/// replaced; -1, with `values` unchanged, when no pixel is kept or the sizes or types differ.
int FillFromNearestKept(const cv::Mat& keep, cv::Mat* values);

}  // namespace dlf
