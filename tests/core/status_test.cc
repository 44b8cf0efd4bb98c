// Status, Result and the early-return macros.
#include <dlf/core/status.h>

#include <gtest/gtest.h>

#include <memory>
#include <string>

namespace dlf {
namespace {

Result<int> Half(int x) {
  if (x % 2) return Status::Error(std::to_string(x) + " is odd");
  return x / 2;
}

// Quarter via two Half calls: the first failure is returned as it is.
Result<int> Quarter(int x) {
  DLF_ASSIGN_OR_RETURN(const int h, Half(x));
  int q = 0;
  DLF_ASSIGN_OR_RETURN(q, Half(h));
  return q;
}

Status Check(int x) {
  DLF_RETURN_IF_ERROR(Quarter(x).status().ok()
                          ? Status::Ok()
                          : Status::Error("no quarter of " + std::to_string(x)));
  return Status::Ok();
}

Result<std::unique_ptr<int>> Boxed(int x) { return std::make_unique<int>(x); }

Result<int> Unbox(int x) {
  DLF_ASSIGN_OR_RETURN(std::unique_ptr<int> p, Boxed(x));  // move-only values are moved out
  return *p;
}

template <int A, int B>
Result<int> Sum(int x) {
  if (x < 0) return Status::Error("negative");
  return A + B + x;
}

// The expression may contain a comma (template arguments).
Result<int> SumOfSums(int x) {
  DLF_ASSIGN_OR_RETURN(const int s, Sum<1, 2>(x));
  return s * 10;
}

TEST(StatusTest, AssignOrReturnAssignsOrPassesTheErrorOn) {
  EXPECT_EQ(*Quarter(12), 3);
  const Result<int> odd = Quarter(6);  // 6 / 2 = 3 is odd
  ASSERT_FALSE(odd.ok());
  EXPECT_EQ(odd.message(), "3 is odd");
  EXPECT_EQ(Quarter(5).message(), "5 is odd");
  EXPECT_EQ(*Unbox(7), 7);
  EXPECT_EQ(*SumOfSums(4), 70);
  EXPECT_EQ(SumOfSums(-1).message(), "negative");
  EXPECT_TRUE(Check(8).ok());
  EXPECT_EQ(Check(6).message(), "no quarter of 6");
  EXPECT_EQ(Status::Error("x").WithContext("file.png").message(), "file.png: x");
}

}  // namespace
}  // namespace dlf
