#include <dlf/core/pfm.h>

#include <dlf/core/file_util.h>

#include <bit>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

namespace dlf {
namespace {

bool IsSpace(unsigned char c) {
  return c == ' ' || c == '\n' || c == '\r' || c == '\t' || c == '\v' || c == '\f';
}

// Reads the next whitespace-delimited token starting at *pos (leading whitespace skipped).
// Returns false when no token starts within the first `limit` bytes.
bool NextToken(const std::vector<unsigned char>& b, size_t* pos, std::string* token) {
  constexpr size_t kMaxToken = 64;
  size_t p = *pos;
  while (p < b.size() && IsSpace(b[p])) ++p;
  const size_t start = p;
  while (p < b.size() && !IsSpace(b[p]) && p - start <= kMaxToken) ++p;
  if (p == start || p - start > kMaxToken) return false;
  token->assign(b.begin() + static_cast<std::ptrdiff_t>(start),
                b.begin() + static_cast<std::ptrdiff_t>(p));
  *pos = p;
  return true;
}

bool ParsePositiveInt(const std::string& s, int64_t* out) {
  if (s.empty() || s.size() > 9) return false;
  int64_t v = 0;
  for (char c : s) {
    if (c < '0' || c > '9') return false;
    v = v * 10 + (c - '0');
  }
  if (v <= 0) return false;
  *out = v;
  return true;
}

uint32_t SwapIfNeeded(uint32_t bits, bool file_little_endian) {
  const bool host_little = std::endian::native == std::endian::little;
  return host_little == file_little_endian ? bits : __builtin_bswap32(bits);
}

}  // namespace

Result<cv::Mat> ReadPfm(const std::string& path, bool infinite_to_nan) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return Status::Error(path + ": file not found");
  std::vector<unsigned char> b;
  DLF_RETURN_IF_ERROR(ReadFileBytes(path, &b));
  if (b.size() < 3 || b[0] != 'P' || (b[1] != 'f' && b[1] != 'F') || !IsSpace(b[2]))
    return Status::Error(path + ": not a PFM file (expected the magic \"Pf\" or \"PF\")");
  const int channels = b[1] == 'F' ? 3 : 1;
  size_t pos = 2;
  std::string w_tok, h_tok, s_tok;
  int64_t width = 0, height = 0;
  if (!NextToken(b, &pos, &w_tok) || !ParsePositiveInt(w_tok, &width))
    return Status::Error(path + ": bad PFM header: width '" + w_tok +
                         "' is not a positive integer");
  if (!NextToken(b, &pos, &h_tok) || !ParsePositiveInt(h_tok, &height))
    return Status::Error(path + ": bad PFM header: height '" + h_tok +
                         "' is not a positive integer");
  if (!NextToken(b, &pos, &s_tok)) return Status::Error(path + ": bad PFM header: missing scale");
  char* end = nullptr;
  const double scale = std::strtod(s_tok.c_str(), &end);
  if (end != s_tok.c_str() + s_tok.size() || !std::isfinite(scale) || scale == 0.0)
    return Status::Error(path + ": bad PFM header: scale '" + s_tok + "' is not a non-zero number");
  if (width > std::numeric_limits<int>::max() / 4 || height > std::numeric_limits<int>::max() / 4 ||
      width * height > (int64_t{1} << 31))
    return Status::Error(path + ": bad PFM header: size " + w_tok + "x" + h_tok + " is too large");
  const bool little = scale < 0;
  const uint64_t data_bytes =
      static_cast<uint64_t>(width) * static_cast<uint64_t>(height) * channels * 4;
  // The pixel data are the last data_bytes of the file; between the scale and them there must
  // be at least one byte, all whitespace.
  if (b.size() < pos + 1 + data_bytes)
    return Status::Error(path + ": truncated PFM: " + w_tok + "x" + h_tok + "x" +
                         std::to_string(channels) + " float32 need " + std::to_string(data_bytes) +
                         " bytes of pixel data, the file has " +
                         std::to_string(b.size() > pos + 1 ? b.size() - pos - 1 : 0));
  const size_t data_start = b.size() - static_cast<size_t>(data_bytes);
  for (size_t p = pos; p < data_start; ++p)
    if (!IsSpace(b[p]))
      return Status::Error(
          path + ": PFM file has " + std::to_string(data_start - pos - 1) +
          " unexpected bytes between the header and the pixel data (or trailing bytes)");

  const int w = static_cast<int>(width), h = static_cast<int>(height);
  cv::Mat img(h, w, channels == 3 ? CV_32FC3 : CV_32FC1);
  const size_t row_floats = static_cast<size_t>(w) * channels;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int file_row = 0; file_row < h; ++file_row) {
    float* dst = img.ptr<float>(h - 1 - file_row);  // file rows run bottom to top
    const unsigned char* src =
        b.data() + data_start + static_cast<size_t>(file_row) * row_floats * 4;
    for (size_t i = 0; i < row_floats; ++i) {
      uint32_t bits;
      std::memcpy(&bits, src + 4 * i, 4);
      bits = SwapIfNeeded(bits, little);
      float f;
      std::memcpy(&f, &bits, 4);
      if (infinite_to_nan && std::isinf(f)) f = nan;
      dst[i] = f;
    }
  }
  return img;
}

Status WritePfm(const std::string& path, const cv::Mat& image, PfmByteOrder byte_order) {
  if (image.empty()) return Status::Error(path + ": refusing to write an empty PFM image");
  if (image.type() != CV_32FC1 && image.type() != CV_32FC3)
    return Status::Error(path + ": PFM needs a CV_32FC1 or CV_32FC3 image, got type " +
                         std::to_string(image.type()) + " with " +
                         std::to_string(image.channels()) + " channels");
  const bool little = byte_order == PfmByteOrder::kLittleEndian;
  const int channels = image.channels();
  const std::string header = std::string(channels == 3 ? "PF" : "Pf") + "\n" +
                             std::to_string(image.cols) + " " + std::to_string(image.rows) + "\n" +
                             (little ? "-1.0" : "1.0") + "\n";
  const size_t row_floats = static_cast<size_t>(image.cols) * channels;
  std::vector<unsigned char> out(header.size() + row_floats * image.rows * 4);
  std::memcpy(out.data(), header.data(), header.size());
  unsigned char* dst = out.data() + header.size();
  for (int file_row = 0; file_row < image.rows; ++file_row) {
    const float* src = image.ptr<float>(image.rows - 1 - file_row);
    for (size_t i = 0; i < row_floats; ++i, dst += 4) {
      uint32_t bits;
      std::memcpy(&bits, &src[i], 4);
      bits = SwapIfNeeded(bits, little);
      std::memcpy(dst, &bits, 4);
    }
  }
  return WriteFileAtomically(path, out);
}

}  // namespace dlf
