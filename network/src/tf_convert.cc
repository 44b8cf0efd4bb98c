// TensorFlow checkpoint -> safetensors weights. See tf_convert.h.
#include <dlf/network/tf_convert.h>

#include <dlf/network/weights.h>

#include <cctype>
#include <map>
#include <set>

namespace dlf::network {
namespace {

using Shape = std::vector<int64_t>;

void AddLayer(std::vector<TfVariableSpec>* v, const std::string& path, const Shape& kernel,
              int64_t bias) {
  v->push_back({path + "/kernel", kernel, false});
  v->push_back({path + "/bias", {bias}, false});
}

std::vector<TfVariableSpec> BuildVariables() {
  // Authors' widths (network/FORMAT.md dlf.widths).
  const int64_t pyr[6] = {16, 32, 64, 96, 128, 196};
  const int64_t fd = 16, fo = 64;
  const int64_t est[5] = {128, 128, 96, 64, 32};
  const int64_t ctx[6] = {128, 128, 128, 96, 64, 32};
  const std::string P = "model/guidance_network/";
  const std::string enc = P + "rgb_features_encoder_decoder/";
  const std::string gc = P + "rgb_guidance_connections/";
  const std::string ft = P + "final_scene_flow_tensors/";
  std::vector<TfVariableSpec> v;

  // 3.1 RGB encoder.
  int64_t cin = 3;
  for (int k = 0; k < 6; ++k) {
    const std::string l = std::to_string(k + 1);
    AddLayer(&v, enc + "conv" + l + "a", {3, 3, cin, pyr[k]}, pyr[k]);
    AddLayer(&v, enc + "conv" + l + "b", {3, 3, pyr[k], pyr[k]}, pyr[k]);
    cin = pyr[k];
  }
  // 3.2 depth encoder kernels.
  cin = 1;
  for (int k = 0; k < 6; ++k) {
    v.push_back({gc + "kernels_" + std::to_string(k) + "b", {3, 3, cin, pyr[k]}, false});
    cin = pyr[k];
  }
  // 3.3 depth decoder kernels.
  v.push_back({ft + "kernels__pyr_top", {3, 3, pyr[5], pyr[5]}, false});
  for (int k = 4; k >= 1; --k) {  // level k+1 output width pyr[k]
    const std::string up = "upsampling" + std::to_string(k + 1) + "to" + std::to_string(k);
    const std::string ks = "kernels_" + std::to_string(k + 2) + "to" + std::to_string(k + 1);
    v.push_back({ft + up + "/" + ks, {3, 3, pyr[k + 1], pyr[k]}, false});
    v.push_back(
        {ft + "refine" + std::to_string(k) + "/kernels_refinement", {3, 3, pyr[k], pyr[k]}, false});
  }
  // 3.4 RGB decoder.
  AddLayer(&v, ft + "conv_pyr_top", {1, 1, 2 * pyr[5], pyr[5]}, pyr[5]);
  for (int k = 4; k >= 1; --k) {
    const std::string s = std::to_string(k + 1) + "to" + std::to_string(k);
    AddLayer(&v, ft + "deconv_upsample" + s, {4, 4, pyr[k], pyr[k + 1]}, pyr[k]);
    AddLayer(&v, ft + "conv_refine" + std::to_string(k), {3, 3, 2 * pyr[k], pyr[k]}, pyr[k]);
  }
  // 3.5 fusion modules, i = 0..4 <-> levels 6..2 (pyr index 5..1).
  for (int i = 0; i < 5; ++i) {
    const std::string n = std::to_string(i);
    AddLayer(&v, ft + "convdepth_refine_a" + n, {3, 3, pyr[5 - i], fd}, fd);
    for (const char* c : {"b", "c", "d"})
      AddLayer(&v, ft + "convdepth_refine_" + c + n, {3, 3, fd, fd}, fd);
  }
  for (int i = 0; i < 5; ++i) {
    const std::string n = std::to_string(i);
    AddLayer(&v, ft + "convconcat_refine_a" + n, {3, 3, pyr[5 - i] + fd, fo}, fo);
    for (const char* c : {"b", "c", "d"})
      AddLayer(&v, ft + "convconcat_refine_" + c + n, {3, 3, fo, fo}, fo);
  }
  // 3.6 scene-flow estimators, levels 6..2.
  for (int level = 6; level >= 2; --level) {
    const std::string s = "model/scene_flow_estimator_" + std::to_string(level) + "/";
    int64_t c = 81 + 2 * fo + (level < 6 ? 8 : 0);
    const char* names[5] = {"conv1", "conv2", "conv3", "conv4", "conv_f"};
    for (int j = 0; j < 5; ++j) {
      AddLayer(&v, s + names[j], {3, 3, c, est[j]}, est[j]);
      c = est[j];
    }
    AddLayer(&v, s + "conv_w", {3, 3, est[4], 4}, 4);
    if (level > 2) {
      AddLayer(&v, s + "deconv_up_flow", {4, 4, 4, 4}, 4);
      AddLayer(&v, s + "deconv_up_feature", {4, 4, 4, est[4]}, 4);
    }
  }
  // 3.7 context network.
  int64_t c = est[4] + 4;
  for (int j = 0; j < 6; ++j) {
    AddLayer(&v, "model/context_network/conv" + std::to_string(j + 1), {3, 3, c, ctx[j]}, ctx[j]);
    c = ctx[j];
  }
  AddLayer(&v, "model/context_network/conv7", {3, 3, ctx[5], 4}, 4);

  // 4.3 nconv biases: frame t, then frame t+1 under the "_1" scopes.
  for (int frame = 0; frame < 2; ++frame) {
    const std::string sfx = frame == 0 ? "" : "_1";
    const std::string g = P + "rgb_guidance_connections" + sfx + "/";
    const std::string f = P + "final_scene_flow_tensors" + sfx + "/";
    for (int k = 0; k < 6; ++k)
      v.push_back({g + "biases" + std::to_string(k) + "b", {1, 1, 1, pyr[k]}, frame == 1});
    v.push_back({f + "biases_pyr_top", {1, 1, 1, pyr[5]}, frame == 1});
    for (int k = 4; k >= 1; --k) {
      const std::string up = "upsampling" + std::to_string(k + 1) + "to" + std::to_string(k);
      const std::string bs = "biases" + std::to_string(k + 2) + "to" + std::to_string(k + 1);
      v.push_back({f + up + "/" + bs, {1, 1, 1, pyr[k]}, frame == 1});
      v.push_back(
          {f + "refine" + std::to_string(k) + "/biasesrefinement", {1, 1, 1, pyr[k]}, frame == 1});
    }
  }
  return v;
}

std::string ShapeText(const Shape& s) {
  std::string out = "[";
  for (size_t i = 0; i < s.size(); ++i) {
    if (i) out += ',';
    out += std::to_string(s[i]);
  }
  return out + "]";
}

// Joins at most `max` names, then "... and N more".
std::string NameList(const std::vector<std::string>& names, size_t max = 20) {
  std::string out;
  for (size_t i = 0; i < names.size() && i < max; ++i) {
    if (i) out += ", ";
    out += names[i];
  }
  if (names.size() > max) out += ", ... and " + std::to_string(names.size() - max) + " more";
  return out;
}

bool StartsWith(const std::string& s, const std::string& p) {
  return s.compare(0, p.size(), p) == 0;
}
bool EndsWith(const std::string& s, const std::string& p) {
  return s.size() >= p.size() && s.compare(s.size() - p.size(), p.size(), p) == 0;
}
void ReplaceFirst(std::string* s, const std::string& from, const std::string& to) {
  const size_t pos = s->find(from);
  if (pos != std::string::npos) s->replace(pos, from.size(), to);
}

const char kWidthsJson[] =
    "{\"pyramid\":[16,32,64,96,128,196],\"fusion_depth\":16,\"fusion_out\":64,"
    "\"estimator\":[128,128,96,64,32],\"context\":[128,128,128,96,64,32]}";
}  // namespace

const std::vector<TfVariableSpec>& DeepLiDARFlowTfVariables() {
  static const std::vector<TfVariableSpec> v = BuildVariables();
  return v;
}

std::string TfT1BiasNamingName(TfT1BiasNaming naming) {
  switch (naming) {
    case TfT1BiasNaming::kScopeSuffix:
      return "scope_1 (spec)";
    case TfT1BiasNaming::kGuidanceNetworkSuffix:
      return "guidance_network_1";
    case TfT1BiasNaming::kModelSuffix:
      return "model_1";
    case TfT1BiasNaming::kVariableSuffix:
      return "variable_1";
  }
  return "?";
}

std::string TfT1BiasCheckpointName(const std::string& canonical, TfT1BiasNaming naming) {
  if (naming == TfT1BiasNaming::kScopeSuffix) return canonical;
  // Back to the frame-t name first.
  std::string base = canonical;
  ReplaceFirst(&base, "/rgb_guidance_connections_1/", "/rgb_guidance_connections/");
  ReplaceFirst(&base, "/final_scene_flow_tensors_1/", "/final_scene_flow_tensors/");
  switch (naming) {
    case TfT1BiasNaming::kGuidanceNetworkSuffix:
      ReplaceFirst(&base, "model/guidance_network/", "model/guidance_network_1/");
      return base;
    case TfT1BiasNaming::kModelSuffix:
      ReplaceFirst(&base, "model/", "model_1/");
      return base;
    case TfT1BiasNaming::kVariableSuffix:
      return base + "_1";
    case TfT1BiasNaming::kScopeSuffix:
      break;
  }
  return canonical;
}

bool IsIgnoredTfVariable(const std::string& name) {
  return name.find("Adam_optimizer") != std::string::npos || StartsWith(name, "train/") ||
         EndsWith(name, "/Adam") || EndsWith(name, "/Adam_1") || name == "global_step" ||
         name == "beta1_power" || name == "beta2_power" || name == "_CHECKPOINTABLE_OBJECT_GRAPH";
}

Status TfConvertOptions::Validate() const {
  if (dataset.empty())
    return Status::Error(
        "TfConvertOptions.dataset is required: KITTI or FT3D (the preprocessing constants the "
        "checkpoint was trained with)");
  if (dataset != "KITTI" && dataset != "FT3D") {
    return Status::Error("TfConvertOptions.dataset must be KITTI or FT3D, got '" + dataset + "'");
  }
  return Status::Ok();
}

std::string DatasetNamedBy(const std::string& prefix) {
  std::string base = prefix.substr(
      prefix.find_last_of('/') == std::string::npos ? 0 : prefix.find_last_of('/') + 1);
  for (char& ch : base) ch = static_cast<char>(std::toupper(static_cast<unsigned char>(ch)));
  const bool kitti = base.find("KITTI") != std::string::npos,
             ft3d = base.find("FT3D") != std::string::npos;
  if (kitti == ft3d) return "";
  return kitti ? "KITTI" : "FT3D";
}

namespace {

// Which naming the frame-(t+1) biases use: exactly one must be complete (all 15 present);
// without a complete one, the naming with the most (`*best_count`), for the message.
Result<TfT1BiasNaming> PickT1BiasNaming(const TfBundle& bundle, const std::string& where,
                                        bool* complete, int* best_count) {
  const auto& vars = DeepLiDARFlowTfVariables();
  std::vector<TfT1BiasNaming> full;
  TfT1BiasNaming best = TfT1BiasNaming::kScopeSuffix;
  *best_count = -1;
  for (TfT1BiasNaming naming : kAllTfT1BiasNamings) {
    int count = 0;
    for (const auto& v : vars)
      if (v.frame_t1_bias && bundle.Find(TfT1BiasCheckpointName(v.name, naming))) ++count;
    if (count == 15) full.push_back(naming);
    if (count > *best_count) *best_count = count, best = naming;
  }
  if (full.size() > 1) {
    return Status::Error(
        where + ": the frame-(t+1) confidence-convolution biases are present under two namings (" +
        TfT1BiasNamingName(full[0]) + " and " + TfT1BiasNamingName(full[1]) +
        "); cannot tell which set is the trained one");
  }
  *complete = !full.empty();
  return full.empty() ? best : full[0];
}

// What keeps the bundle from being a DeepLiDARFlow checkpoint (missing model variables, wrong
// dtypes or shapes, unexpected keys unless allowed); empty when nothing does.
std::string CheckpointProblems(const TfBundle& bundle,
                               const std::map<std::string, const TfVariableSpec*>& key_to_var,
                               const TfConvertReport& report, const TfConvertOptions& options,
                               bool complete, int best_count) {
  std::vector<std::string> missing, wrong;
  for (const auto& [key, v] : key_to_var) {
    const TfTensorInfo* t = bundle.Find(key);
    if (!t) {
      missing.push_back(key);
      continue;
    }
    if (t->dtype != static_cast<int>(TfDataType::kFloat)) {
      wrong.push_back(key + " (dtype " + TfDataTypeName(t->dtype) + ", expected DT_FLOAT)");
    } else if (t->shape != v->shape) {
      wrong.push_back(key + " (shape " + ShapeText(t->shape) + ", expected " + ShapeText(v->shape) +
                      ")");
    }
  }
  std::string problems;
  if (!missing.empty()) {
    problems += std::to_string(missing.size()) + " model variable(s) missing: " + NameList(missing);
    if (!complete && best_count > 0) {
      problems += " (frame-(t+1) biases: best naming " + TfT1BiasNamingName(report.t1_bias_naming) +
                  " has " + std::to_string(best_count) + " of 15)";
    }
  }
  if (!wrong.empty()) {
    problems += std::string(problems.empty() ? "" : "; ") + std::to_string(wrong.size()) +
                " variable(s) with the wrong dtype or shape: " + NameList(wrong);
  }
  if (!report.unexpected.empty() && !options.allow_unexpected) {
    problems +=
        std::string(problems.empty() ? "" : "; ") + std::to_string(report.unexpected.size()) +
        " unexpected variable(s) (neither model variables of reference-network.md section 10 "
        "nor optimiser/bookkeeping keys): " +
        NameList(report.unexpected);
  }
  return problems;
}

// The weights file's metadata: format, widths, the dataset's preprocessing, provenance.
void SetMetadata(const TfBundle& bundle, const TfConvertOptions& options,
                 const TfConvertReport& report, SafeTensors* st) {
  st->metadata["dlf.format"] = "deeplidarflow-weights";
  st->metadata["dlf.format_version"] = "1";
  st->metadata["dlf.widths"] = kWidthsJson;
  st->metadata["dlf.preprocessing"] = Preprocessing::ForDataset(options.dataset)->ToJson();
  std::string prov =
      "converted by dlf-convert-tf from the TensorFlow checkpoint '" + bundle.prefix() +
      "' (tensor bundle, " + std::to_string(bundle.num_shards()) + " shard(s), producer version " +
      std::to_string(bundle.producer_version()) + "): " + std::to_string(report.num_converted) +
      " model tensors copied unchanged (float32, TF layouts, data CRC32C verified), " +
      std::to_string(report.ignored.size()) + " optimiser/bookkeeping keys ignored";
  if (!report.unexpected.empty()) {
    prov += ", " + std::to_string(report.unexpected.size()) + " unexpected keys ignored";
  }
  prov += "; frame-(t+1) nconv bias naming: " + TfT1BiasNamingName(report.t1_bias_naming) +
          "; preprocessing: " + options.dataset;
  if (!options.provenance_note.empty()) prov += "; " + options.provenance_note;
  st->metadata["dlf.provenance"] = prov;
}

}  // namespace

Result<SafeTensors> ConvertTfBundle(const TfBundle& bundle, const TfConvertOptions& options,
                                    TfConvertReport* report) {
  DLF_RETURN_IF_ERROR(options.Validate());
  const std::string named = DatasetNamedBy(bundle.prefix());
  if (!named.empty() && named != options.dataset)
    return Status::Error(bundle.prefix() + ": the checkpoint is named for " + named +
                         " but the conversion was asked for " + options.dataset +
                         " preprocessing constants (rename the checkpoint or pass its dataset)");
  TfConvertReport local;
  if (!report) report = &local;
  *report = TfConvertReport();
  const std::string where = bundle.prefix() + ".index";
  bool complete = false;
  int best_count = 0;
  DLF_ASSIGN_OR_RETURN(const TfT1BiasNaming naming,
                       PickT1BiasNaming(bundle, where, &complete, &best_count));
  report->t1_bias_naming = naming;

  // Map every checkpoint key to a model variable (or ignore it, or call it unexpected).
  std::map<std::string, const TfVariableSpec*> key_to_var;
  for (const auto& v : DeepLiDARFlowTfVariables())
    key_to_var[v.frame_t1_bias ? TfT1BiasCheckpointName(v.name, naming) : v.name] = &v;
  for (const auto& t : bundle.tensors()) {
    if (key_to_var.count(t.name)) continue;
    if (IsIgnoredTfVariable(t.name))
      report->ignored.push_back(t.name);
    else
      report->unexpected.push_back(t.name);
  }
  const std::string problems =
      CheckpointProblems(bundle, key_to_var, *report, options, complete, best_count);
  if (!problems.empty())
    return Status::Error(where + ": not a DeepLiDARFlow checkpoint: " + problems);

  SafeTensors st;
  for (const auto& [key, v] : key_to_var) {
    DLF_ASSIGN_OR_RETURN(auto values, bundle.ReadFloat(key));
    TensorData td;
    td.dtype = "F32";
    td.shape = v->shape;
    td.values = std::move(values);
    st.tensors[v->name] = std::move(td);
  }
  report->num_converted = static_cast<int>(st.tensors.size());
  SetMetadata(bundle, options, *report, &st);
  return st;
}

Status ConvertTfCheckpoint(const std::string& prefix, const std::string& out_path,
                           const TfConvertOptions& options, TfConvertReport* report) {
  DLF_RETURN_IF_ERROR(options.Validate());
  DLF_ASSIGN_OR_RETURN(auto bundle, TfBundle::Open(prefix));
  DLF_ASSIGN_OR_RETURN(auto st, ConvertTfBundle(bundle, options, report));
  return WriteSafeTensors(out_path, st);
}

}  // namespace dlf::network
