// Helpers shared by the GoogleTest suites.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>

#include <string>
#include <vector>

namespace dlf::testing {

/// Folder of the real third-party files (../shared/data next to the project root), or the
/// value of DLF_SHARED_DATA when set. Empty when it cannot be found.
std::string SharedDataDir();

/// A fresh, empty temporary folder for one test. It is removed when the process exits normally
/// and no test failed; kept when a test failed, or when DLF_KEEP_TEST_DIRS=1 is set.
std::string MakeTempDir(const std::string& tag);

/// The project's source folder (for fixtures committed under tests/).
std::string SourceDir();

/// True when `s` contains `sub` (for checking error messages).
inline bool Contains(const std::string& s, const std::string& sub) {
  return s.find(sub) != std::string::npos;
}

/// Whole file as bytes (empty when unreadable).
std::vector<unsigned char> ReadBytes(const std::string& path);

/// Writes `bytes` to `path` as is (test fixtures: truncated or corrupted copies).
void WriteBytes(const std::string& path, const std::vector<unsigned char>& bytes);

/// Whole file as text (empty when unreadable).
std::string ReadText(const std::string& path);

/// Folder of the running test binary; the built tools (dlf-*) sit beside it.
std::string BinDir();

/// Exit code and captured output of a tool run.
struct ToolRun {
  int rc;
  std::string out, err;
};

/// Runs BinDir()/tool with `args` (shell words), stdout and stderr captured in files in `dir`.
ToolRun RunTool(const std::string& tool, const std::string& args, const std::string& dir);

}  // namespace dlf::testing

/// Skips the current test, visibly, when the shared data folder (or `sub` inside it) is absent.
/// Defines `const std::string shared_dir` for the test body.
#define DLF_REQUIRE_SHARED_DATA(sub)                                            \
  const std::string shared_dir = ::dlf::testing::SharedDataDir();               \
  if (shared_dir.empty() || !std::filesystem::exists(shared_dir + "/" + (sub))) \
  GTEST_SKIP() << "SKIPPED: shared data folder '" << (sub)                      \
               << "' not found (set DLF_SHARED_DATA to ../shared/data)"
