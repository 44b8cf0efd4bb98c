#include <dlf/core/lidar_scan.h>

#include <dlf/core/file_util.h>
#include <dlf/core/ply.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <sstream>

namespace dlf {
namespace {

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

std::vector<std::string> Words(const std::string& line) {
  std::istringstream in(line);
  std::vector<std::string> w;
  for (std::string s; in >> s;) w.push_back(s);
  return w;
}

bool ParseInt(const std::string& s, long long* v) {
  if (s.empty()) return false;
  char* end = nullptr;
  errno = 0;
  *v = std::strtoll(s.c_str(), &end, 10);
  return errno == 0 && end == s.c_str() + s.size();
}

bool ParseDouble(const std::string& s, double* v) {
  if (s.empty()) return false;
  char* end = nullptr;
  *v = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size();
}

struct PcdField {
  std::string name;
  int size = 0;
  char type = 0;
  int count = 1;
  size_t offset = 0;  // bytes from the start of a binary record
  int column = 0;     // first value of this field in an ascii line
};

// One value of a binary record, as double.
double Decode(const unsigned char* p, char type, int size) {
  switch (type) {
    case 'F':
      if (size == 4) {
        float f;
        std::memcpy(&f, p, 4);
        return f;
      } else {
        double d;
        std::memcpy(&d, p, 8);
        return d;
      }
    case 'I': {
      switch (size) {
        case 1:
          return static_cast<std::int8_t>(p[0]);
        case 2: {
          std::int16_t v;
          std::memcpy(&v, p, 2);
          return v;
        }
        case 4: {
          std::int32_t v;
          std::memcpy(&v, p, 4);
          return v;
        }
        default: {
          std::int64_t v;
          std::memcpy(&v, p, 8);
          return static_cast<double>(v);
        }
      }
    }
    default: {
      switch (size) {
        case 1:
          return p[0];
        case 2: {
          std::uint16_t v;
          std::memcpy(&v, p, 2);
          return v;
        }
        case 4: {
          std::uint32_t v;
          std::memcpy(&v, p, 4);
          return v;
        }
        default: {
          std::uint64_t v;
          std::memcpy(&v, p, 8);
          return static_cast<double>(v);
        }
      }
    }
  }
}

}  // namespace

Result<std::vector<VelodynePoint>> ReadPcd(const std::string& path) {
  std::vector<unsigned char> bytes;
  DLF_RETURN_IF_ERROR(ReadFileBytes(path, &bytes));
  auto fail = [&](const std::string& m) { return Status::Error(path + ": " + m); };

  // Header: lines up to and including DATA.
  std::vector<PcdField> fields;
  std::vector<std::string> sizes, types, counts;
  long long width = -1, height = -1, points = -1;
  std::string data_kind;
  size_t pos = 0;
  int line_no = 0;
  while (data_kind.empty()) {
    if (pos >= bytes.size())
      return fail("header ends before its DATA line (not a PCD file, or truncated)");
    size_t end = pos;
    while (end < bytes.size() && bytes[end] != '\n') ++end;
    std::string line(bytes.begin() + static_cast<long>(pos),
                     bytes.begin() + static_cast<long>(end));
    pos = end < bytes.size() ? end + 1 : end;
    ++line_no;
    if (line_no > 64) return fail("header longer than 64 lines (not a PCD file?)");
    if (const size_t hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    std::vector<std::string> w = Words(line);
    if (w.empty()) continue;
    const std::string key = w[0];
    std::vector<std::string> v(w.begin() + 1, w.end());
    if (key == "VERSION") {
      continue;
    } else if (key == "FIELDS" || key == "COLUMNS") {
      if (v.empty()) return fail("FIELDS lists no field");
      for (const std::string& n : v) fields.push_back({n});
    } else if (key == "SIZE") {
      sizes = v;
    } else if (key == "TYPE") {
      types = v;
    } else if (key == "COUNT") {
      counts = v;
    } else if (key == "WIDTH" || key == "HEIGHT" || key == "POINTS") {
      long long n = 0;
      if (v.size() != 1 || !ParseInt(v[0], &n) || n < 0)
        return fail(key + " must be one non-negative integer");
      (key == "WIDTH" ? width : key == "HEIGHT" ? height : points) = n;
    } else if (key == "VIEWPOINT") {
      const double identity[7] = {0, 0, 0, 1, 0, 0, 0};
      if (v.size() != 7) return fail("VIEWPOINT needs 7 values (tx ty tz qw qx qy qz)");
      for (int i = 0; i < 7; ++i) {
        double d = 0;
        if (!ParseDouble(v[i], &d)) return fail("VIEWPOINT value '" + v[i] + "' is not a number");
        if (std::abs(d - identity[i]) > 1e-9)
          return fail(
              "VIEWPOINT is not the identity (0 0 0 1 0 0 0); transform the points into the LiDAR "
              "frame first");
      }
    } else if (key == "DATA") {
      if (v.size() != 1) return fail("DATA needs one value (ascii or binary)");
      data_kind = v[0];
    } else {
      return fail("unknown header key '" + key + "' on line " + std::to_string(line_no) +
                  " (not a PCD file?)");
    }
  }
  if (fields.empty()) return fail("no FIELDS line");
  if (sizes.size() != fields.size() || types.size() != fields.size())
    return fail("SIZE and TYPE need one value per field (" + std::to_string(fields.size()) +
                " fields)");
  if (!counts.empty() && counts.size() != fields.size())
    return fail("COUNT needs one value per field");
  if (width < 0 || height < 0) return fail("WIDTH and HEIGHT are required");
  // Counts are checked before any arithmetic on them: a crafted header must not overflow.
  constexpr long long kMaxPoints = 1LL << 31;
  if (width > kMaxPoints || height > kMaxPoints)
    return fail("WIDTH " + std::to_string(width) + " or HEIGHT " + std::to_string(height) +
                " is too large (at most 2^31)");
  long long cells = 0;
  if (__builtin_mul_overflow(width, height, &cells) || cells > kMaxPoints)
    return fail("WIDTH * HEIGHT = " + std::to_string(width) + " * " + std::to_string(height) +
                " is too large (at most 2^31 points)");
  if (points < 0) points = cells;
  if (cells != points) return fail("WIDTH * HEIGHT differs from POINTS");
  size_t record = 0;
  int column = 0;
  for (size_t i = 0; i < fields.size(); ++i) {
    PcdField& f = fields[i];
    long long size = 0, count = 1;
    if (!ParseInt(sizes[i], &size)) return fail("SIZE '" + sizes[i] + "' is not an integer");
    if (!counts.empty() && (!ParseInt(counts[i], &count) || count < 1 || count > 4096))
      return fail("COUNT '" + counts[i] + "' is not an integer in [1, 4096]");
    if (types[i].size() != 1 || std::string("FIU").find(types[i][0]) == std::string::npos)
      return fail("TYPE '" + types[i] + "' of field " + f.name + " is not F, I or U");
    f.type = types[i][0];
    f.size = static_cast<int>(size);
    f.count = static_cast<int>(count);
    const bool ok_size = f.type == 'F' ? (size == 4 || size == 8)
                                       : (size == 1 || size == 2 || size == 4 || size == 8);
    if (!ok_size)
      return fail("field " + f.name + ": SIZE " + sizes[i] + " is not valid for TYPE " + types[i]);
    f.offset = record;
    f.column = column;
    record += static_cast<size_t>(f.size) * static_cast<size_t>(f.count);
    column += f.count;
    // At most 2^20 values per point (a record of at most 8 MiB): more is no LiDAR scan, and the
    // counters stay far from overflowing.
    if (column > (1 << 20))
      return fail("more than 2^20 values per point (" + std::to_string(fields.size()) +
                  " fields)");
  }
  auto find = [&](const char* name) -> const PcdField* {
    for (const PcdField& f : fields)
      if (f.name == name) return &f;
    return nullptr;
  };
  const PcdField* px = find("x");
  const PcdField* py = find("y");
  const PcdField* pz = find("z");
  const PcdField* pr = find("intensity");
  if (pr == nullptr) pr = find("reflectance");
  if (px == nullptr || py == nullptr || pz == nullptr) return fail("FIELDS has no x, y and z");
  if (points > kMaxPoints) return fail("POINTS " + std::to_string(points) + " is too large");

  // Memory is reserved only for points the data can hold (header counts are not trusted).
  std::vector<VelodynePoint> out;
  auto keep = [&](double x, double y, double z, double r) {
    if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) return;
    out.push_back({static_cast<float>(x), static_cast<float>(y), static_cast<float>(z),
                   std::isfinite(r) ? static_cast<float>(r) : 0.f});
  };
  if (data_kind == "binary") {
    size_t need = 0;
    if (__builtin_mul_overflow(record, static_cast<size_t>(points), &need))
      return fail("binary data size " + std::to_string(points) + " points of " +
                  std::to_string(record) + " bytes overflows");
    if (bytes.size() - pos < need)
      return fail("truncated binary data: " + std::to_string(bytes.size() - pos) + " bytes for " +
                  std::to_string(points) + " points of " + std::to_string(record) + " bytes");
    if (bytes.size() - pos > need) return fail("trailing bytes after the binary data");
    out.reserve(static_cast<size_t>(points));
    for (long long i = 0; i < points; ++i) {
      const unsigned char* rec = bytes.data() + pos + static_cast<size_t>(i) * record;
      auto get = [&](const PcdField* f) {
        return f == nullptr ? 0.0 : Decode(rec + f->offset, f->type, f->size);
      };
      keep(get(px), get(py), get(pz), get(pr));
    }
  } else if (data_kind == "ascii") {
    std::vector<double> values(static_cast<size_t>(column));
    // Each data line holds at least one digit and a line break.
    out.reserve(std::min(static_cast<size_t>(points), (bytes.size() - pos) / 2 + 1));
    long long i = 0;
    while (pos < bytes.size()) {
      size_t end = pos;
      while (end < bytes.size() && bytes[end] != '\n') ++end;
      const std::string line(bytes.begin() + static_cast<long>(pos),
                             bytes.begin() + static_cast<long>(end));
      pos = end < bytes.size() ? end + 1 : end;
      const std::vector<std::string> w = Words(line);
      if (w.empty()) continue;
      if (i >= points) return fail("more data lines than POINTS (" + std::to_string(points) + ")");
      if (w.size() != values.size())
        return fail("point " + std::to_string(i) + ": " + std::to_string(w.size()) +
                    " values, expected " + std::to_string(values.size()));
      for (size_t k = 0; k < w.size(); ++k) {
        // strtod reads "nan" and "inf" too: such points are left out below.
        if (!ParseDouble(w[k], &values[k]))
          return fail("point " + std::to_string(i) + ": '" + w[k] + "' is not a number");
      }
      auto get = [&](const PcdField* f) {
        return f == nullptr ? 0.0 : values[static_cast<size_t>(f->column)];
      };
      keep(get(px), get(py), get(pz), get(pr));
      ++i;
    }
    if (i != points)
      return fail("truncated: " + std::to_string(i) + " data lines of " + std::to_string(points));
  } else if (data_kind == "binary_compressed") {
    return fail(
        "DATA binary_compressed is not supported; convert it first, e.g. "
        "pcl_convert_pcd_ascii_binary IN OUT 1");
  } else {
    return fail("unknown DATA kind '" + data_kind + "' (ascii or binary)");
  }
  return out;
}

const std::vector<std::string>& LidarScanExtensions() {
  static const std::vector<std::string> ext = {".bin", ".ply", ".pcd"};
  return ext;
}

Result<std::vector<VelodynePoint>> ReadLidarScan(const std::string& path) {
  const size_t dot = path.find_last_of('.');
  const size_t slash = path.find_last_of('/');
  const std::string ext = dot == std::string::npos || (slash != std::string::npos && dot < slash)
                              ? ""
                              : Lower(path.substr(dot));
  if (ext == ".bin") return ReadVelodyneBin(path);
  if (ext == ".pcd") return ReadPcd(path);
  if (ext == ".ply") {
    DLF_ASSIGN_OR_RETURN(auto cloud, ReadPly(path));
    std::vector<VelodynePoint> out;
    out.reserve(cloud.points.size());
    for (const PlyPoint& p : cloud.points)
      if (std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z))
        out.push_back({p.x, p.y, p.z, 0.f});
    return out;
  }
  return Status::Error(path + ": unknown scan format '" + ext + "' (expected .bin, .ply or .pcd)");
}

}  // namespace dlf
