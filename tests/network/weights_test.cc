// Weights loader: the tensor list against the spec (section 8.1 / 10) and every bad-file case.
#include <dlf/network/weights.h>

#include <dlf/core/file_util.h>
#include <dlf/network/safetensors.h>

#include <gtest/gtest.h>

#include <random>
#include <set>

#include "common/test_util.h"

namespace dlf::network {
namespace {

SafeTensors MakeWeights(const Widths& w, unsigned seed = 1) {
  SafeTensors st;
  st.metadata["dlf.format"] = "deeplidarflow-weights";
  st.metadata["dlf.format_version"] = "1";
  st.metadata["dlf.widths"] = w.ToJson();
  st.metadata["dlf.preprocessing"] = Preprocessing().ToJson();
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-0.1f, 0.1f);
  for (const TensorSpec& s : ExpectedTensors(w)) {
    TensorData t{"F32", s.shape, {}};
    t.values.resize(t.NumElements());
    for (float& v : t.values) v = u(rng);
    st.tensors[s.name] = t;
  }
  return st;
}

Widths Small() {
  Widths w;
  w.pyramid = {3, 4, 5, 6, 7, 8};
  w.fusion_depth = 3;
  w.fusion_out = 5;
  w.estimator = {6, 5, 4, 3, 2};
  w.context = {4, 4, 3, 3, 2, 2};
  return w;
}

TEST(WeightsTest, AuthorsTensorListMatchesSpec) {
  const std::vector<TensorSpec> specs = ExpectedTensors(Widths());
  EXPECT_EQ(specs.size(), 257u);  // section 8.1: 212 tf.layers + 15 nconv kernels + 30 biases
  int64_t params = 0;
  std::set<std::string> names;
  for (const TensorSpec& s : specs) {
    int64_t n = 1;
    for (int64_t d : s.shape) n *= d;
    params += n;
    names.insert(s.name);
  }
  EXPECT_EQ(names.size(), specs.size());
  EXPECT_EQ(params, 8296404);  // section 8.1 total, both nconv bias sets
  auto shape_of = [&](const std::string& n) {
    for (const TensorSpec& s : specs)
      if (s.name == n) return s.shape;
    return std::vector<int64_t>{};
  };
  EXPECT_EQ(shape_of("model/guidance_network/final_scene_flow_tensors/deconv_upsample5to4/kernel"),
            (std::vector<int64_t>{4, 4, 128, 196}));
  EXPECT_EQ(shape_of("model/scene_flow_estimator_6/conv1/kernel"),
            (std::vector<int64_t>{3, 3, 209, 128}));
  EXPECT_EQ(shape_of("model/scene_flow_estimator_5/conv1/kernel"),
            (std::vector<int64_t>{3, 3, 217, 128}));
  EXPECT_EQ(shape_of("model/scene_flow_estimator_6/deconv_up_feature/kernel"),
            (std::vector<int64_t>{4, 4, 4, 32}));
  EXPECT_EQ(shape_of("model/guidance_network/final_scene_flow_tensors_1/upsampling5to4/biases6to5"),
            (std::vector<int64_t>{1, 1, 1, 128}));
  EXPECT_EQ(shape_of("model/guidance_network/final_scene_flow_tensors/kernels__pyr_top"),
            (std::vector<int64_t>{3, 3, 196, 196}));
  EXPECT_EQ(shape_of("model/context_network/conv1/kernel"), (std::vector<int64_t>{3, 3, 36, 128}));
  EXPECT_TRUE(shape_of("model/scene_flow_estimator_2/deconv_up_flow/kernel").empty());
}

TEST(WeightsTest, LoadsValidFileWithMetadata) {
  const std::string dir = testing::MakeTempDir("weights_ok");
  SafeTensors st = MakeWeights(Small());
  st.metadata["dlf.provenance"] = "unit test";
  st.metadata["dlf.preprocessing"] =
      R"({"rgb_mean":[0.424101,0.40341005,0.36796424],"disp_mean":41.232,"disp_std":35.423,"input_rule":"crop64"})";
  ASSERT_TRUE(WriteSafeTensors(dir + "/w.safetensors", st, /*fp16=*/true).ok());
  auto w = LoadWeights(dir + "/w.safetensors");
  ASSERT_TRUE(w.ok()) << w.message();
  EXPECT_EQ(w->widths.pyramid, Small().pyramid);
  EXPECT_EQ(w->widths.fusion_out, 5);
  EXPECT_EQ(w->preprocessing.input_rule, InputRule::kCrop64);
  EXPECT_DOUBLE_EQ(w->preprocessing.disp_std, 35.423);
  EXPECT_EQ(w->provenance, "unit test");
  EXPECT_EQ(w->tensors.size(), ExpectedTensors(Small()).size());
}

struct BadCase {
  std::string name, expect;
};

TEST(WeightsTest, BadFilesGiveClearErrors) {
  const std::string dir = testing::MakeTempDir("weights_bad");
  const std::string victim = "model/context_network/conv3/kernel";
  std::vector<std::pair<BadCase, SafeTensors>> cases;
  {
    SafeTensors st = MakeWeights(Small());
    st.tensors.erase(victim);
    cases.push_back({{"missing", "missing tensor '" + victim + "'"}, st});
  }
  {
    SafeTensors st = MakeWeights(Small());
    st.tensors[victim].shape = {3, 3, 4, 1};
    st.tensors[victim].values.resize(36);
    cases.push_back(
        {{"misshaped", "tensor '" + victim + "' has shape [3, 3, 4, 1], expected [3, 3, 4, 3]"},
         st});
  }
  {
    SafeTensors st = MakeWeights(Small());
    st.tensors["model/extra/thing"] = {"F32", {2}, {1, 2}};
    cases.push_back({{"extra", "unexpected extra tensor 'model/extra/thing'"}, st});
  }
  {
    SafeTensors st = MakeWeights(Small());
    st.metadata.erase("dlf.format");
    cases.push_back({{"noformat", "dlf.format"}, st});
  }
  {  // Regression (one-truth issue, item 2): such a file used to load with KITTI's constants.
    SafeTensors st = MakeWeights(Small());
    st.metadata.erase("dlf.preprocessing");
    cases.push_back({{"nopreprocessing", "no dlf.preprocessing"}, st});
  }
  {
    SafeTensors st = MakeWeights(Small());
    st.metadata["dlf.widths"] = R"({"pyramid":[1,2]})";
    cases.push_back({{"badwidths", "pyramid"}, st});
  }
  {
    SafeTensors st = MakeWeights(Small());
    st.tensors[victim].values[0] = std::numeric_limits<float>::quiet_NaN();
    cases.push_back({{"nan", "non-finite"}, st});
  }
  for (auto& [c, st] : cases) {
    const std::string path = dir + "/" + c.name + ".safetensors";
    ASSERT_TRUE(WriteSafeTensors(path, st).ok());
    auto w = LoadWeights(path);
    ASSERT_FALSE(w.ok()) << c.name;
    EXPECT_NE(w.message().find(path), std::string::npos) << w.message();
    EXPECT_NE(w.message().find(c.expect), std::string::npos) << c.name << ": " << w.message();
  }
  // Extra tensors are accepted when allowed.
  EXPECT_TRUE(LoadWeights(dir + "/extra.safetensors", /*allow_extra_tensors=*/true).ok());
  // Truncated file: the last tensor's bytes are cut.
  std::vector<unsigned char> bytes;
  ASSERT_TRUE(WriteSafeTensors(dir + "/full.safetensors", MakeWeights(Small())).ok());
  ASSERT_TRUE(ReadFileBytes(dir + "/full.safetensors", &bytes).ok());
  bytes.resize(bytes.size() - 10);
  ASSERT_TRUE(WriteFileAtomically(dir + "/trunc.safetensors", bytes).ok());
  auto t = LoadWeights(dir + "/trunc.safetensors");
  ASSERT_FALSE(t.ok());
  EXPECT_NE(t.message().find("trunc.safetensors"), std::string::npos);
  EXPECT_NE(t.message().find("out of range"), std::string::npos) << t.message();
  // Wrong dtype of an expected tensor.
  std::string header_dtype = "F32";
  auto st = MakeWeights(Small());
  ASSERT_TRUE(WriteSafeTensors(dir + "/dt.safetensors", st).ok());
  ASSERT_TRUE(ReadFileBytes(dir + "/dt.safetensors", &bytes).ok());
  std::string all(bytes.begin(), bytes.end());
  const size_t pos = all.find("\"dtype\":\"F32\"");
  ASSERT_NE(pos, std::string::npos);
  all.replace(pos, 13, "\"dtype\":\"I32\"");  // same length: offsets stay valid
  ASSERT_TRUE(WriteFileAtomically(dir + "/dt.safetensors", all).ok());
  auto d = LoadWeights(dir + "/dt.safetensors");
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.message().find("dtype I32"), std::string::npos) << d.message();
}

TEST(WeightsTest, WidthsAndPreprocessingJson) {
  auto w = Widths::FromJson(Widths().ToJson());
  ASSERT_TRUE(w.ok());
  EXPECT_EQ(w->context, Widths().context);
  EXPECT_FALSE(Widths::FromJson("[1]").ok());
  EXPECT_FALSE(Widths::FromJson(R"({"fusion_out":0})").ok());
  EXPECT_FALSE(Preprocessing::FromJson(R"({"disp_std":0})").ok());
  EXPECT_FALSE(Preprocessing::FromJson(R"({"input_rule":"stretch"})").ok());
  EXPECT_FALSE(Preprocessing::FromJson(R"({"flow_units":"metres"})").ok());
  EXPECT_FALSE(Preprocessing::FromJson(R"({"flow_units":1})").ok());
  EXPECT_EQ(Preprocessing::FromJson("{}")->flow_units, FlowUnits::kInputPixels);
  auto units = Preprocessing::FromJson(R"({"flow_units":"network"})");
  ASSERT_TRUE(units.ok()) << units.message();
  EXPECT_EQ(units->flow_units, FlowUnits::kNetworkPixels);
  EXPECT_EQ(Preprocessing::FromJson(units->ToJson())->flow_units, FlowUnits::kNetworkPixels);
  // The authors' constants keep FORMAT.md's string: the default units are not written.
  EXPECT_EQ(Preprocessing::Kitti().ToJson().find("flow_units"), std::string::npos);
  // The named sets (reference-network.md): KITTI's are the defaults, FT3D's crop.
  EXPECT_EQ(Preprocessing::Kitti().ToJson(), Preprocessing().ToJson());
  EXPECT_DOUBLE_EQ(Preprocessing::Kitti().disp_mean, 28.1591);
  EXPECT_DOUBLE_EQ(Preprocessing::Ft3d().disp_std, 35.423);
  EXPECT_EQ(Preprocessing::Ft3d().input_rule, InputRule::kCrop64);
  EXPECT_EQ(Preprocessing::ForDataset("FT3D")->ToJson(), Preprocessing::Ft3d().ToJson());
  EXPECT_FALSE(Preprocessing::ForDataset("kitti").ok());
}

}  // namespace
}  // namespace dlf::network
