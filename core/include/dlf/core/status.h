// Status and Result<T>: how every file reader and user-facing call reports errors.
//
// A failed call returns a Status whose message names the file (or argument) and the
// problem, e.g. "disp_occ_0/000000_10.png: expected a 16-bit single-channel PNG, got 8-bit".
// Broken internal invariants are programming errors and may abort (DLF_CHECK).
#pragma once

#include <cstdio>
#include <cstdlib>
#include <optional>
#include <string>
#include <utility>

namespace dlf {

/// Outcome of an operation: ok, or an error with a human-readable message.
class [[nodiscard]] Status {
 public:
  Status() = default;
  static Status Ok() { return Status(); }
  static Status Error(std::string message) { return Status(std::move(message), true); }

  bool ok() const { return !failed_; }
  const std::string& message() const { return message_; }

  /// Returns a copy whose message is prefixed with `context + ": "`.
  Status WithContext(const std::string& context) const {
    if (ok()) return *this;
    return Error(context + ": " + message_);
  }

 private:
  Status(std::string m, bool f) : message_(std::move(m)), failed_(f) {}
  std::string message_;
  bool failed_ = false;
};

/// A value or an error Status. Access value() only when ok().
template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : value_(std::move(value)) {}         // NOLINT
  Result(Status status) : status_(std::move(status)) {  // NOLINT
    if (status_.ok())
      status_ = Status::Error("Result constructed from an ok Status without a value");
  }
  bool ok() const { return value_.has_value(); }
  const Status& status() const { return status_; }
  const std::string& message() const { return status_.message(); }
  T& value() & { return *value_; }
  const T& value() const& { return *value_; }
  T&& value() && { return std::move(*value_); }
  T* operator->() { return &*value_; }
  const T* operator->() const { return &*value_; }
  T& operator*() { return *value_; }
  const T& operator*() const { return *value_; }

 private:
  std::optional<T> value_;
  Status status_;
};

}  // namespace dlf

/// Returns early from a function returning Status or Result<T> when `expr` failed.
#define DLF_RETURN_IF_ERROR(expr)              \
  do {                                         \
    ::dlf::Status dlf_status_ = (expr);        \
    if (!dlf_status_.ok()) return dlf_status_; \
  } while (0)

/// Evaluates `expr` (a Result<T>); returns its Status from the enclosing function when it
/// failed, else moves its value into `lhs`, which may declare a variable:
///   DLF_ASSIGN_OR_RETURN(cv::Mat image, ReadRgbImage(path));
/// The expression may contain commas (GetMatrix<3, 4>(f, "P2")); `lhs` may not.
#define DLF_ASSIGN_OR_RETURN(lhs, ...) \
  DLF_ASSIGN_OR_RETURN_IMPL_(DLF_STATUS_CONCAT_(dlf_result_, __LINE__), lhs, __VA_ARGS__)
#define DLF_ASSIGN_OR_RETURN_IMPL_(tmp, lhs, ...) \
  auto tmp = (__VA_ARGS__);                       \
  if (!tmp.ok()) return tmp.status();             \
  lhs = std::move(*tmp)
#define DLF_STATUS_CONCAT_(a, b) DLF_STATUS_CONCAT_INNER_(a, b)
#define DLF_STATUS_CONCAT_INNER_(a, b) a##b

/// Aborts with a message when an internal invariant is broken (a programming error).
#define DLF_CHECK(cond)                                                                 \
  do {                                                                                  \
    if (!(cond)) {                                                                      \
      std::fprintf(stderr, "%s:%d: DLF_CHECK failed: %s\n", __FILE__, __LINE__, #cond); \
      std::abort();                                                                     \
    }                                                                                   \
  } while (0)
