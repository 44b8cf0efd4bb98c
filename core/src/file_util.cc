#include <dlf/core/file_util.h>

#include <opencv2/imgcodecs.hpp>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <unistd.h>

namespace dlf {

Status ReadFileBytes(const std::string& path, std::vector<unsigned char>* bytes) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return Status::Error(path + ": cannot open for reading (" + std::strerror(errno) + ")");
  f.seekg(0, std::ios::end);
  const std::streamoff n = f.tellg();
  if (n < 0) return Status::Error(path + ": cannot determine the file size");
  f.seekg(0);
  bytes->resize(static_cast<size_t>(n));
  if (n > 0 && !f.read(reinterpret_cast<char*>(bytes->data()), n))
    return Status::Error(path + ": read failed");
  return Status::Ok();
}

Status WriteFileAtomically(const std::string& path, const void* data, size_t size) {
  static std::atomic<unsigned> counter{0};
  const std::string tmp = path + ".tmp." + std::to_string(::getpid()) + "." +
                          std::to_string(counter.fetch_add(1));
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f) return Status::Error(path + ": cannot open for writing (" + std::strerror(errno) + ")");
  const bool wrote = size == 0 || std::fwrite(data, 1, size, f) == size;
  const bool flushed = std::fflush(f) == 0 && ::fsync(::fileno(f)) == 0;
  const bool closed = std::fclose(f) == 0;
  if (!wrote || !flushed || !closed) {
    std::remove(tmp.c_str());
    return Status::Error(path + ": write failed (" + std::strerror(errno) + ")");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    std::remove(tmp.c_str());
    return Status::Error(path + ": cannot rename the temporary file into place (" + why + ")");
  }
  return Status::Ok();
}

Status WriteImageAtomically(const std::string& path, const cv::Mat& image,
                            const std::vector<int>& params) {
  if (image.empty()) return Status::Error(path + ": refusing to write an empty image");
  const auto dot = path.find_last_of('.');
  if (dot == std::string::npos) return Status::Error(path + ": no file extension to choose a format");
  std::vector<unsigned char> buf;
  try {
    if (!cv::imencode(path.substr(dot), image, buf, params))
      return Status::Error(path + ": image encoding failed");
  } catch (const cv::Exception& e) {
    return Status::Error(path + ": image encoding failed: " + e.what());
  }
  return WriteFileAtomically(path, buf);
}

Status MakeDirectories(const std::string& path) {
  std::error_code ec;
  std::filesystem::create_directories(path, ec);
  if (ec) return Status::Error(path + ": cannot create folder (" + ec.message() + ")");
  if (!std::filesystem::is_directory(path)) return Status::Error(path + ": exists and is not a folder");
  return Status::Ok();
}

}  // namespace dlf
