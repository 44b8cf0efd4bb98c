#include <dlf/network/weights.h>

// GCC 12 reports a false -Wrestrict inside std::string concatenation (GCC bug 105329).
#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ == 12
#pragma GCC diagnostic ignored "-Wrestrict"
#endif
#include <dlf/network/safetensors.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <sstream>

namespace dlf::network {
namespace {

std::string ShapeStr(const std::vector<int64_t>& s) {
  std::ostringstream o;
  o << "[";
  for (size_t i = 0; i < s.size(); ++i) o << (i ? ", " : "") << s[i];
  o << "]";
  return o.str();
}

Status ReadIntList(const nlohmann::json& j, const char* key, size_t n, std::vector<int>* out) {
  if (!j.contains(key)) return Status::Ok();
  const auto& v = j[key];
  if (!v.is_array() || v.size() != n)
    return Status::Error(std::string(key) + " must be a list of " + std::to_string(n) +
                         " integers");
  out->clear();
  for (const auto& x : v) {
    if (!x.is_number_integer()) return Status::Error(std::string(key) + " must hold integers");
    out->push_back(x.get<int>());
  }
  return Status::Ok();
}

}  // namespace

Status Widths::Validate() const {
  if (pyramid.size() != 6) return Status::Error("widths.pyramid must have 6 entries");
  if (estimator.size() != 5) return Status::Error("widths.estimator must have 5 entries");
  if (context.size() != 6) return Status::Error("widths.context must have 6 entries");
  auto pos = [](const std::vector<int>& v) {
    for (int x : v)
      if (x <= 0) return false;
    return true;
  };
  if (!pos(pyramid) || !pos(estimator) || !pos(context) || fusion_depth <= 0 || fusion_out <= 0)
    return Status::Error("widths must be positive");
  return Status::Ok();
}

Result<Widths> Widths::FromJson(const std::string& text) {
  nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return Status::Error("dlf.widths is not a JSON object");
  Widths w;
  DLF_RETURN_IF_ERROR(ReadIntList(j, "pyramid", 6, &w.pyramid).WithContext("dlf.widths"));
  DLF_RETURN_IF_ERROR(ReadIntList(j, "estimator", 5, &w.estimator).WithContext("dlf.widths"));
  DLF_RETURN_IF_ERROR(ReadIntList(j, "context", 6, &w.context).WithContext("dlf.widths"));
  for (const char* k : {"fusion_depth", "fusion_out"}) {
    if (!j.contains(k)) continue;
    if (!j[k].is_number_integer())
      return Status::Error(std::string("dlf.widths: ") + k + " must be an integer");
    (std::string(k) == "fusion_depth" ? w.fusion_depth : w.fusion_out) = j[k].get<int>();
  }
  DLF_RETURN_IF_ERROR(w.Validate().WithContext("dlf.widths"));
  return w;
}

std::string Widths::ToJson() const {
  nlohmann::json j = {{"pyramid", pyramid},
                      {"fusion_depth", fusion_depth},
                      {"fusion_out", fusion_out},
                      {"estimator", estimator},
                      {"context", context}};
  return j.dump();
}

Status Preprocessing::Validate() const {
  for (double m : rgb_mean)
    if (!std::isfinite(m)) return Status::Error("preprocessing.rgb_mean must be finite");
  if (!std::isfinite(disp_mean) || !std::isfinite(disp_std) || disp_std <= 0)
    return Status::Error("preprocessing.disp_mean must be finite and disp_std > 0");
  return Status::Ok();
}

Result<Preprocessing> Preprocessing::FromJson(const std::string& text) {
  nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object())
    return Status::Error("dlf.preprocessing is not a JSON object");
  Preprocessing p;
  if (j.contains("rgb_mean")) {
    const auto& m = j["rgb_mean"];
    if (!m.is_array() || m.size() != 3)
      return Status::Error("dlf.preprocessing: rgb_mean must have 3 numbers");
    for (int c = 0; c < 3; ++c) {
      if (!m[c].is_number())
        return Status::Error("dlf.preprocessing: rgb_mean must have 3 numbers");
      p.rgb_mean[c] = m[c].get<double>();
    }
  }
  for (const char* k : {"disp_mean", "disp_std"}) {
    if (!j.contains(k)) continue;
    if (!j[k].is_number())
      return Status::Error(std::string("dlf.preprocessing: ") + k + " must be a number");
    (std::string(k) == "disp_mean" ? p.disp_mean : p.disp_std) = j[k].get<double>();
  }
  if (j.contains("input_rule")) {
    const std::string r = j["input_rule"].is_string() ? j["input_rule"].get<std::string>() : "";
    if (r == "resize64")
      p.input_rule = InputRule::kResize64;
    else if (r == "crop64")
      p.input_rule = InputRule::kCrop64;
    else
      return Status::Error("dlf.preprocessing: input_rule must be \"resize64\" or \"crop64\"");
  }
  if (j.contains("flow_units")) {
    const std::string u = j["flow_units"].is_string() ? j["flow_units"].get<std::string>() : "";
    if (u == "input")
      p.flow_units = FlowUnits::kInputPixels;
    else if (u == "network")
      p.flow_units = FlowUnits::kNetworkPixels;
    else
      return Status::Error("dlf.preprocessing: flow_units must be \"input\" or \"network\"");
  }
  DLF_RETURN_IF_ERROR(p.Validate().WithContext("dlf.preprocessing"));
  return p;
}

Preprocessing Preprocessing::Kitti() { return Preprocessing{}; }

Preprocessing Preprocessing::Ft3d() {
  Preprocessing p;
  p.rgb_mean = {0.424101, 0.40341005, 0.36796424};
  p.disp_mean = 41.232;
  p.disp_std = 35.423;
  p.input_rule = InputRule::kCrop64;
  return p;
}

Result<Preprocessing> Preprocessing::ForDataset(const std::string& dataset) {
  if (dataset == "KITTI") return Kitti();
  if (dataset == "FT3D") return Ft3d();
  return Status::Error("preprocessing dataset must be KITTI or FT3D, got '" + dataset + "'");
}

std::string Preprocessing::ToJson() const {
  nlohmann::ordered_json j;  // in network/FORMAT.md's key order
  j["rgb_mean"] = rgb_mean;
  j["disp_mean"] = disp_mean;
  j["disp_std"] = disp_std;
  j["input_rule"] = input_rule == InputRule::kResize64 ? "resize64" : "crop64";
  // Written only when not the default, so the authors' constants keep FORMAT.md's string.
  if (flow_units == FlowUnits::kNetworkPixels) j["flow_units"] = "network";
  return j.dump();
}

std::vector<TensorSpec> ExpectedTensors(const Widths& w) {
  const std::vector<int>& P = w.pyramid;
  const int FD = w.fusion_depth, FO = w.fusion_out;
  const std::string G = "model/guidance_network/";
  const std::string E = G + "rgb_features_encoder_decoder/";
  const std::string C = G + "rgb_guidance_connections/";
  const std::string F = G + "final_scene_flow_tensors/";
  std::vector<TensorSpec> out;
  auto conv = [&](const std::string& path, int k, int cin, int cout) {
    out.push_back({path + "/kernel", {k, k, cin, cout}});
    out.push_back({path + "/bias", {cout}});
  };
  auto deconv = [&](const std::string& path, int cin, int cout) {
    out.push_back({path + "/kernel", {4, 4, cout, cin}});
    out.push_back({path + "/bias", {cout}});
  };
  for (int k = 0; k < 6; ++k) {
    const std::string l = std::to_string(k + 1);
    conv(E + "conv" + l + "a", 3, k == 0 ? 3 : P[k - 1], P[k]);
    conv(E + "conv" + l + "b", 3, P[k], P[k]);
  }
  for (int k = 0; k < 6; ++k)
    out.push_back({C + "kernels_" + std::to_string(k) + "b", {3, 3, k == 0 ? 1 : P[k - 1], P[k]}});
  out.push_back({F + "kernels__pyr_top", {3, 3, P[5], P[5]}});
  for (int k = 4; k >= 1; --k) {
    out.push_back({F + "upsampling" + std::to_string(k + 1) + "to" + std::to_string(k) +
                       "/kernels_" + std::to_string(k + 2) + "to" + std::to_string(k + 1),
                   {3, 3, P[k + 1], P[k]}});
    out.push_back({F + "refine" + std::to_string(k) + "/kernels_refinement", {3, 3, P[k], P[k]}});
  }
  conv(F + "conv_pyr_top", 1, 2 * P[5], P[5]);
  for (int k = 4; k >= 1; --k) {
    deconv(F + "deconv_upsample" + std::to_string(k + 1) + "to" + std::to_string(k), P[k + 1],
           P[k]);
    conv(F + "conv_refine" + std::to_string(k), 3, 2 * P[k], P[k]);
  }
  for (int i = 0; i < 5; ++i) {
    const int k = 5 - i;
    const std::string s = std::to_string(i);
    conv(F + "convdepth_refine_a" + s, 3, P[k], FD);
    for (const char* c : {"b", "c", "d"}) conv(F + "convdepth_refine_" + c + s, 3, FD, FD);
  }
  for (int i = 0; i < 5; ++i) {
    const int k = 5 - i;
    const std::string s = std::to_string(i);
    conv(F + "convconcat_refine_a" + s, 3, P[k] + FD, FO);
    for (const char* c : {"b", "c", "d"}) conv(F + "convconcat_refine_" + c + s, 3, FO, FO);
  }
  const std::vector<int>& Es = w.estimator;
  for (int l = 6; l >= 2; --l) {
    const std::string S = "model/scene_flow_estimator_" + std::to_string(l) + "/";
    const int cin = 81 + 2 * FO + (l < 6 ? 8 : 0);
    conv(S + "conv1", 3, cin, Es[0]);
    conv(S + "conv2", 3, Es[0], Es[1]);
    conv(S + "conv3", 3, Es[1], Es[2]);
    conv(S + "conv4", 3, Es[2], Es[3]);
    conv(S + "conv_f", 3, Es[3], Es[4]);
    conv(S + "conv_w", 3, Es[4], 4);
    if (l >= 3) {
      deconv(S + "deconv_up_flow", 4, 4);
      deconv(S + "deconv_up_feature", Es[4], 4);
    }
  }
  const std::vector<int>& Cx = w.context;
  const std::string X = "model/context_network/";
  int cin = Es[4] + 4;
  for (int i = 0; i < 6; ++i) {
    conv(X + "conv" + std::to_string(i + 1), 3, cin, Cx[i]);
    cin = Cx[i];
  }
  conv(X + "conv7", 3, cin, 4);
  for (const std::string& scope : {std::string(""), std::string("_1")}) {
    const std::string Cb = G + "rgb_guidance_connections" + scope + "/";
    const std::string Fb = G + "final_scene_flow_tensors" + scope + "/";
    for (int k = 0; k < 6; ++k)
      out.push_back({Cb + "biases" + std::to_string(k) + "b", {1, 1, 1, P[k]}});
    out.push_back({Fb + "biases_pyr_top", {1, 1, 1, P[5]}});
    for (int k = 4; k >= 1; --k) {
      out.push_back({Fb + "upsampling" + std::to_string(k + 1) + "to" + std::to_string(k) +
                         "/biases" + std::to_string(k + 2) + "to" + std::to_string(k + 1),
                     {1, 1, 1, P[k]}});
      out.push_back({Fb + "refine" + std::to_string(k) + "/biasesrefinement", {1, 1, 1, P[k]}});
    }
  }
  return out;
}

const std::vector<float>& Weights::Get(const std::string& name) const {
  auto it = tensors.find(name);
  if (it == tensors.end()) {
    std::fprintf(stderr, "Weights::Get: missing tensor %s\n", name.c_str());
    std::abort();
  }
  return it->second;
}

Result<Weights> LoadWeights(const std::string& path, bool allow_extra_tensors) {
  DLF_ASSIGN_OR_RETURN(SafeTensors st, ReadSafeTensors(path));
  auto fail = [&](const std::string& what) { return Status::Error(path + ": " + what); };
  Weights w;
  w.metadata = st.metadata;
  auto meta = [&](const std::string& k) -> const std::string* {
    auto it = st.metadata.find(k);
    return it == st.metadata.end() ? nullptr : &it->second;
  };
  const std::string* fmt = meta("dlf.format");
  if (fmt == nullptr || *fmt != "deeplidarflow-weights")
    return fail(
        "not a DeepLiDARFlow weights file (metadata dlf.format != \"deeplidarflow-weights\")");
  const std::string* ver = meta("dlf.format_version");
  if (ver == nullptr || *ver != "1") return fail("unsupported dlf.format_version (expected \"1\")");
  if (const std::string* s = meta("dlf.widths")) {
    Result<Widths> r = Widths::FromJson(*s);
    if (!r.ok()) return fail(r.message());
    w.widths = *r;
  }
  const std::string* pre = meta("dlf.preprocessing");
  if (pre == nullptr)
    return fail("no dlf.preprocessing metadata (the input normalisation the weights were trained "
                "with; dlf-convert-tf --dataset writes it)");
  Result<Preprocessing> pr = Preprocessing::FromJson(*pre);
  if (!pr.ok()) return fail(pr.message());
  w.preprocessing = *pr;
  if (const std::string* s = meta("dlf.provenance")) w.provenance = *s;

  const std::vector<TensorSpec> expected = ExpectedTensors(w.widths);
  for (const TensorSpec& spec : expected) {
    auto it = st.tensors.find(spec.name);
    if (it == st.tensors.end())
      return fail("missing tensor '" + spec.name + "' " + ShapeStr(spec.shape));
    const TensorData& t = it->second;
    if (t.dtype != "F32" && t.dtype != "F16")
      return fail("tensor '" + spec.name + "' has dtype " + t.dtype + ", expected F32 or F16");
    if (t.shape != spec.shape)
      return fail("tensor '" + spec.name + "' has shape " + ShapeStr(t.shape) + ", expected " +
                  ShapeStr(spec.shape));
    for (float v : t.values)
      if (!std::isfinite(v)) return fail("tensor '" + spec.name + "' holds a non-finite value");
  }
  if (!allow_extra_tensors && st.tensors.size() > expected.size()) {
    std::map<std::string, int> names;
    for (const TensorSpec& s : expected) names[s.name] = 1;
    for (const auto& [name, t] : st.tensors)
      if (!names.count(name))
        return fail("unexpected extra tensor '" + name + "' " + ShapeStr(t.shape));
  }
  for (const TensorSpec& spec : expected)
    w.tensors[spec.name] = std::move(st.tensors[spec.name].values);
  return w;
}

}  // namespace dlf::network
