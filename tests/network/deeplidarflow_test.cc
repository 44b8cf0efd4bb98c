// DeepLiDARFlow API: bad inputs give clear errors, edge inputs work, backends and threads agree.
#include <dlf/network/deeplidarflow.h>

#include <dlf/network/safetensors.h>

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <thread>

#include "common/test_util.h"

namespace dlf::network {
namespace {

Widths Small() {
  Widths w;
  w.pyramid = {4, 4, 6, 6, 8, 8};
  w.fusion_depth = 4;
  w.fusion_out = 6;
  w.estimator = {8, 6, 6, 4, 4};
  w.context = {6, 6, 6, 4, 4, 4};
  return w;
}

Weights RandomWeights(unsigned seed) {
  Weights w;
  w.widths = Small();
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-0.4f, 0.4f);
  for (const TensorSpec& s : ExpectedTensors(w.widths)) {
    int64_t n = 1;
    for (int64_t d : s.shape) n *= d;
    std::vector<float> v(n);
    for (float& x : v) x = u(rng);
    w.tensors[s.name] = v;
  }
  return w;
}

struct Frames {
  cv::Mat i0, i1, d0, d1;
};

Frames MakeFrames(int h, int w, unsigned seed, double lidar_fraction = 0.05) {
  std::mt19937 rng(seed);
  Frames f{cv::Mat(h, w, CV_8UC3), cv::Mat(h, w, CV_8UC3), cv::Mat::zeros(h, w, CV_32FC1),
           cv::Mat::zeros(h, w, CV_32FC1)};
  cv::randu(f.i0, 0, 255);
  cv::randu(f.i1, 0, 255);
  std::uniform_real_distribution<float> u(0, 1);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (u(rng) < lidar_fraction) f.d0.at<float>(y, x) = 5 + 60 * u(rng);
      if (u(rng) < lidar_fraction) f.d1.at<float>(y, x) = 5 + 60 * u(rng);
    }
  return f;
}

std::unique_ptr<DeepLiDARFlow> MakeNet(
    NetworkOptions::Backend backend = NetworkOptions::Backend::kOptimized, int threads = 2) {
  NetworkOptions o;
  o.backend = backend;
  o.num_threads = threads;
  auto r = DeepLiDARFlow::Create(RandomWeights(7), o);
  EXPECT_TRUE(r.ok()) << r.message();
  return std::move(r).value();
}

double MaxAbsDiff(const SceneFlow& a, const SceneFlow& b) {
  double m = 0;
  const cv::Mat* pa[4] = {&a.u, &a.v, &a.d0, &a.d1};
  const cv::Mat* pb[4] = {&b.u, &b.v, &b.d0, &b.d1};
  for (int c = 0; c < 4; ++c) m = std::max(m, cv::norm(*pa[c], *pb[c], cv::NORM_INF));
  return m;
}

bool AllFinite(const SceneFlow& s) {
  for (const cv::Mat* p : {&s.u, &s.v, &s.d0, &s.d1})
    if (!cv::checkRange(*p)) return false;
  return true;
}

TEST(DeepLiDARFlowTest, InputSizeRules) {
  EXPECT_EQ(*NetworkInputSize(375, 1242, InputRule::kResize64), cv::Size(1216, 384));
  EXPECT_EQ(*NetworkInputSize(150, 300, InputRule::kResize64), cv::Size(320, 128));
  EXPECT_EQ(*NetworkInputSize(20, 20, InputRule::kResize64), cv::Size(64, 64));  // at least 64
  EXPECT_EQ(*NetworkInputSize(540, 960, InputRule::kCrop64), cv::Size(960, 512));
  EXPECT_FALSE(NetworkInputSize(40, 960, InputRule::kCrop64).ok());
  EXPECT_FALSE(NetworkInputSize(0, 10, InputRule::kResize64).ok());
}

TEST(DeepLiDARFlowTest, OptimisedMatchesReferenceBackend) {
  auto fast_net = MakeNet();
  auto ref_net = MakeNet(NetworkOptions::Backend::kReference);
  Frames f = MakeFrames(70, 130, 1);  // resize64 -> 64x128
  NetworkOutputs of, orf;
  auto a = fast_net->Estimate(f.i0, f.i1, f.d0, f.d1, &of);
  auto b = ref_net->Estimate(f.i0, f.i1, f.d0, f.d1, &orf);
  ASSERT_TRUE(a.ok()) << a.message();
  ASSERT_TRUE(b.ok()) << b.message();
  EXPECT_EQ(a->height(), 70);
  EXPECT_EQ(a->width(), 130);
  EXPECT_TRUE(AllFinite(*a));
  const double scale = cv::norm(b->u, cv::NORM_INF) + 1e-6;
  EXPECT_LT(MaxAbsDiff(*a, *b) / scale, 1e-4);
  for (int p = 0; p < 5; ++p) {
    ASSERT_TRUE(of.flows[p].SameShape(orf.flows[p]));
    EXPECT_EQ(of.flows[p].h(), 64 >> (6 - p));
  }
  EXPECT_EQ(of.confidences[1][4].c(), Small().pyramid[1]);  // K2 of frame t+1
}

// The convolution kernels are per network (NetworkOptions), not a process-wide switch: two
// networks with the direct kernel and with oneDNN (Winograd on / off) run side by side in one
// process and each agrees with the reference backend.
TEST(DeepLiDARFlowTest, KernelChoiceIsPerNetwork) {
  auto ref_net = MakeNet(NetworkOptions::Backend::kReference);
  Frames f = MakeFrames(70, 130, 1);
  auto ref = ref_net->Estimate(f.i0, f.i1, f.d0, f.d1);
  ASSERT_TRUE(ref.ok()) << ref.message();
  const double scale = cv::norm(ref->u, cv::NORM_INF) + 1e-6;
  std::vector<std::unique_ptr<DeepLiDARFlow>> nets;
  for (auto [onednn, winograd] : {std::pair{false, false}, {true, false}, {true, true}}) {
    NetworkOptions o;
    o.use_onednn = onednn;
    o.use_winograd = winograd;
    auto r = DeepLiDARFlow::Create(RandomWeights(7), o);
    ASSERT_TRUE(r.ok()) << r.message();
    nets.push_back(std::move(r).value());
  }
  for (const auto& net : nets) {  // interleaved: no state leaks from one network to another
    auto a = net->Estimate(f.i0, f.i1, f.d0, f.d1);
    ASSERT_TRUE(a.ok()) << a.message();
    EXPECT_LT(MaxAbsDiff(*a, *ref) / scale, 1e-4);
  }
}

TEST(DeepLiDARFlowTest, BadInputsGiveClearErrors) {
  auto net = MakeNet();
  Frames f = MakeFrames(64, 64, 2);
  cv::Mat small_img(32, 64, CV_8UC3, cv::Scalar(0));
  auto r = net->Estimate(f.i0, small_img, f.d0, f.d1);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("different sizes"), std::string::npos) << r.message();
  cv::Mat small_disp(32, 64, CV_32FC1, cv::Scalar(0));
  r = net->Estimate(f.i0, f.i1, f.d0, small_disp);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("disp1"), std::string::npos) << r.message();
  cv::Mat gray(64, 64, CV_8UC1, cv::Scalar(0));
  EXPECT_FALSE(net->Estimate(gray, f.i1, f.d0, f.d1).ok());
  cv::Mat dbl(64, 64, CV_64FC1, cv::Scalar(0));
  EXPECT_FALSE(net->Estimate(f.i0, f.i1, dbl, f.d1).ok());
  cv::Mat inf_disp = f.d0.clone();
  inf_disp.at<float>(3, 4) = std::numeric_limits<float>::infinity();
  r = net->Estimate(f.i0, f.i1, inf_disp, f.d1);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("infinite"), std::string::npos) << r.message();
  // Network-level input: NaN, wrong shape, size not a multiple of 64.
  NetworkOutputs out;
  Tensor bad(2, 64, 64, 4);
  bad.at(1, 5, 5, 3) = std::numeric_limits<float>::quiet_NaN();
  Status s = net->Forward(bad, &out);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("NaN"), std::string::npos);
  EXPECT_FALSE(net->Forward(Tensor(2, 64, 96, 4), &out).ok());
  EXPECT_FALSE(net->Forward(Tensor(1, 64, 64, 4), &out).ok());
  EXPECT_FALSE(net->Forward(Tensor(2, 64, 64, 4), nullptr).ok());
}

TEST(DeepLiDARFlowTest, AllZeroAndNanLidarAreMissing) {
  auto net = MakeNet();
  Frames f = MakeFrames(64, 128, 3);
  cv::Mat zero = cv::Mat::zeros(64, 128, CV_32FC1);
  auto z = net->Estimate(f.i0, f.i1, zero, zero);
  ASSERT_TRUE(z.ok()) << z.message();
  EXPECT_TRUE(AllFinite(*z));
  cv::Mat nan_map(64, 128, CV_32FC1, cv::Scalar(std::numeric_limits<float>::quiet_NaN()));
  cv::Mat neg(64, 128, CV_32FC1, cv::Scalar(-3.0f));
  auto n = net->Estimate(f.i0, f.i1, nan_map, neg);
  ASSERT_TRUE(n.ok()) << n.message();
  EXPECT_EQ(MaxAbsDiff(*z, *n), 0.0);  // NaN and <= 0 count as missing, exactly like 0
  auto with = net->Estimate(f.i0, f.i1, f.d0, f.d1);
  ASSERT_TRUE(with.ok());
  EXPECT_GT(MaxAbsDiff(*z, *with), 0.0);  // the LiDAR does influence the result
}

TEST(DeepLiDARFlowTest, Crop64LeavesBorderNaN) {
  Weights w = RandomWeights(7);
  w.preprocessing.input_rule = InputRule::kCrop64;
  auto net = DeepLiDARFlow::Create(std::move(w));
  ASSERT_TRUE(net.ok());
  Frames f = MakeFrames(70, 64, 4);  // crop 64x64 at row offset 3
  auto r = (*net)->Estimate(f.i0, f.i1, f.d0, f.d1);
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_TRUE(std::isnan(r->u.at<float>(2, 10)));
  EXPECT_FALSE(std::isnan(r->u.at<float>(3, 10)));
  EXPECT_FALSE(std::isnan(r->d1.at<float>(66, 63)));
  EXPECT_TRUE(std::isnan(r->d1.at<float>(67, 0)));
}

TEST(DeepLiDARFlowTest, NetworkPixelFlowIsRescaledToInputPixels) {
  // The same weights, declared in input pixels and in network pixels. A 70x150 frame goes to a
  // 64x128 network input (resize64), so u must scale by 150 / 128 and v by 70 / 64 exactly;
  // d0, d1 must not change. A 64x128 frame is not resized: nothing may change.
  Weights wi = RandomWeights(7);
  Weights wn = RandomWeights(7);
  wn.preprocessing.flow_units = FlowUnits::kNetworkPixels;
  auto in_px = DeepLiDARFlow::Create(std::move(wi));
  auto net_px = DeepLiDARFlow::Create(std::move(wn));
  ASSERT_TRUE(in_px.ok() && net_px.ok());
  Frames f = MakeFrames(70, 150, 5);
  auto a = (*in_px)->Estimate(f.i0, f.i1, f.d0, f.d1);
  auto b = (*net_px)->Estimate(f.i0, f.i1, f.d0, f.d1);
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_GT(cv::norm(a->u, cv::NORM_INF), 1e-3);
  ASSERT_GT(cv::norm(a->v, cv::NORM_INF), 1e-3);
  cv::Mat u_expected = a->u * (150.0 / 128.0), v_expected = a->v * (70.0 / 64.0);
  EXPECT_LE(cv::norm(b->u, u_expected, cv::NORM_INF), 1e-5 * cv::norm(a->u, cv::NORM_INF));
  EXPECT_LE(cv::norm(b->v, v_expected, cv::NORM_INF), 1e-5 * cv::norm(a->v, cv::NORM_INF));
  EXPECT_EQ(cv::norm(b->d0, a->d0, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(b->d1, a->d1, cv::NORM_INF), 0.0);

  Frames g = MakeFrames(64, 128, 6);
  auto c = (*in_px)->Estimate(g.i0, g.i1, g.d0, g.d1);
  auto d = (*net_px)->Estimate(g.i0, g.i1, g.d0, g.d1);
  ASSERT_TRUE(c.ok() && d.ok());
  EXPECT_EQ(MaxAbsDiff(*c, *d), 0.0);
}

TEST(DeepLiDARFlowTest, ConcurrentCallsAndThreadCountsAgree) {
  auto net2 = MakeNet(NetworkOptions::Backend::kOptimized, 2);
  auto net1 = MakeNet(NetworkOptions::Backend::kOptimized, 1);
  Frames a = MakeFrames(64, 128, 5), b = MakeFrames(64, 128, 6);
  auto ra = net1->Estimate(a.i0, a.i1, a.d0, a.d1);
  auto rb = net1->Estimate(b.i0, b.i1, b.d0, b.d1);
  ASSERT_TRUE(ra.ok() && rb.ok());
  Result<SceneFlow> ta = Status::Error("unset"), tb = Status::Error("unset");
  std::thread t1([&] { ta = net2->Estimate(a.i0, a.i1, a.d0, a.d1); });
  std::thread t2([&] { tb = net2->Estimate(b.i0, b.i1, b.d0, b.d1); });
  t1.join();
  t2.join();
  ASSERT_TRUE(ta.ok() && tb.ok());
  const double scale = cv::norm(ra->u, cv::NORM_INF) + 1e-6;
  EXPECT_LT(MaxAbsDiff(*ta, *ra) / scale, 1e-5);
  EXPECT_LT(MaxAbsDiff(*tb, *rb) / scale, 1e-5);
}

// NetworkOptions::release_work_buffers frees the work tensors after each pass: the next
// passes, of another size and of the first again, give the same bits as a network that keeps
// them.
TEST(DeepLiDARFlowTest, ReleasedWorkBuffersGiveTheSameEstimates) {
  NetworkOptions keep, release;
  keep.release_work_buffers = false;
  release.release_work_buffers = true;
  auto nk = DeepLiDARFlow::Create(RandomWeights(7), keep);
  auto nr = DeepLiDARFlow::Create(RandomWeights(7), release);
  ASSERT_TRUE(nk.ok() && nr.ok());
  const Frames a = MakeFrames(64, 128, 5), b = MakeFrames(128, 192, 6);
  for (const Frames* f : {&a, &b, &a}) {
    auto rk = (*nk)->Estimate(f->i0, f->i1, f->d0, f->d1);
    auto rr = (*nr)->Estimate(f->i0, f->i1, f->d0, f->d1);
    ASSERT_TRUE(rk.ok() && rr.ok());
    EXPECT_EQ(MaxAbsDiff(*rk, *rr), 0.0);
  }
}

TEST(DeepLiDARFlowTest, LoadReportsWeightsProblems) {
  auto r = DeepLiDARFlow::Load("/nonexistent/weights.safetensors");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("/nonexistent/weights.safetensors"), std::string::npos);
  NetworkOptions o;
  o.num_threads = 0;
  EXPECT_FALSE(DeepLiDARFlow::Create(RandomWeights(1), o).ok());
}

}  // namespace
}  // namespace dlf::network
