// The optimised operators must compute the same function as the reference ones (random inputs,
// odd sizes, 1 and 2 threads); the reference operators are checked by hand in ops_reference_test.
#include <dlf/network/ops.h>

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

namespace dlf::network {
namespace {

Tensor Random(int n, int h, int w, int c, std::mt19937* rng, float lo = -1, float hi = 1) {
  Tensor t(n, h, w, c);
  std::uniform_real_distribution<float> u(lo, hi);
  for (size_t i = 0; i < t.size(); ++i) t.data()[i] = u(*rng);
  return t;
}

std::vector<float> RandomVec(size_t n, std::mt19937* rng, float scale = 1) {
  std::vector<float> v(n);
  std::uniform_real_distribution<float> u(-scale, scale);
  for (auto& x : v) x = u(*rng);
  return v;
}

// max |a - b| / max(max |b|, tiny)
double RelErr(const Tensor& a, const Tensor& b) {
  EXPECT_TRUE(a.SameShape(b));
  double num = 0, den = 1e-30;
  for (size_t i = 0; i < a.size(); ++i) {
    num = std::max(num, double(std::fabs(a.data()[i] - b.data()[i])));
    den = std::max(den, double(std::fabs(b.data()[i])));
  }
  return num / den;
}

// Runs the test body with oneDNN (when built with it) and with the built-in direct kernel.
class OpsFastConvTest : public ::testing::TestWithParam<bool> {
 protected:
  void SetUp() override {
    if (GetParam() && !fast::HaveOneDnn()) GTEST_SKIP() << "SKIPPED: built without oneDNN";
  }
  // The kernels of this run of the test (per op: no process-wide switch).
  fast::ConvKernels Kernels() const { return {GetParam(), true}; }
};

struct ConvCase {
  int h, w, cin, cout, k, stride, dilation;
};

TEST_P(OpsFastConvTest, ConvMatchesReference) {
  std::mt19937 rng(1);
  const std::vector<ConvCase> cases = {
      {12, 16, 3, 16, 3, 2, 1}, {9, 7, 5, 4, 3, 2, 1},     {10, 12, 17, 33, 3, 1, 1},
      {20, 20, 8, 12, 3, 1, 4}, {24, 18, 6, 10, 3, 1, 16}, {6, 8, 40, 20, 1, 1, 1},
      {5, 3, 1, 16, 3, 1, 1},
  };
  for (const ConvCase& c : cases) {
    for (int threads : {1, 2}) {
      Tensor in = Random(1, c.h, c.w, c.cin, &rng);
      std::vector<float> k = RandomVec(size_t(c.k) * c.k * c.cin * c.cout, &rng, 0.3f);
      std::vector<float> b = RandomVec(c.cout, &rng);
      ConvKernel ck{k.data(), b.data(), c.k, c.k, c.cin, c.cout};
      Tensor ref_out, fast_out;
      ref::Conv2D(in, ck, c.stride, c.dilation, 0.1f, &ref_out);
      fast::ConvOp op;
      op.InitConv(ck, c.stride, c.dilation);
      op.SetKernels(Kernels());
      EXPECT_EQ(op.UsesOneDnn(), GetParam());
      op.Run(in, 0.1f, &fast_out, threads);
      EXPECT_LT(RelErr(fast_out, ref_out), 1e-5)
          << c.h << "x" << c.w << " cin " << c.cin << " s" << c.stride;
      op.Run(in, kLinear, &fast_out, threads);  // second plan (no activation) on the same op
      ref::Conv2D(in, ck, c.stride, c.dilation, kLinear, &ref_out);
      EXPECT_LT(RelErr(fast_out, ref_out), 1e-5);
    }
  }
}

// A random 3x3 stride-1 convolution of the given shape and dilation run by oneDNN with and
// without Winograd, 1 and 2 threads, both activations, against the reference convolution.
// Winograd rounds differently: ~3e-6 of the output's magnitude here.
struct WinogradCase {
  int n, h, w, cin, cout, d;
};
void ExpectMatchesReferenceWithAndWithoutWinograd(const WinogradCase& c, std::mt19937* rng) {
  Tensor in = Random(c.n, c.h, c.w, c.cin, rng);
  std::vector<float> k = RandomVec(size_t(9) * c.cin * c.cout, rng, 0.3f);
  std::vector<float> b = RandomVec(c.cout, rng);
  const ConvKernel ck{k.data(), b.data(), 3, 3, c.cin, c.cout};
  for (float slope : {0.1f, kLinear}) {
    Tensor ref_out;
    ref::Conv2D(in, ck, 1, c.d, slope, &ref_out);
    for (bool winograd : {true, false}) {
      for (int threads : {1, 2}) {
        fast::ConvOp op;
        op.InitConv(ck, 1, c.d);
        op.SetKernels({true, winograd});
        EXPECT_EQ(op.UsesWinograd(), winograd);
        Tensor out;
        op.Run(in, slope, &out, threads);
        ASSERT_TRUE(out.SameShape(ref_out));
        EXPECT_LT(RelErr(out, ref_out), winograd ? 2e-5 : 1e-5)
            << c.n << "x" << c.h << "x" << c.w << " " << c.cin << "->" << c.cout << " d " << c.d
            << " slope " << slope << " winograd " << winograd << " threads " << threads;
      }
    }
  }
}

// Shapes where oneDNN's Winograd F(4x4, 3x3) is used (>= 32 inputs, >= 64 outputs, >= 400
// output pixels): output channels that are not a multiple of 16 exercise the blocked layout's
// padding, batch 2 the batch stride. With Winograd forbidden the same op runs the direct form.
TEST(OpsFastWinogradTest, EligibleConvMatchesReferenceWithAndWithoutWinograd) {
  if (!fast::HaveOneDnn()) GTEST_SKIP() << "SKIPPED: built without oneDNN";
  std::mt19937 rng(5);
  for (const WinogradCase& c : std::vector<WinogradCase>{
           {1, 23, 37, 40, 70, 1}, {2, 20, 24, 32, 64, 1}, {1, 33, 45, 81, 96, 1}})
    ExpectMatchesReferenceWithAndWithoutWinograd(c, &rng);
}

// Dilated 3x3 convolutions whose d * d phase images are large enough for Winograd run in the
// space-to-batch form (an undilated convolution over the phases): input channels a multiple of
// 16 take the direct gather into the blocked layout, others the NHWC copy and oneDNN's reorder;
// a size that d does not divide keeps the dilated direct kernel. Each against the reference.
TEST(OpsFastWinogradTest, DilatedConvMatchesReferenceInTheSpaceToBatchForm) {
  if (!fast::HaveOneDnn()) GTEST_SKIP() << "SKIPPED: built without oneDNN";
  std::mt19937 rng(9);
  for (const WinogradCase& c : std::vector<WinogradCase>{{1, 48, 56, 32, 64, 2},
                                                         {2, 80, 84, 48, 70, 4},
                                                         {1, 48, 56, 40, 64, 2},
                                                         {1, 47, 56, 32, 64, 2},
                                                         {1, 96, 160, 32, 64, 8}})
    ExpectMatchesReferenceWithAndWithoutWinograd(c, &rng);
}

// A chain of convolutions equals the reference convolutions one after the other: Winograd
// layers in a row (217 -> 128 -> 128 -> 96, kept in the blocked layout between them), a narrow
// direct layer breaking the run (96 -> 32), Winograd again (32 -> 64 -> 64 -> 70 -> 64, the run
// broken after the 70-channel output, which has padding channels in the blocked layout), with
// and without Winograd, one or two threads, and a chain of one.
TEST(OpsFastWinogradTest, ConvChainMatchesTheReferenceLayerByLayer) {
  if (!fast::HaveOneDnn()) GTEST_SKIP() << "SKIPPED: built without oneDNN";
  std::mt19937 rng(11);
  const std::vector<int> widths = {217, 128, 128, 96, 32, 64, 64, 70, 64};
  std::vector<std::vector<float>> kernels, biases;
  std::vector<ConvKernel> cks;
  for (size_t i = 0; i + 1 < widths.size(); ++i) {
    kernels.push_back(RandomVec(size_t(9) * widths[i] * widths[i + 1], &rng, 0.1f));
    biases.push_back(RandomVec(widths[i + 1], &rng));
  }
  for (size_t i = 0; i + 1 < widths.size(); ++i)
    cks.push_back({kernels[i].data(), biases[i].data(), 3, 3, widths[i], widths[i + 1]});
  for (int n : {1, 2}) {
    Tensor in = Random(n, 24, 36, widths[0], &rng);
    for (size_t len : {cks.size(), size_t(1)}) {
      Tensor ref_a, ref_b;
      const Tensor* cur = &in;
      for (size_t i = 0; i < len; ++i) {
        Tensor* dst = i % 2 ? &ref_b : &ref_a;
        ref::Conv2D(*cur, cks[i], 1, 1, 0.1f, dst);
        cur = dst;
      }
      for (bool winograd : {true, false}) {
        for (int threads : {1, 2}) {
          std::vector<fast::ConvOp> ops(len);
          std::vector<fast::ConvOp*> ptrs;
          for (size_t i = 0; i < len; ++i) {
            ops[i].InitConv(cks[i], 1, 1);
            ops[i].SetKernels({true, winograd});
            ptrs.push_back(&ops[i]);
          }
          Tensor temp, out;
          fast::ConvOp::RunChain(ptrs, in, 0.1f, &temp, &out, threads);
          ASSERT_TRUE(out.SameShape(*cur));
          EXPECT_LT(RelErr(out, *cur), winograd ? 5e-5 : 1e-5)
              << "n " << n << " length " << len << " winograd " << winograd << " threads "
              << threads;
        }
      }
    }
  }
}

TEST_P(OpsFastConvTest, DeconvMatchesReference) {
  std::mt19937 rng(2);
  // Batch 2 and both activations too: the oneDNN path runs a phase convolution + pixel shuffle.
  for (auto [n, h, w, cin, cout] : std::vector<std::array<int, 5>>{
           {1, 3, 5, 4, 4}, {1, 6, 7, 32, 4}, {1, 4, 4, 19, 13}, {2, 5, 9, 16, 24}}) {
    Tensor in = Random(n, h, w, cin, &rng);
    std::vector<float> k = RandomVec(16 * cin * cout, &rng, 0.3f);
    std::vector<float> b = RandomVec(cout, &rng);
    ConvKernel ck{k.data(), b.data(), 4, 4, cin, cout};
    fast::ConvOp op;
    op.InitDeconv(ck);
    op.SetKernels(Kernels());
    for (float slope : {0.1f, kLinear})
      for (int threads : {1, 2}) {
        Tensor ref_out, fast_out;
        ref::ConvTranspose4x4s2(in, ck, slope, &ref_out);
        op.Run(in, slope, &fast_out, threads);
        EXPECT_LT(RelErr(fast_out, ref_out), 1e-5)
            << n << " x " << cin << "->" << cout << " slope " << slope;
      }
  }
}

TEST_P(OpsFastConvTest, NConvMatchesReference) {
  std::mt19937 rng(3);
  for (auto [h, w, cin, cout] : std::vector<std::array<int, 4>>{{8, 10, 1, 16}, {7, 9, 24, 20}}) {
    Tensor data = Random(1, h, w, cin, &rng);
    Tensor conf = Random(1, h, w, cin, &rng, 0, 2);
    for (size_t i = 0; i < conf.size(); i += 3) conf.data()[i] = 0;  // sparse confidence
    std::vector<float> raw = RandomVec(9 * cin * cout, &rng, 2);
    std::vector<float> s(raw.size());
    for (size_t i = 0; i < raw.size(); ++i) s[i] = Softplus(raw[i]);
    std::vector<float> b = RandomVec(cout, &rng);
    NConvKernel nk{s.data(), b.data(), cin, cout};
    Tensor rd, rc, fd, fc, s1, s2;
    ref::NConv(data, conf, nk, &rd, &rc);
    fast::ConvOp op;
    op.InitNConv(nk);
    op.SetKernels(Kernels());
    op.RunNConv(data, conf, &fd, &fc, &s1, &s2, 2);
    EXPECT_LT(RelErr(fd, rd), 1e-5);
    EXPECT_LT(RelErr(fc, rc), 1e-5);
  }
}

INSTANTIATE_TEST_SUITE_P(Backends, OpsFastConvTest, ::testing::Values(true, false),
                         [](const ::testing::TestParamInfo<bool>& i) {
                           return i.param ? "OneDnn" : "Direct";
                         });

TEST(OpsFastTest, ElementwiseOpsMatchReference) {
  std::mt19937 rng(4);
  for (int threads : {1, 2}) {
    Tensor a = Random(1, 10, 14, 7, &rng), b = Random(1, 10, 14, 7, &rng);
    Tensor r, f, r2, f2;
    // Max-pool with many ties (quantised confidence).
    Tensor conf = Random(1, 10, 14, 7, &rng, 0, 3);
    for (size_t i = 0; i < conf.size(); ++i) conf.data()[i] = std::floor(conf.data()[i]);
    ref::ConfMaxPool(a, conf, &r, &r2);
    fast::ConfMaxPool(a, conf, &f, &f2, threads);
    EXPECT_EQ(RelErr(f, r), 0.0);
    EXPECT_EQ(RelErr(f2, r2), 0.0);
    ref::UpsampleNearest2x(a, &r);
    fast::UpsampleNearest2x(a, &f, threads);
    EXPECT_EQ(RelErr(f, r), 0.0);
    ref::Add(a, b, &r);
    fast::Add(a, b, &f, threads);
    EXPECT_EQ(RelErr(f, r), 0.0);
    ref::Concat({&a, &b, &conf}, &r);
    fast::Concat({&a, &b, &conf}, &f, threads);
    EXPECT_EQ(RelErr(f, r), 0.0);
    Tensor flow = Random(1, 10, 14, 4, &rng, -6, 6);
    ref::Warp(a, flow, 1.25f, &r);
    fast::Warp(a, flow, 1.25f, &f, threads);
    EXPECT_LT(RelErr(f, r), 1e-6);
    Tensor f1 = Random(1, 11, 13, 64, &rng), g = Random(1, 11, 13, 64, &rng);
    ref::CostVolume(f1, g, 0.1f, &r);
    fast::CostVolume(f1, g, 0.1f, &f, threads);
    EXPECT_LT(RelErr(f, r), 1e-5);
    ref::ResizeBilinearLegacy(a, 37, 21, &r);
    fast::ResizeBilinearLegacy(a, 37, 21, &f, threads);
    EXPECT_EQ(RelErr(f, r), 0.0);
    ref::ResizeNearestLegacy(a, 7, 29, &r);
    fast::ResizeNearestLegacy(a, 7, 29, &f, threads);
    EXPECT_EQ(RelErr(f, r), 0.0);
  }
}

}  // namespace
}  // namespace dlf::network
