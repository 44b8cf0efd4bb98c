#include <dlf/core/util.h>

#include <dlfcn.h>
#include <gtest/gtest.h>

namespace dlf {
namespace {

// The test programs keep the C library's allocator (only the tools link tcmalloc), unless the
// run preloads one: the answer must agree with where malloc comes from.
TEST(UtilTest, TcmallocIsTheAllocatorAgreesWithWhereMallocComesFrom) {
  Dl_info info{};
  ASSERT_NE(dladdr(dlsym(RTLD_DEFAULT, "malloc"), &info), 0);
  const std::string from = info.dli_fname ? info.dli_fname : "";
  EXPECT_EQ(TcmallocIsTheAllocator(), from.find("tcmalloc") != std::string::npos) << from;
}

TEST(UtilTest, SizeText) { EXPECT_EQ(SizeText(cv::Mat(375, 1242, CV_8UC1)), "1242x375"); }

}  // namespace
}  // namespace dlf
