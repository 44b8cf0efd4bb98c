#include <dlf/core/kitti_png.h>

#include <dlf/core/file_util.h>
#include <dlf/core/types.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

namespace dlf {
namespace {

std::string DepthName(int depth) {
  switch (depth) {
    case CV_8U:
      return "8-bit";
    case CV_8S:
      return "8-bit signed";
    case CV_16U:
      return "16-bit";
    case CV_16S:
      return "16-bit signed";
    case CV_32S:
      return "32-bit integer";
    case CV_32F:
      return "32-bit float";
    case CV_64F:
      return "64-bit float";
    default:
      return "unknown-depth";
  }
}

std::string Describe(const cv::Mat& m) {
  return DepthName(m.depth()) + " " + std::to_string(m.channels()) + "-channel";
}

bool HasPngSignature(const std::vector<unsigned char>& b) {
  static const unsigned char kSig[8] = {0x89, 'P', 'N', 'G', 0x0D, 0x0A, 0x1A, 0x0A};
  return b.size() >= 8 && std::memcmp(b.data(), kSig, 8) == 0;
}

// Reads and decodes an image file without any conversion (cv::IMREAD_UNCHANGED).
// `require_png`: reject files that do not start with the PNG signature.
Result<cv::Mat> DecodeFile(const std::string& path, bool require_png) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return Status::Error(path + ": file not found");
  if (std::filesystem::is_directory(path, ec))
    return Status::Error(path + ": is a folder, not an image file");
  std::vector<unsigned char> bytes;
  DLF_RETURN_IF_ERROR(ReadFileBytes(path, &bytes));
  if (bytes.empty()) return Status::Error(path + ": file is empty");
  if (require_png && !HasPngSignature(bytes))
    return Status::Error(path + ": not a PNG file (bad signature)");
  cv::Mat img;
  try {
    img = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    return Status::Error(path + ": cannot decode the image (corrupt or truncated): " + e.what());
  }
  if (img.empty())
    return Status::Error(path + ": cannot decode the image (corrupt or truncated file)");
  return img;
}

Status CheckPngPath(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  if (ext != ".png") return Status::Error(path + ": a KITTI PNG file must have the extension .png");
  return Status::Ok();
}

cv::Mat DecodeKittiDisparity(const cv::Mat& raw) {
  cv::Mat d(raw.rows, raw.cols, CV_32FC1);
  for (int r = 0; r < raw.rows; ++r) {
    const uint16_t* src = raw.ptr<uint16_t>(r);
    float* dst = d.ptr<float>(r);
    for (int c = 0; c < raw.cols; ++c)
      dst[c] = src[c] == 0 ? kInvalid : static_cast<float>(src[c]) / 256.0f;
  }
  return d;
}

cv::Mat EncodeKittiDisparity(const cv::Mat& disparity) {
  cv::Mat raw(disparity.rows, disparity.cols, CV_16UC1);
  for (int r = 0; r < disparity.rows; ++r) {
    const float* src = disparity.ptr<float>(r);
    uint16_t* dst = raw.ptr<uint16_t>(r);
    for (int c = 0; c < disparity.cols; ++c) {
      const float d = src[c];
      // Zero is invalid too: a disparity of 0 is a point at infinity, which no estimate can
      // claim; stored as the devkit's smallest valid value (1/256 px, ~100 km at KITTI's
      // calibration) it poisoned every 3D metric read back from the file.
      if (!std::isfinite(d) || !(d > 0.0f)) {
        dst[c] = 0;
        continue;
      }
      // Devkit: (uint16)max(d * 256.0, 1.0), computed in double, truncating. The clamp at
      // 65535 is ours (the devkit's cast is undefined there).
      const double scaled = std::min(std::max(static_cast<double>(d) * 256.0, 1.0), 65535.0);
      dst[c] = static_cast<uint16_t>(scaled);
    }
  }
  return raw;
}

FlowField DecodeKittiFlow(const cv::Mat& raw) {
  FlowField f;
  f.u.create(raw.rows, raw.cols, CV_32FC1);
  f.v.create(raw.rows, raw.cols, CV_32FC1);
  for (int r = 0; r < raw.rows; ++r) {
    // OpenCV order B, G, R = file (valid, v, u).
    const cv::Vec<uint16_t, 3>* src = raw.ptr<cv::Vec<uint16_t, 3>>(r);
    float* u = f.u.ptr<float>(r);
    float* v = f.v.ptr<float>(r);
    for (int c = 0; c < raw.cols; ++c) {
      if (src[c][0] > 0) {
        u[c] = (static_cast<float>(src[c][2]) - 32768.0f) / 64.0f;
        v[c] = (static_cast<float>(src[c][1]) - 32768.0f) / 64.0f;
      } else {
        u[c] = v[c] = kInvalid;
      }
    }
  }
  return f;
}

cv::Mat EncodeKittiFlow(const cv::Mat& u, const cv::Mat& v) {
  // Devkit: (uint16)max(min(f * 64 + 32768, 65535), 0) in float arithmetic, truncating.
  auto encode = [](float f) -> uint16_t {
    const float e = f * 64.0f + 32768.0f;
    return static_cast<uint16_t>(std::max(std::min(e, 65535.0f), 0.0f));
  };
  cv::Mat raw(u.rows, u.cols, CV_16UC3);
  for (int r = 0; r < u.rows; ++r) {
    const float* pu = u.ptr<float>(r);
    const float* pv = v.ptr<float>(r);
    cv::Vec<uint16_t, 3>* dst = raw.ptr<cv::Vec<uint16_t, 3>>(r);
    for (int c = 0; c < u.cols; ++c) {
      if (std::isfinite(pu[c]) && std::isfinite(pv[c]))
        dst[c] = cv::Vec<uint16_t, 3>(1, encode(pv[c]), encode(pu[c]));  // B, G, R
      else
        dst[c] = cv::Vec<uint16_t, 3>(0, 0, 0);
    }
  }
  return raw;
}

}  // namespace

Result<cv::Mat> ReadKittiDisparity(const std::string& path) {
  DLF_ASSIGN_OR_RETURN(cv::Mat img, DecodeFile(path, /*require_png=*/true));
  const cv::Mat& raw = img;
  if (raw.depth() != CV_16U || raw.channels() != 1)
    return Status::Error(path + ": expected a 16-bit single-channel PNG (KITTI disparity), got " +
                         Describe(raw));
  return DecodeKittiDisparity(raw);
}

Status WriteKittiDisparity(const std::string& path, const cv::Mat& disparity) {
  if (disparity.empty()) return Status::Error(path + ": refusing to write an empty disparity map");
  if (disparity.type() != CV_32FC1)
    return Status::Error(path + ": disparity must be CV_32FC1, got " + Describe(disparity));
  DLF_RETURN_IF_ERROR(CheckPngPath(path));
  return WriteImageAtomically(path, EncodeKittiDisparity(disparity));
}

Result<FlowField> ReadKittiFlow(const std::string& path) {
  DLF_ASSIGN_OR_RETURN(cv::Mat img, DecodeFile(path, /*require_png=*/true));
  const cv::Mat& raw = img;
  if (raw.depth() != CV_16U || raw.channels() != 3)
    return Status::Error(path + ": expected a 16-bit 3-channel PNG (KITTI flow), got " +
                         Describe(raw));
  return DecodeKittiFlow(raw);
}

Status WriteKittiFlow(const std::string& path, const cv::Mat& u, const cv::Mat& v) {
  if (u.empty() || v.empty())
    return Status::Error(path + ": refusing to write an empty flow field");
  if (u.type() != CV_32FC1 || v.type() != CV_32FC1)
    return Status::Error(path + ": flow planes must be CV_32FC1, got u " + Describe(u) + " and v " +
                         Describe(v));
  if (u.size() != v.size())
    return Status::Error(path + ": u is " + std::to_string(u.cols) + "x" + std::to_string(u.rows) +
                         " but v is " + std::to_string(v.cols) + "x" + std::to_string(v.rows));
  DLF_RETURN_IF_ERROR(CheckPngPath(path));
  return WriteImageAtomically(path, EncodeKittiFlow(u, v));
}

SceneFlow AsStoredInKittiPngs(const SceneFlow& flow) {
  SceneFlow q;
  FlowField f = DecodeKittiFlow(EncodeKittiFlow(flow.u, flow.v));
  q.u = f.u;
  q.v = f.v;
  q.d0 = DecodeKittiDisparity(EncodeKittiDisparity(flow.d0));
  q.d1 = DecodeKittiDisparity(EncodeKittiDisparity(flow.d1));
  return q;
}

Result<cv::Mat> ReadRgbImage(const std::string& path) {
  DLF_ASSIGN_OR_RETURN(cv::Mat img, DecodeFile(path, /*require_png=*/false));
  const cv::Mat& raw = img;
  if (raw.depth() != CV_8U)
    return Status::Error(path + ": expected an 8-bit colour or grey image, got " + Describe(raw));
  cv::Mat rgb;
  switch (raw.channels()) {
    case 1:
      cv::cvtColor(raw, rgb, cv::COLOR_GRAY2RGB);
      break;
    case 3:
      cv::cvtColor(raw, rgb, cv::COLOR_BGR2RGB);
      break;
    case 4:
      cv::cvtColor(raw, rgb, cv::COLOR_BGRA2RGB);
      break;
    default:
      return Status::Error(path + ": expected 1, 3 or 4 channels, got " + Describe(raw));
  }
  return rgb;
}

Status WriteRgbImage(const std::string& path, const cv::Mat& rgb) {
  if (rgb.empty()) return Status::Error(path + ": refusing to write an empty image");
  if (rgb.type() == CV_8UC1) return WriteImageAtomically(path, rgb);
  if (rgb.type() != CV_8UC3)
    return Status::Error(path + ": image must be CV_8UC3 (R, G, B) or CV_8UC1, got " +
                         Describe(rgb));
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  return WriteImageAtomically(path, bgr);
}

Result<cv::Mat> ReadObjectMap(const std::string& path) {
  DLF_ASSIGN_OR_RETURN(cv::Mat img, DecodeFile(path, /*require_png=*/true));
  const cv::Mat& raw = img;
  if (raw.depth() != CV_8U || raw.channels() != 1)
    return Status::Error(path + ": expected an 8-bit single-channel PNG (KITTI object map), got " +
                         Describe(raw));
  return raw;
}

}  // namespace dlf
