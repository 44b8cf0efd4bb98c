#include "common/test_util.h"

#include <unistd.h>
#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <mutex>

#include <sys/wait.h>
#include <sstream>

namespace dlf::testing {

std::string ReadText(const std::string& path) {
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

std::string BinDir() {
  return std::filesystem::read_symlink("/proc/self/exe").parent_path().string();
}

ToolRun RunTool(const std::string& tool, const std::string& args, const std::string& dir) {
  const std::string out = dir + "/stdout.txt", err = dir + "/stderr.txt";
  const std::string cmd = BinDir() + "/" + tool + " " + args + " > " + out + " 2> " + err;
  const int status = std::system(cmd.c_str());
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, ReadText(out), ReadText(err)};
}

std::string SourceDir() {
  if (const char* env = std::getenv("DLF_SOURCE_DIR")) return env;
  return DLF_SOURCE_DIR;
}

std::string SharedDataDir() {
  namespace fs = std::filesystem;
  if (const char* env = std::getenv("DLF_SHARED_DATA")) return fs::is_directory(env) ? env : "";
  for (const fs::path p : {fs::path(SourceDir()) / ".." / "shared" / "data",
                           fs::path(SourceDir()) / "shared" / "data"}) {
    if (fs::is_directory(p)) return fs::weakly_canonical(p).string();
  }
  return "";
}

namespace {

// The folders MakeTempDir made in this process. ctest runs each test in its own process, so they
// are removed when that test passed and kept for a look when it failed (or always with
// DLF_KEEP_TEST_DIRS=1). gtest's UnitTest is a function-local static made before the first
// MakeTempDir call, so it is still alive when this one is destroyed.
class TempDirRegistry {
 public:
  void Add(const std::filesystem::path& p) {
    std::lock_guard<std::mutex> lock(mutex_);
    dirs_.push_back(p);
  }
  ~TempDirRegistry() {
    const char* keep = std::getenv("DLF_KEEP_TEST_DIRS");
    if (keep != nullptr && *keep != '\0' && std::string(keep) != "0") return;
    if (::testing::UnitTest::GetInstance()->Failed()) return;
    for (const auto& d : dirs_) {
      std::error_code ec;
      std::filesystem::remove_all(d, ec);
    }
  }

 private:
  std::mutex mutex_;
  std::vector<std::filesystem::path> dirs_;
};

TempDirRegistry& TempDirs() {
  static TempDirRegistry registry;
  return registry;
}

}  // namespace

std::string MakeTempDir(const std::string& tag) {
  static std::atomic<int> n{0};
  const auto p = std::filesystem::temp_directory_path() /
                 ("dlf_test_" + tag + "_" + std::to_string(::getpid()) + "_" + std::to_string(n++));
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  TempDirs().Add(p);
  return p.string();
}

std::vector<unsigned char> ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void WriteBytes(const std::string& path, const std::vector<unsigned char>& bytes) {
  std::ofstream f(path, std::ios::binary);
  f.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
}

}  // namespace dlf::testing
