// safetensors reader / writer (see safetensors.h).
#include <dlf/network/safetensors.h>

#include <dlf/core/file_util.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <set>
#include <utility>

namespace dlf::network {
namespace {

// Size in bytes of one element, 0 for dtypes we do not know.
int ElementSize(const std::string& dtype) {
  if (dtype == "F64" || dtype == "I64" || dtype == "U64") return 8;
  if (dtype == "F32" || dtype == "I32" || dtype == "U32") return 4;
  if (dtype == "F16" || dtype == "BF16" || dtype == "I16" || dtype == "U16") return 2;
  if (dtype == "U8" || dtype == "I8" || dtype == "BOOL" || dtype == "F8_E4M3" || dtype == "F8_E5M2")
    return 1;
  return 0;
}

template <typename T>
T LoadLE(const unsigned char* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));  // the supported hosts are little endian (checked below)
  return v;
}

static_assert(std::endian::native == std::endian::little,
              "safetensors I/O assumes a little-endian host");

// Converts `n` elements of `dtype` at `p` to float; false for dtypes not converted.
bool ConvertToFloat(const std::string& dtype, const unsigned char* p, size_t n,
                    std::vector<float>* out) {
  out->resize(n);
  float* o = out->data();
  if (dtype == "F32") {
    if (n > 0) std::memcpy(o, p, n * 4);  // an empty tensor: o may be null (UB for memcpy)
  } else if (dtype == "F16") {
    for (size_t i = 0; i < n; ++i) o[i] = HalfToFloat(LoadLE<uint16_t>(p + 2 * i));
  } else if (dtype == "BF16") {
    for (size_t i = 0; i < n; ++i) {
      const uint32_t bits = static_cast<uint32_t>(LoadLE<uint16_t>(p + 2 * i)) << 16;
      o[i] = std::bit_cast<float>(bits);
    }
  } else if (dtype == "F64") {
    for (size_t i = 0; i < n; ++i) o[i] = static_cast<float>(LoadLE<double>(p + 8 * i));
  } else if (dtype == "U8") {
    for (size_t i = 0; i < n; ++i) o[i] = static_cast<float>(p[i]);
  } else if (dtype == "I8") {
    for (size_t i = 0; i < n; ++i) o[i] = static_cast<float>(static_cast<int8_t>(p[i]));
  } else if (dtype == "U16") {
    for (size_t i = 0; i < n; ++i) o[i] = static_cast<float>(LoadLE<uint16_t>(p + 2 * i));
  } else if (dtype == "I16") {
    for (size_t i = 0; i < n; ++i) o[i] = static_cast<float>(LoadLE<int16_t>(p + 2 * i));
  } else if (dtype == "I32") {
    for (size_t i = 0; i < n; ++i) o[i] = static_cast<float>(LoadLE<int32_t>(p + 4 * i));
  } else if (dtype == "U32") {
    for (size_t i = 0; i < n; ++i) o[i] = static_cast<float>(LoadLE<uint32_t>(p + 4 * i));
  } else if (dtype == "I64") {
    for (size_t i = 0; i < n; ++i) o[i] = static_cast<float>(LoadLE<int64_t>(p + 8 * i));
  } else {
    out->clear();
    return false;
  }
  return true;
}

struct Span {
  uint64_t begin, end;
  std::string name;
};

}  // namespace

float HalfToFloat(uint16_t h) {
  const uint32_t sign = static_cast<uint32_t>(h & 0x8000u) << 16;
  const uint32_t exp = (h >> 10) & 0x1Fu;
  const uint32_t mant = h & 0x3FFu;
  uint32_t bits;
  if (exp == 0) {
    if (mant == 0) {
      bits = sign;
    } else {  // subnormal: value = mant * 2^-24
      const float v = static_cast<float>(mant) * 5.9604644775390625e-8f;
      return sign ? -v : v;
    }
  } else if (exp == 31) {
    bits = sign | 0x7F800000u | (mant << 13);
  } else {
    bits = sign | ((exp + 112) << 23) | (mant << 13);
  }
  return std::bit_cast<float>(bits);
}

uint16_t FloatToHalf(float f) {
  const uint32_t x = std::bit_cast<uint32_t>(f);
  const uint16_t sign = static_cast<uint16_t>((x >> 16) & 0x8000u);
  const uint32_t absx = x & 0x7FFFFFFFu;
  if (absx >= 0x7F800000u) {  // inf or NaN
    return static_cast<uint16_t>(sign | 0x7C00u | (absx > 0x7F800000u ? 0x200u : 0u));
  }
  if (absx >= 0x477FF000u)
    return static_cast<uint16_t>(sign | 0x7C00u);  // rounds to >= 65520 -> inf
  if (absx < 0x38800000u) {  // below the smallest normal half (2^-14): subnormal or zero
    // value / 2^-24, rounded to nearest even.
    const float a = std::bit_cast<float>(absx);
    const float scaled = a * 16777216.0f;    // exact (power of two)
    const float r = std::nearbyint(scaled);  // default rounding mode: nearest even
    return static_cast<uint16_t>(sign | static_cast<uint16_t>(r));
  }
  // Normal: re-bias the exponent, round the 23-bit mantissa to 10 bits (nearest even).
  uint32_t v = absx - (112u << 23);
  const uint32_t lsb = (v >> 13) & 1u;
  v += 0xFFFu + lsb;
  return static_cast<uint16_t>(sign | (v >> 13));
}

namespace {

// The header JSON (duplicate keys refused: nlohmann would keep the last one silently; the
// parser callback sees every key of every object). Messages do not name the file.
Result<nlohmann::json> ParseHeaderJson(const char* begin, uint64_t length) {
  std::vector<std::set<std::string>> open_objects;
  std::string duplicate;
  const nlohmann::json::parser_callback_t on_event = [&](int, nlohmann::json::parse_event_t event,
                                                         nlohmann::json& parsed) {
    using E = nlohmann::json::parse_event_t;
    if (event == E::object_start) open_objects.emplace_back();
    if (event == E::object_end && !open_objects.empty()) open_objects.pop_back();
    if (event == E::key && !open_objects.empty() && duplicate.empty() &&
        !open_objects.back().insert(parsed.get<std::string>()).second)
      duplicate = parsed.get<std::string>();
    return true;
  };
  nlohmann::json header =
      nlohmann::json::parse(begin, begin + length, on_event, /*allow_exceptions=*/false);
  if (header.is_discarded()) return Status::Error("header is not valid JSON");
  if (!duplicate.empty()) return Status::Error("header JSON has the key '" + duplicate + "' twice");
  if (!header.is_object()) return Status::Error("header JSON is not an object");
  return header;
}

// One tensor entry of the header, checked against the data block, with its values as float.
Result<TensorData> ParseTensorEntry(const std::string& key, const nlohmann::json& v,
                                    const unsigned char* data, uint64_t data_size, Span* span) {
  auto fail = [&](const std::string& what) {
    return Status::Error("tensor '" + key + "': " + what);
  };
  if (!v.is_object()) return fail("entry is not an object");
  if (!v.contains("dtype") || !v["dtype"].is_string()) return fail("missing or non-string dtype");
  if (!v.contains("shape") || !v["shape"].is_array()) return fail("missing or non-array shape");
  if (!v.contains("data_offsets") || !v["data_offsets"].is_array() || v["data_offsets"].size() != 2)
    return fail("data_offsets must be an array of two integers");
  TensorData t;
  t.dtype = v["dtype"].get<std::string>();
  const int esize = ElementSize(t.dtype);
  if (esize == 0) return fail("unknown dtype '" + t.dtype + "'");
  uint64_t count = 1;
  for (const auto& d : v["shape"]) {
    if (!d.is_number_unsigned()) return fail("shape entries must be non-negative integers");
    const uint64_t dim = d.get<uint64_t>();
    if (dim != 0 && count > std::numeric_limits<uint64_t>::max() / 16 / dim)
      return fail("shape is too large");
    count *= dim;
    t.shape.push_back(static_cast<int64_t>(dim));
  }
  const auto& off = v["data_offsets"];
  if (!off[0].is_number_unsigned() || !off[1].is_number_unsigned())
    return fail("data_offsets must be non-negative integers");
  const uint64_t b = off[0].get<uint64_t>(), e = off[1].get<uint64_t>();
  if (b > e || e > data_size) {
    return fail("data_offsets [" + std::to_string(b) + ", " + std::to_string(e) +
                "] out of range of the data block (" + std::to_string(data_size) +
                " bytes; file truncated?)");
  }
  if (e - b != count * static_cast<uint64_t>(esize)) {
    return fail("byte size " + std::to_string(e - b) + " does not match shape x " + t.dtype +
                " size (" + std::to_string(count * esize) + ")");
  }
  ConvertToFloat(t.dtype, data + b, static_cast<size_t>(count), &t.values);
  *span = {b, e, key};
  return t;
}

// The tensors must not overlap and must index the whole data block (the format allows no holes
// and no bytes after the last tensor).
Status CheckCoverage(std::vector<Span> spans, uint64_t data_size) {
  std::sort(spans.begin(), spans.end(),
            [](const Span& a, const Span& b) { return a.begin < b.begin; });
  for (size_t i = 1; i < spans.size(); ++i) {
    if (spans[i].begin < spans[i - 1].end && spans[i].end > spans[i].begin) {
      return Status::Error("tensors '" + spans[i - 1].name + "' and '" + spans[i].name +
                           "' overlap in the data block");
    }
  }
  uint64_t covered = 0;
  for (const Span& sp : spans) {
    if (sp.begin > covered)
      return Status::Error("the data block has " + std::to_string(sp.begin - covered) +
                           " unindexed bytes before tensor '" + sp.name + "'");
    covered = std::max(covered, sp.end);
  }
  if (covered != data_size)
    return Status::Error(std::to_string(data_size - covered) +
                         " trailing bytes after the last tensor (the data block is " +
                         std::to_string(data_size) + " bytes, the tensors end at " +
                         std::to_string(covered) + ")");
  return Status::Ok();
}

}  // namespace

Result<SafeTensors> ParseSafeTensors(const std::vector<unsigned char>& bytes,
                                     const std::string& name) {
  auto fail = [&](const std::string& what) { return Status::Error(name + ": " + what); };
  if (bytes.size() < 8) {
    return fail("not a safetensors file: " + std::to_string(bytes.size()) +
                " bytes, shorter than the 8-byte header length");
  }
  const uint64_t header_len = LoadLE<uint64_t>(bytes.data());
  if (header_len > bytes.size() - 8) {
    return fail("truncated or corrupt: header length " + std::to_string(header_len) +
                " exceeds the file size " + std::to_string(bytes.size()));
  }
  auto header = ParseHeaderJson(reinterpret_cast<const char*>(bytes.data() + 8), header_len);
  if (!header.ok()) return fail(header.message());
  const unsigned char* data = bytes.data() + 8 + header_len;
  const uint64_t data_size = bytes.size() - 8 - header_len;
  SafeTensors st;
  std::vector<Span> spans;
  for (auto it = header->begin(); it != header->end(); ++it) {
    const std::string& key = it.key();
    const nlohmann::json& v = it.value();
    if (key == "__metadata__") {
      if (!v.is_object()) return fail("__metadata__ is not an object");
      for (auto m = v.begin(); m != v.end(); ++m) {
        if (!m.value().is_string())
          return fail("__metadata__ value of '" + m.key() + "' is not a string");
        st.metadata[m.key()] = m.value().get<std::string>();
      }
      continue;
    }
    Span span;
    auto t = ParseTensorEntry(key, v, data, data_size, &span);
    if (!t.ok()) return fail(t.message());
    spans.push_back(span);
    st.tensors.emplace(key, std::move(*t));
  }
  if (Status s = CheckCoverage(std::move(spans), data_size); !s.ok()) return fail(s.message());
  return st;
}

Result<SafeTensors> ReadSafeTensors(const std::string& path) {
  std::vector<unsigned char> bytes;
  DLF_RETURN_IF_ERROR(ReadFileBytes(path, &bytes));
  return ParseSafeTensors(bytes, path);
}

Status WriteSafeTensors(const std::string& path, const SafeTensors& st, bool fp16) {
  nlohmann::json header = nlohmann::json::object();
  if (!st.metadata.empty()) {
    nlohmann::json meta = nlohmann::json::object();
    for (const auto& [k, v] : st.metadata) meta[k] = v;
    header["__metadata__"] = meta;
  }
  const int esize = fp16 ? 2 : 4;
  uint64_t offset = 0;
  for (const auto& [name, t] : st.tensors) {
    if (name == "__metadata__")
      return Status::Error(path + ": '__metadata__' cannot be a tensor name");
    for (int64_t d : t.shape)
      if (d < 0) return Status::Error(path + ": tensor '" + name + "' has a negative dimension");
    if (static_cast<int64_t>(t.values.size()) != t.NumElements()) {
      return Status::Error(path + ": tensor '" + name + "' has " + std::to_string(t.values.size()) +
                           " values but its shape holds " + std::to_string(t.NumElements()));
    }
    const uint64_t n = t.values.size() * static_cast<uint64_t>(esize);
    header[name] = {{"dtype", fp16 ? "F16" : "F32"},
                    {"shape", t.shape},
                    {"data_offsets", {offset, offset + n}}};
    offset += n;
  }
  std::string h = header.dump();
  while ((h.size() % 8) != 0) h.push_back(' ');  // the format allows trailing spaces
  std::vector<unsigned char> out(8 + h.size() + offset);
  const uint64_t hl = h.size();
  std::memcpy(out.data(), &hl, 8);
  std::memcpy(out.data() + 8, h.data(), h.size());
  unsigned char* p = out.data() + 8 + h.size();
  for (const auto& [name, t] : st.tensors) {
    if (fp16) {
      for (float f : t.values) {
        const uint16_t hv = FloatToHalf(f);
        std::memcpy(p, &hv, 2);
        p += 2;
      }
    } else if (!t.values.empty()) {  // memcpy from an empty vector's null data() is UB (UBSan)
      std::memcpy(p, t.values.data(), t.values.size() * 4);
      p += t.values.size() * 4;
    }
  }
  return WriteFileAtomically(path, out);
}

}  // namespace dlf::network
