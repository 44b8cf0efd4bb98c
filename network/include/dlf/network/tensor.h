// A minimal 4-D float32 tensor in NHWC layout for the native DeepLiDARFlow forward pass.
//
// Layout: element (n, y, x, c) lives at data()[((n * h + y) * w + x) * c + c]; channels are
// the fastest axis. An owning tensor allocates 64-byte aligned storage (AVX-512 friendly)
// that is reused by Reshape() when it is large enough; a view wraps memory owned elsewhere.
// Not thread-safe for concurrent mutation (like std::vector).
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>

namespace dlf::network {

class Tensor {
 public:
  /// An empty tensor (all dimensions 0).
  Tensor() = default;
  /// An owning tensor of shape [n, h, w, c], filled with zeros.
  Tensor(int n, int h, int w, int c);

  /// A non-owning view of `data` (at least n*h*w*c floats, kept alive by the caller).
  static Tensor View(float* data, int n, int h, int w, int c);

  Tensor(const Tensor&) = delete;  // copies are explicit: Clone()
  Tensor& operator=(const Tensor&) = delete;
  Tensor(Tensor&&) noexcept;
  Tensor& operator=(Tensor&&) noexcept;
  ~Tensor();

  /// A deep, owning copy.
  Tensor Clone() const;

  /// Sets the shape of an owning (or empty) tensor. Keeps the storage when its capacity
  /// suffices, otherwise reallocates; contents are unspecified afterwards (not zeroed).
  /// Aborts if called on a view whose capacity is too small.
  void Reshape(int n, int h, int w, int c);

  /// Fills every element with `v`.
  void Fill(float v);

  int n() const { return n_; }
  int h() const { return h_; }
  int w() const { return w_; }
  int c() const { return c_; }
  /// Number of elements n*h*w*c.
  size_t size() const { return static_cast<size_t>(n_) * h_ * w_ * c_; }
  bool empty() const { return size() == 0; }
  bool owns() const { return owned_ != nullptr; }
  /// True when the shapes are equal.
  bool SameShape(const Tensor& o) const {
    return n_ == o.n_ && h_ == o.h_ && w_ == o.w_ && c_ == o.c_;
  }

  float* data() { return data_; }
  const float* data() const { return data_; }
  /// Pointer to pixel (n, y, x), i.e. its channel 0.
  float* pixel(int n, int y, int x) {
    return data_ + ((static_cast<size_t>(n) * h_ + y) * w_ + x) * c_;
  }
  const float* pixel(int n, int y, int x) const {
    return data_ + ((static_cast<size_t>(n) * h_ + y) * w_ + x) * c_;
  }
  float& at(int n, int y, int x, int ch) { return pixel(n, y, x)[ch]; }
  float at(int n, int y, int x, int ch) const { return pixel(n, y, x)[ch]; }

 private:
  struct Free {
    void operator()(float* p) const;
  };
  float* data_ = nullptr;
  std::unique_ptr<float, Free> owned_;
  size_t capacity_ = 0;  // in floats
  int n_ = 0, h_ = 0, w_ = 0, c_ = 0;
};

}  // namespace dlf::network
