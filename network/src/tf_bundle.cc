// TensorFlow tensor-bundle reader: BundleHeaderProto / BundleEntryProto decoding and shard
// access. See tf_bundle.h for the format and the design choices.
#include <dlf/network/tf_bundle.h>

#include <dlf/core/file_util.h>

#include <bit>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>

namespace dlf::network {
namespace {

static_assert(std::endian::native == std::endian::little,
              "the bundle reader assumes a little-endian host");

// A bounds-checked protobuf wire-format cursor over one message's bytes.
class WireReader {
 public:
  WireReader(const std::string& bytes) : d_(bytes.data()), n_(bytes.size()) {}  // NOLINT
  bool done() const { return pos_ >= n_; }

  bool Varint(uint64_t* v) {
    uint64_t r = 0;
    for (int shift = 0; shift <= 63; shift += 7) {
      if (pos_ >= n_) return false;
      const auto b = static_cast<unsigned char>(d_[pos_++]);
      r |= uint64_t(b & 0x7f) << shift;
      if (!(b & 0x80)) {
        *v = r;
        return true;
      }
    }
    return false;
  }
  bool Fixed32(uint32_t* v) {
    if (n_ - pos_ < 4) return false;
    std::memcpy(v, d_ + pos_, 4);
    pos_ += 4;
    return true;
  }
  bool Bytes(std::string* s) {
    uint64_t len = 0;
    if (!Varint(&len) || len > n_ - pos_) return false;
    s->assign(d_ + pos_, len);
    pos_ += len;
    return true;
  }
  // Skips a field of wire type `wt` (0 varint, 1 fixed64, 2 length-delimited, 5 fixed32).
  bool Skip(int wt) {
    uint64_t v = 0;
    uint32_t f = 0;
    std::string s;
    switch (wt) {
      case 0:
        return Varint(&v);
      case 1:
        if (n_ - pos_ < 8) return false;
        pos_ += 8;
        return true;
      case 2:
        return Bytes(&s);
      case 5:
        return Fixed32(&f);
      default:
        return false;  // groups (3, 4) and invalid types do not occur in these messages
    }
  }
  // Reads a tag; false at a malformed tag.
  bool Tag(int* field, int* wt) {
    uint64_t t = 0;
    if (!Varint(&t) || (t >> 3) == 0 || (t >> 3) > 0x1fffffff) return false;
    *field = static_cast<int>(t >> 3);
    *wt = static_cast<int>(t & 7);
    return true;
  }

 private:
  const char* d_;
  size_t n_;
  size_t pos_ = 0;
};

struct Header {
  int64_t num_shards = 0;
  int64_t endianness = 0;
  int64_t producer = 0;
};

// Decodes a message of (field -> handler) shape; `on_field` returns false for a wire error.
template <typename F>
bool DecodeMessage(const std::string& bytes, F on_field) {
  WireReader r(bytes);
  while (!r.done()) {
    int field = 0, wt = 0;
    if (!r.Tag(&field, &wt)) return false;
    if (!on_field(r, field, wt)) return false;
  }
  return true;
}

bool DecodeHeader(const std::string& bytes, Header* h) {
  return DecodeMessage(bytes, [&](WireReader& r, int field, int wt) {
    uint64_t v = 0;
    if (field == 1 && wt == 0) {
      if (!r.Varint(&v)) return false;
      h->num_shards = static_cast<int64_t>(v);
      return true;
    }
    if (field == 2 && wt == 0) {
      if (!r.Varint(&v)) return false;
      h->endianness = static_cast<int64_t>(v);
      return true;
    }
    if (field == 3 && wt == 2) {
      std::string version;
      if (!r.Bytes(&version)) return false;
      return DecodeMessage(version, [&](WireReader& vr, int vf, int vwt) {
        uint64_t x = 0;
        if (vf == 1 && vwt == 0) {
          if (!vr.Varint(&x)) return false;
          h->producer = static_cast<int64_t>(x);
          return true;
        }
        return vr.Skip(vwt);
      });
    }
    return r.Skip(wt);
  });
}

// Returns an empty string on success, else what is wrong.
std::string DecodeEntry(const std::string& bytes, TfTensorInfo* e) {
  std::string problem;
  const bool ok = DecodeMessage(bytes, [&](WireReader& r, int field, int wt) {
    uint64_t v = 0;
    switch (field) {
      case 1:
      case 3:
      case 4:
      case 5:
        if (wt != 0) break;
        if (!r.Varint(&v)) return false;
        if (field == 1) e->dtype = static_cast<int>(v);
        if (field == 3) e->shard_id = static_cast<int>(static_cast<int32_t>(v));
        if (field == 4) e->offset = static_cast<int64_t>(v);
        if (field == 5) e->size = static_cast<int64_t>(v);
        return true;
      case 6:
        if (wt != 5) break;
        return r.Fixed32(&e->masked_crc32c);
      case 7:
        if (wt != 2) break;
        ++e->num_slices;
        return r.Skip(wt);
      case 2: {
        if (wt != 2) break;
        std::string shape;
        if (!r.Bytes(&shape)) return false;
        return DecodeMessage(shape, [&](WireReader& sr, int sf, int swt) {
          uint64_t x = 0;
          if (sf == 2 && swt == 2) {
            std::string dim;
            if (!sr.Bytes(&dim)) return false;
            int64_t size = 0;
            const bool dim_ok = DecodeMessage(dim, [&](WireReader& dr, int df, int dwt) {
              uint64_t y = 0;
              if (df == 1 && dwt == 0) {
                if (!dr.Varint(&y)) return false;
                size = static_cast<int64_t>(y);
                return true;
              }
              return dr.Skip(dwt);
            });
            if (!dim_ok) return false;
            e->shape.push_back(size);
            return true;
          }
          if (sf == 3 && swt == 0) {
            if (!sr.Varint(&x)) return false;
            e->unknown_rank = x != 0;
            return true;
          }
          return sr.Skip(swt);
        });
      }
      default:
        return r.Skip(wt);
    }
    problem = "field " + std::to_string(field) + " has wire type " + std::to_string(wt);
    return false;
  });
  if (!ok) return problem.empty() ? "malformed protobuf" : problem;
  if (e->unknown_rank) return "shape has unknown rank";
  int64_t elements = 1;
  for (int64_t d : e->shape) {
    if (d < 0) return "negative dimension " + std::to_string(d);
    if (d > 0 && elements > (int64_t(1) << 60) / d) return "shape has too many elements";
    elements *= d;
  }
  if (e->offset < 0 || e->size < 0) return "negative offset or size";
  return "";
}

// The CRC32C TensorFlow stores for a tensor's bytes. For numeric dtypes it covers the raw
// bytes. A DT_STRING tensor is stored as the varint64 length of every element, then a fixed32
// masked CRC32C of the lengths, then the string bytes; its CRC covers each length as a 4-byte
// little-endian integer (8 bytes for lengths >= 2^32), then the fixed32, then the bytes.
// Returns false (with `problem`) when a string tensor's layout does not parse.
bool TensorCrc(const TfTensorInfo& e, const std::vector<unsigned char>& b, uint32_t* crc,
               std::string* problem) {
  if (e.dtype != static_cast<int>(TfDataType::kString)) {
    *crc = tfformat::Crc32c(b.data(), b.size());
    return true;
  }
  size_t pos = 0;
  uint32_t c = 0;
  uint64_t total = 0;
  for (int64_t i = 0; i < e.NumElements(); ++i) {
    uint64_t len = 0;
    bool ok = false;
    for (int shift = 0; shift <= 63 && pos < b.size(); shift += 7) {
      const unsigned char byte = b[pos++];
      len |= uint64_t(byte & 0x7f) << shift;
      if (!(byte & 0x80)) {
        ok = true;
        break;
      }
    }
    if (!ok) {
      *problem = "string lengths do not decode";
      return false;
    }
    if (len <= 0xffffffffull) {
      const uint32_t l32 = static_cast<uint32_t>(len);
      c = tfformat::Crc32cExtend(c, &l32, 4);
    } else {
      c = tfformat::Crc32cExtend(c, &len, 8);
    }
    total += len;
  }
  if (b.size() - pos < 4 || b.size() - pos - 4 != total) {
    *problem = "string lengths do not add up to the stored size";
    return false;
  }
  c = tfformat::Crc32cExtend(c, b.data() + pos, b.size() - pos);
  *crc = c;
  return true;
}

}  // namespace

std::string TfDataTypeName(int dtype) {
  static const char* const kNames[] = {
      "DT_INVALID",    "DT_FLOAT",  "DT_DOUBLE",    "DT_INT32",   "DT_UINT8",   "DT_INT16",
      "DT_INT8",       "DT_STRING", "DT_COMPLEX64", "DT_INT64",   "DT_BOOL",    "DT_QINT8",
      "DT_QUINT8",     "DT_QINT32", "DT_BFLOAT16",  "DT_QINT16",  "DT_QUINT16", "DT_UINT16",
      "DT_COMPLEX128", "DT_HALF",   "DT_RESOURCE",  "DT_VARIANT", "DT_UINT32",  "DT_UINT64"};
  if (dtype >= 0 && dtype < int(sizeof(kNames) / sizeof(kNames[0]))) return kNames[dtype];
  return "DT_" + std::to_string(dtype);
}

int64_t TfTensorInfo::NumElements() const {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  return n;
}

std::string TfBundle::ShardPath(int shard_id) const {
  char buf[64];
  std::snprintf(buf, sizeof(buf), ".data-%05d-of-%05d", shard_id, num_shards_);
  return prefix_ + buf;
}

Result<TfBundle> TfBundle::Open(const std::string& prefix) {
  const std::string index_path = prefix + ".index";
  std::vector<unsigned char> bytes;
  DLF_RETURN_IF_ERROR(ReadFileBytes(index_path, &bytes));
  TfBundle b;
  b.prefix_ = prefix;
  DLF_ASSIGN_OR_RETURN(auto entries, tfformat::ParseTable(bytes, index_path, &b.stats_));
  if (entries.empty() || !entries.front().first.empty()) {
    return Status::Error(index_path +
                         ": no bundle header (the entry with the empty key is missing)");
  }
  Header h;
  if (!DecodeHeader(entries.front().second, &h)) {
    return Status::Error(index_path + ": the bundle header (BundleHeaderProto) does not decode");
  }
  if (h.endianness != 0) {
    return Status::Error(index_path +
                         ": the bundle is big-endian; only little-endian bundles are supported");
  }
  if (h.num_shards < 1 || h.num_shards > 99999) {
    return Status::Error(index_path + ": invalid shard count " + std::to_string(h.num_shards));
  }
  b.num_shards_ = static_cast<int>(h.num_shards);
  b.producer_ = static_cast<int>(h.producer);

  std::vector<uint64_t> shard_sizes(b.num_shards_);
  for (int s = 0; s < b.num_shards_; ++s) {
    const std::string path = b.ShardPath(s);
    std::error_code ec;
    const auto sz = std::filesystem::file_size(path, ec);
    if (ec)
      return Status::Error(path + ": data shard missing or unreadable (" + ec.message() + ")");
    shard_sizes[s] = sz;
  }

  for (size_t i = 1; i < entries.size(); ++i) {
    TfTensorInfo e;
    e.name = entries[i].first;
    const std::string problem = DecodeEntry(entries[i].second, &e);
    if (!problem.empty()) {
      return Status::Error(index_path + ": entry for tensor '" + e.name +
                           "' (BundleEntryProto) is invalid: " + problem);
    }
    if (e.shard_id < 0 || e.shard_id >= b.num_shards_) {
      return Status::Error(index_path + ": tensor '" + e.name + "' names shard " +
                           std::to_string(e.shard_id) + " of " + std::to_string(b.num_shards_));
    }
    const uint64_t end = uint64_t(e.offset) + uint64_t(e.size);
    if (e.num_slices == 0 && end > shard_sizes[e.shard_id]) {
      return Status::Error(
          b.ShardPath(e.shard_id) + ": tensor '" + e.name + "' (bytes " + std::to_string(e.offset) +
          ".." + std::to_string(end) + ") lies beyond the end of the shard (" +
          std::to_string(shard_sizes[e.shard_id]) + " bytes); truncated data file");
    }
    b.by_name_[e.name] = b.tensors_.size();
    b.tensors_.push_back(std::move(e));
  }
  return b;
}

const TfTensorInfo* TfBundle::Find(const std::string& name) const {
  auto it = by_name_.find(name);
  return it == by_name_.end() ? nullptr : &tensors_[it->second];
}

Result<std::vector<unsigned char>> TfBundle::ReadRaw(const std::string& name) const {
  const TfTensorInfo* e = Find(name);
  if (!e) return Status::Error(prefix_ + ".index: no tensor named '" + name + "'");
  if (e->num_slices > 0) {
    return Status::Error(prefix_ + ".index: tensor '" + name +
                         "' is partitioned into slices, which is not supported");
  }
  const std::string path = ShardPath(e->shard_id);
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::Error(path + ": cannot open data shard");
  std::vector<unsigned char> buf(static_cast<size_t>(e->size));
  in.seekg(e->offset);
  if (e->size > 0) in.read(reinterpret_cast<char*>(buf.data()), e->size);
  if (!in || in.gcount() != e->size) {
    return Status::Error(path + ": short read of tensor '" + name + "' (" +
                         std::to_string(e->size) + " bytes at offset " + std::to_string(e->offset) +
                         ")");
  }
  uint32_t actual = 0;
  std::string problem;
  if (!TensorCrc(*e, buf, &actual, &problem)) {
    return Status::Error(path + ": tensor '" + name + "' is corrupt: " + problem);
  }
  const uint32_t stored = tfformat::UnmaskCrc32c(e->masked_crc32c);
  if (actual != stored) {
    char msg[96];
    std::snprintf(msg, sizeof(msg), "stored CRC32C 0x%08x, computed 0x%08x", stored, actual);
    return Status::Error(path + ": CRC mismatch in the bytes of tensor '" + name + "' (" + msg +
                         "); the data file is corrupt");
  }
  return buf;
}

Result<std::vector<float>> TfBundle::ReadFloat(const std::string& name) const {
  const TfTensorInfo* e = Find(name);
  if (!e) return Status::Error(prefix_ + ".index: no tensor named '" + name + "'");
  if (e->dtype != static_cast<int>(TfDataType::kFloat)) {
    return Status::Error(prefix_ + ".index: tensor '" + name + "' has dtype " +
                         TfDataTypeName(e->dtype) + "; reading it is unsupported (only DT_FLOAT)");
  }
  const int64_t count = e->NumElements();
  if (count < 0 || count > std::numeric_limits<int64_t>::max() / 4 || e->size != 4 * count) {
    return Status::Error(prefix_ + ".index: tensor '" + name + "' holds " +
                         std::to_string(e->size) + " bytes, but its shape needs " +
                         std::to_string(4 * count));
  }
  DLF_ASSIGN_OR_RETURN(auto raw, ReadRaw(name));
  std::vector<float> out(static_cast<size_t>(count));
  if (count > 0) std::memcpy(out.data(), raw.data(), raw.size());
  return out;
}

}  // namespace dlf::network
