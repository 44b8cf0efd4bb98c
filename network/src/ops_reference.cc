// Reference (plain loop) implementations of the graph operators; see ops.h.
#include <dlf/core/status.h>
#include <dlf/network/ops.h>

#include <algorithm>
#include <cmath>
#include <cstring>

namespace dlf::network {

SamePadding ComputeSamePadding(int in, int k, int stride, int dilation) {
  const int out = (in + stride - 1) / stride;
  const int k_eff = (k - 1) * dilation + 1;
  const int total = std::max((out - 1) * stride + k_eff - in, 0);
  return {out, total / 2, total - total / 2};
}

float Softplus(float x) {
  // log(1 + e^x) = max(x, 0) + log1p(e^-|x|)
  return std::max(x, 0.0f) + std::log1p(std::exp(-std::fabs(x)));
}

namespace ref {
namespace {
inline float Act(float v, float slope) { return v > 0 ? v : v * slope; }
}  // namespace

void Conv2D(const Tensor& in, const ConvKernel& k, int stride, int dilation, float slope,
            Tensor* out) {
  DLF_CHECK(in.c() == k.cin && stride >= 1 && dilation >= 1);
  const SamePadding py = ComputeSamePadding(in.h(), k.kh, stride, dilation);
  const SamePadding px = ComputeSamePadding(in.w(), k.kw, stride, dilation);
  out->Reshape(in.n(), py.out, px.out, k.cout);
  std::vector<double> acc(k.cout);
  for (int n = 0; n < in.n(); ++n)
    for (int oy = 0; oy < py.out; ++oy)
      for (int ox = 0; ox < px.out; ++ox) {
        for (int co = 0; co < k.cout; ++co) acc[co] = k.bias ? k.bias[co] : 0.0;
        for (int ky = 0; ky < k.kh; ++ky) {
          const int iy = oy * stride - py.before + ky * dilation;
          if (iy < 0 || iy >= in.h()) continue;
          for (int kx = 0; kx < k.kw; ++kx) {
            const int ix = ox * stride - px.before + kx * dilation;
            if (ix < 0 || ix >= in.w()) continue;
            const float* src = in.pixel(n, iy, ix);
            const float* wk = k.kernel + (static_cast<size_t>(ky) * k.kw + kx) * k.cin * k.cout;
            for (int ci = 0; ci < k.cin; ++ci)
              for (int co = 0; co < k.cout; ++co) acc[co] += double(src[ci]) * wk[ci * k.cout + co];
          }
        }
        float* dst = out->pixel(n, oy, ox);
        for (int co = 0; co < k.cout; ++co) dst[co] = Act(static_cast<float>(acc[co]), slope);
      }
}

void ConvTranspose4x4s2(const Tensor& in, const ConvKernel& k, float slope, Tensor* out) {
  DLF_CHECK(in.c() == k.cin && k.kh == 4 && k.kw == 4);
  const int oh = 2 * in.h(), ow = 2 * in.w();
  std::vector<double> acc(static_cast<size_t>(in.n()) * oh * ow * k.cout, 0.0);
  for (int n = 0; n < in.n(); ++n)
    for (int i = 0; i < in.h(); ++i)
      for (int j = 0; j < in.w(); ++j) {
        const float* src = in.pixel(n, i, j);
        for (int ky = 0; ky < 4; ++ky) {
          const int y = 2 * i + ky - 1;
          if (y < 0 || y >= oh) continue;
          for (int kx = 0; kx < 4; ++kx) {
            const int x = 2 * j + kx - 1;
            if (x < 0 || x >= ow) continue;
            double* a = &acc[((static_cast<size_t>(n) * oh + y) * ow + x) * k.cout];
            // K[ky, kx, co, ci]
            const float* wk = k.kernel + (static_cast<size_t>(ky) * 4 + kx) * k.cout * k.cin;
            for (int co = 0; co < k.cout; ++co)
              for (int ci = 0; ci < k.cin; ++ci) a[co] += double(src[ci]) * wk[co * k.cin + ci];
          }
        }
      }
  out->Reshape(in.n(), oh, ow, k.cout);
  for (size_t idx = 0; idx < out->size(); ++idx) {
    const int co = static_cast<int>(idx % k.cout);
    out->data()[idx] = Act(static_cast<float>(acc[idx] + (k.bias ? k.bias[co] : 0.0)), slope);
  }
}

void NConv(const Tensor& data, const Tensor& conf, const NConvKernel& k, Tensor* out_data,
           Tensor* out_conf) {
  DLF_CHECK(data.SameShape(conf) && data.c() == k.cin);
  Tensor masked(data.n(), data.h(), data.w(), data.c());
  for (size_t i = 0; i < data.size(); ++i) masked.data()[i] = data.data()[i] * conf.data()[i];
  ConvKernel s{k.softplus_kernel, nullptr, 3, 3, k.cin, k.cout};
  Tensor num, den;
  Conv2D(conf, s, 1, 1, kLinear, &den);
  Conv2D(masked, s, 1, 1, kLinear, &num);
  std::vector<double> sums(k.cout, 0.0);
  for (int t = 0; t < 9 * k.cin; ++t)
    for (int co = 0; co < k.cout; ++co) sums[co] += k.softplus_kernel[t * k.cout + co];
  out_data->Reshape(den.n(), den.h(), den.w(), den.c());
  out_conf->Reshape(den.n(), den.h(), den.w(), den.c());
  for (size_t i = 0; i < den.size(); ++i) {
    const int co = static_cast<int>(i % k.cout);
    const float d = den.data()[i];
    out_data->data()[i] = Act(num.data()[i] / (d + 1e-5f) + k.bias[co], 0.2f);
    out_conf->data()[i] = static_cast<float>(d / sums[co]);
  }
}

void ConfMaxPool(const Tensor& data, const Tensor& conf, Tensor* out_data, Tensor* out_conf) {
  DLF_CHECK(data.SameShape(conf));
  const int oh = data.h() / 2, ow = data.w() / 2, C = data.c();
  out_data->Reshape(data.n(), oh, ow, C);
  out_conf->Reshape(data.n(), oh, ow, C);
  for (int n = 0; n < data.n(); ++n)
    for (int y = 0; y < oh; ++y)
      for (int x = 0; x < ow; ++x)
        for (int c = 0; c < C; ++c) {
          int by = 2 * y, bx = 2 * x;
          float best = conf.at(n, by, bx, c);
          // Row-major window order; only a strictly greater value replaces the current one.
          const int oy[4] = {0, 0, 1, 1}, ox[4] = {0, 1, 0, 1};
          int arg = 0;
          for (int q = 1; q < 4; ++q) {
            const float v = conf.at(n, 2 * y + oy[q], 2 * x + ox[q], c);
            if (v > best) {
              best = v;
              arg = q;
            }
          }
          out_conf->at(n, y, x, c) = best;
          out_data->at(n, y, x, c) = data.at(n, by + oy[arg], bx + ox[arg], c);
        }
}

void UpsampleNearest2x(const Tensor& in, Tensor* out) {
  out->Reshape(in.n(), 2 * in.h(), 2 * in.w(), in.c());
  for (int n = 0; n < in.n(); ++n)
    for (int y = 0; y < out->h(); ++y)
      for (int x = 0; x < out->w(); ++x)
        for (int c = 0; c < in.c(); ++c) out->at(n, y, x, c) = in.at(n, y / 2, x / 2, c);
}

void Warp(const Tensor& f2, const Tensor& flow, float scale, Tensor* out) {
  DLF_CHECK(flow.n() == f2.n() && flow.h() == f2.h() && flow.w() == f2.w() && flow.c() >= 2);
  const int H = f2.h(), W = f2.w(), C = f2.c();
  out->Reshape(f2.n(), H, W, C);
  for (int n = 0; n < f2.n(); ++n)
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const float u = flow.at(n, y, x, 0) * scale, v = flow.at(n, y, x, 1) * scale;
        const float fu = std::floor(u), fv = std::floor(v);
        const float ax = u - fu, ay = v - fv;
        const int x0 = x + static_cast<int>(fu), y0 = y + static_cast<int>(fv);
        const int cx0 = std::clamp(x0, 0, W - 1), cx1 = std::clamp(x0 + 1, 0, W - 1);
        const int cy0 = std::clamp(y0, 0, H - 1), cy1 = std::clamp(y0 + 1, 0, H - 1);
        for (int c = 0; c < C; ++c) {
          out->at(n, y, x, c) =
              (1 - ay) * (1 - ax) * f2.at(n, cy0, cx0, c) + (1 - ay) * ax * f2.at(n, cy0, cx1, c) +
              ay * (1 - ax) * f2.at(n, cy1, cx0, c) + ay * ax * f2.at(n, cy1, cx1, c);
        }
      }
}

void CostVolume(const Tensor& f1, const Tensor& f2, float slope, Tensor* out) {
  DLF_CHECK(f1.SameShape(f2));
  const int H = f1.h(), W = f1.w(), C = f1.c();
  out->Reshape(f1.n(), H, W, 81);
  for (int n = 0; n < f1.n(); ++n)
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x)
        for (int dy = -4; dy <= 4; ++dy)
          for (int dx = -4; dx <= 4; ++dx) {
            double s = 0;
            const int yy = y + dy, xx = x + dx;
            if (yy >= 0 && yy < H && xx >= 0 && xx < W)
              for (int c = 0; c < C; ++c) s += double(f1.at(n, y, x, c)) * f2.at(n, yy, xx, c);
            const float mean = static_cast<float>(s / C) / 81.0f;
            out->at(n, y, x, 9 * (dy + 4) + (dx + 4)) = Act(mean, slope);
          }
}

void LeakyRelu(const Tensor& in, float slope, Tensor* out) {
  out->Reshape(in.n(), in.h(), in.w(), in.c());
  for (size_t i = 0; i < in.size(); ++i) out->data()[i] = Act(in.data()[i], slope);
}

void Add(const Tensor& a, const Tensor& b, Tensor* out) {
  DLF_CHECK(a.SameShape(b));
  out->Reshape(a.n(), a.h(), a.w(), a.c());
  for (size_t i = 0; i < a.size(); ++i) out->data()[i] = a.data()[i] + b.data()[i];
}

void Concat(const std::vector<const Tensor*>& parts, Tensor* out) {
  DLF_CHECK(!parts.empty());
  int C = 0;
  for (const Tensor* p : parts) {
    DLF_CHECK(p->n() == parts[0]->n() && p->h() == parts[0]->h() && p->w() == parts[0]->w());
    C += p->c();
  }
  out->Reshape(parts[0]->n(), parts[0]->h(), parts[0]->w(), C);
  for (int n = 0; n < out->n(); ++n)
    for (int y = 0; y < out->h(); ++y)
      for (int x = 0; x < out->w(); ++x) {
        int off = 0;
        for (const Tensor* p : parts) {
          for (int c = 0; c < p->c(); ++c) out->at(n, y, x, off + c) = p->at(n, y, x, c);
          off += p->c();
        }
      }
}

void ResizeBilinearLegacy(const Tensor& in, int out_h, int out_w, Tensor* out) {
  out->Reshape(in.n(), out_h, out_w, in.c());
  const float sy = static_cast<float>(in.h()) / static_cast<float>(out_h);
  const float sx = static_cast<float>(in.w()) / static_cast<float>(out_w);
  for (int n = 0; n < in.n(); ++n)
    for (int y = 0; y < out_h; ++y) {
      const float fy = static_cast<float>(y) * sy;
      const int y0 = static_cast<int>(std::floor(fy));
      const int y1 = std::min(static_cast<int>(std::ceil(fy)), in.h() - 1);
      const float ay = fy - static_cast<float>(y0);
      for (int x = 0; x < out_w; ++x) {
        const float fx = static_cast<float>(x) * sx;
        const int x0 = static_cast<int>(std::floor(fx));
        const int x1 = std::min(static_cast<int>(std::ceil(fx)), in.w() - 1);
        const float ax = fx - static_cast<float>(x0);
        for (int c = 0; c < in.c(); ++c) {
          const float tl = in.at(n, y0, x0, c), tr = in.at(n, y0, x1, c);
          const float bl = in.at(n, y1, x0, c), br = in.at(n, y1, x1, c);
          const float top = tl + (tr - tl) * ax, bottom = bl + (br - bl) * ax;
          out->at(n, y, x, c) = top + (bottom - top) * ay;
        }
      }
    }
}

void ResizeNearestLegacy(const Tensor& in, int out_h, int out_w, Tensor* out) {
  out->Reshape(in.n(), out_h, out_w, in.c());
  const float sy = static_cast<float>(in.h()) / static_cast<float>(out_h);
  const float sx = static_cast<float>(in.w()) / static_cast<float>(out_w);
  for (int n = 0; n < in.n(); ++n)
    for (int y = 0; y < out_h; ++y) {
      const int iy = std::min(static_cast<int>(std::floor(static_cast<float>(y) * sy)), in.h() - 1);
      for (int x = 0; x < out_w; ++x) {
        const int ix =
            std::min(static_cast<int>(std::floor(static_cast<float>(x) * sx)), in.w() - 1);
        std::memcpy(out->pixel(n, y, x), in.pixel(n, iy, ix), sizeof(float) * in.c());
      }
    }
}

}  // namespace ref
}  // namespace dlf::network
