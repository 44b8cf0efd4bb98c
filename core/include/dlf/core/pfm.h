// PFM (Portable Float Map) images, as used by FlyingThings3D / Middlebury for disparity.
//
// File layout: a text header of three whitespace-separated fields, then raw float32 pixels:
//   "Pf" (grey, 1 channel) or "PF" (colour, 3 channels R, G, B interleaved),
//   "<width> <height>",
//   "<scale>": a non-zero decimal number whose sign gives the byte order of the pixel data
//              (negative = little endian, positive = big endian); its magnitude is ignored,
// followed by exactly one whitespace byte (extra whitespace before it is tolerated) and
// width * height * channels float32 values, rows stored bottom to top (the first row in the
// file is the bottom row of the image).
#pragma once

#include <dlf/core/status.h>

#include <opencv2/core.hpp>

#include <string>

namespace dlf {

/// Byte order of the float32 pixel data in a PFM file.
enum class PfmByteOrder { kLittleEndian, kBigEndian };

/// Reads a PFM file -> CV_32FC1 ("Pf") or CV_32FC3 ("PF", channels in file order R, G, B),
/// top row first in memory. When `infinite_to_nan` is true (default), +-Inf values (Middlebury
/// marks unknown disparity with +Inf) are returned as NaN, the project's "invalid" marker;
/// NaN values are returned as NaN. Errors (naming the file): missing file, bad magic, bad or
/// non-positive size, zero / non-numeric scale, truncated pixel data, trailing bytes.
Result<cv::Mat> ReadPfm(const std::string& path, bool infinite_to_nan = true);

/// Writes a CV_32FC1 (-> "Pf") or CV_32FC3 (R, G, B -> "PF") image atomically, rows bottom to
/// top, with scale -1.0 (little endian, default) or 1.0 (big endian). Values are written bit
/// for bit (NaN stays NaN). Errors: empty image or another type, I/O failure.
Status WritePfm(const std::string& path, const cv::Mat& image,
                PfmByteOrder byte_order = PfmByteOrder::kLittleEndian);

}  // namespace dlf
