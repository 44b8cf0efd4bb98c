#include <dlf/network/tensor.h>

#include <dlf/core/status.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <new>

namespace dlf::network {

void Tensor::Free::operator()(float* p) const { std::free(p); }

namespace {
float* AllocateAligned(size_t count) {
  const size_t bytes = std::max<size_t>(64, (count * sizeof(float) + 63) / 64 * 64);
  void* p = std::aligned_alloc(64, bytes);
  if (p == nullptr) throw std::bad_alloc();
  return static_cast<float*>(p);
}
}  // namespace

Tensor::Tensor(int n, int h, int w, int c) {
  Reshape(n, h, w, c);
  Fill(0.0f);
}

Tensor Tensor::View(float* data, int n, int h, int w, int c) {
  Tensor t;
  t.data_ = data;
  t.n_ = n;
  t.h_ = h;
  t.w_ = w;
  t.c_ = c;
  t.capacity_ = t.size();
  return t;
}

Tensor::Tensor(Tensor&& o) noexcept { *this = std::move(o); }

Tensor& Tensor::operator=(Tensor&& o) noexcept {
  if (this == &o) return *this;
  owned_ = std::move(o.owned_);
  data_ = o.data_;
  capacity_ = o.capacity_;
  n_ = o.n_;
  h_ = o.h_;
  w_ = o.w_;
  c_ = o.c_;
  o.data_ = nullptr;
  o.capacity_ = 0;
  o.n_ = o.h_ = o.w_ = o.c_ = 0;
  return *this;
}

Tensor::~Tensor() = default;

Tensor Tensor::Clone() const {
  Tensor t;
  t.Reshape(n_, h_, w_, c_);
  if (size() > 0) std::memcpy(t.data_, data_, size() * sizeof(float));
  return t;
}

void Tensor::Reshape(int n, int h, int w, int c) {
  DLF_CHECK(n >= 0 && h >= 0 && w >= 0 && c >= 0);
  const size_t count = static_cast<size_t>(n) * h * w * c;
  if (count > capacity_) {
    DLF_CHECK(owned_ != nullptr || data_ == nullptr);  // a view cannot grow
    owned_.reset(AllocateAligned(count));
    data_ = owned_.get();
    capacity_ = count;
  }
  n_ = n;
  h_ = h;
  w_ = w;
  c_ = c;
}

void Tensor::Fill(float v) { std::fill(data_, data_ + size(), v); }

}  // namespace dlf::network
