#include <dlf/core/ply.h>

#include <dlf/core/file_util.h>

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

namespace dlf {
namespace {

// ---- little helpers for byte order -------------------------------------------------------

template <typename T>
T LoadScalar(const unsigned char* p, bool little) {
  unsigned char buf[sizeof(T)];
  std::memcpy(buf, p, sizeof(T));
  if ((std::endian::native == std::endian::little) != little)
    for (size_t i = 0; i < sizeof(T) / 2; ++i) std::swap(buf[i], buf[sizeof(T) - 1 - i]);
  T v;
  std::memcpy(&v, buf, sizeof(T));
  return v;
}

void AppendFloatLE(float f, std::vector<unsigned char>* out) {
  unsigned char buf[4];
  std::memcpy(buf, &f, 4);
  if constexpr (std::endian::native == std::endian::big) {
    std::swap(buf[0], buf[3]);
    std::swap(buf[1], buf[2]);
  }
  out->insert(out->end(), buf, buf + 4);
}

void AppendFloatText(float f, std::string* out) {
  char buf[32];
  const auto res = std::to_chars(buf, buf + sizeof(buf), f);  // shortest round-trip form
  out->append(buf, res.ptr);
}

// ---- header model --------------------------------------------------------------------------

enum class ScalarType { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };

bool ParseType(const std::string& s, ScalarType* t, size_t* size) {
  struct Entry {
    const char* a;
    const char* b;
    ScalarType t;
    size_t n;
  };
  static const Entry kTypes[] = {
      {"char", "int8", ScalarType::kInt8, 1},        {"uchar", "uint8", ScalarType::kUint8, 1},
      {"short", "int16", ScalarType::kInt16, 2},     {"ushort", "uint16", ScalarType::kUint16, 2},
      {"int", "int32", ScalarType::kInt32, 4},       {"uint", "uint32", ScalarType::kUint32, 4},
      {"float", "float32", ScalarType::kFloat32, 4}, {"double", "float64", ScalarType::kFloat64, 8},
  };
  for (const auto& e : kTypes)
    if (s == e.a || s == e.b) {
      *t = e.t;
      *size = e.n;
      return true;
    }
  return false;
}

double LoadBinary(const unsigned char* p, ScalarType t, bool little) {
  switch (t) {
    case ScalarType::kInt8:
      return static_cast<int8_t>(*p);
    case ScalarType::kUint8:
      return *p;
    case ScalarType::kInt16:
      return LoadScalar<int16_t>(p, little);
    case ScalarType::kUint16:
      return LoadScalar<uint16_t>(p, little);
    case ScalarType::kInt32:
      return LoadScalar<int32_t>(p, little);
    case ScalarType::kUint32:
      return LoadScalar<uint32_t>(p, little);
    case ScalarType::kFloat32:
      return LoadScalar<float>(p, little);
    case ScalarType::kFloat64:
      return LoadScalar<double>(p, little);
  }
  return 0;
}

// Which PlyPoint field a property fills (-1 = skipped): 0..2 position, 3..5 motion, 6..8 colour,
// 9..11 own motion.
constexpr int kNumFields = 12;
int FieldIndex(const std::string& name) {
  static const char* kNames[kNumFields] = {
      "x",   "y",     "z",    "motion_x",     "motion_y",     "motion_z",
      "red", "green", "blue", "own_motion_x", "own_motion_y", "own_motion_z"};
  for (int i = 0; i < kNumFields; ++i)
    if (name == kNames[i]) return i;
  return -1;
}

struct Property {
  std::string name;
  ScalarType type;
  size_t size;
  int field;
};

// Stores `value` into field `field` of `p`; false when a colour value is not in 0..255.
bool Assign(int field, double value, PlyPoint* p) {
  switch (field) {
    case 0:
      p->x = static_cast<float>(value);
      return true;
    case 1:
      p->y = static_cast<float>(value);
      return true;
    case 2:
      p->z = static_cast<float>(value);
      return true;
    case 3:
      p->mx = static_cast<float>(value);
      return true;
    case 4:
      p->my = static_cast<float>(value);
      return true;
    case 5:
      p->mz = static_cast<float>(value);
      return true;
    case 9:
      p->ox = static_cast<float>(value);
      return true;
    case 10:
      p->oy = static_cast<float>(value);
      return true;
    case 11:
      p->oz = static_cast<float>(value);
      return true;
    default:
      break;
  }
  if (!(value >= 0 && value <= 255) || value != std::floor(value)) return false;
  const auto c = static_cast<std::uint8_t>(value);
  if (field == 6)
    p->r = c;
  else if (field == 7)
    p->g = c;
  else if (field == 8)
    p->b = c;
  return true;
}

bool IsSpace(unsigned char c) { return c == ' ' || c == '\n' || c == '\r' || c == '\t'; }

}  // namespace

Status PlyWriteOptions::Validate() const {
  if (comment.find_first_of("\r\n") != std::string::npos)
    return Status::Error("PlyWriteOptions.comment: must be a single line");
  return Status::Ok();
}

Status WritePly(const std::string& path, const std::vector<PlyPoint>& points,
                const PlyWriteOptions& options) {
  DLF_RETURN_IF_ERROR(options.Validate().WithContext(path));
  std::vector<const PlyPoint*> kept;
  kept.reserve(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    const PlyPoint& p = points[i];
    bool finite = std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
    if (options.write_motion)
      finite = finite && std::isfinite(p.mx) && std::isfinite(p.my) && std::isfinite(p.mz);
    if (options.write_own_motion)
      finite = finite && std::isfinite(p.ox) && std::isfinite(p.oy) && std::isfinite(p.oz);
    if (finite)
      kept.push_back(&p);
    else if (!options.drop_non_finite)
      return Status::Error(
          path + ": point " + std::to_string(i) + " has a non-finite position or motion " +
          "(NaN or Inf); nothing written (set drop_non_finite to leave such points out)");
  }
  const bool ascii = options.format == PlyFormat::kAscii;
  std::string header = "ply\nformat ";
  header += ascii ? "ascii 1.0\n" : "binary_little_endian 1.0\n";
  if (!options.comment.empty()) header += "comment " + options.comment + "\n";
  header += "element vertex " + std::to_string(kept.size()) + "\n";
  header += "property float x\nproperty float y\nproperty float z\n";
  if (options.write_motion)
    header += "property float motion_x\nproperty float motion_y\nproperty float motion_z\n";
  if (options.write_own_motion)
    header +=
        "property float own_motion_x\nproperty float own_motion_y\nproperty float own_motion_z\n";
  if (options.write_colour)
    header += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  header += "end_header\n";

  std::vector<unsigned char> out(header.begin(), header.end());
  if (ascii) {
    std::string body;
    body.reserve(kept.size() * 64);
    for (const PlyPoint* p : kept) {
      const float f[9] = {p->x, p->y, p->z, p->mx, p->my, p->mz, p->ox, p->oy, p->oz};
      for (int i = 0; i < 9; ++i) {
        if ((i >= 3 && i < 6 && !options.write_motion) || (i >= 6 && !options.write_own_motion))
          continue;
        if (i) body += ' ';
        AppendFloatText(f[i], &body);
      }
      if (options.write_colour) {
        for (const std::uint8_t c : {p->r, p->g, p->b}) {
          body += ' ';
          body += std::to_string(c);
        }
      }
      body += '\n';
    }
    out.insert(out.end(), body.begin(), body.end());
  } else {
    out.reserve(out.size() + kept.size() * 27);
    for (const PlyPoint* p : kept) {
      AppendFloatLE(p->x, &out);
      AppendFloatLE(p->y, &out);
      AppendFloatLE(p->z, &out);
      if (options.write_motion) {
        AppendFloatLE(p->mx, &out);
        AppendFloatLE(p->my, &out);
        AppendFloatLE(p->mz, &out);
      }
      if (options.write_own_motion) {
        AppendFloatLE(p->ox, &out);
        AppendFloatLE(p->oy, &out);
        AppendFloatLE(p->oz, &out);
      }
      if (options.write_colour) {
        out.push_back(p->r);
        out.push_back(p->g);
        out.push_back(p->b);
      }
    }
  }
  return WriteFileAtomically(path, out);
}

namespace {

// A PLY header: the one vertex element's count and properties, and where its data starts.
struct PlyHeader {
  bool ascii = false, little = true;
  int64_t count = 0;
  std::vector<Property> props;
  size_t data_start = 0;
};

// Parses the text lines after the "ply" magic up to and including "end_header". Messages do
// not name the file (ReadPly prefixes it).
Result<PlyHeader> ParsePlyHeader(const std::vector<unsigned char>& b) {
  PlyHeader h;
  size_t pos = 0;
  bool have_format = false, have_vertex = false;
  int line_no = 0;
  while (true) {
    const auto nl = std::find(b.begin() + static_cast<std::ptrdiff_t>(pos), b.end(), '\n');
    if (nl == b.end()) return Status::Error("malformed PLY header (no end_header line)");
    std::string line(b.begin() + static_cast<std::ptrdiff_t>(pos), nl);
    pos = static_cast<size_t>(nl - b.begin()) + 1;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    ++line_no;
    if (line_no == 1) continue;  // "ply"
    std::istringstream ss(line);
    std::string key;
    ss >> key;
    const std::string where = "PLY header line " + std::to_string(line_no) + " ('" + line + "')";
    if (key == "end_header") {
      h.data_start = pos;
      break;
    } else if (key == "comment" || key == "obj_info" || key.empty()) {
      continue;
    } else if (key == "format") {
      std::string fmt, version;
      ss >> fmt >> version;
      if (fmt == "ascii")
        h.ascii = true;
      else if (fmt == "binary_little_endian")
        h.little = true;
      else if (fmt == "binary_big_endian")
        h.little = false;
      else
        return Status::Error(where + ": unknown format '" + fmt + "'");
      if (version != "1.0") return Status::Error(where + ": unsupported version '" + version + "'");
      have_format = true;
    } else if (key == "element") {
      std::string name, count_text;
      ss >> name >> count_text;
      if (name != "vertex" || have_vertex)
        return Status::Error(where +
                             ": unsupported element (only one 'vertex' element is supported)");
      if (count_text.empty() || count_text.size() > 10 ||
          count_text.find_first_not_of("0123456789") != std::string::npos)
        return Status::Error(where + ": bad vertex count '" + count_text + "'");
      h.count = std::stoll(count_text);
      have_vertex = true;
    } else if (key == "property") {
      if (!have_vertex) return Status::Error(where + ": property before any element");
      std::string type, name;
      ss >> type >> name;
      if (type == "list") return Status::Error(where + ": list properties are not supported");
      Property p;
      if (!ParseType(type, &p.type, &p.size))
        return Status::Error(where + ": unknown property type '" + type + "'");
      if (name.empty()) return Status::Error(where + ": property without a name");
      p.name = name;
      p.field = FieldIndex(name);
      for (const Property& q : h.props)
        if (q.name == name) return Status::Error(where + ": duplicate property '" + name + "'");
      h.props.push_back(p);
    } else {
      return Status::Error(where + ": unknown header keyword '" + key + "'");
    }
  }
  if (!have_format) return Status::Error("malformed PLY header (no format line)");
  if (!have_vertex) return Status::Error("malformed PLY header (no 'element vertex')");
  return h;
}

Status DecodePlyAscii(const std::vector<unsigned char>& b, const PlyHeader& h, PlyCloud* cloud) {
  const size_t remaining = b.size() - h.data_start;
  // Every value needs at least two bytes (a digit and a separator), bounding the count.
  if (h.count > 0 && static_cast<uint64_t>(h.count) * h.props.size() > remaining)
    return Status::Error("truncated PLY data: " + std::to_string(h.count) + " vertices announced");
  cloud->points.resize(static_cast<size_t>(h.count));
  const char* p = reinterpret_cast<const char*>(b.data() + h.data_start);
  const char* end = reinterpret_cast<const char*>(b.data() + b.size());
  for (int64_t i = 0; i < h.count; ++i) {
    for (const Property& prop : h.props) {
      while (p < end && IsSpace(static_cast<unsigned char>(*p))) ++p;
      if (p == end)
        return Status::Error("truncated PLY data: vertex " + std::to_string(i) + " of " +
                             std::to_string(h.count) + " is incomplete");
      double value = 0;
      const auto res = std::from_chars(p, end, value);
      if (res.ec != std::errc() ||
          (res.ptr != end && !IsSpace(static_cast<unsigned char>(*res.ptr))))
        return Status::Error("malformed PLY data: vertex " + std::to_string(i) + ", property '" +
                             prop.name + "' is not a number");
      p = res.ptr;
      if (prop.field >= 0 && !Assign(prop.field, value, &cloud->points[static_cast<size_t>(i)]))
        return Status::Error("vertex " + std::to_string(i) + ": colour value out of 0..255");
    }
  }
  while (p < end && IsSpace(static_cast<unsigned char>(*p))) ++p;
  if (p != end) return Status::Error("unexpected data after the last PLY vertex");
  return Status::Ok();
}

Status DecodePlyBinary(const std::vector<unsigned char>& b, const PlyHeader& h, PlyCloud* cloud) {
  const size_t remaining = b.size() - h.data_start;
  size_t record = 0;
  for (const Property& prop : h.props) record += prop.size;
  const uint64_t needed = static_cast<uint64_t>(h.count) * record;
  if (remaining < needed)
    return Status::Error("truncated PLY data: " + std::to_string(h.count) + " vertices of " +
                         std::to_string(record) + " bytes need " + std::to_string(needed) +
                         " bytes, the file has " + std::to_string(remaining));
  if (remaining > needed)
    return Status::Error(std::to_string(remaining - needed) +
                         " unexpected bytes after the last PLY vertex");
  cloud->points.resize(static_cast<size_t>(h.count));
  const unsigned char* p = b.data() + h.data_start;
  for (int64_t i = 0; i < h.count; ++i) {
    for (const Property& prop : h.props) {
      if (prop.field >= 0 && !Assign(prop.field, LoadBinary(p, prop.type, h.little),
                                     &cloud->points[static_cast<size_t>(i)]))
        return Status::Error("vertex " + std::to_string(i) + ": colour value out of 0..255");
      p += prop.size;
    }
  }
  return Status::Ok();
}

Result<PlyCloud> DecodePly(const std::vector<unsigned char>& b) {
  DLF_ASSIGN_OR_RETURN(const PlyHeader h, ParsePlyHeader(b));
  bool present[kNumFields] = {};
  for (const Property& p : h.props)
    if (p.field >= 0) present[p.field] = true;
  if (!present[0] || !present[1] || !present[2])
    return Status::Error("PLY vertex element lacks one of the properties x, y, z");
  PlyCloud cloud;
  cloud.has_motion = present[3] && present[4] && present[5];
  cloud.has_colour = present[6] && present[7] && present[8];
  cloud.has_own_motion = present[9] && present[10] && present[11];
  DLF_RETURN_IF_ERROR(h.ascii ? DecodePlyAscii(b, h, &cloud) : DecodePlyBinary(b, h, &cloud));
  return cloud;
}

}  // namespace

Result<PlyCloud> ReadPly(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return Status::Error(path + ": file not found");
  std::vector<unsigned char> b;
  DLF_RETURN_IF_ERROR(ReadFileBytes(path, &b));
  if (b.size() < 4 || std::memcmp(b.data(), "ply", 3) != 0 || (b[3] != '\n' && b[3] != '\r'))
    return Status::Error(path + ": not a PLY file (missing the \"ply\" magic line)");
  auto cloud = DecodePly(b);
  if (!cloud.ok()) return Status::Error(path + ": " + cloud.message());
  return cloud;
}

}  // namespace dlf
