#include <dlf/core/file_util.h>

#include <opencv2/imgcodecs.hpp>

#include <unistd.h>
#include <atomic>
#include <cctype>
#include <chrono>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>

namespace dlf {

bool IsFile(const std::string& path) {
  std::error_code ec;
  return !path.empty() && std::filesystem::is_regular_file(path, ec);
}

bool IsDir(const std::string& path) {
  std::error_code ec;
  return !path.empty() && std::filesystem::is_directory(path, ec);
}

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

namespace {

constexpr const char* kTempMarker = ".dlf-tmp.";

// Who wrote a temporary: the host name and the PID namespace (its inode in /proc/self/ns/pid),
// so that a pid is only ever compared with the processes of the namespace it belongs to.
// Characters other than letters, digits and '-' are replaced by '-' (the name holds no dots).
const std::string& OwnerIdentity() {
  static const std::string id = [] {
    char host[256] = {0};
    if (::gethostname(host, sizeof(host) - 1) != 0 || host[0] == 0) std::strcpy(host, "host");
    std::string h(host);
    for (char& c : h)
      if (!std::isalnum(static_cast<unsigned char>(c)) && c != '-') c = '-';
    if (h.size() > 64) h.resize(64);
    std::error_code ec;
    const std::string ns = std::filesystem::read_symlink("/proc/self/ns/pid", ec).string();
    std::string inode;
    for (char c : ns)
      if (std::isdigit(static_cast<unsigned char>(c))) inode += c;
    return h + "-" + (inode.empty() ? std::string("0") : inode);
  }();
  return id;
}

}  // namespace

std::string TemporaryPathFor(const std::string& path) {
  static std::atomic<unsigned> counter{0};
  return path + kTempMarker + OwnerIdentity() + "." + std::to_string(::getpid()) + "." +
         std::to_string(counter.fetch_add(1));
}

Status WriteFileAtomically(const std::string& path, const void* data, size_t size) {
  const std::string tmp = TemporaryPathFor(path);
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
  if (dot == std::string::npos)
    return Status::Error(path + ": no file extension to choose a format");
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
  if (!std::filesystem::is_directory(path))
    return Status::Error(path + ": exists and is not a folder");
  return Status::Ok();
}

Status ValidateNameComponent(const std::string& name, const std::string& what) {
  auto bad = [&](const std::string& why) {
    return Status::Error(what + " '" + name + "' " + why +
                         " (it names output files, so it must be a plain file name)");
  };
  if (name.empty()) return Status::Error(what + " is empty");
  if (name.size() > 200) return bad("is longer than 200 bytes");
  if (name == "." || name == "..") return bad("is a relative folder");
  for (char c : name) {
    if (c == '/' || c == '\\') return bad("contains a path separator");
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f)
      return bad("contains a control character");
  }
  return Status::Ok();
}

int RemoveStaleTemporaries(const std::string& dir, double lease_seconds) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return 0;
  const auto now = fs::file_time_type::clock::now();
  int removed = 0;
  for (auto it =
           fs::recursive_directory_iterator(dir, fs::directory_options::skip_permission_denied, ec);
       !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
    if (!it->is_regular_file(ec)) continue;
    const std::string name = it->path().filename().string();
    // <name>.dlf-tmp.<owner>.<pid>.<n>, as TemporaryPathFor makes them; nothing else is touched.
    const size_t marker = name.rfind(kTempMarker);
    if (marker == std::string::npos || marker == 0) continue;
    const std::string rest = name.substr(marker + std::strlen(kTempMarker));
    const size_t dot_n = rest.rfind('.');
    if (dot_n == std::string::npos || dot_n == 0) continue;
    const size_t dot_pid = rest.rfind('.', dot_n - 1);
    if (dot_pid == std::string::npos || dot_pid == 0) continue;
    const std::string owner = rest.substr(0, dot_pid),
                      pid_text = rest.substr(dot_pid + 1, dot_n - dot_pid - 1),
                      n_text = rest.substr(dot_n + 1);
    auto digits = [](const std::string& t) {
      return !t.empty() && t.size() <= 10 && t.find_first_not_of("0123456789") == std::string::npos;
    };
    if (!digits(pid_text) || !digits(n_text) || owner.find('.') != std::string::npos) continue;
    bool stale = false;
    if (owner == OwnerIdentity()) {
      // Ours: stale when its process no longer runs (kill(pid, 0) fails with ESRCH).
      const long pid = std::stol(pid_text);
      stale = pid != static_cast<long>(::getpid()) &&
              !(pid > 0 && pid <= 0x7fffffffL &&
                (::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM));
    } else {
      // Another host or PID namespace: its pid means nothing here. Stale only when older than
      // the lease (one file write never takes that long).
      const auto mtime = it->last_write_time(ec);
      if (ec) {
        ec.clear();
        continue;
      }
      stale = std::chrono::duration<double>(now - mtime).count() > lease_seconds;
    }
    if (!stale) continue;
    std::error_code rm_ec;
    if (fs::remove(it->path(), rm_ec)) ++removed;
  }
  return removed;
}

}  // namespace dlf
