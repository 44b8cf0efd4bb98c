// Reading and writing safetensors files (the weights and parity-fixture format of
// network/FORMAT.md).
//
// Layout of a safetensors file: an 8-byte little-endian unsigned header length N, then N
// bytes of UTF-8 JSON, then the raw tensor bytes. The JSON holds one entry per tensor,
// `"name": {"dtype": "F32", "shape": [..], "data_offsets": [begin, end]}` with offsets
// relative to the start of the data block (row-major, little endian), and an optional
// `"__metadata__": {string: string}` object.
#pragma once

#include <dlf/core/status.h>

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace dlf::network {

/// One tensor of a safetensors file.
struct TensorData {
  /// The dtype string as stored in the file: "F32", "F16", "U8", "I64", ...
  std::string dtype;
  /// Shape, outermost axis first (row-major). Empty for a scalar.
  std::vector<int64_t> shape;
  /// The values converted to float32, row-major, for the dtypes F32, F16, BF16, F64, U8,
  /// I8, U16, I16, I32, U32 and I64 (integers converted exactly where representable).
  /// For any other dtype (BOOL, F8_*, ...) the tensor is listed with an EMPTY vector, so a
  /// caller that needs the values must check `values.size() == NumElements()`.
  std::vector<float> values;

  /// Product of the shape (1 for a scalar).
  int64_t NumElements() const {
    int64_t n = 1;
    for (int64_t d : shape) n *= d;
    return n;
  }
};

/// The whole content of a safetensors file.
struct SafeTensors {
  std::map<std::string, TensorData> tensors;
  std::map<std::string, std::string> metadata;  ///< the "__metadata__" object
};

/// Reads a safetensors file. Every structural problem is an error naming the file and the
/// problem: a file shorter than 8 bytes, a header length beyond the end of the file, header
/// JSON that does not parse or is not an object, a tensor entry without a valid dtype /
/// shape / data_offsets, offsets out of the data block, a byte size that does not match
/// shape x element size, overlapping tensors, or metadata values that are not strings.
Result<SafeTensors> ReadSafeTensors(const std::string& path);

/// Parses safetensors bytes already in memory; `name` is used in error messages.
Result<SafeTensors> ParseSafeTensors(const std::vector<unsigned char>& bytes,
                                     const std::string& name);

/// Writes `st` to `path` atomically (dlf::WriteFileAtomically). Tensors are stored as F32,
/// or as F16 when `fp16` is true (round to nearest even; values beyond the F16 range become
/// +-inf). The `dtype` field of the inputs is ignored; every tensor must have
/// values.size() == NumElements() and non-negative dimensions, else an error names it.
/// Tensors are laid out in name order, packed, with the header padded to 8 bytes.
Status WriteSafeTensors(const std::string& path, const SafeTensors& st, bool fp16 = false);

/// IEEE half <-> float conversions used by the reader and writer (exposed for tests).
float HalfToFloat(uint16_t h);
uint16_t FloatToHalf(float f);

}  // namespace dlf::network
