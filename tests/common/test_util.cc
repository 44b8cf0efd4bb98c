#include "common/test_util.h"

#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <unistd.h>

namespace dlf::testing {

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

std::string MakeTempDir(const std::string& tag) {
  static std::atomic<int> n{0};
  const auto p = std::filesystem::temp_directory_path() /
                 ("dlf_test_" + tag + "_" + std::to_string(::getpid()) + "_" + std::to_string(n++));
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p.string();
}

}  // namespace dlf::testing
