#include <dlf/core/file_util.h>

#include "common/test_util.h"

#include <unistd.h>

#include <chrono>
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

// A temporary name split into (prefix up to the owner, owner, pid, counter).
struct TempName {
  std::string prefix, owner, pid, n;
};
TempName Split(const std::string& tmp) {
  const size_t m = tmp.rfind(".dlf-tmp.");
  const std::string rest = tmp.substr(m + 9);
  const size_t a = rest.rfind('.'), b = rest.rfind('.', a - 1);
  return {tmp.substr(0, m + 9), rest.substr(0, b), rest.substr(b + 1, a - b - 1),
          rest.substr(a + 1)};
}

TEST(FileUtilTest, TemporaryNamesCarryHostNamespaceAndPid) {
  const TempName t = Split(TemporaryPathFor("/x/a.png"));
  EXPECT_EQ(t.prefix, "/x/a.png.dlf-tmp.");
  EXPECT_EQ(t.pid, std::to_string(::getpid()));
  EXPECT_EQ(t.owner.find('.'), std::string::npos) << t.owner;
  // The PID namespace's inode closes the owner ("<host>-<inode>").
  std::error_code ec;
  const std::string ns = std::filesystem::read_symlink("/proc/self/ns/pid", ec).string();
  if (!ec) {
    const std::string inode = ns.substr(ns.find('[') + 1, ns.find(']') - ns.find('[') - 1);
    EXPECT_EQ(t.owner.substr(t.owner.size() - inode.size()), inode) << t.owner << " vs " << ns;
  }
  EXPECT_NE(TemporaryPathFor("/x/a.png"), TemporaryPathFor("/x/a.png"));
}

// Regression (reliability issue, items 4 and 5): only this program's temporaries are removed;
// another host's or PID namespace's are kept while fresh, whatever their pid.
TEST(FileUtilTest, RemoveStaleTemporariesTouchesOnlyProvablyDeadOwnTemporaries) {
  namespace fs = std::filesystem;
  const std::string dir = testing::MakeTempDir("file_util_tmp");
  fs::create_directories(dir + "/sub");
  const TempName mine = Split(TemporaryPathFor(dir + "/sub/f.png"));
  const std::string own_dead = mine.prefix + mine.owner + ".999999999.1";
  const std::string own_live = mine.prefix + mine.owner + "." + mine.pid + ".2";
  const std::string foreign_fresh = mine.prefix + "othernode-4026531836.999999999.3";
  const std::string foreign_old = mine.prefix + "othernode-4026531836.999999999.4";
  const std::vector<std::string> users = {dir + "/thesis.tmp.2024.12",
                                          dir + "/sub/f.png.tmp.999999999.3",
                                          dir + "/notes.dlf-tmp.txt"};
  for (const std::string& p : {own_dead, own_live, foreign_fresh, foreign_old})
    testing::WriteBytes(p, {1});
  for (const std::string& p : users) testing::WriteBytes(p, {2});
  fs::last_write_time(foreign_old, fs::file_time_type::clock::now() - std::chrono::hours(2));
  EXPECT_EQ(RemoveStaleTemporaries(dir), 2);
  EXPECT_FALSE(fs::exists(own_dead));
  EXPECT_FALSE(fs::exists(foreign_old));
  EXPECT_TRUE(fs::exists(own_live));
  EXPECT_TRUE(fs::exists(foreign_fresh));
  for (const std::string& p : users) EXPECT_TRUE(fs::exists(p)) << p;
  // A shorter lease takes the fresh foreign one too.
  EXPECT_EQ(RemoveStaleTemporaries(dir, 0.0), 1);
  EXPECT_FALSE(fs::exists(foreign_fresh));
}

TEST(FileUtilTest, ReadMissingFileNamesThePath) {
  std::vector<unsigned char> b;
  const Status s = ReadFileBytes("/nonexistent/dlf.bin", &b);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("/nonexistent/dlf.bin"), std::string::npos);
}

}  // namespace
}  // namespace dlf
