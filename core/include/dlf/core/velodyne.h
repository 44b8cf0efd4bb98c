// KITTI velodyne scans: a flat little-endian float32 file of (x, y, z, reflectance) records,
// in the LiDAR frame (x forward, y left, z up), metres.
#pragma once

#include <dlf/core/status.h>

#include <string>
#include <vector>

namespace dlf {

/// One return: position in metres in the LiDAR frame, reflectance as stored (KITTI: 0..1).
struct VelodynePoint {
  float x, y, z, reflectance;
};

/// Reads a whole scan, in file order. An empty file is a valid scan with no points.
/// Errors (naming the file): missing file, size not a multiple of 16 bytes, any non-finite
/// value (the error names the record index).
Result<std::vector<VelodynePoint>> ReadVelodyneBin(const std::string& path);

/// Writes atomically (temporary file, then rename), little-endian float32.
/// Errors: a non-finite value (nothing is written), or an I/O failure.
Status WriteVelodyneBin(const std::string& path, const std::vector<VelodynePoint>& points);

}  // namespace dlf
