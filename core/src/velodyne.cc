#include <dlf/core/velodyne.h>

#include <dlf/core/file_util.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>

namespace dlf {
namespace {

static_assert(sizeof(VelodynePoint) == 16, "VelodynePoint must be four packed float32");

// The file is little-endian float32; convert on big-endian hosts.
float LoadLittleEndianFloat(const unsigned char* p) {
  uint32_t bits;
  std::memcpy(&bits, p, 4);
  if constexpr (std::endian::native == std::endian::big) bits = __builtin_bswap32(bits);
  float f;
  std::memcpy(&f, &bits, 4);
  return f;
}

void StoreLittleEndianFloat(float f, unsigned char* p) {
  uint32_t bits;
  std::memcpy(&bits, &f, 4);
  if constexpr (std::endian::native == std::endian::big) bits = __builtin_bswap32(bits);
  std::memcpy(p, &bits, 4);
}

}  // namespace

Result<std::vector<VelodynePoint>> ReadVelodyneBin(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return Status::Error(path + ": file not found");
  std::vector<unsigned char> bytes;
  DLF_RETURN_IF_ERROR(ReadFileBytes(path, &bytes));
  if (bytes.size() % 16 != 0)
    return Status::Error(
        path + ": size " + std::to_string(bytes.size()) +
        " bytes is not a multiple of 16 (records of 4 float32: x, y, z, reflectance); "
        "truncated or not a velodyne scan");
  std::vector<VelodynePoint> points(bytes.size() / 16);
  for (size_t i = 0; i < points.size(); ++i) {
    const unsigned char* rec = bytes.data() + 16 * i;
    VelodynePoint& p = points[i];
    p.x = LoadLittleEndianFloat(rec);
    p.y = LoadLittleEndianFloat(rec + 4);
    p.z = LoadLittleEndianFloat(rec + 8);
    p.reflectance = LoadLittleEndianFloat(rec + 12);
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z) ||
        !std::isfinite(p.reflectance))
      return Status::Error(path + ": point " + std::to_string(i) + " (byte offset " +
                           std::to_string(16 * i) + ") has a non-finite value (NaN or Inf)");
  }
  return points;
}

Status WriteVelodyneBin(const std::string& path, const std::vector<VelodynePoint>& points) {
  std::vector<unsigned char> bytes(points.size() * 16);
  for (size_t i = 0; i < points.size(); ++i) {
    const VelodynePoint& p = points[i];
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z) ||
        !std::isfinite(p.reflectance))
      return Status::Error(path + ": refusing to write point " + std::to_string(i) +
                           " with a non-finite value (NaN or Inf)");
    unsigned char* rec = bytes.data() + 16 * i;
    StoreLittleEndianFloat(p.x, rec);
    StoreLittleEndianFloat(p.y, rec + 4);
    StoreLittleEndianFloat(p.z, rec + 8);
    StoreLittleEndianFloat(p.reflectance, rec + 12);
  }
  return WriteFileAtomically(path, bytes);
}

}  // namespace dlf
