// Tests of the TensorFlow checkpoint converter (dlf/network/tf_convert.h) on bundles written
// by the test-only writer: the variable list against reference-network.md section 10 (a copy
// of the spec's list is committed in tests/network/data), byte-exact conversion of every
// variable under each accepted naming of the frame-(t+1) biases, every rejection case, and an
// end-to-end check: PyTorch-reference weights -> TF bundle -> converter -> native engine,
// compared with the PyTorch reference's outputs.
#include <dlf/network/deeplidarflow.h>
#include <dlf/network/safetensors.h>
#include <dlf/network/tf_convert.h>
#include <dlf/network/weights.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "common/test_util.h"
#include "network/tf_bundle_writer.h"

namespace dlf::network {
namespace {

namespace fs = std::filesystem;
using dlf::testing::FakeTensor;
using dlf::testing::FloatTensor;
using ::testing::HasSubstr;

TfConvertOptions KittiOptions() {
  TfConvertOptions o;
  o.dataset = "KITTI";
  return o;
}

TfConvertOptions Ft3dOptions() {
  TfConvertOptions o;
  o.dataset = "FT3D";
  return o;
}

const std::string kP = "model/guidance_network/";

// The bundles here are tens of MB each: every temp folder is removed when the tests end.
std::vector<std::string>& TempDirs() {
  static std::vector<std::string> dirs;
  return dirs;
}
std::string TempDir(const std::string& tag) {
  TempDirs().push_back(dlf::testing::MakeTempDir(tag));
  return TempDirs().back();
}
class RemoveTempDirs : public ::testing::Environment {
 public:
  void TearDown() override {
    for (const auto& d : TempDirs()) {
      std::error_code ec;
      fs::remove_all(d, ec);
    }
  }
};
const auto* const kRemoveTempDirs = ::testing::AddGlobalTestEnvironment(new RemoveTempDirs);

// The spec's list, parsed from the committed copy: "name, [d0, d1, ...]" per line.
std::vector<std::pair<std::string, std::vector<int64_t>>> SpecList() {
  std::ifstream in(dlf::testing::SourceDir() +
                   "/tests/network/data/reference_network_section10.txt");
  std::vector<std::pair<std::string, std::vector<int64_t>>> out;
  std::string line;
  while (std::getline(in, line)) {
    const size_t comma = line.find(", [");
    if (comma == std::string::npos) continue;
    std::vector<int64_t> shape;
    std::stringstream ss(line.substr(comma + 3));
    int64_t d;
    char sep;
    while (ss >> d) {
      shape.push_back(d);
      ss >> sep;
    }
    out.emplace_back(line.substr(0, comma), shape);
  }
  return out;
}

// Known value of element k of the i-th variable: integer part i+1 identifies the tensor.
float KnownValue(size_t i, size_t k) {
  return static_cast<float>(i + 1) + static_cast<float>(k % 1024) / 1024.f;
}

struct BundleSpec {
  TfT1BiasNaming naming = TfT1BiasNaming::kScopeSuffix;
  bool snappy = false;
  bool with_optimizer = false;    // Adam slots + train/ bookkeeping
  std::set<std::string> drop;     // canonical names to leave out
  std::vector<FakeTensor> extra;  // added as is
};

// Writes a bundle holding every section-10 variable (KnownValue), named per `spec`.
std::string WriteFullBundle(const std::string& tag, const BundleSpec& spec,
                            const std::string& name = "DeepLiDARFlow-KITTI") {
  const std::string dir = TempDir(tag);
  std::vector<FakeTensor> ts;
  const auto& vars = DeepLiDARFlowTfVariables();
  for (size_t i = 0; i < vars.size(); ++i) {
    const bool dropped = spec.drop.count(vars[i].name) > 0;  // its slots stay, if any
    int64_t n = 1;
    for (int64_t d : vars[i].shape) n *= d;
    std::vector<float> v(static_cast<size_t>(n));
    for (size_t k = 0; k < v.size(); ++k) v[k] = KnownValue(i, k);
    const std::string key =
        vars[i].frame_t1_bias ? TfT1BiasCheckpointName(vars[i].name, spec.naming) : vars[i].name;
    if (!dropped) ts.push_back(FloatTensor(key, vars[i].shape, v));
    if (spec.with_optimizer) {
      for (float& x : v) x = -x;  // slots hold other values: picking one by mistake shows
      ts.push_back(FloatTensor(key + "/Adam_optimizer", vars[i].shape, v));
      ts.push_back(FloatTensor(key + "/Adam_optimizer_1", vars[i].shape, v));
    }
  }
  if (spec.with_optimizer) {
    ts.push_back(FloatTensor("train/beta1_power", {}, {0.9f}));
    ts.push_back(FloatTensor("train/beta2_power", {}, {0.999f}));
    FakeTensor step;
    step.name = "train/global_step";
    step.dtype = 9;  // DT_INT64
    step.bytes = std::string(8, '\0');
    ts.push_back(step);
  }
  for (const auto& e : spec.extra) ts.push_back(e);
  dlf::testing::BundleWriterOptions opt;
  opt.snappy = spec.snappy;
  opt.entries_per_block = 37;
  opt.restart_interval = 16;
  EXPECT_TRUE(dlf::testing::WriteTestBundle(dir + "/" + name, ts, opt));
  return dir + "/" + name;
}

// --- The variable list ---
TEST(TfConvertVariablesTest, MatchSpecSection10InOrder) {
  const auto spec = SpecList();
  const auto& vars = DeepLiDARFlowTfVariables();
  ASSERT_EQ(spec.size(), 257u) << "tests/network/data/reference_network_section10.txt unreadable?";
  ASSERT_EQ(vars.size(), 257u);
  int t1 = 0;
  for (size_t i = 0; i < vars.size(); ++i) {
    EXPECT_EQ(vars[i].name, spec[i].first) << i;
    EXPECT_EQ(vars[i].shape, spec[i].second) << vars[i].name;
    t1 += vars[i].frame_t1_bias;
    EXPECT_EQ(vars[i].frame_t1_bias, vars[i].name.find("_1/") != std::string::npos) << vars[i].name;
  }
  EXPECT_EQ(t1, 15);
}

TEST(TfConvertVariablesTest, AgreeWithTheEnginesExpectedTensors) {
  std::set<std::pair<std::string, std::vector<int64_t>>> mine, engine;
  for (const auto& v : DeepLiDARFlowTfVariables()) mine.insert({v.name, v.shape});
  for (const auto& t : ExpectedTensors(Widths{})) engine.insert({t.name, t.shape});
  EXPECT_EQ(mine, engine);
}

TEST(TfConvertVariablesTest, T1BiasNamings) {
  const std::string a = kP + "rgb_guidance_connections_1/biases0b";
  const std::string b = kP + "final_scene_flow_tensors_1/upsampling5to4/biases6to5";
  EXPECT_EQ(TfT1BiasCheckpointName(a, TfT1BiasNaming::kScopeSuffix), a);
  EXPECT_EQ(TfT1BiasCheckpointName(a, TfT1BiasNaming::kGuidanceNetworkSuffix),
            "model/guidance_network_1/rgb_guidance_connections/biases0b");
  EXPECT_EQ(TfT1BiasCheckpointName(a, TfT1BiasNaming::kModelSuffix),
            "model_1/guidance_network/rgb_guidance_connections/biases0b");
  EXPECT_EQ(TfT1BiasCheckpointName(a, TfT1BiasNaming::kVariableSuffix),
            "model/guidance_network/rgb_guidance_connections/biases0b_1");
  EXPECT_EQ(TfT1BiasCheckpointName(b, TfT1BiasNaming::kGuidanceNetworkSuffix),
            "model/guidance_network_1/final_scene_flow_tensors/upsampling5to4/biases6to5");
  EXPECT_EQ(TfT1BiasCheckpointName(b, TfT1BiasNaming::kVariableSuffix),
            "model/guidance_network/final_scene_flow_tensors/upsampling5to4/biases6to5_1");
}

TEST(TfConvertVariablesTest, IgnoredKeys) {
  const std::string k = "model/context_network/conv1/kernel";
  EXPECT_TRUE(IsIgnoredTfVariable(k + "/Adam_optimizer"));
  EXPECT_TRUE(IsIgnoredTfVariable(k + "/Adam_optimizer_1"));
  EXPECT_TRUE(IsIgnoredTfVariable("train/" + k + "/Adam_optimizer"));
  EXPECT_TRUE(IsIgnoredTfVariable("train/global_step"));
  EXPECT_TRUE(IsIgnoredTfVariable("train/beta1_power"));
  EXPECT_TRUE(IsIgnoredTfVariable("global_step"));
  EXPECT_TRUE(IsIgnoredTfVariable(k + "/Adam"));
  EXPECT_FALSE(IsIgnoredTfVariable(k));
  EXPECT_FALSE(IsIgnoredTfVariable(kP + "rgb_guidance_connections_1/biases0b"));
  EXPECT_FALSE(IsIgnoredTfVariable("model/training_layer/kernel"));
}

TEST(TfConvertOptionsTest, Validate) {
  TfConvertOptions o;
  // Regression (one-truth issue, item 2): the dataset used to default to KITTI.
  EXPECT_FALSE(o.Validate().ok());
  EXPECT_THAT(o.Validate().message(), HasSubstr("required"));
  o.dataset = "KITTI";
  EXPECT_TRUE(o.Validate().ok());
  o.dataset = "FT3D";
  EXPECT_TRUE(o.Validate().ok());
  o.dataset = "kitti";
  EXPECT_FALSE(o.Validate().ok());
  EXPECT_THAT(o.Validate().message(), HasSubstr("kitti"));
}

// --- Conversion of a complete bundle ---
TEST(TfConvertTest, EveryVariableArrivesByteExactUnderEachNaming) {
  const auto& vars = DeepLiDARFlowTfVariables();
  int round = 0;
  for (TfT1BiasNaming naming : kAllTfT1BiasNamings) {
    BundleSpec spec;
    spec.naming = naming;
    spec.snappy = (round % 2) == 1;
    spec.with_optimizer = round++ < 2;  // slots in two rounds (they triple the bundle size)
    const std::string prefix = WriteFullBundle("tfconv", spec);
    const std::string out = fs::path(prefix).parent_path().string() + "/kitti.safetensors";
    TfConvertReport report;
    const Status st = ConvertTfCheckpoint(prefix, out, KittiOptions(), &report);
    ASSERT_TRUE(st.ok()) << st.message();
    EXPECT_EQ(report.num_converted, 257);
    EXPECT_EQ(report.t1_bias_naming, naming) << TfT1BiasNamingName(naming);
    EXPECT_EQ(report.ignored.size(), spec.with_optimizer ? 2u * 257 + 3 : 0u);
    EXPECT_TRUE(report.unexpected.empty());

    auto file = ReadSafeTensors(out);
    ASSERT_TRUE(file.ok()) << file.message();
    ASSERT_EQ(file->tensors.size(), 257u);
    for (size_t i = 0; i < vars.size(); ++i) {
      auto it = file->tensors.find(vars[i].name);  // canonical name whatever the naming
      ASSERT_NE(it, file->tensors.end()) << vars[i].name;
      EXPECT_EQ(it->second.dtype, "F32");
      EXPECT_EQ(it->second.shape, vars[i].shape) << vars[i].name;
      ASSERT_EQ(it->second.values.size(), static_cast<size_t>(it->second.NumElements()));
      std::vector<float> expect(it->second.values.size());
      for (size_t k = 0; k < expect.size(); ++k) expect[k] = KnownValue(i, k);
      EXPECT_EQ(std::memcmp(expect.data(), it->second.values.data(), expect.size() * 4), 0)
          << vars[i].name;
    }
    EXPECT_EQ(file->metadata["dlf.format"], "deeplidarflow-weights");
    EXPECT_EQ(file->metadata["dlf.format_version"], "1");
    // Strings of network/FORMAT.md.
    EXPECT_EQ(file->metadata["dlf.widths"],
              "{\"pyramid\":[16,32,64,96,128,196],\"fusion_depth\":16,\"fusion_out\":64,"
              "\"estimator\":[128,128,96,64,32],\"context\":[128,128,128,96,64,32]}");
    EXPECT_EQ(file->metadata["dlf.preprocessing"],
              "{\"rgb_mean\":[0.3791041,0.39846687,0.38367166],\"disp_mean\":28.1591,"
              "\"disp_std\":19.9899,\"input_rule\":\"resize64\"}");
    EXPECT_THAT(file->metadata["dlf.provenance"], HasSubstr("dlf-convert-tf"));
    EXPECT_THAT(file->metadata["dlf.provenance"], HasSubstr(TfT1BiasNamingName(naming)));

    // The engine's loader accepts the file and finds every tensor under its name.
    auto w = LoadWeights(out);
    ASSERT_TRUE(w.ok()) << w.message();
    EXPECT_EQ(w->Get(kP + "rgb_guidance_connections_1/biases0b")[0],
              KnownValue(vars.size() - 15, 0));  // first frame-(t+1) bias is entry 242
  }
}

TEST(TfConvertTest, Ft3dPreprocessingAndProvenanceNote) {
  const std::string prefix = WriteFullBundle("tfft3d", BundleSpec{}, "DeepLiDARFlow-FT3D");
  const std::string out = prefix + ".safetensors";
  TfConvertOptions opt;
  opt.dataset = "FT3D";
  opt.provenance_note = "downloaded 2024-01-01";
  ASSERT_TRUE(ConvertTfCheckpoint(prefix, out, opt, nullptr).ok());
  auto w = LoadWeights(out);
  ASSERT_TRUE(w.ok()) << w.message();
  EXPECT_EQ(w->preprocessing.input_rule, InputRule::kCrop64);
  EXPECT_DOUBLE_EQ(w->preprocessing.disp_mean, 41.232);
  EXPECT_DOUBLE_EQ(w->preprocessing.disp_std, 35.423);
  EXPECT_DOUBLE_EQ(w->preprocessing.rgb_mean[0], 0.424101);
  EXPECT_THAT(w->provenance, HasSubstr("downloaded 2024-01-01"));
}

// --- Rejections: a clear error naming the problem, and no output file ---
void ExpectRejected(const std::string& prefix, const std::vector<std::string>& substrings,
                    const TfConvertOptions& opt = KittiOptions()) {
  const std::string out = prefix + ".safetensors";
  fs::remove(out);
  const Status st = ConvertTfCheckpoint(prefix, out, opt, nullptr);
  ASSERT_FALSE(st.ok());
  for (const auto& s : substrings) EXPECT_THAT(st.message(), HasSubstr(s));
  EXPECT_FALSE(fs::exists(out)) << "partial output written";
  for (const auto& e : fs::directory_iterator(fs::path(prefix).parent_path()))
    EXPECT_EQ(e.path().string().find(".safetensors"), std::string::npos) << e.path();
}

TEST(TfConvertRejectTest, MissingVariable) {
  BundleSpec spec;
  spec.with_optimizer = true;  // the slots of the missing variable must not stand in for it
  spec.drop = {"model/context_network/conv7/bias"};
  ExpectRejected(WriteFullBundle("tfmiss", spec),
                 {"1 model variable(s) missing", "model/context_network/conv7/bias",
                  "DeepLiDARFlow-KITTI.index"});
}

TEST(TfConvertRejectTest, MissingFrameT1Bias) {
  BundleSpec spec;
  spec.naming = TfT1BiasNaming::kModelSuffix;
  spec.drop = {kP + "final_scene_flow_tensors_1/refine2/biasesrefinement"};
  ExpectRejected(
      WriteFullBundle("tfmisst1", spec),
      {"model_1/guidance_network/final_scene_flow_tensors/refine2/biasesrefinement", "14 of 15"});
}

TEST(TfConvertRejectTest, WrongShapeAndDtype) {
  BundleSpec spec;
  const std::string k = kP + "rgb_features_encoder_decoder/conv1a/kernel";
  const std::string b = "model/scene_flow_estimator_4/conv2/bias";
  spec.drop = {k, b};
  spec.extra.push_back(FloatTensor(k, {3, 3, 3, 17}, std::vector<float>(3 * 3 * 3 * 17, 0.f)));
  FakeTensor dbl;
  dbl.name = b;
  dbl.dtype = 2;  // DT_DOUBLE
  dbl.shape = {128};
  dbl.bytes = std::string(128 * 8, '\0');
  spec.extra.push_back(dbl);
  ExpectRejected(WriteFullBundle("tfshape", spec), {k + " (shape [3,3,3,17], expected [3,3,3,16])",
                                                    b + " (dtype DT_DOUBLE, expected DT_FLOAT)"});
}

// Regression (one-truth issue, item 2): a checkpoint named for FT3D converted with KITTI's
// constants (the old default) is refused; DatasetNamedBy reads the name.
TEST(TfConvertTest, DatasetMismatchWithTheCheckpointNameIsRefused) {
  EXPECT_EQ(DatasetNamedBy("model/DeepLiDARFlow-FT3D"), "FT3D");
  EXPECT_EQ(DatasetNamedBy("a/kitti_run/DeepLiDARFlow-kitti"), "KITTI");
  EXPECT_EQ(DatasetNamedBy("FT3D/model"), "");  // only the file name counts
  EXPECT_EQ(DatasetNamedBy("ckpt-KITTI-from-FT3D"), "");  // both: ambiguous
  const std::string prefix = WriteFullBundle("tfnamed", BundleSpec{}, "DeepLiDARFlow-FT3D");
  ExpectRejected(prefix, {"named for FT3D", "KITTI"});
  EXPECT_FALSE(fs::exists(prefix + ".safetensors"));
  ASSERT_TRUE(ConvertTfCheckpoint(prefix, prefix + ".safetensors", Ft3dOptions(), nullptr).ok());
  ExpectRejected(prefix, {"required"}, TfConvertOptions{});
}

TEST(TfConvertRejectTest, UnexpectedVariableUnlessAllowed) {
  BundleSpec spec;
  spec.extra.push_back(FloatTensor("model/occlusion_estimator/conv1/kernel", {1}, {1.f}));
  const std::string prefix = WriteFullBundle("tfunexp", spec);
  ExpectRejected(prefix, {"1 unexpected variable(s)", "model/occlusion_estimator/conv1/kernel"});
  TfConvertOptions opt = KittiOptions();
  opt.allow_unexpected = true;
  TfConvertReport report;
  ASSERT_TRUE(ConvertTfCheckpoint(prefix, prefix + ".safetensors", opt, &report).ok());
  EXPECT_EQ(report.unexpected, std::vector<std::string>{"model/occlusion_estimator/conv1/kernel"});
  EXPECT_EQ(report.num_converted, 257);
}

TEST(TfConvertRejectTest, TwoCompleteBiasNamingsAreAmbiguous) {
  BundleSpec spec;  // kScopeSuffix, plus a second complete set under kVariableSuffix
  for (const auto& v : DeepLiDARFlowTfVariables()) {
    if (!v.frame_t1_bias) continue;
    spec.extra.push_back(
        FloatTensor(TfT1BiasCheckpointName(v.name, TfT1BiasNaming::kVariableSuffix), v.shape,
                    std::vector<float>(static_cast<size_t>(v.shape[3]), 0.f)));
  }
  ExpectRejected(WriteFullBundle("tfambig", spec), {"two namings", "scope_1 (spec)", "variable_1"});
}

TEST(TfConvertRejectTest, CorruptTensorBytesAndExistingOutputUntouched) {
  const std::string prefix = WriteFullBundle("tfcorrupt", BundleSpec{});
  auto b = TfBundle::Open(prefix);
  ASSERT_TRUE(b.ok()) << b.message();
  const TfTensorInfo* t = b->Find("model/context_network/conv3/kernel");
  ASSERT_NE(t, nullptr);
  {
    std::fstream f(prefix + ".data-00000-of-00001",
                   std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(t->offset + 100);
    f.put('\x5a');
  }
  const std::string out = prefix + ".safetensors";
  { std::ofstream(out) << "previous"; }
  const Status st = ConvertTfCheckpoint(prefix, out, KittiOptions(), nullptr);
  ASSERT_FALSE(st.ok());
  EXPECT_THAT(st.message(), HasSubstr("CRC mismatch"));
  EXPECT_THAT(st.message(), HasSubstr("model/context_network/conv3/kernel"));
  std::ifstream in(out);
  std::string content;
  std::getline(in, content);
  EXPECT_EQ(content, "previous");
}

TEST(TfConvertRejectTest, NotACheckpointAndBadOptions) {
  DLF_REQUIRE_SHARED_DATA("tf-bundles/saved_model_half_plus_two_gpu");
  const std::string dir = TempDir("tfnotckpt");
  const std::string out = dir + "/x.safetensors";
  Status st =
      ConvertTfCheckpoint(shared_dir + "/tf-bundles/saved_model_half_plus_two_gpu/variables", out,
                          KittiOptions(), nullptr);
  ASSERT_FALSE(st.ok());
  EXPECT_THAT(st.message(), HasSubstr("257 model variable(s) missing"));
  EXPECT_THAT(st.message(), HasSubstr("unexpected"));
  EXPECT_FALSE(fs::exists(out));
  st = ConvertTfCheckpoint(dir + "/nothing", out, KittiOptions(), nullptr);
  ASSERT_FALSE(st.ok());
  EXPECT_THAT(st.message(), HasSubstr("nothing.index"));
  TfConvertOptions bad;
  bad.dataset = "SINTEL";
  EXPECT_FALSE(ConvertTfCheckpoint(dir + "/nothing", out, bad, nullptr).ok());
}

// --- End to end against the PyTorch reference ---
// Parity fixtures (network/FORMAT.md): $DLF_PARITY_FIXTURES, <build>/fixtures/parity, or made
// here with /usr/bin/python3 network/training/make_parity_fixtures.py when torch is present.
std::string ParityFixtures() {
  if (const char* e = std::getenv("DLF_PARITY_FIXTURES"))
    if (fs::exists(std::string(e) + "/case_128x256.safetensors")) return e;
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const fs::path d = exe.parent_path().parent_path() / "fixtures" / "parity";
    if (fs::exists(d / "case_128x256.safetensors") && fs::exists(d / "weights.safetensors"))
      return d.string();
  }
  if (std::system("/usr/bin/python3 -c 'import torch' >/dev/null 2>&1") != 0) return "";
  const std::string dir = TempDir("tfparity");
  const std::string cmd = "/usr/bin/python3 '" + dlf::testing::SourceDir() +
                          "/network/training/make_parity_fixtures.py' --out '" + dir + "' --quiet";
  if (std::system(cmd.c_str()) != 0) return "";
  return dir;
}

double MaxRelErr(const Tensor& native, const std::vector<float>& ref) {
  double num = 0, den = 0;
  for (size_t i = 0; i < ref.size(); ++i) {
    num = std::max(num, std::fabs(double(native.data()[i]) - ref[i]));
    den = std::max(den, std::fabs(double(ref[i])));
  }
  return den > 0 ? num / den : num;
}

// Moves a name between frames: the first "/rgb_guidance_connections" or
// "/final_scene_flow_tensors" scope followed by `from` gets `to` instead.
std::string OtherFrame(const std::string& name, const std::string& from, const std::string& to) {
  for (const char* scope : {"/rgb_guidance_connections", "/final_scene_flow_tensors"}) {
    const std::string f = std::string(scope) + from;
    const size_t p = name.find(f);
    if (p != std::string::npos) return name.substr(0, p) + scope + to + name.substr(p + f.size());
  }
  ADD_FAILURE() << "no frame scope in " << name;
  return name;
}

// Writes the reference weights as a TF training checkpoint (frame-(t+1) biases under `naming`,
// Adam slots holding other values); `swap_frames` exchanges the frame-t and t+1 nconv biases.
std::string ReferenceAsBundle(const SafeTensors& ref, TfT1BiasNaming naming, bool swap_frames) {
  const std::string dir = TempDir("tfe2e");
  std::vector<FakeTensor> ts;
  for (const auto& v : DeepLiDARFlowTfVariables()) {
    // Source tensor in the reference file; with swap_frames an nconv bias takes the other
    // frame's values (only "biases" names have a frame-(t+1) twin).
    std::string src = v.name;
    if (swap_frames && v.name.find("/biases") != std::string::npos) {
      src = v.frame_t1_bias ? OtherFrame(v.name, "_1/", "/") : OtherFrame(v.name, "/", "_1/");
    }
    const TensorData& td = ref.tensors.at(src);
    const std::string key = v.frame_t1_bias ? TfT1BiasCheckpointName(v.name, naming) : v.name;
    ts.push_back(FloatTensor(key, v.shape, td.values));
    std::vector<float> slot(td.values.size(), 0.25f);
    ts.push_back(FloatTensor("train/" + key + "/Adam_optimizer", v.shape, slot));
  }
  FakeTensor step;
  step.name = "train/global_step";
  step.dtype = 3;  // DT_INT32
  step.bytes = std::string(4, '\0');
  ts.push_back(step);
  dlf::testing::BundleWriterOptions opt;
  opt.snappy = true;
  EXPECT_TRUE(dlf::testing::WriteTestBundle(dir + "/DeepLiDARFlow-FT3D", ts, opt));
  return dir + "/DeepLiDARFlow-FT3D";
}

TEST(TfConvertEndToEndTest, NativeOnConvertedCheckpointMatchesPyTorchReference) {
  const std::string fx = ParityFixtures();
  if (fx.empty())
    GTEST_SKIP() << "SKIPPED: no parity fixtures and no /usr/bin/python3 with torch to make them";
  auto ref = ReadSafeTensors(fx + "/weights.safetensors");
  ASSERT_TRUE(ref.ok()) << ref.message();
  auto cs = ReadSafeTensors(fx + "/case_128x256.safetensors");
  ASSERT_TRUE(cs.ok()) << cs.message();
  const TensorData& in = cs->tensors.at("input");
  ASSERT_EQ(in.shape, (std::vector<int64_t>{1, 2, 128, 256, 4}));

  double err_ok = 0, err_swapped = 0;
  for (bool swap : {false, true}) {
    const std::string prefix =
        ReferenceAsBundle(*ref, TfT1BiasNaming::kGuidanceNetworkSuffix, swap);
    const std::string out = prefix + ".safetensors";
    TfConvertReport report;
    const Status st = ConvertTfCheckpoint(prefix, out, Ft3dOptions(), &report);
    ASSERT_TRUE(st.ok()) << st.message();
    EXPECT_EQ(report.t1_bias_naming, TfT1BiasNaming::kGuidanceNetworkSuffix);
    NetworkOptions nopt;
    auto net = DeepLiDARFlow::Load(out, nopt);
    ASSERT_TRUE(net.ok()) << net.message();
    Tensor input(2, 128, 256, 4);
    std::copy(in.values.begin(), in.values.end(), input.data());
    NetworkOutputs o;
    ASSERT_TRUE((*net)->Forward(input, &o).ok());
    const char* names[5] = {"flow6", "flow5", "flow4", "flow3", "flow2"};
    double worst = 0;
    for (int p = 0; p < 5; ++p) {
      ASSERT_EQ(o.flows[p].size(), cs->tensors.at(names[p]).values.size());
      worst = std::max(worst, MaxRelErr(o.flows[p], cs->tensors.at(names[p]).values));
    }
    ASSERT_EQ(o.output.size(), cs->tensors.at("output").values.size());
    worst = std::max(worst, MaxRelErr(o.refined2, cs->tensors.at("refined2").values));
    worst = std::max(worst, MaxRelErr(o.output, cs->tensors.at("output").values));
    (swap ? err_swapped : err_ok) = worst;
  }
  std::printf("max relative error vs PyTorch: converted %.3g, frame biases swapped %.3g\n", err_ok,
              err_swapped);
  EXPECT_LE(err_ok, 1e-4);
  // Control: the comparison is sensitive to where the frame-(t+1) biases land.
  EXPECT_GT(err_swapped, 1e-3);
}

}  // namespace
}  // namespace dlf::network
