// KITTI 2015 16-bit PNG encodings, bit-exact with the KITTI devkit (io_disp.h, io_flow.h).
//
// Disparity PNG: uint16 grey, value = round(d * 256) clamped to [1, 65535] for valid pixels
// (a valid disparity of 0 is stored as 1), 0 = invalid.
// Flow PNG: uint16 3-channel, file channel order R, G, B = (u, v, valid);
// u = (R - 32768) / 64, v = (G - 32768) / 64, valid = B > 0. Written values are
// round(u * 64 + 32768) clamped to [0, 65535].
#pragma once

#include <dlf/core/status.h>

#include <opencv2/core.hpp>

#include <string>

namespace dlf {

/// Reads a KITTI disparity PNG -> CV_32FC1, NaN where the file holds 0.
/// Errors: missing/corrupt file, not 16-bit, not single-channel.
Result<cv::Mat> ReadKittiDisparity(const std::string& path);

/// Writes CV_32FC1 disparity (NaN, Inf or negative = invalid) atomically.
Status WriteKittiDisparity(const std::string& path, const cv::Mat& disparity);

/// Optical flow with per-pixel validity: u, v CV_32FC1 (NaN where invalid).
struct FlowField {
  cv::Mat u, v;
};

/// Reads a KITTI flow PNG. Errors: missing/corrupt file, not 16-bit, not 3-channel.
Result<FlowField> ReadKittiFlow(const std::string& path);

/// Writes a flow field atomically; a pixel is valid when both u and v are finite.
Status WriteKittiFlow(const std::string& path, const cv::Mat& u, const cv::Mat& v);

/// Reads an 8-bit colour image (PNG/JPEG, grey, RGB or RGBA) -> CV_8UC3 in R, G, B order.
Result<cv::Mat> ReadRgbImage(const std::string& path);

/// Writes a CV_8UC3 R, G, B image (or CV_8UC1) atomically as PNG.
Status WriteRgbImage(const std::string& path, const cv::Mat& rgb);

/// Reads a KITTI object map (uint8 PNG, 0 = background) -> CV_8UC1.
Result<cv::Mat> ReadObjectMap(const std::string& path);

}  // namespace dlf
