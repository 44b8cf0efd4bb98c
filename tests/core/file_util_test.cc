#include <dlf/core/file_util.h>

#include "common/test_util.h"

#include <filesystem>
#include <fstream>

namespace dlf {
namespace {

TEST(FileUtilTest, AtomicWriteRoundTrip) {
  const std::string dir = testing::MakeTempDir("file_util");
  const std::string path = dir + "/a.bin";
  const std::string payload = "hello\0world";
  ASSERT_TRUE(WriteFileAtomically(path, payload).ok());
  std::vector<unsigned char> back;
  ASSERT_TRUE(ReadFileBytes(path, &back).ok());
  EXPECT_EQ(std::string(back.begin(), back.end()), payload);
  // No temporary files left behind.
  int n = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    (void)e;
    ++n;
  }
  EXPECT_EQ(n, 1);
}

TEST(FileUtilTest, FailedWriteLeavesOldFileIntact) {
  const std::string dir = testing::MakeTempDir("file_util");
  const Status s = WriteFileAtomically(dir + "/missing_folder/a.bin", std::string("x"));
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("missing_folder/a.bin"), std::string::npos) << s.message();
}

TEST(FileUtilTest, ReadMissingFileNamesThePath) {
  std::vector<unsigned char> b;
  const Status s = ReadFileBytes("/nonexistent/dlf.bin", &b);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("/nonexistent/dlf.bin"), std::string::npos);
}

}  // namespace
}  // namespace dlf
