// LiDAR scans in the formats a rig folder may hold: KITTI velodyne .bin, PLY and PCD.
//
// Every reader returns the points in file order, in the LiDAR's own frame and units (metres),
// as VelodynePoint (x, y, z, reflectance).
//
// PCD (Point Cloud Library format, versions 0.6 and 0.7): a header of "KEY values" lines
// (VERSION, FIELDS, SIZE, TYPE, COUNT, WIDTH, HEIGHT, VIEWPOINT, POINTS, DATA; '#' starts a
// comment) followed by the data, "DATA ascii" (one point per line) or "DATA binary" (packed
// little-endian records). Fields x, y, z are required; "intensity" (or "reflectance") fills
// reflectance, 0 otherwise; every other field is skipped. Types F (size 4 or 8), I and U (size
// 1, 2, 4 or 8) and COUNT > 1 are read. "binary_compressed" is refused with an error that says
// how to convert it. Points with a non-finite x, y or z (how PCD marks missing returns of an
// organised cloud) are left out. VIEWPOINT must be the identity (tx ty tz qw qx qy qz =
// 0 0 0 1 0 0 0): a scan with another viewpoint is refused rather than silently mis-placed.
#pragma once

#include <dlf/core/status.h>
#include <dlf/core/velodyne.h>

#include <string>
#include <vector>

namespace dlf {

/// Reads a PCD file (see above). Errors name the file and the problem: missing file, a
/// malformed or incomplete header (the key), a header whose fields disagree (SIZE / TYPE /
/// COUNT counts, WIDTH * HEIGHT != POINTS), no x, y or z field, an unsupported DATA kind,
/// truncated or malformed data (the point index), a non-identity viewpoint.
Result<std::vector<VelodynePoint>> ReadPcd(const std::string& path);

/// Reads a scan by its extension (case-insensitive): .bin (ReadVelodyneBin), .ply (ReadPly:
/// x, y, z; reflectance 0), .pcd (ReadPcd). Any other extension is an error naming the file.
Result<std::vector<VelodynePoint>> ReadLidarScan(const std::string& path);

/// The scan file extensions ReadLidarScan accepts, lower case with the dot: .bin, .ply, .pcd.
const std::vector<std::string>& LidarScanExtensions();

}  // namespace dlf
