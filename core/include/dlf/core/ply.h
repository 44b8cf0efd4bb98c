// PLY point clouds: 3D points with an optional per-point motion vector and colour, e.g. the
// scene-flow points of frame t (position in the camera frame at t, motion to t+1).
//
// WritePly writes one element "vertex" with, in this order,
//   property float x, y, z                     position (units of the caller, metres here)
//   property float motion_x, motion_y, motion_z   motion vector, same units   (if write_motion)
//   property float own_motion_x, own_motion_y, own_motion_z
//                                                 a second motion vector      (if write_own_motion;
//                                                 the scene-flow outputs: the motion without the
//                                                 camera's, 0 for static points)
//   property uchar red, green, blue               colour, 0..255              (if write_colour)
// as "binary_little_endian 1.0" (default) or "ascii 1.0" (floats in shortest round-trip form,
// so ascii output reads back bit for bit).
#pragma once

#include <dlf/core/status.h>

#include <cstdint>
#include <string>
#include <vector>

namespace dlf {

/// One point. Motion and colour are ignored by the writer when disabled in the options.
struct PlyPoint {
  float x = 0, y = 0, z = 0;         ///< position
  float mx = 0, my = 0, mz = 0;      ///< motion vector
  float ox = 0, oy = 0, oz = 0;      ///< own motion vector (written with write_own_motion)
  std::uint8_t r = 0, g = 0, b = 0;  ///< colour, R, G, B
};

enum class PlyFormat { kBinaryLittleEndian, kAscii };

struct PlyWriteOptions {
  PlyFormat format = PlyFormat::kBinaryLittleEndian;  ///< file encoding; default binary LE
  bool write_motion = true;                           ///< default true: write motion_x/y/z
  bool write_colour = true;                           ///< default true: write red/green/blue
  bool write_own_motion = false;  ///< default false: write own_motion_x/y/z
  /// Default false: a point with a non-finite position (or motion, when written) is an error
  /// and nothing is written. True: such points are left out of the file.
  bool drop_non_finite = false;
  std::string comment;  ///< optional header comment (one line; default none)

  /// Errors: comment containing a line break.
  Status Validate() const;
};

/// Writes atomically (temporary file, then rename). Errors name the file: invalid options,
/// a non-finite value (with its point index) unless drop_non_finite, I/O failure.
Status WritePly(const std::string& path, const std::vector<PlyPoint>& points,
                const PlyWriteOptions& options = {});

/// Contents of a PLY file read back.
struct PlyCloud {
  std::vector<PlyPoint> points;
  bool has_motion = false;  ///< the file had motion_x, motion_y, motion_z
  bool has_colour = false;  ///< the file had red, green, blue
  bool has_own_motion = false;  ///< the file had own_motion_x, own_motion_y, own_motion_z
};

/// Reads a PLY file with a single "vertex" element of scalar properties (ascii,
/// binary_little_endian or binary_big_endian); x, y, z are required, motion_*, own_motion_*
/// and red/green/blue are optional, other scalar properties are skipped. Errors (naming the file): missing
/// file, not a PLY file, malformed or unsupported header (list properties, other elements),
/// truncated or malformed data, trailing data.
Result<PlyCloud> ReadPly(const std::string& path);

}  // namespace dlf
