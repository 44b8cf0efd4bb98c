// Hand-computed cases for the reference operators (reference-network.md section 2).
#include <dlf/network/ops.h>

#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <vector>

namespace dlf::network {
namespace {

Tensor Make(int n, int h, int w, int c, const std::vector<float>& v) {
  Tensor t(n, h, w, c);
  EXPECT_EQ(v.size(), t.size());
  for (size_t i = 0; i < v.size(); ++i) t.data()[i] = v[i];
  return t;
}

TEST(OpsReferenceTest, SamePadding) {
  SamePadding p = ComputeSamePadding(8, 3, 2, 1);  // stride 2, even input: 0 before, 1 after
  EXPECT_EQ(p.out, 4);
  EXPECT_EQ(p.before, 0);
  EXPECT_EQ(p.after, 1);
  p = ComputeSamePadding(7, 3, 2, 1);
  EXPECT_EQ(p.out, 4);
  EXPECT_EQ(p.before, 1);
  EXPECT_EQ(p.after, 1);
  p = ComputeSamePadding(10, 3, 1, 4);  // dilation d: pad d each side
  EXPECT_EQ(p.out, 10);
  EXPECT_EQ(p.before, 4);
  EXPECT_EQ(p.after, 4);
  p = ComputeSamePadding(10, 1, 1, 1);
  EXPECT_EQ(p.before + p.after, 0);
}

TEST(OpsReferenceTest, Stride2ConvUsesAsymmetricPadding) {
  // 4x4 input 1..16, 3x3 kernel of ones, bias -60, lrelu 0.1.
  std::vector<float> v(16);
  for (int i = 0; i < 16; ++i) v[i] = float(i + 1);
  Tensor in = Make(1, 4, 4, 1, v);
  std::vector<float> k(9, 1.0f);
  float b = -60.0f;
  Tensor out;
  ref::Conv2D(in, {k.data(), &b, 3, 3, 1, 1}, 2, 1, 0.1f, &out);
  ASSERT_EQ(out.h(), 2);
  ASSERT_EQ(out.w(), 2);
  // Windows rows/cols {0,1,2} and {2,3,pad}: sums 54, 45, 72, 54.
  EXPECT_FLOAT_EQ(out.at(0, 0, 0, 0), -0.6f);
  EXPECT_FLOAT_EQ(out.at(0, 0, 1, 0), -1.5f);
  EXPECT_FLOAT_EQ(out.at(0, 1, 0, 0), 12.0f);
  EXPECT_FLOAT_EQ(out.at(0, 1, 1, 0), -0.6f);
}

TEST(OpsReferenceTest, DilatedConvAndKernelLayout) {
  // Impulse at the centre of a 5x5 image, kernel k[ky][kx] = 10*ky + kx, dilation 2:
  // out[y,x] = k[(4-y)/2][(4-x)/2] where both are integers, else 0.
  Tensor in(1, 5, 5, 1);
  in.at(0, 2, 2, 0) = 1.0f;
  std::vector<float> k(9);
  for (int ky = 0; ky < 3; ++ky)
    for (int kx = 0; kx < 3; ++kx) k[ky * 3 + kx] = float(10 * ky + kx);
  Tensor out;
  ref::Conv2D(in, {k.data(), nullptr, 3, 3, 1, 1}, 1, 2, kLinear, &out);
  EXPECT_EQ(out.at(0, 0, 0, 0), 22.0f);
  EXPECT_EQ(out.at(0, 2, 2, 0), 11.0f);
  EXPECT_EQ(out.at(0, 4, 4, 0), 0.0f);
  EXPECT_EQ(out.at(0, 0, 4, 0), 20.0f);
  EXPECT_EQ(out.at(0, 4, 0, 0), 2.0f);
  EXPECT_EQ(out.at(0, 1, 1, 0), 0.0f);

  // 1x1 conv, cin 2 -> cout 3, kernel [1,1,cin,cout]: out[co] = sum_ci in[ci] K[ci][co] + b.
  Tensor px = Make(1, 1, 1, 2, {2.0f, -1.0f});
  std::vector<float> k2 = {1, 2, 3, /*ci=1*/ 10, 20, 30};
  std::vector<float> b2 = {0.5f, 0, 0};
  ref::Conv2D(px, {k2.data(), b2.data(), 1, 1, 2, 3}, 1, 1, kLinear, &out);
  EXPECT_FLOAT_EQ(out.at(0, 0, 0, 0), 2 - 10 + 0.5f);
  EXPECT_FLOAT_EQ(out.at(0, 0, 0, 1), 4 - 20);
  EXPECT_FLOAT_EQ(out.at(0, 0, 0, 2), 6 - 30);
}

TEST(OpsReferenceTest, TransposedConv) {
  // One input pixel: out[y,x] = K[y+1][x+1].
  std::vector<float> k(16);
  for (int ky = 0; ky < 4; ++ky)
    for (int kx = 0; kx < 4; ++kx) k[ky * 4 + kx] = float(10 * ky + kx);
  Tensor one = Make(1, 1, 1, 1, {1.0f});
  Tensor out;
  ref::ConvTranspose4x4s2(one, {k.data(), nullptr, 4, 4, 1, 1}, kLinear, &out);
  ASSERT_EQ(out.h(), 2);
  ASSERT_EQ(out.w(), 2);
  EXPECT_EQ(out.at(0, 0, 0, 0), 11.0f);
  EXPECT_EQ(out.at(0, 0, 1, 0), 12.0f);
  EXPECT_EQ(out.at(0, 1, 0, 0), 21.0f);
  EXPECT_EQ(out.at(0, 1, 1, 0), 22.0f);
  // Two pixels (a=1, b=2) in a row overlap at output x=1: a*K[1][2] + b*K[1][0] = 12 + 20.
  Tensor two = Make(1, 1, 2, 1, {1.0f, 2.0f});
  float bias = 0.5f;
  ref::ConvTranspose4x4s2(two, {k.data(), &bias, 4, 4, 1, 1}, kLinear, &out);
  ASSERT_EQ(out.w(), 4);
  EXPECT_FLOAT_EQ(out.at(0, 0, 1, 0), 32.5f);
  EXPECT_FLOAT_EQ(out.at(0, 0, 0, 0), 11.5f);          // a*K[1][1]
  EXPECT_FLOAT_EQ(out.at(0, 0, 3, 0), 2 * 12 + 0.5f);  // b*K[1][2]
  // Channel layout [ky,kx,cout,cin]: cin 2 -> cout 3 at tap (1,1).
  std::vector<float> k3(16 * 6, 0.0f);
  for (int co = 0; co < 3; ++co)
    for (int ci = 0; ci < 2; ++ci) k3[(1 * 4 + 1) * 6 + co * 2 + ci] = float(co * 10 + ci + 1);
  Tensor px = Make(1, 1, 1, 2, {1.0f, 100.0f});
  ref::ConvTranspose4x4s2(px, {k3.data(), nullptr, 4, 4, 2, 3}, 0.1f, &out);
  EXPECT_FLOAT_EQ(out.at(0, 0, 0, 0), 1 + 200.0f);
  EXPECT_FLOAT_EQ(out.at(0, 0, 0, 2), 21 + 2200.0f);
  EXPECT_FLOAT_EQ(out.at(0, 1, 1, 1), 0.0f);
}

TEST(OpsReferenceTest, NConvHandCase) {
  // Raw W = 0 -> S = ln 2 everywhere. 4x4 image, one confident pixel (1,1) with value 5.
  EXPECT_FLOAT_EQ(Softplus(0.0f), std::log(2.0f));
  EXPECT_FLOAT_EQ(Softplus(100.0f), 100.0f);
  EXPECT_NEAR(Softplus(-100.0f), std::exp(-100.0f), 1e-45);
  const float s = std::log(2.0f);
  std::vector<float> S(9, s);
  float b = -1.0f;
  Tensor data(1, 4, 4, 1), conf(1, 4, 4, 1);
  data.at(0, 1, 1, 0) = 5.0f;
  conf.at(0, 1, 1, 0) = 1.0f;
  data.at(0, 3, 3, 0) = 7.0f;  // not confident: must be ignored
  Tensor od, oc;
  ref::NConv(data, conf, {S.data(), &b, 1, 1}, &od, &oc);
  const float inside = 5.0f * s / (s + 1e-5f) - 1.0f;
  EXPECT_NEAR(od.at(0, 0, 0, 0), inside, 1e-5);
  EXPECT_NEAR(od.at(0, 2, 2, 0), inside, 1e-5);
  EXPECT_NEAR(oc.at(0, 2, 2, 0), 1.0f / 9.0f, 1e-7);
  // (3,3) sees no confidence: lrelu_0.2(b) = -0.2, confidence 0.
  EXPECT_FLOAT_EQ(od.at(0, 3, 3, 0), -0.2f);
  EXPECT_EQ(oc.at(0, 3, 3, 0), 0.0f);
}

TEST(OpsReferenceTest, ConfMaxPoolTieBreakAndGather) {
  // Window conf (row-major) = 0.5, 0.7, 0.7, 0.1 -> first max (top-right), data 2.
  Tensor conf = Make(1, 2, 4, 1, {0.5f, 0.7f, 0, 0, 0.7f, 0.1f, 0, 0});
  Tensor data = Make(1, 2, 4, 1, {1, 2, 5, 6, 3, 4, 7, 8});
  Tensor od, oc;
  ref::ConfMaxPool(data, conf, &od, &oc);
  ASSERT_EQ(od.w(), 2);
  EXPECT_EQ(oc.at(0, 0, 0, 0), 0.7f);
  EXPECT_EQ(od.at(0, 0, 0, 0), 2.0f);
  EXPECT_EQ(oc.at(0, 0, 1, 0), 0.0f);  // all zero -> top-left data
  EXPECT_EQ(od.at(0, 0, 1, 0), 5.0f);
  // Per channel: channel 1 argmax at bottom-right.
  Tensor c2 = Make(1, 2, 2, 2, {1, 0, 0, 0, 0, 0, 0, 3});
  Tensor d2 = Make(1, 2, 2, 2, {10, 20, 30, 40, 50, 60, 70, 80});
  ref::ConfMaxPool(d2, c2, &od, &oc);
  EXPECT_EQ(od.at(0, 0, 0, 0), 10.0f);
  EXPECT_EQ(od.at(0, 0, 0, 1), 80.0f);
  EXPECT_EQ(oc.at(0, 0, 0, 1), 3.0f);
}

TEST(OpsReferenceTest, UpsampleNearest) {
  Tensor in = Make(1, 1, 2, 1, {1, 2});
  Tensor out;
  ref::UpsampleNearest2x(in, &out);
  ASSERT_EQ(out.h(), 2);
  ASSERT_EQ(out.w(), 4);
  EXPECT_EQ(out.at(0, 1, 1, 0), 1.0f);
  EXPECT_EQ(out.at(0, 0, 2, 0), 2.0f);
  EXPECT_EQ(out.at(0, 1, 3, 0), 2.0f);
}

TEST(OpsReferenceTest, WarpBilinearWithClamping) {
  // f2[y,x] = 10y + x on 3x4: bilinear interpolation of a linear function is exact inside.
  std::vector<float> v;
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 4; ++x) v.push_back(float(10 * y + x));
  Tensor f2 = Make(1, 3, 4, 1, v);
  Tensor flow(1, 3, 4, 4);
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 4; ++x) {
      flow.at(0, y, x, 0) = 0.25f;   // u * scale 2 = 0.5
      flow.at(0, y, x, 1) = 0.125f;  // v * 2 = 0.25
      flow.at(0, y, x, 2) = 99.0f;   // channels 2, 3 unused
    }
  flow.at(0, 1, 0, 0) = -0.75f;  // u = -1.5 at (x=0, y=1): both x corners clamp to 0
  Tensor out;
  ref::Warp(f2, flow, 2.0f, &out);
  EXPECT_FLOAT_EQ(out.at(0, 0, 0, 0), 3.0f);  // 10*0.25 + 0.5
  EXPECT_FLOAT_EQ(out.at(0, 0, 1, 0), 4.0f);
  EXPECT_FLOAT_EQ(out.at(0, 2, 3, 0), 23.0f);  // all corners clamp to (2,3)
  // x corners -2,-1 -> 0 with a_x = 0.5: rows 1 (0.75) and 2 (0.25) -> 10*1.25 = 12.5
  EXPECT_FLOAT_EQ(out.at(0, 1, 0, 0), 12.5f);
  // Right edge x=3: x0=3, x1=4->3, weights unchanged -> 10*(0.25)+3 at y=0.
  EXPECT_FLOAT_EQ(out.at(0, 0, 3, 0), 5.5f);
}

TEST(OpsReferenceTest, CostVolumeOrderAndNormalisation) {
  // 9x9, C = 2. f2[y,x] = (9y + x, 1). f1 at centre (4,4) = (1, 2).
  Tensor f1(1, 9, 9, 2), f2(1, 9, 9, 2);
  for (int y = 0; y < 9; ++y)
    for (int x = 0; x < 9; ++x) {
      f2.at(0, y, x, 0) = float(9 * y + x);
      f2.at(0, y, x, 1) = 1.0f;
    }
  f1.at(0, 4, 4, 0) = 1.0f;
  f1.at(0, 4, 4, 1) = 2.0f;
  f1.at(0, 0, 0, 0) = 1.0f;   // corner pixel: only non-negative offsets are inside
  f1.at(0, 8, 0, 0) = -1.0f;  // negative correlation -> slope 0.1
  Tensor cv;
  ref::CostVolume(f1, f2, 0.1f, &cv);
  ASSERT_EQ(cv.c(), 81);
  // k = 9*(dy+4) + (dx+4) reads f2[4+dy, 4+dx] = 9*(4+dy) + (4+dx) = k.
  for (int k : {0, 1, 9, 40, 80})
    EXPECT_FLOAT_EQ(cv.at(0, 4, 4, k), float(k + 2) / 2.0f / 81.0f) << k;
  EXPECT_EQ(cv.at(0, 0, 0, 0), 0.0f);                                 // (-4,-4) outside
  EXPECT_FLOAT_EQ(cv.at(0, 0, 0, 80), 40.0f / 2.0f / 81.0f);          // f2[4,4] = 40
  EXPECT_FLOAT_EQ(cv.at(0, 0, 0, 41), 1.0f / 2.0f / 81.0f);           // (0,+1): f2[0,1] = 1
  EXPECT_FLOAT_EQ(cv.at(0, 8, 0, 40), -0.1f * 72.0f / 2.0f / 81.0f);  // f2[8,0] = 72
}

TEST(OpsReferenceTest, LeakyReluAddConcat) {
  Tensor a = Make(1, 1, 1, 3, {-2, 0, 3});
  Tensor out;
  ref::LeakyRelu(a, 0.2f, &out);
  EXPECT_FLOAT_EQ(out.data()[0], -0.4f);
  EXPECT_EQ(out.data()[2], 3.0f);
  Tensor b = Make(1, 1, 1, 3, {1, 1, 1});
  ref::Add(a, b, &out);
  EXPECT_EQ(out.data()[0], -1.0f);
  Tensor c = Make(1, 1, 2, 1, {7, 8});
  Tensor d = Make(1, 1, 2, 2, {1, 2, 3, 4});
  ref::Concat({&c, &d}, &out);
  ASSERT_EQ(out.c(), 3);
  EXPECT_EQ(std::vector<float>(out.data(), out.data() + 6), (std::vector<float>{7, 1, 2, 8, 3, 4}));
}

TEST(OpsReferenceTest, LegacyBilinearResize) {
  Tensor in = Make(1, 2, 2, 1, {0, 1, 2, 3});
  Tensor out;
  ref::ResizeBilinearLegacy(in, 4, 4, &out);
  // Top-left aligned grid: src = dst * 0.5, last rows/cols replicate the border.
  EXPECT_FLOAT_EQ(out.at(0, 0, 0, 0), 0.0f);
  EXPECT_FLOAT_EQ(out.at(0, 0, 1, 0), 0.5f);
  EXPECT_FLOAT_EQ(out.at(0, 1, 0, 0), 1.0f);
  EXPECT_FLOAT_EQ(out.at(0, 1, 1, 0), 1.5f);
  EXPECT_FLOAT_EQ(out.at(0, 3, 3, 0), 3.0f);
  EXPECT_FLOAT_EQ(out.at(0, 0, 3, 0), 1.0f);
  // Integer downsampling picks in[2y, 2x].
  std::vector<float> v(16);
  for (int i = 0; i < 16; ++i) v[i] = float(i);
  Tensor big = Make(1, 4, 4, 1, v);
  ref::ResizeBilinearLegacy(big, 2, 2, &out);
  EXPECT_EQ(std::vector<float>(out.data(), out.data() + 4), (std::vector<float>{0, 2, 8, 10}));
}

TEST(OpsReferenceTest, LegacyNearestResizeKittiSize) {
  // 375x1242 -> 384x1216 duplicates 9 rows and drops 26 columns (spec section 1.3).
  Tensor in(1, 375, 1242, 1);
  for (int y = 0; y < 375; ++y)
    for (int x = 0; x < 1242; ++x) in.at(0, y, x, 0) = float(y * 10000 + x);
  Tensor out;
  ref::ResizeNearestLegacy(in, 384, 1216, &out);
  std::set<int> rows, cols;
  for (int y = 0; y < 384; ++y) rows.insert(int(out.at(0, y, 0, 0)) / 10000);
  for (int x = 0; x < 1216; ++x) cols.insert(int(out.at(0, 0, x, 0)) % 10000);
  EXPECT_EQ(rows.size(), 375u);                         // every row kept, 384 - 375 = 9 duplicates
  EXPECT_EQ(cols.size(), 1216u);                        // 1242 - 1216 = 26 columns dropped
  EXPECT_EQ(out.at(0, 0, 0, 0), 0.0f);                  // top-left aligned
  EXPECT_EQ(int(out.at(0, 0, 1215, 0)) % 10000, 1240);  // floor(1215 * 1242/1216) = 1240
  Tensor small = Make(1, 3, 1, 1, {1, 2, 3});
  ref::ResizeNearestLegacy(small, 2, 1, &out);  // s = 1.5: rows 0 and floor(1.5) = 1
  EXPECT_EQ(out.at(0, 1, 0, 0), 2.0f);
}

}  // namespace
}  // namespace dlf::network
