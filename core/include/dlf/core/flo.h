// Middlebury optical-flow files (.flo), as used by Sintel, FlyingChairs and Middlebury.
//
// File layout, all little endian: the tag float 202021.25 (bytes "PIEH"), int32 width,
// int32 height, then width * height pairs of float32 (u, v), row-major from the top-left
// pixel, u positive to the right and v positive down, in pixels. The file is exactly
// 12 + 8 * width * height bytes long.
// Unknown flow: Middlebury's rule is |u| > 1e9 or |v| > 1e9 or either is NaN.
#pragma once

#include <dlf/core/kitti_png.h>  // FlowField
#include <dlf/core/status.h>

#include <opencv2/core.hpp>

#include <string>

namespace dlf {

/// Value written for both components of an unknown (invalid) flow vector (Middlebury's 1e10).
inline constexpr float kFloUnknown = 1e10f;

/// Reads a .flo file -> u, v CV_32FC1; a pixel whose u or v is unknown (see above, including
/// +-Inf) gets NaN in both planes. Errors (naming the file): missing file, wrong tag, width or
/// height not in 1..100000, truncated data, trailing bytes.
Result<FlowField> ReadFlo(const std::string& path);

/// Writes u, v (CV_32FC1, same size) atomically. A pixel is written as known when both u and v
/// are finite (values are stored bit for bit, so a finite value above 1e9 reads back as
/// unknown); otherwise both components are written as kFloUnknown.
Status WriteFlo(const std::string& path, const cv::Mat& u, const cv::Mat& v);

}  // namespace dlf
