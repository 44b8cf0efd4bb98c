// C++ vs PyTorch parity on the fixtures of network/FORMAT.md (written by
// network/training/make_parity_fixtures.py, an independent implementation of the spec).
//
// Relative error per tensor: max_i |native_i - torch_i| / max_i |torch_i|; required <= 1e-4.
// Fixtures come from $DLF_PARITY_FIXTURES or <build>/fixtures/parity; the tests skip visibly
// when they are absent.
#include <dlf/network/deeplidarflow.h>
#include <dlf/network/safetensors.h>

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

namespace dlf::network {
namespace {

constexpr double kMaxRelErr = 1e-4;

std::string FixtureDir() {
  if (const char* e = std::getenv("DLF_PARITY_FIXTURES")) return e;
  return DLF_BUILD_DIR "/fixtures/parity";
}

#define REQUIRE_FIXTURES()                                    \
  const std::string dir = FixtureDir();                       \
  if (!std::filesystem::exists(dir + "/weights.safetensors")) \
  GTEST_SKIP()                                                \
      << "SKIPPED: parity fixtures not found in " << dir      \
      << " (run network/training/make_parity_fixtures.py --out DIR, set DLF_PARITY_FIXTURES)"

double RelErr(const float* native, const std::vector<float>& torch, size_t n) {
  double num = 0, den = 0;
  for (size_t i = 0; i < n; ++i) {
    num = std::max(num, std::fabs(double(native[i]) - torch[i]));
    den = std::max(den, std::fabs(double(torch[i])));
  }
  return den > 0 ? num / den : num;
}

void CheckTensor(const std::string& name, const Tensor& native, const TensorData& torch) {
  ASSERT_EQ(torch.values.size(), native.size()) << name << ": element count";
  ASSERT_EQ(torch.shape.back(), native.c()) << name;
  const double e = RelErr(native.data(), torch.values, native.size());
  std::printf("  %-9s max rel err %.3g\n", name.c_str(), e);
  EXPECT_LE(e, kMaxRelErr) << name;
}

void RunGraphCase(const std::string& dir, const std::string& file,
                  NetworkOptions::Backend backend) {
  NetworkOptions opt;
  opt.backend = backend;
  auto net = DeepLiDARFlow::Load(dir + "/weights.safetensors", opt);
  ASSERT_TRUE(net.ok()) << net.message();
  auto fx = ReadSafeTensors(dir + "/" + file);
  ASSERT_TRUE(fx.ok()) << fx.message();
  const TensorData& in = fx->tensors.at("input");
  ASSERT_EQ(in.shape.size(), 5u);
  const int H = int(in.shape[2]), W = int(in.shape[3]);
  Tensor input(2, H, W, 4);
  std::copy(in.values.begin(), in.values.end(), input.data());
  NetworkOutputs out;
  ASSERT_TRUE((*net)->Forward(input, &out).ok());
  std::printf("%s (%s):\n", file.c_str(),
              backend == NetworkOptions::Backend::kReference ? "reference" : "optimised");
  const char* names[5] = {"flow6", "flow5", "flow4", "flow3", "flow2"};
  for (int p = 0; p < 5; ++p) CheckTensor(names[p], out.flows[p], fx->tensors.at(names[p]));
  CheckTensor("refined2", out.refined2, fx->tensors.at("refined2"));
  CheckTensor("output", out.output, fx->tensors.at("output"));
}

TEST(ParityTest, Graph128x256Optimised) {
  REQUIRE_FIXTURES();
  RunGraphCase(dir, "case_128x256.safetensors", NetworkOptions::Backend::kOptimized);
}

TEST(ParityTest, Graph192x320Optimised) {
  REQUIRE_FIXTURES();
  RunGraphCase(dir, "case_192x320.safetensors", NetworkOptions::Backend::kOptimized);
}

TEST(ParityTest, Graph128x256Reference) {
  REQUIRE_FIXTURES();
  RunGraphCase(dir, "case_128x256.safetensors", NetworkOptions::Backend::kReference);
}

TEST(ParityTest, RawPreprocessingResize64) {
  REQUIRE_FIXTURES();
  auto net = DeepLiDARFlow::Load(dir + "/weights.safetensors");
  ASSERT_TRUE(net.ok()) << net.message();
  auto fx = ReadSafeTensors(dir + "/case_raw_150x300.safetensors");
  ASSERT_TRUE(fx.ok()) << fx.message();
  auto to_image = [&](const std::string& n) {
    const TensorData& t = fx->tensors.at(n);
    cv::Mat m(int(t.shape[0]), int(t.shape[1]), CV_8UC3);
    for (size_t i = 0; i < t.values.size(); ++i) m.data[i] = static_cast<uint8_t>(t.values[i]);
    return m;
  };
  auto to_disp = [&](const std::string& n) {
    const TensorData& t = fx->tensors.at(n);
    cv::Mat m(int(t.shape[0]), int(t.shape[1]), CV_32FC1);
    std::copy(t.values.begin(), t.values.end(), m.ptr<float>());
    return m;
  };
  auto sf =
      (*net)->Estimate(to_image("image0"), to_image("image1"), to_disp("disp0"), to_disp("disp1"));
  ASSERT_TRUE(sf.ok()) << sf.message();
  ASSERT_EQ(sf->height(), 150);
  ASSERT_EQ(sf->width(), 300);
  Tensor native(1, 150, 300, 4);
  const cv::Mat* planes[4] = {&sf->u, &sf->v, &sf->d0, &sf->d1};
  for (int y = 0; y < 150; ++y)
    for (int x = 0; x < 300; ++x)
      for (int c = 0; c < 4; ++c) native.at(0, y, x, c) = planes[c]->at<float>(y, x);
  std::printf("case_raw_150x300 (resize64 -> 128x320):\n");
  CheckTensor("output", native, fx->tensors.at("output"));
}

}  // namespace
}  // namespace dlf::network
