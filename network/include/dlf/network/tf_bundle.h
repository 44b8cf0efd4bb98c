// Reader of TensorFlow "tensor bundle" checkpoints (the TF1 "V2" checkpoint format), so that
// the authors' published DeepLiDARFlow weights can be used without TensorFlow.
//
// A bundle with prefix P is:
//   P.index                    a LevelDB-format sorted table (string key -> string value);
//   P.data-00000-of-0000N ...  the shards: raw tensor bytes (little endian, row-major).
// In the .index table the empty key holds a BundleHeaderProto (num_shards, endianness,
// version); every other key is a tensor name whose value is a BundleEntryProto (dtype,
// shape, shard_id, offset, size, crc32c of the tensor bytes, slices).
//
// Table layout read here (LevelDB table format, as TensorFlow's tensorflow/core/lib/io
// writes it):
//   - a 48-byte footer at the end: two block handles (metaindex, index; each a varint64
//     offset and a varint64 size) padded with zeros to 40 bytes, then the 8-byte magic
//     0xdb4775248b80fb57 (little endian);
//   - every block is followed by a 5-byte trailer: 1 compression-type byte (0 = none,
//     1 = Snappy) and the masked CRC32C of the block bytes plus the type byte;
//   - a block's (uncompressed) contents are entries {varint32 shared, varint32 non_shared,
//     varint32 value_len, key delta (non_shared bytes), value}, where a key is the first
//     `shared` bytes of the previous key plus the delta, then a restart array of fixed32
//     offsets (entries with shared = 0) and a fixed32 restart count;
//   - the index block's values are the block handles of the data blocks.
// Every structural problem (truncation, bad magic, CRC mismatch, bad varint, key order,
// restart array, handle out of range, bad protobuf, missing shard, tensor out of its shard)
// is reported as an error naming the file and the problem; nothing aborts.
//
// Design choices:
//   - Protobuf: the five messages used (BundleHeaderProto, VersionDef, BundleEntryProto,
//     TensorShapeProto, TensorShapeProto.Dim) are decoded by a small hand-written
//     wire-format decoder (varint, fixed32, length-delimited; unknown fields skipped by wire
//     type) instead of libprotobuf. Reasons: only 13 scalar fields are read; the protoc
//     compiler is not installed on the project's machines (libprotobuf-dev alone cannot
//     generate code), and a generated-code step would add a build-time tool and a
//     vendored .proto for four tiny messages; the decoder is bounds-checked on every read,
//     which is what an untrusted-file reader needs. Field numbers (tensor_bundle.proto,
//     tensor_shape.proto, versions.proto): header num_shards=1, endianness=2, version=3
//     {producer=1, min_consumer=2, bad_consumers=3}; entry dtype=1, shape=2, shard_id=3,
//     offset=4, size=5, crc32c=6 (fixed32), slices=7; shape dim=2 {size=1, name=2},
//     unknown_rank=3.
//   - CRC32C (Castagnoli, reflected polynomial 0x82F63B78): a table-driven implementation
//     ("slicing by 8", about 30 lines, ~400 MB/s on one core). Snappy and the C++ standard
//     library do not expose it, and a library dependency for one checksum loop is not worth
//     its packaging cost; it is checked against the RFC 3720 test vectors and against the
//     CRCs stored in the real bundles.
//   - Snappy: Debian's libsnappy (the format is not worth re-implementing).
#pragma once

#include <dlf/core/status.h>

#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace dlf::network {

/// TensorFlow DataType enum values (tensorflow/core/framework/types.proto).
enum class TfDataType : int {
  kInvalid = 0,
  kFloat = 1,
  kDouble = 2,
  kInt32 = 3,
  kUint8 = 4,
  kInt16 = 5,
  kInt8 = 6,
  kString = 7,
  kComplex64 = 8,
  kInt64 = 9,
  kBool = 10,
  kQint8 = 11,
  kQuint8 = 12,
  kQint32 = 13,
  kBfloat16 = 14,
  kQint16 = 15,
  kQuint16 = 16,
  kUint16 = 17,
  kComplex128 = 18,
  kHalf = 19,
  kResource = 20,
  kVariant = 21,
  kUint32 = 22,
  kUint64 = 23,
};

/// "DT_FLOAT", "DT_STRING", ...; "DT_<number>" for values this list does not name.
std::string TfDataTypeName(int dtype);

/// One tensor listed in a bundle's index (a decoded BundleEntryProto plus its key).
struct TfTensorInfo {
  std::string name;            ///< the table key, e.g. "model/context_network/conv1/kernel"
  int dtype = 0;               ///< TfDataType value as stored
  std::vector<int64_t> shape;  ///< dimensions, outermost first; empty = scalar
  bool unknown_rank = false;   ///< TensorShapeProto.unknown_rank
  int shard_id = 0;            ///< which .data-NNNNN shard holds the bytes
  int64_t offset = 0;          ///< byte offset of the tensor in its shard
  int64_t size = 0;            ///< byte size of the tensor in its shard
  uint32_t masked_crc32c = 0;  ///< masked CRC32C of those bytes, as stored
  int num_slices = 0;          ///< number of TensorSliceProto entries (partitioned vars)

  /// Product of the shape (1 for a scalar).
  int64_t NumElements() const;
};

/// A summary of the .index table's physical layout (for tests and the --list tool).
struct TfIndexStats {
  int num_data_blocks = 0;          ///< data blocks referenced by the index block
  int num_snappy_blocks = 0;        ///< blocks (index, metaindex and data) stored Snappy-compressed
  int num_uncompressed_blocks = 0;  ///< blocks stored uncompressed
};

/// An opened bundle: the index is parsed and validated at Open(); tensor bytes are read
/// (and CRC-checked) on demand. Only little-endian bundles are accepted.
class TfBundle {
 public:
  /// Opens the bundle with checkpoint prefix `prefix` (reads `prefix + ".index"`, checks
  /// that every shard `prefix + ".data-%05d-of-%05d"` exists and that every tensor's byte
  /// range lies inside its shard). Errors name the file and the problem.
  static Result<TfBundle> Open(const std::string& prefix);

  const std::string& prefix() const { return prefix_; }
  int num_shards() const { return num_shards_; }
  int producer_version() const { return producer_; }  ///< VersionDef.producer of the header
  const TfIndexStats& index_stats() const { return stats_; }

  /// All tensors, sorted by name (the table order).
  const std::vector<TfTensorInfo>& tensors() const { return tensors_; }
  /// The tensor called `name`, or nullptr.
  const TfTensorInfo* Find(const std::string& name) const;

  /// Reads a DT_FLOAT tensor's values (row-major, NumElements() floats) after checking the
  /// stored CRC32C of its bytes. Any other dtype, a sliced (partitioned) tensor, a size
  /// that is not 4 x NumElements(), a short read or a CRC mismatch is an error naming the
  /// tensor and the file.
  Result<std::vector<float>> ReadFloat(const std::string& name) const;

  /// Reads the raw bytes of any tensor as stored in its shard and checks their CRC32C.
  /// (DT_STRING tensors are stored as varint64 element lengths, a fixed32 masked CRC32C of
  /// the lengths, then the bytes; their stored CRC covers each length as a fixed32, the
  /// length checksum and the bytes, and is verified that way.)
  Result<std::vector<unsigned char>> ReadRaw(const std::string& name) const;

  /// Path of shard `shard_id`: prefix + ".data-%05d-of-%05d".
  std::string ShardPath(int shard_id) const;

 private:
  std::string prefix_;
  int num_shards_ = 0;
  int producer_ = 0;
  TfIndexStats stats_;
  std::vector<TfTensorInfo> tensors_;
  std::map<std::string, size_t> by_name_;
};

/// Low-level pieces of the format, exposed for tests and the test-only bundle writer.
namespace tfformat {

/// CRC32C (Castagnoli) of `n` bytes, continuing from `crc` (0 to start).
uint32_t Crc32cExtend(uint32_t crc, const void* data, size_t n);
inline uint32_t Crc32c(const void* data, size_t n) { return Crc32cExtend(0, data, n); }
/// LevelDB / TensorFlow CRC masking: ((crc >> 15) | (crc << 17)) + 0xa282ead8.
uint32_t MaskCrc32c(uint32_t crc);
uint32_t UnmaskCrc32c(uint32_t masked);

/// Snappy raw-format compression / decompression (libsnappy). Uncompress returns false on
/// corrupt input.
std::string SnappyCompress(const std::string& raw);
bool SnappyUncompress(const char* data, size_t n, std::string* out);

/// The table magic number (last 8 bytes of a .index file, little endian).
constexpr uint64_t kTableMagic = 0xdb4775248b80fb57ull;
/// Footer length: two padded block handles (40 bytes) + magic (8 bytes).
constexpr size_t kFooterSize = 48;
/// Block trailer: compression type byte + fixed32 masked CRC.
constexpr size_t kBlockTrailerSize = 5;

/// Parses a whole .index table (`bytes`, named `file` in errors) into its key/value
/// entries, in table order, verifying the footer, every block CRC, block structure and
/// strictly increasing keys.
Result<std::vector<std::pair<std::string, std::string>>> ParseTable(
    const std::vector<unsigned char>& bytes, const std::string& file, TfIndexStats* stats);

}  // namespace tfformat

}  // namespace dlf::network
