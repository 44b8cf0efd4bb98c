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

namespace {

// The header lines of a PCD file, up to and including DATA, as written (not yet checked
// against each other).
struct PcdHeader {
  std::vector<PcdField> fields;
  std::vector<std::string> sizes, types, counts;
  long long width = -1, height = -1, points = -1;
  std::string data_kind;
  size_t data_offset = 0;  ///< first byte after the DATA line
};

// One line of bytes from `*pos` (without its '\n'); `*pos` moves past it.
std::string NextLine(const std::vector<unsigned char>& bytes, size_t* pos) {
  size_t end = *pos;
  while (end < bytes.size() && bytes[end] != '\n') ++end;
  std::string line(bytes.begin() + static_cast<long>(*pos), bytes.begin() + static_cast<long>(end));
  *pos = end < bytes.size() ? end + 1 : end;
  return line;
}

Result<PcdHeader> ParsePcdHeader(const std::vector<unsigned char>& bytes) {
  PcdHeader h;
  size_t pos = 0;
  int line_no = 0;
  while (h.data_kind.empty()) {
    if (pos >= bytes.size())
      return Status::Error("header ends before its DATA line (not a PCD file, or truncated)");
    std::string line = NextLine(bytes, &pos);
    ++line_no;
    if (line_no > 64) return Status::Error("header longer than 64 lines (not a PCD file?)");
    if (const size_t hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    std::vector<std::string> w = Words(line);
    if (w.empty()) continue;
    const std::string key = w[0];
    std::vector<std::string> v(w.begin() + 1, w.end());
    if (key == "VERSION") {
      continue;
    } else if (key == "FIELDS" || key == "COLUMNS") {
      if (v.empty()) return Status::Error("FIELDS lists no field");
      for (const std::string& n : v) h.fields.push_back({n});
    } else if (key == "SIZE") {
      h.sizes = v;
    } else if (key == "TYPE") {
      h.types = v;
    } else if (key == "COUNT") {
      h.counts = v;
    } else if (key == "WIDTH" || key == "HEIGHT" || key == "POINTS") {
      long long n = 0;
      if (v.size() != 1 || !ParseInt(v[0], &n) || n < 0)
        return Status::Error(key + " must be one non-negative integer");
      (key == "WIDTH" ? h.width : key == "HEIGHT" ? h.height : h.points) = n;
    } else if (key == "VIEWPOINT") {
      const double identity[7] = {0, 0, 0, 1, 0, 0, 0};
      if (v.size() != 7) return Status::Error("VIEWPOINT needs 7 values (tx ty tz qw qx qy qz)");
      for (int i = 0; i < 7; ++i) {
        double d = 0;
        if (!ParseDouble(v[i], &d))
          return Status::Error("VIEWPOINT value '" + v[i] + "' is not a number");
        if (std::abs(d - identity[i]) > 1e-9)
          return Status::Error(
              "VIEWPOINT is not the identity (0 0 0 1 0 0 0); transform the points into the LiDAR "
              "frame first");
      }
    } else if (key == "DATA") {
      if (v.size() != 1) return Status::Error("DATA needs one value (ascii or binary)");
      h.data_kind = v[0];
    } else {
      return Status::Error("unknown header key '" + key + "' on line " + std::to_string(line_no) +
                           " (not a PCD file?)");
    }
  }
  h.data_offset = pos;
  return h;
}

constexpr long long kMaxPcdPoints = 1LL << 31;

// Checks the header's counts (before any arithmetic on them: a crafted header must not
// overflow) and lays the fields out in a record: offsets, value columns. Returns the record
// size in bytes; `*columns` = values per point.
Result<size_t> LayOutPcdFields(PcdHeader* h, int* columns) {
  std::vector<PcdField>& fields = h->fields;
  if (fields.empty()) return Status::Error("no FIELDS line");
  if (h->sizes.size() != fields.size() || h->types.size() != fields.size())
    return Status::Error("SIZE and TYPE need one value per field (" +
                         std::to_string(fields.size()) + " fields)");
  if (!h->counts.empty() && h->counts.size() != fields.size())
    return Status::Error("COUNT needs one value per field");
  if (h->width < 0 || h->height < 0) return Status::Error("WIDTH and HEIGHT are required");
  if (h->width > kMaxPcdPoints || h->height > kMaxPcdPoints)
    return Status::Error("WIDTH " + std::to_string(h->width) + " or HEIGHT " +
                         std::to_string(h->height) + " is too large (at most 2^31)");
  long long cells = 0;
  if (__builtin_mul_overflow(h->width, h->height, &cells) || cells > kMaxPcdPoints)
    return Status::Error("WIDTH * HEIGHT = " + std::to_string(h->width) + " * " +
                         std::to_string(h->height) + " is too large (at most 2^31 points)");
  if (h->points < 0) h->points = cells;
  if (cells != h->points) return Status::Error("WIDTH * HEIGHT differs from POINTS");
  size_t record = 0;
  int column = 0;
  for (size_t i = 0; i < fields.size(); ++i) {
    PcdField& f = fields[i];
    const std::string& size_text = h->sizes[i];
    const std::string& type = h->types[i];
    long long size = 0, count = 1;
    if (!ParseInt(size_text, &size))
      return Status::Error("SIZE '" + size_text + "' is not an integer");
    if (!h->counts.empty() && (!ParseInt(h->counts[i], &count) || count < 1 || count > 4096))
      return Status::Error("COUNT '" + h->counts[i] + "' is not an integer in [1, 4096]");
    if (type.size() != 1 || std::string("FIU").find(type[0]) == std::string::npos)
      return Status::Error("TYPE '" + type + "' of field " + f.name + " is not F, I or U");
    f.type = type[0];
    f.size = static_cast<int>(size);
    f.count = static_cast<int>(count);
    const bool ok_size = f.type == 'F' ? (size == 4 || size == 8)
                                       : (size == 1 || size == 2 || size == 4 || size == 8);
    if (!ok_size)
      return Status::Error("field " + f.name + ": SIZE " + size_text + " is not valid for TYPE " +
                           type);
    f.offset = record;
    f.column = column;
    record += static_cast<size_t>(f.size) * static_cast<size_t>(f.count);
    column += f.count;
    // At most 2^20 values per point (a record of at most 8 MiB): more is no LiDAR scan, and the
    // counters stay far from overflowing.
    if (column > (1 << 20))
      return Status::Error("more than 2^20 values per point (" + std::to_string(fields.size()) +
                           " fields)");
  }
  *columns = column;
  return record;
}

// The fields a scan point is read from; intensity (or reflectance) is optional.
struct PcdPointFields {
  const PcdField *x = nullptr, *y = nullptr, *z = nullptr, *r = nullptr;
};

// Appends a point with finite coordinates (a non-finite intensity becomes 0).
void KeepPoint(double x, double y, double z, double r, std::vector<VelodynePoint>* out) {
  if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) return;
  out->push_back({static_cast<float>(x), static_cast<float>(y), static_cast<float>(z),
                  std::isfinite(r) ? static_cast<float>(r) : 0.f});
}

// Memory is reserved only for points the data can hold (header counts are not trusted).
Status DecodePcdBinary(const std::vector<unsigned char>& bytes, const PcdHeader& h, size_t record,
                       const PcdPointFields& f, std::vector<VelodynePoint>* out) {
  const size_t pos = h.data_offset;
  size_t need = 0;
  if (__builtin_mul_overflow(record, static_cast<size_t>(h.points), &need))
    return Status::Error("binary data size " + std::to_string(h.points) + " points of " +
                         std::to_string(record) + " bytes overflows");
  if (bytes.size() - pos < need)
    return Status::Error("truncated binary data: " + std::to_string(bytes.size() - pos) +
                         " bytes for " + std::to_string(h.points) + " points of " +
                         std::to_string(record) + " bytes");
  if (bytes.size() - pos > need) return Status::Error("trailing bytes after the binary data");
  out->reserve(static_cast<size_t>(h.points));
  for (long long i = 0; i < h.points; ++i) {
    const unsigned char* rec = bytes.data() + pos + static_cast<size_t>(i) * record;
    auto get = [&](const PcdField* p) {
      return p == nullptr ? 0.0 : Decode(rec + p->offset, p->type, p->size);
    };
    KeepPoint(get(f.x), get(f.y), get(f.z), get(f.r), out);
  }
  return Status::Ok();
}

Status DecodePcdAscii(const std::vector<unsigned char>& bytes, const PcdHeader& h, int columns,
                      const PcdPointFields& f, std::vector<VelodynePoint>* out) {
  size_t pos = h.data_offset;
  std::vector<double> values(static_cast<size_t>(columns));
  // Each data line holds at least one digit and a line break.
  out->reserve(std::min(static_cast<size_t>(h.points), (bytes.size() - pos) / 2 + 1));
  long long i = 0;
  while (pos < bytes.size()) {
    const std::vector<std::string> w = Words(NextLine(bytes, &pos));
    if (w.empty()) continue;
    if (i >= h.points)
      return Status::Error("more data lines than POINTS (" + std::to_string(h.points) + ")");
    if (w.size() != values.size())
      return Status::Error("point " + std::to_string(i) + ": " + std::to_string(w.size()) +
                           " values, expected " + std::to_string(values.size()));
    for (size_t k = 0; k < w.size(); ++k) {
      // strtod reads "nan" and "inf" too: such points are left out by KeepPoint.
      if (!ParseDouble(w[k], &values[k]))
        return Status::Error("point " + std::to_string(i) + ": '" + w[k] + "' is not a number");
    }
    auto get = [&](const PcdField* p) {
      return p == nullptr ? 0.0 : values[static_cast<size_t>(p->column)];
    };
    KeepPoint(get(f.x), get(f.y), get(f.z), get(f.r), out);
    ++i;
  }
  if (i != h.points)
    return Status::Error("truncated: " + std::to_string(i) + " data lines of " +
                         std::to_string(h.points));
  return Status::Ok();
}

Status ReadPcdInto(const std::vector<unsigned char>& bytes, std::vector<VelodynePoint>* out) {
  DLF_ASSIGN_OR_RETURN(PcdHeader h, ParsePcdHeader(bytes));
  int columns = 0;
  DLF_ASSIGN_OR_RETURN(const size_t record, LayOutPcdFields(&h, &columns));
  auto find = [&](const char* name) -> const PcdField* {
    for (const PcdField& f : h.fields)
      if (f.name == name) return &f;
    return nullptr;
  };
  PcdPointFields f{find("x"), find("y"), find("z"), find("intensity")};
  if (f.r == nullptr) f.r = find("reflectance");
  if (f.x == nullptr || f.y == nullptr || f.z == nullptr)
    return Status::Error("FIELDS has no x, y and z");
  if (h.points > kMaxPcdPoints)
    return Status::Error("POINTS " + std::to_string(h.points) + " is too large");
  if (h.data_kind == "binary") return DecodePcdBinary(bytes, h, record, f, out);
  if (h.data_kind == "ascii") return DecodePcdAscii(bytes, h, columns, f, out);
  if (h.data_kind == "binary_compressed")
    return Status::Error(
        "DATA binary_compressed is not supported; convert it first, e.g. "
        "pcl_convert_pcd_ascii_binary IN OUT 1");
  return Status::Error("unknown DATA kind '" + h.data_kind + "' (ascii or binary)");
}

}  // namespace

Result<std::vector<VelodynePoint>> ReadPcd(const std::string& path) {
  std::vector<unsigned char> bytes;
  DLF_RETURN_IF_ERROR(ReadFileBytes(path, &bytes));
  std::vector<VelodynePoint> out;
  if (Status s = ReadPcdInto(bytes, &out); !s.ok()) return Status::Error(path + ": " + s.message());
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
