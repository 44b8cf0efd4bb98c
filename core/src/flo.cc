#include <dlf/core/flo.h>

#include <dlf/core/file_util.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

namespace dlf {
namespace {

constexpr float kTag = 202021.25f;
constexpr float kUnknownThreshold = 1e9f;
constexpr int64_t kMaxSide = 100000;

uint32_t Load32(const unsigned char* p) {
  uint32_t v;
  std::memcpy(&v, p, 4);
  if constexpr (std::endian::native == std::endian::big) v = __builtin_bswap32(v);
  return v;
}

void Store32(uint32_t v, unsigned char* p) {
  if constexpr (std::endian::native == std::endian::big) v = __builtin_bswap32(v);
  std::memcpy(p, &v, 4);
}

float LoadFloat(const unsigned char* p) {
  const uint32_t bits = Load32(p);
  float f;
  std::memcpy(&f, &bits, 4);
  return f;
}

void StoreFloat(float f, unsigned char* p) {
  uint32_t bits;
  std::memcpy(&bits, &f, 4);
  Store32(bits, p);
}

bool Unknown(float u, float v) {
  return std::isnan(u) || std::isnan(v) || std::fabs(u) > kUnknownThreshold ||
         std::fabs(v) > kUnknownThreshold;
}

}  // namespace

Result<FlowField> ReadFlo(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return Status::Error(path + ": file not found");
  std::vector<unsigned char> b;
  DLF_RETURN_IF_ERROR(ReadFileBytes(path, &b));
  if (b.size() < 12)
    return Status::Error(path + ": truncated .flo file (" + std::to_string(b.size()) +
                         " bytes, the header alone needs 12)");
  const float tag = LoadFloat(b.data());
  if (tag != kTag)
    return Status::Error(path + ": not a .flo file (wrong magic; expected 202021.25 = \"PIEH\")");
  const int64_t w = static_cast<int32_t>(Load32(b.data() + 4));
  const int64_t h = static_cast<int32_t>(Load32(b.data() + 8));
  if (w < 1 || w > kMaxSide || h < 1 || h > kMaxSide)
    return Status::Error(path + ": bad .flo size " + std::to_string(w) + "x" + std::to_string(h) +
                         " (width and height must be in 1..100000)");
  const uint64_t expected = 12 + static_cast<uint64_t>(w) * static_cast<uint64_t>(h) * 8;
  if (b.size() < expected)
    return Status::Error(path + ": truncated .flo file: " + std::to_string(w) + "x" +
                         std::to_string(h) + " needs " + std::to_string(expected) +
                         " bytes, the file has " + std::to_string(b.size()));
  if (b.size() > expected)
    return Status::Error(path + ": .flo file has " + std::to_string(b.size() - expected) +
                         " unexpected trailing bytes after the " + std::to_string(w) + "x" +
                         std::to_string(h) + " flow");
  FlowField f;
  f.u.create(static_cast<int>(h), static_cast<int>(w), CV_32FC1);
  f.v.create(static_cast<int>(h), static_cast<int>(w), CV_32FC1);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const unsigned char* p = b.data() + 12;
  for (int r = 0; r < f.u.rows; ++r) {
    float* u = f.u.ptr<float>(r);
    float* v = f.v.ptr<float>(r);
    for (int c = 0; c < f.u.cols; ++c, p += 8) {
      const float a = LoadFloat(p), bb = LoadFloat(p + 4);
      const bool unknown = Unknown(a, bb);
      u[c] = unknown ? nan : a;
      v[c] = unknown ? nan : bb;
    }
  }
  return f;
}

Status WriteFlo(const std::string& path, const cv::Mat& u, const cv::Mat& v) {
  if (u.empty() || v.empty())
    return Status::Error(path + ": refusing to write an empty flow field");
  if (u.type() != CV_32FC1 || v.type() != CV_32FC1)
    return Status::Error(path + ": flow planes must be CV_32FC1");
  if (u.size() != v.size())
    return Status::Error(path + ": u is " + std::to_string(u.cols) + "x" + std::to_string(u.rows) +
                         " but v is " + std::to_string(v.cols) + "x" + std::to_string(v.rows));
  if (u.cols > kMaxSide || u.rows > kMaxSide)
    return Status::Error(path + ": flow field too large for .flo");
  std::vector<unsigned char> out(12 + static_cast<size_t>(u.rows) * u.cols * 8);
  StoreFloat(kTag, out.data());
  Store32(static_cast<uint32_t>(u.cols), out.data() + 4);
  Store32(static_cast<uint32_t>(u.rows), out.data() + 8);
  unsigned char* p = out.data() + 12;
  for (int r = 0; r < u.rows; ++r) {
    const float* pu = u.ptr<float>(r);
    const float* pv = v.ptr<float>(r);
    for (int c = 0; c < u.cols; ++c, p += 8) {
      const bool known = std::isfinite(pu[c]) && std::isfinite(pv[c]);
      StoreFloat(known ? pu[c] : kFloUnknown, p);
      StoreFloat(known ? pv[c] : kFloUnknown, p + 4);
    }
  }
  return WriteFileAtomically(path, out);
}

}  // namespace dlf
