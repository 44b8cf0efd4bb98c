#include "common/run_support.h"

#include "common/app_util.h"

#include <dlf/calib/alignment.h>
#include <dlf/core/file_util.h>
#include <dlf/core/kitti_scene_flow.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

namespace dlf::apps {

const RunFlags& DefaultRunFlags() {
  static const RunFlags defaults;
  return defaults;
}

Status MakeOptions(const RunFlags& f, pipeline::PipelineOptions* o, pipeline::OutputOptions* out) {
  auto methods = pipeline::ParseMethods(f.methods);
  if (!methods.ok()) return methods.status().WithContext("--methods");
  o->methods = *methods;
  o->model_path = f.model;
  o->network.num_threads = f.threads;
  auto dm = densify::ParseDensifyMethod(f.densify);
  if (!dm.ok()) return dm.status().WithContext("--densify");
  o->conventional.densify.method = *dm;
  auto am = densify::ParseDensifyMethod(f.anchor_densify);
  if (!am.ok()) return am.status().WithContext("--anchor_densify");
  o->anchor_densify.method = *am;
  auto fm = densify::ParseFlowMethod(f.flow);
  if (!fm.ok()) return fm.status().WithContext("--flow");
  o->conventional.flow.method = *fm;
  o->refinement.num_threads = f.threads;
  o->refinement.levels = f.levels;
  // The module's default finest level (1: solve at half resolution) needs two levels.
  if (f.levels >= 1)
    o->refinement.finest_level = std::min(o->refinement.finest_level, f.levels - 1);
  o->refinement.use_ego_motion = f.ego_motion;
  o->refinement.scene_model = f.scene_model;
  o->network_lidar_scale = f.network_lidar_scale;
  o->network_free_to_static = f.network_free_to_static;
  o->conventional_motion_stereo_gate = f.conventional_motion_stereo_gate;
  o->parallel_refinements = f.parallel_refinements;
  o->refinement.time_budget_seconds = f.time_budget;
  o->max_memory_gb = f.max_memory_gb;
  if (!f.iterations.empty()) {
    o->refinement.iterations.clear();
    for (const std::string& s : SplitCommaList(f.iterations)) {
      try {
        size_t used = 0;
        const int n = std::stoi(s, &used);
        if (used != s.size()) throw std::invalid_argument(s);
        o->refinement.iterations.push_back(n);
      } catch (const std::exception&) {
        return Status::Error("--iterations: '" + s + "' is not an integer");
      }
    }
  }
  DLF_RETURN_IF_ERROR(
      refinement::SetRefinementOptions(f.refine, &o->refinement).WithContext("--refine"));
  DLF_RETURN_IF_ERROR(o->Validate());
  out->write_pfm = f.pfm;
  out->write_pictures = f.pictures;
  out->write_panel = f.panel;
  out->write_ply = f.ply;
  out->write_flo = f.flo;
  out->ply_stride = f.ply_stride;
  out->max_depth_m = f.max_depth;
  out->picture_max_disparity_px = f.picture_max_disparity;
  out->picture_max_flow_px = f.picture_max_flow;
  return out->Validate().WithContext("--ply_stride / --max_depth / --picture_max_*");
}

void WarnAboutLidar(const pipeline::FrameInput& input, const std::string& context) {
  for (const std::string& w : pipeline::FrameInputWarnings(input))
    std::fprintf(stderr, "warning: %s: %s\n", context.c_str(), w.c_str());
}

Status RunFrame(pipeline::Pipeline& pipe, const Frame& frame, const std::string& out,
                const pipeline::OutputOptions& output, pipeline::MethodEvaluator* evaluator,
                bool* has_gt) {
  const std::string ctx = "frame " + frame.id;
  auto input = pipeline::MakeFrameInput(frame);
  if (!input.ok()) return input.status().WithContext(ctx);
  WarnAboutLidar(*input, ctx);
  auto result = pipe.Process(*input);
  if (!result.ok()) return result.status().WithContext(ctx);
  for (const std::string& w : pipeline::EstimateWarnings(*result))
    std::fprintf(stderr, "warning: %s: %s\n", ctx.c_str(), w.c_str());
  const GroundTruth* gt = frame.gt ? &*frame.gt : nullptr;
  nlohmann::json extra;
  extra["version"] = DLF_VERSION;
  extra["model"] = pipe.model_path();
  extra["model_sha256"] = pipe.model_sha256();
  extra["options"] = nlohmann::json::parse(pipeline::OptionsJson(pipe.options()));
  if (!frame.root.empty()) extra["source"] = frame.root;
  auto text = pipeline::WriteFrameOutputs(out, frame.id, *input, *result, gt, output, extra.dump());
  if (!text.ok()) return text.status().WithContext(ctx);
  if (has_gt) *has_gt = gt != nullptr;
  if (evaluator != nullptr && gt != nullptr) {
    for (const pipeline::MethodEstimate& e : result->estimates) {
      DLF_RETURN_IF_ERROR(
          evaluator->Add(e.method, frame.id, e.flow, *gt, input->lidar0, input->camera));
      evaluator->AddTime(e.method, result->MethodTotalSeconds(e.method));
    }
  }
  return Status::Ok();
}

Status RunSourceFrame(pipeline::Pipeline& pipe, const FrameSource& source, const std::string& id,
                      const std::string& out, const pipeline::OutputOptions& output,
                      pipeline::MethodEvaluator* evaluator, bool* has_gt) {
  DLF_ASSIGN_OR_RETURN(auto frame, source.Load(id, /*load_ground_truth=*/true));
  return RunFrame(pipe, frame, out, output, evaluator, has_gt);
}

Status EvaluateWrittenFrame(const FrameSource& source, const std::string& id,
                            const std::string& out, pipeline::MethodEvaluator* evaluator,
                            bool* has_gt) {
  DLF_ASSIGN_OR_RETURN(const Frame frame, source.Load(id, /*load_ground_truth=*/true));
  *has_gt = frame.gt.has_value();
  if (!*has_gt) return Status::Ok();
  auto input = pipeline::MakeFrameInput(frame);
  if (!input.ok()) return input.status().WithContext("frame " + id);
  const std::string summary_path = pipeline::SummaryPath(out, id);
  std::vector<unsigned char> bytes;
  DLF_RETURN_IF_ERROR(ReadFileBytes(summary_path, &bytes));
  const std::string text(bytes.begin(), bytes.end());
  for (pipeline::Method m : evaluator->methods()) {
    const std::string dir = out + "/" + pipeline::MethodName(m);
    DLF_ASSIGN_OR_RETURN(auto est, ReadKittiSceneFlow(dir, id, frame.image0.size()));
    DLF_RETURN_IF_ERROR(evaluator->Add(m, id, est, *frame.gt, input->lidar0, input->camera));
    auto seconds = pipeline::SummaryMethodSeconds(text, m);
    if (!seconds.ok()) return seconds.status().WithContext(summary_path);
    if (std::isfinite(*seconds)) evaluator->AddTime(m, *seconds);
  }
  return Status::Ok();
}

Result<std::string> WriteMetrics(const std::string& out, const pipeline::MethodEvaluator& evaluator,
                                 int frames, const std::string& basename) {
  std::string md =
      "Dense evaluation over " + std::to_string(frames) +
      " frames (KITTI 2015 outliers > 3 px and > 5 %, all pixels with ground truth, occ):\n\n" +
      evaluator.DenseTable() + "\nSparse evaluation at the LiDAR points of frame t:\n\n" +
      evaluator.SparseTable();
  DLF_RETURN_IF_ERROR(WriteFileAtomically(out + "/" + basename + ".md", md));
  DLF_RETURN_IF_ERROR(WriteFileAtomically(out + "/" + basename + ".json", evaluator.ToJsonText()));
  return md;
}

Status CheckDriveCalibration(const char* tool, const std::vector<std::string>& ids, int max_frames,
                             const std::function<Result<Frame>(const std::string&)>& load,
                             const std::string& json_path) {
  if (max_frames < 0)
    return Status::Error("--calibration_check_frames must be >= 0 (got " +
                         std::to_string(max_frames) + ")");
  const int want = std::min<int>(max_frames, static_cast<int>(ids.size()));
  calib::AlignmentPool pool;
  nlohmann::json used = nlohmann::json::array();
  for (int k = 0; k < want; ++k) {
    const size_t i = want == 1 ? 0 : static_cast<size_t>(k) * (ids.size() - 1) / (want - 1);
    auto frame = load(ids[i]);
    if (!frame.ok()) continue;
    auto input = pipeline::MakeFrameInput(*frame);
    if (!input.ok() || !input->lidar_alignment) continue;
    DLF_RETURN_IF_ERROR(pool.Add(input->image0, input->camera, input->lidar0.points)
                            .WithContext("calibration check, frame " + ids[i]));
    used.push_back(ids[i]);
  }
  if (pool.frames() == 0) return Status::Ok();
  auto check = pool.Check();
  if (!check.ok()) return check.status().WithContext("calibration check");
  const calib::AlignmentCheck& a = *check;
  nlohmann::json j = pipeline::AlignmentCheckJson(a);
  j["frame_ids"] = used;
  DLF_RETURN_IF_ERROR(WriteFileAtomically(json_path, j.dump(2) + "\n"));
  char what[96];
  std::snprintf(what, sizeof what, "calibration check (%d frame(s) pooled)", pool.frames());
  if (a.looks_wrong)
    std::fprintf(stderr, "%s: warning: %s\n", tool,
                 pipeline::LidarAlignmentWarning(what, a).c_str());
  else if (!a.checked)
    std::fprintf(stderr,
                 "%s: %s: %d depth-edge points and %d gap contours, too few to judge the "
                 "LiDAR -> camera calibration\n",
                 tool, what, a.edge_points, a.gaps.contours);
  return Status::Ok();
}

}  // namespace dlf::apps
