// KITTI velodyne scans: a flat little-endian float32 file of (x, y, z, reflectance) records,
// in the LiDAR frame (x forward, y left, z up), metres.
#pragma once

#include <dlf/core/status.h>

#include <string>
#include <vector>

namespace dlf {

struct VelodynePoint {
  float x, y, z, reflectance;
};

/// Errors: missing file, size not a multiple of 16 bytes, non-finite coordinates.
Result<std::vector<VelodynePoint>> ReadVelodyneBin(const std::string& path);

/// Writes atomically.
Status WriteVelodyneBin(const std::string& path, const std::vector<VelodynePoint>& points);

}  // namespace dlf
