// Tests of the shared test helpers: the temporary folders of MakeTempDir are cleaned up.
#include "common/test_util.h"

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include <sys/wait.h>

namespace dlf::testing {
namespace {

namespace fs = std::filesystem;

// Run only as a child of the tests below (disabled otherwise): makes a folder with a file in
// it, writes the folder's path to DLF_TEST_UTIL_PATH_FILE and fails when DLF_TEST_UTIL_FAIL=1.
TEST(TestUtilChild, DISABLED_MakesAFolder) {
  const char* path_file = std::getenv("DLF_TEST_UTIL_PATH_FILE");
  ASSERT_NE(path_file, nullptr);
  const std::string dir = MakeTempDir("test_util_child");
  std::ofstream(dir + "/a.txt") << "x";
  std::ofstream(path_file) << dir;
  const char* fail = std::getenv("DLF_TEST_UTIL_FAIL");
  EXPECT_FALSE(fail != nullptr && std::string(fail) == "1") << "failing on purpose";
}

// Runs the child test with the given environment; returns the folder it made.
std::string RunChild(const std::string& env, int* exit_code) {
  const std::string scratch = MakeTempDir("test_util");
  const std::string path_file = scratch + "/path.txt";
  const std::string cmd = "env DLF_TEST_UTIL_PATH_FILE=" + path_file + " " + env + " " + BinDir() +
                          "/test_util_test --gtest_also_run_disabled_tests" +
                          " --gtest_filter=TestUtilChild.DISABLED_MakesAFolder > " + scratch +
                          "/out.txt 2>&1";
  const int status = std::system(cmd.c_str());
  *exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return ReadText(path_file);
}

TEST(MakeTempDirTest, RemovedWhenTheTestsPassed) {
  int code = -1;
  const std::string dir = RunChild("DLF_KEEP_TEST_DIRS=", &code);
  EXPECT_EQ(code, 0);
  ASSERT_FALSE(dir.empty());
  EXPECT_FALSE(fs::exists(dir)) << dir;
}

TEST(MakeTempDirTest, KeptWhenATestFailed) {
  int code = -1;
  const std::string dir = RunChild("DLF_KEEP_TEST_DIRS= DLF_TEST_UTIL_FAIL=1", &code);
  EXPECT_NE(code, 0);
  ASSERT_FALSE(dir.empty());
  EXPECT_TRUE(fs::exists(fs::path(dir) / "a.txt")) << dir;
  fs::remove_all(dir);
}

TEST(MakeTempDirTest, KeptOnRequest) {
  int code = -1;
  const std::string dir = RunChild("DLF_KEEP_TEST_DIRS=1", &code);
  EXPECT_EQ(code, 0);
  ASSERT_FALSE(dir.empty());
  EXPECT_TRUE(fs::exists(fs::path(dir) / "a.txt")) << dir;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace dlf::testing
