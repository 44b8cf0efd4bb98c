// SHA-256 of files against the published FIPS 180-2 test vectors.
#include <dlf/core/hash.h>

#include <gtest/gtest.h>

#include <fstream>
#include <string>

#include "common/test_util.h"

namespace dlf {
namespace {

TEST(HashTest, Sha256MatchesThePublishedVectors) {
  const std::string dir = dlf::testing::MakeTempDir("hash");
  std::ofstream(dir + "/abc") << "abc";
  std::ofstream(dir + "/empty");
  std::ofstream(dir + "/two_blocks") << "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq";
  EXPECT_EQ(*Sha256OfFile(dir + "/abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(*Sha256OfFile(dir + "/empty"),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(*Sha256OfFile(dir + "/two_blocks"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  // One million 'a' (read in several chunks).
  std::ofstream(dir + "/million") << std::string(1000000, 'a');
  EXPECT_EQ(*Sha256OfFile(dir + "/million"),
            "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
  auto missing = Sha256OfFile(dir + "/none");
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.message().find(dir + "/none"), std::string::npos);
}

}  // namespace
}  // namespace dlf
