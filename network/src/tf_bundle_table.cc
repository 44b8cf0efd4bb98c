// LevelDB-format table reading for TensorFlow .index files, CRC32C and Snappy helpers.
// See tf_bundle.h for the layout and the design choices.
#include <dlf/network/tf_bundle.h>

#include <snappy.h>

#include <array>
#include <cstdio>
#include <cstring>
#include <string_view>

namespace dlf::network::tfformat {
namespace {

// Tables for the reflected Castagnoli polynomial, "slicing by 8": t[0] is the classic
// byte-at-a-time table, t[j][i] the CRC of byte i followed by j zero bytes, so that eight
// input bytes are folded per step with eight independent look-ups.
using CrcTables = std::array<std::array<uint32_t, 256>, 8>;
CrcTables MakeCrcTables() {
  CrcTables t{};
  for (uint32_t i = 0; i < 256; ++i) {
    uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1u) ? (c >> 1) ^ 0x82F63B78u : (c >> 1);
    t[0][i] = c;
  }
  for (uint32_t i = 0; i < 256; ++i)
    for (int j = 1; j < 8; ++j) t[j][i] = (t[j - 1][i] >> 8) ^ t[0][t[j - 1][i] & 0xffu];
  return t;
}

uint32_t LoadLe32(const unsigned char* p) {
  return uint32_t(p[0]) | (uint32_t(p[1]) << 8) | (uint32_t(p[2]) << 16) | (uint32_t(p[3]) << 24);
}

// Bounds-checked varint decoding over [*pos, end). Returns false on overrun or overlong.
bool GetVarint64(const unsigned char* data, size_t end, size_t* pos, uint64_t* value) {
  uint64_t result = 0;
  for (int shift = 0; shift <= 63; shift += 7) {
    if (*pos >= end) return false;
    const unsigned char byte = data[(*pos)++];
    result |= uint64_t(byte & 0x7f) << shift;
    if ((byte & 0x80) == 0) {
      *value = result;
      return true;
    }
  }
  return false;
}

bool GetVarint32(const unsigned char* data, size_t end, size_t* pos, uint32_t* value) {
  uint64_t v = 0;
  if (!GetVarint64(data, end, pos, &v) || v > 0xffffffffull) return false;
  *value = static_cast<uint32_t>(v);
  return true;
}

struct BlockHandle {
  uint64_t offset = 0;
  uint64_t size = 0;
};

std::string HandleText(const BlockHandle& h) {
  return "offset " + std::to_string(h.offset) + ", size " + std::to_string(h.size);
}

// Reads the block at `h` (contents + trailer), verifies the trailer CRC and returns the
// uncompressed contents. `limit` is where block data may end (start of the footer).
Result<std::string> ReadBlock(const std::vector<unsigned char>& bytes, const BlockHandle& h,
                              size_t limit, const std::string& file, const std::string& what,
                              TfIndexStats* stats) {
  if (h.offset > limit || h.size > limit || h.offset + h.size + kBlockTrailerSize > limit) {
    return Status::Error(file + ": " + what + " block (" + HandleText(h) +
                         ") extends beyond the table data (" + std::to_string(limit) +
                         " bytes before the footer); the file is truncated or corrupt");
  }
  const unsigned char* block = bytes.data() + h.offset;
  const unsigned char type = block[h.size];
  const uint32_t stored = UnmaskCrc32c(LoadLe32(block + h.size + 1));
  const uint32_t actual = Crc32cExtend(Crc32cExtend(0, block, h.size), &type, 1);
  if (stored != actual) {
    char buf[96];
    std::snprintf(buf, sizeof(buf), "stored CRC32C 0x%08x, computed 0x%08x", stored, actual);
    return Status::Error(file + ": CRC mismatch in " + what + " block (" + HandleText(h) +
                         "): " + buf);
  }
  if (type == 0) {
    if (stats) ++stats->num_uncompressed_blocks;
    return std::string(reinterpret_cast<const char*>(block), h.size);
  }
  if (type == 1) {
    std::string out;
    if (!SnappyUncompress(reinterpret_cast<const char*>(block), h.size, &out)) {
      return Status::Error(file + ": " + what + " block (" + HandleText(h) +
                           ") is marked Snappy-compressed but does not decompress");
    }
    if (stats) ++stats->num_snappy_blocks;
    return out;
  }
  return Status::Error(file + ": " + what + " block (" + HandleText(h) +
                       ") has unknown compression type " + std::to_string(int(type)) +
                       " (expected 0 = none or 1 = Snappy)");
}

// Decodes the entries of one block's contents, appending them to `out`.
Status ParseBlock(const std::string& contents, const std::string& file, const std::string& what,
                  std::vector<std::pair<std::string, std::string>>* out) {
  const auto* d = reinterpret_cast<const unsigned char*>(contents.data());
  const size_t n = contents.size();
  const std::string where = file + ": " + what + " block: ";
  if (n < 4) return Status::Error(where + "only " + std::to_string(n) + " bytes, no restart count");
  const uint32_t num_restarts = LoadLe32(d + n - 4);
  if (num_restarts == 0 || uint64_t(num_restarts) * 4 > n - 4) {
    return Status::Error(where + "invalid restart count " + std::to_string(num_restarts) +
                         " for a block of " + std::to_string(n) + " bytes");
  }
  const size_t entries_end = n - 4 - size_t(num_restarts) * 4;
  std::vector<uint32_t> restarts(num_restarts);
  for (uint32_t i = 0; i < num_restarts; ++i) restarts[i] = LoadLe32(d + entries_end + 4 * i);

  std::string key;
  size_t pos = 0;
  size_t next_restart = 0;
  while (pos < entries_end) {
    const size_t entry_start = pos;
    uint32_t shared = 0, non_shared = 0, value_len = 0;
    if (!GetVarint32(d, entries_end, &pos, &shared) ||
        !GetVarint32(d, entries_end, &pos, &non_shared) ||
        !GetVarint32(d, entries_end, &pos, &value_len)) {
      return Status::Error(where + "bad entry header at byte " + std::to_string(entry_start));
    }
    if (shared > key.size()) {
      return Status::Error(where + "entry at byte " + std::to_string(entry_start) + " shares " +
                           std::to_string(shared) + " key bytes but the previous key has only " +
                           std::to_string(key.size()));
    }
    if (uint64_t(non_shared) + value_len > entries_end - pos) {
      return Status::Error(where + "entry at byte " + std::to_string(entry_start) +
                           " runs past the end of the block");
    }
    const bool is_restart = next_restart < restarts.size() && restarts[next_restart] == entry_start;
    if (is_restart) {
      if (shared != 0) {
        return Status::Error(where + "restart point at byte " + std::to_string(entry_start) +
                             " has a prefix-compressed key (shared = " + std::to_string(shared) +
                             ")");
      }
      ++next_restart;
    } else if (next_restart < restarts.size() && restarts[next_restart] < entry_start) {
      return Status::Error(where + "restart offset " + std::to_string(restarts[next_restart]) +
                           " does not point at an entry");
    }
    std::string new_key = key.substr(0, shared);
    new_key.append(reinterpret_cast<const char*>(d + pos), non_shared);
    pos += non_shared;
    if (!out->empty() && !(out->back().first < new_key)) {
      return Status::Error(where + "keys out of order: '" + new_key + "' after '" +
                           out->back().first + "'");
    }
    out->emplace_back(new_key, std::string(reinterpret_cast<const char*>(d + pos), value_len));
    pos += value_len;
    key = std::move(new_key);
  }
  if (next_restart != restarts.size()) {
    return Status::Error(where + "restart offset " + std::to_string(restarts[next_restart]) +
                         " does not point at an entry");
  }
  return Status::Ok();
}

Result<BlockHandle> DecodeHandle(const unsigned char* data, size_t end, size_t* pos,
                                 const std::string& file, const std::string& what) {
  BlockHandle h;
  if (!GetVarint64(data, end, pos, &h.offset) || !GetVarint64(data, end, pos, &h.size)) {
    return Status::Error(file + ": cannot decode the " + what + " block handle");
  }
  return h;
}

}  // namespace

uint32_t Crc32cExtend(uint32_t crc, const void* data, size_t n) {
  static const CrcTables t = MakeCrcTables();
  const auto* p = static_cast<const unsigned char*>(data);
  uint32_t c = ~crc;
  for (; n >= 8; n -= 8, p += 8) {
    const uint32_t lo = LoadLe32(p) ^ c;
    const uint32_t hi = LoadLe32(p + 4);
    c = t[7][lo & 0xff] ^ t[6][(lo >> 8) & 0xff] ^ t[5][(lo >> 16) & 0xff] ^ t[4][lo >> 24] ^
        t[3][hi & 0xff] ^ t[2][(hi >> 8) & 0xff] ^ t[1][(hi >> 16) & 0xff] ^ t[0][hi >> 24];
  }
  for (; n > 0; --n, ++p) c = t[0][(c ^ *p) & 0xffu] ^ (c >> 8);
  return ~c;
}

uint32_t MaskCrc32c(uint32_t crc) { return ((crc >> 15) | (crc << 17)) + 0xa282ead8u; }

uint32_t UnmaskCrc32c(uint32_t masked) {
  const uint32_t rot = masked - 0xa282ead8u;
  return (rot >> 17) | (rot << 15);
}

std::string SnappyCompress(const std::string& raw) {
  std::string out;
  snappy::Compress(raw.data(), raw.size(), &out);
  return out;
}

bool SnappyUncompress(const char* data, size_t n, std::string* out) {
  size_t len = 0;
  if (!snappy::GetUncompressedLength(data, n, &len)) return false;
  if (len > (size_t(1) << 30)) return false;  // a table block is never this large
  return snappy::Uncompress(data, n, out);
}

Result<std::vector<std::pair<std::string, std::string>>> ParseTable(
    const std::vector<unsigned char>& bytes, const std::string& file, TfIndexStats* stats) {
  TfIndexStats local;
  if (!stats) stats = &local;
  *stats = TfIndexStats();
  const size_t n = bytes.size();
  if (n < kFooterSize) {
    return Status::Error(file + ": truncated table: " + std::to_string(n) +
                         " bytes, shorter than the 48-byte footer");
  }
  const unsigned char* footer = bytes.data() + n - kFooterSize;
  const uint64_t magic = uint64_t(LoadLe32(footer + 40)) | (uint64_t(LoadLe32(footer + 44)) << 32);
  if (magic != kTableMagic) {
    char buf[64];
    std::snprintf(buf, sizeof(buf), "0x%016llx", static_cast<unsigned long long>(magic));
    return Status::Error(file + ": not a TensorFlow index table or truncated: footer magic is " +
                         buf + ", expected 0xdb4775248b80fb57");
  }
  size_t pos = 0;
  DLF_ASSIGN_OR_RETURN(auto meta, DecodeHandle(footer, 40, &pos, file, "metaindex"));
  DLF_ASSIGN_OR_RETURN(auto index, DecodeHandle(footer, 40, &pos, file, "index"));
  const size_t limit = n - kFooterSize;

  // The metaindex block is not used by bundles, but its CRC is still checked.
  DLF_RETURN_IF_ERROR(ReadBlock(bytes, meta, limit, file, "metaindex", stats).status());

  DLF_ASSIGN_OR_RETURN(auto index_contents, ReadBlock(bytes, index, limit, file, "index", stats));
  std::vector<std::pair<std::string, std::string>> index_entries;
  DLF_RETURN_IF_ERROR(ParseBlock(index_contents, file, "index", &index_entries));

  std::vector<std::pair<std::string, std::string>> entries;
  for (size_t b = 0; b < index_entries.size(); ++b) {
    const std::string& v = index_entries[b].second;
    size_t p = 0;
    const auto* vd = reinterpret_cast<const unsigned char*>(v.data());
    const std::string what = "data block #" + std::to_string(b);
    DLF_ASSIGN_OR_RETURN(auto h, DecodeHandle(vd, v.size(), &p, file, what));
    DLF_ASSIGN_OR_RETURN(auto contents, ReadBlock(bytes, h, limit, file, what, stats));
    const size_t before = entries.size();
    DLF_RETURN_IF_ERROR(ParseBlock(contents, file, what, &entries));
    // Index keys separate blocks: every key of block b must be <= its index key.
    if (entries.size() > before && entries.back().first > index_entries[b].first) {
      return Status::Error(file + ": " + what + " holds key '" + entries.back().first +
                           "' beyond its index key '" + index_entries[b].first + "'");
    }
    ++stats->num_data_blocks;
  }
  return entries;
}

}  // namespace dlf::network::tfformat
