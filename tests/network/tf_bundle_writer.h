// Test-only writer of TensorFlow tensor bundles (.index LevelDB table + one data shard), used
// to build checkpoints with known content for tf_bundle_test and tf_convert_test. It writes
// the format as described in dlf/network/tf_bundle.h, independently of the reader's code
// except for the CRC32C / Snappy helpers (which tf_bundle_test checks on published vectors).
#pragma once

#include <dlf/network/tf_bundle.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

namespace dlf::testing {

struct FakeTensor {
  std::string name;
  int dtype = 1;  // DT_FLOAT
  std::vector<int64_t> shape;
  std::string bytes;  // raw little-endian contents
};

inline FakeTensor FloatTensor(const std::string& name, const std::vector<int64_t>& shape,
                              const std::vector<float>& values) {
  FakeTensor t;
  t.name = name;
  t.shape = shape;
  t.bytes.assign(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(float));
  return t;
}

struct BundleWriterOptions {
  bool snappy = false;         // compress every block with Snappy
  int entries_per_block = 16;  // data-block size in entries
  int restart_interval = 4;    // prefix-compression restart interval
  int num_shards = 1;          // tensor i (in name order) goes to shard i % num_shards
};

namespace bundle_writer_detail {

inline void PutVarint(std::string* s, uint64_t v) {
  while (v >= 0x80) {
    s->push_back(static_cast<char>((v & 0x7f) | 0x80));
    v >>= 7;
  }
  s->push_back(static_cast<char>(v));
}
inline void PutFixed32(std::string* s, uint32_t v) {
  for (int i = 0; i < 4; ++i) s->push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}
inline void PutTag(std::string* s, int field, int wt) {
  PutVarint(s, uint64_t(field) << 3 | uint64_t(wt));
}
inline void PutBytesField(std::string* s, int field, const std::string& b) {
  PutTag(s, field, 2);
  PutVarint(s, b.size());
  s->append(b);
}

inline std::string EntryProto(const FakeTensor& t, int shard, int64_t offset) {
  std::string shape;
  for (int64_t d : t.shape) {
    std::string dim;
    PutTag(&dim, 1, 0);
    PutVarint(&dim, static_cast<uint64_t>(d));
    PutBytesField(&shape, 2, dim);
  }
  std::string e;
  PutTag(&e, 1, 0);
  PutVarint(&e, static_cast<uint64_t>(t.dtype));
  PutBytesField(&e, 2, shape);
  if (shard != 0) {
    PutTag(&e, 3, 0);
    PutVarint(&e, static_cast<uint64_t>(shard));
  }
  if (offset != 0) {
    PutTag(&e, 4, 0);
    PutVarint(&e, static_cast<uint64_t>(offset));
  }
  PutTag(&e, 5, 0);
  PutVarint(&e, t.bytes.size());
  PutTag(&e, 6, 5);
  PutFixed32(
      &e, network::tfformat::MaskCrc32c(network::tfformat::Crc32c(t.bytes.data(), t.bytes.size())));
  return e;
}

// One block: prefix-compressed entries + restart array.
inline std::string BuildBlock(const std::vector<std::pair<std::string, std::string>>& kv,
                              int restart_interval) {
  std::string out;
  std::vector<uint32_t> restarts;
  std::string prev;
  for (size_t i = 0; i < kv.size(); ++i) {
    size_t shared = 0;
    if (i % restart_interval == 0) {
      restarts.push_back(static_cast<uint32_t>(out.size()));
    } else {
      while (shared < prev.size() && shared < kv[i].first.size() &&
             prev[shared] == kv[i].first[shared])
        ++shared;
    }
    PutVarint(&out, shared);
    PutVarint(&out, kv[i].first.size() - shared);
    PutVarint(&out, kv[i].second.size());
    out.append(kv[i].first, shared, std::string::npos);
    out.append(kv[i].second);
    prev = kv[i].first;
  }
  if (restarts.empty()) restarts.push_back(0);
  for (uint32_t r : restarts) PutFixed32(&out, r);
  PutFixed32(&out, static_cast<uint32_t>(restarts.size()));
  return out;
}

// Appends block + trailer to `file`, returns the encoded handle.
inline std::string AppendBlock(std::string* file, const std::string& contents, bool snappy) {
  const std::string stored = snappy ? network::tfformat::SnappyCompress(contents) : contents;
  const char type = snappy ? 1 : 0;
  std::string handle;
  PutVarint(&handle, file->size());
  PutVarint(&handle, stored.size());
  file->append(stored);
  uint32_t crc = network::tfformat::Crc32c(stored.data(), stored.size());
  crc = network::tfformat::Crc32cExtend(crc, &type, 1);
  file->push_back(type);
  PutFixed32(file, network::tfformat::MaskCrc32c(crc));
  return handle;
}

}  // namespace bundle_writer_detail

/// Writes prefix.index and prefix.data-NNNNN-of-MMMMM. Returns false on an I/O error.
inline bool WriteTestBundle(const std::string& prefix, std::vector<FakeTensor> tensors,
                            const BundleWriterOptions& opt = {}) {
  using namespace bundle_writer_detail;
  std::sort(tensors.begin(), tensors.end(),
            [](const FakeTensor& a, const FakeTensor& b) { return a.name < b.name; });
  std::vector<std::string> data(static_cast<size_t>(opt.num_shards));
  std::vector<std::pair<std::string, std::string>> kv;
  std::string header;
  PutTag(&header, 1, 0);
  PutVarint(&header, static_cast<uint64_t>(opt.num_shards));
  std::string version;
  PutTag(&version, 1, 0);
  PutVarint(&version, 1);  // producer
  PutBytesField(&header, 3, version);
  kv.emplace_back("", header);
  for (size_t i = 0; i < tensors.size(); ++i) {
    std::string& shard = data[i % data.size()];
    kv.emplace_back(tensors[i].name, EntryProto(tensors[i], static_cast<int>(i % data.size()),
                                                static_cast<int64_t>(shard.size())));
    shard.append(tensors[i].bytes);
  }
  std::string file;
  std::vector<std::pair<std::string, std::string>> index;
  for (size_t b = 0; b < kv.size(); b += opt.entries_per_block) {
    std::vector<std::pair<std::string, std::string>> part(
        kv.begin() + b, kv.begin() + std::min(kv.size(), b + opt.entries_per_block));
    index.emplace_back(part.back().first,
                       AppendBlock(&file, BuildBlock(part, opt.restart_interval), opt.snappy));
  }
  const std::string meta_handle = AppendBlock(&file, BuildBlock({}, 1), opt.snappy);
  const std::string index_handle = AppendBlock(&file, BuildBlock(index, 1), opt.snappy);
  std::string footer = meta_handle + index_handle;
  footer.resize(40, '\0');
  PutFixed32(&footer, static_cast<uint32_t>(network::tfformat::kTableMagic & 0xffffffffu));
  PutFixed32(&footer, static_cast<uint32_t>(network::tfformat::kTableMagic >> 32));
  file.append(footer);
  std::ofstream idx(prefix + ".index", std::ios::binary);
  idx.write(file.data(), static_cast<std::streamsize>(file.size()));
  bool ok = static_cast<bool>(idx);
  for (size_t s = 0; s < data.size(); ++s) {
    char suffix[64];
    std::snprintf(suffix, sizeof(suffix), ".data-%05d-of-%05d", static_cast<int>(s),
                  opt.num_shards);
    std::ofstream dat(prefix + suffix, std::ios::binary);
    dat.write(data[s].data(), static_cast<std::streamsize>(data[s].size()));
    ok = ok && static_cast<bool>(dat);
  }
  return ok;
}

}  // namespace dlf::testing
