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

// Runs the child with `env`; expects it to pass or fail and its folder to be kept or not.
void ExpectChild(const std::string& env, bool passes, bool kept) {
  int code = -1;
  const std::string dir = RunChild(env, &code);
  EXPECT_EQ(code == 0, passes) << env << ": exit code " << code;
  ASSERT_FALSE(dir.empty()) << env;
  EXPECT_EQ(fs::exists(fs::path(dir) / "a.txt"), kept) << env << ": " << dir;
  EXPECT_EQ(fs::exists(dir), kept) << env << ": " << dir;
  fs::remove_all(dir);
}

TEST(MakeTempDirTest, RemovedWhenTheTestsPassed) {
  ExpectChild("DLF_KEEP_TEST_DIRS=", /*passes=*/true, /*kept=*/false);
}

TEST(MakeTempDirTest, KeptWhenATestFailed) {
  ExpectChild("DLF_KEEP_TEST_DIRS= DLF_TEST_UTIL_FAIL=1", /*passes=*/false, /*kept=*/true);
}

TEST(MakeTempDirTest, KeptOnRequest) {
  ExpectChild("DLF_KEEP_TEST_DIRS=1", /*passes=*/true, /*kept=*/true);
}

}  // namespace
}  // namespace dlf::testing
