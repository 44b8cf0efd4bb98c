// KITTI 2015 16-bit PNG encodings, bit-exact with the KITTI devkit (io_disp.h, io_flow.h).
//
// Disparity PNG: uint16 grey. Reading: value 0 = invalid (NaN), else d = value / 256.
// Writing: a pixel is valid when d is finite and d >= 0 (NaN, +-Inf and negative values are
// written as 0 = invalid); valid pixels are stored as (uint16) min(max(d * 256, 1), 65535)
// computed in double with a truncating cast, exactly as the devkit does (so a valid
// disparity of 0 is stored as 1, and 1.00390625 as 257); the clamp at 65535 (d >= 256) is
// ours, the devkit's cast is undefined there.
// Flow PNG: uint16 3-channel, file channel order R, G, B = (u, v, valid).
// Reading: valid when B > 0; then u = (R - 32768) / 64, v = (G - 32768) / 64, else both NaN.
// Writing: a pixel is valid when u and v are both finite; then R, G =
// (uint16) max(min(f * 64 + 32768, 65535), 0) in float arithmetic, truncating (so
// u = -0.5 -> 32736), and B = 1; invalid pixels are written as (0, 0, 0).
// All readers check the PNG signature, bit depth and channel count and name the file in
// every error; all writers write to a temporary file and rename it into place.
#pragma once

#include <dlf/core/status.h>
#include <dlf/core/types.h>

#include <opencv2/core.hpp>

#include <string>

namespace dlf {

/// Reads a KITTI disparity PNG -> CV_32FC1, NaN where the file holds 0.
/// Errors: missing/corrupt file, not 16-bit, not single-channel.
Result<cv::Mat> ReadKittiDisparity(const std::string& path);

/// Writes CV_32FC1 disparity in pixels (NaN, Inf, zero or negative = invalid, stored as 0)
/// atomically; positive values below 1/256 px are stored as 1 (the devkit's rule). `path` must
/// end in ".png".
Status WriteKittiDisparity(const std::string& path, const cv::Mat& disparity);

/// Optical flow with per-pixel validity: u, v CV_32FC1 (NaN where invalid).
struct FlowField {
  cv::Mat u, v;
};

/// Reads a KITTI flow PNG. Errors: missing/corrupt file, not 16-bit, not 3-channel.
Result<FlowField> ReadKittiFlow(const std::string& path);

/// Writes a flow field (u, v CV_32FC1 of one size, pixels) atomically; a pixel is valid when
/// both u and v are finite. `path` must end in ".png".
Status WriteKittiFlow(const std::string& path, const cv::Mat& u, const cv::Mat& v);

/// The estimate as the three KITTI PNGs of WriteKittiDisparity / WriteKittiFlow store it and
/// the readers give it back (flow to 1/64 px, disparity to 1/256 px, invalid pixels NaN),
/// without touching the disk: every metric a tool reports is computed on this, so that the
/// numbers of a run and of a later evaluation of its files agree to the last digit. The
/// planes must be CV_32FC1 of one size.
SceneFlow AsStoredInKittiPngs(const SceneFlow& flow);

/// Reads an 8-bit colour image (PNG/JPEG, grey, RGB or RGBA) -> CV_8UC3 in R, G, B order
/// (grey is replicated, alpha is dropped). Errors: missing/corrupt file, not 8-bit.
Result<cv::Mat> ReadRgbImage(const std::string& path);

/// Writes a CV_8UC3 R, G, B image (or CV_8UC1 grey) atomically; the format comes from the
/// extension of `path` (".png" for lossless output).
Status WriteRgbImage(const std::string& path, const cv::Mat& rgb);

/// Reads a KITTI object map (uint8 grey PNG, 0 = background) -> CV_8UC1.
/// Errors: missing/corrupt file, not 8-bit single-channel.
Result<cv::Mat> ReadObjectMap(const std::string& path);

}  // namespace dlf
