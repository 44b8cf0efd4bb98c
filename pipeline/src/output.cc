#include <dlf/pipeline/output.h>

#include "estimate_planes.h"

#include <dlf/core/file_util.h>
#include <dlf/core/flo.h>
#include <dlf/core/kitti_png.h>
#include <dlf/core/kitti_scene_flow.h>
#include <dlf/core/metrics_report.h>
#include <dlf/core/pfm.h>
#include <dlf/core/ply.h>
#include <dlf/core/visualization.h>

#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <variant>

namespace dlf::pipeline {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

bool Exists(const std::string& p) {
  std::error_code ec;
  return fs::is_regular_file(p, ec);
}

json Num(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

// Records every file it writes so that a failed frame can be rolled back.
class FrameWriter {
 public:
  explicit FrameWriter(std::string out) : out_(std::move(out)) {}
  Status Write(const std::string& rel, const std::function<Status(const std::string&)>& write) {
    const std::string path = out_ + "/" + rel;
    DLF_RETURN_IF_ERROR(MakeDirectories(fs::path(path).parent_path().string()));
    DLF_RETURN_IF_ERROR(write(path));
    written_.push_back(path);
    return Status::Ok();
  }
  void RollBack() {
    for (const std::string& p : written_) {
      std::error_code ec;
      fs::remove(p, ec);
    }
    written_.clear();
  }

 private:
  std::string out_;
  std::vector<std::string> written_;
};

float MaxFinite(const cv::Mat& a, const cv::Mat& b = cv::Mat()) {
  float m = 0;
  for (int r = 0; r < a.rows; ++r)
    for (int c = 0; c < a.cols; ++c) {
      float v = a.at<float>(r, c);
      if (!b.empty()) {
        const float w = b.at<float>(r, c);
        v = std::sqrt(v * v + w * w);
      }
      if (std::isfinite(v)) m = std::max(m, v);
    }
  return m;
}

std::vector<PlyPoint> PlyPoints(const MethodEstimate& e, const cv::Mat& rgb, int stride,
                                double max_depth_m) {
  std::vector<PlyPoint> pts;
  if (e.motion.points_t.empty()) return pts;
  for (int r = 0; r < rgb.rows; r += stride)
    for (int c = 0; c < rgb.cols; c += stride) {
      const cv::Vec3f p = e.motion.points_t.at<cv::Vec3f>(r, c);
      const cv::Vec3f m = e.motion.motion.at<cv::Vec3f>(r, c);
      if (!std::isfinite(p[0]) || !std::isfinite(m[0]) || !std::isfinite(p[2]) ||
          !std::isfinite(m[2]))
        continue;
      if (!(p[2] <= max_depth_m && p[2] + m[2] <= max_depth_m)) continue;
      const cv::Vec3b col = rgb.at<cv::Vec3b>(r, c);
      const cv::Vec3f o =
          e.own_motion.empty() ? cv::Vec3f(0, 0, 0) : e.own_motion.at<cv::Vec3f>(r, c);
      pts.push_back({p[0], p[1], p[2], m[0], m[1], m[2], o[0], o[1], o[2], col[0], col[1], col[2]});
    }
  return pts;
}

// I0 in grey, tinted by the scene model: static pixels blue with the static probability as
// brightness, rigid objects in a colour per label, free-model pixels red.
cv::Mat SceneModelPicture(const cv::Mat& rgb, const cv::Mat& probability, const cv::Mat& labels) {
  cv::Mat out(rgb.size(), CV_8UC3);
  for (int r = 0; r < rgb.rows; ++r)
    for (int c = 0; c < rgb.cols; ++c) {
      const cv::Vec3b p = rgb.at<cv::Vec3b>(r, c);
      const float g = (p[0] + p[1] + p[2]) / 3.0f / 255.0f;
      const int l = labels.at<int>(r, c);
      cv::Vec3f tint;
      if (l == 0)
        tint = cv::Vec3f(0.2f, 0.4f, 0.6f + 0.4f * probability.at<float>(r, c));
      else if (l < 0)
        tint = cv::Vec3f(1.0f, 0.25f, 0.2f);
      else
        tint = cv::Vec3f(0.3f + 0.7f * ((l * 97) % 7) / 6.0f, 0.9f,
                         0.3f + 0.7f * ((l * 37) % 5) / 4.0f);
      for (int k = 0; k < 3; ++k)
        out.at<cv::Vec3b>(r, c)[k] =
            cv::saturate_cast<uchar>(255.0f * (0.35f * g + 0.65f * tint[k] * (0.4f + 0.6f * g)));
    }
  return out;
}

// The key to SceneModelPicture, width x height: its three kinds of pixel as swatches.
cv::Mat SceneModelKey(int width, int height) {
  cv::Mat key(height, width, CV_8UC3, cv::Scalar(40, 40, 40));
  const cv::Mat grey(1, 1, CV_8UC3, cv::Scalar(200, 200, 200));
  struct Swatch {
    const char* text;
    cv::Mat probability;
    int label;
  };
  const Swatch swatches[] = {{"static (brighter: more probable)", cv::Mat(1, 1, CV_32FC1, 1.0f), 0},
                             {"rigid object (colour per object)", cv::Mat(1, 1, CV_32FC1, 0.0f), 1},
                             {"free model", cv::Mat(1, 1, CV_32FC1, 0.0f), -1}};
  const int slot = width / 3;
  for (int k = 0; k < 3; ++k) {
    const cv::Mat labels(1, 1, CV_32SC1, swatches[k].label);
    const cv::Vec3b c =
        SceneModelPicture(grey, swatches[k].probability, labels).at<cv::Vec3b>(0, 0);
    const cv::Rect box(k * slot + 4, 3, std::max(1, height - 6), height - 6);
    cv::rectangle(key, box, cv::Scalar(c[0], c[1], c[2]), cv::FILLED);
    cv::putText(key, swatches[k].text, cv::Point(box.x + box.width + 4, height / 2 + 4),
                cv::FONT_HERSHEY_SIMPLEX, 0.35, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  }
  return key;
}

// Height of the key strip below the standalone error and scene-model pictures (px).
constexpr int kKeyStripHeight = 24;

}  // namespace

nlohmann::json AlignmentCheckJson(const calib::AlignmentCheck& a) {
  const calib::GapCheck& g = a.gaps;
  return {{"checked", a.checked},
          {"frames", a.frames},
          {"edges_checked", a.edges_checked},
          {"edge_points", a.edge_points},
          {"lift", a.lift},
          {"gain", a.gain},
          {"warn_threshold", a.warn_threshold},
          {"gaps",
           {{"checked", g.checked},
            {"contours", g.contours},
            {"gain", g.gain},
            {"warn_threshold", g.warn_threshold},
            {"looks_wrong", g.looks_wrong}}},
          {"looks_wrong", a.looks_wrong},
          {"best_perturbation", a.BestPerturbationText()}};
}

nlohmann::json RefinementSummaryJson(const refinement::Summary& s) {
  json j;
  j["total_seconds"] = s.total_seconds;
  const refinement::StageSeconds& st = s.stage_seconds;
  j["stage_seconds"] = {{"prepare", st.prepare},
                        {"ego_motion", st.ego_motion},
                        {"pyramid", st.pyramid},
                        {"scene_model", st.scene_model},
                        {"finish", st.finish}};
  j["filled_invalid_init_pixels"] = s.filled_invalid_init_pixels;
  j["ego_motion_used"] = s.ego_motion_used;
  j["ego_motion_inliers"] = s.ego_motion_inliers;
  j["ego_motion_points"] = s.ego_motion_points;
  j["ego_motion_photometric"] = s.ego_motion_photometric;
  j["ego_motion_polished"] = s.ego_motion_polished;
  if (s.ego_motion_photometric)
    j["ego_motion_photometric_residual"] = s.ego_motion_photometric_residual;
  if (s.ego_motion_used) {
    auto motion = [](const refinement::EgoMotion& m) {
      const auto& R = m.rotation;
      const auto& t = m.translation;
      return json{
          {"rotation",
           {{R(0, 0), R(0, 1), R(0, 2)}, {R(1, 0), R(1, 1), R(1, 2)}, {R(2, 0), R(2, 1), R(2, 2)}}},
          {"translation_m", {t.x(), t.y(), t.z()}}};
    };
    j["ego_motion"] = motion(s.ego_motion);
    j["ego_motion_initial"] = motion(s.ego_motion_initial);
  }
  j["scene_model_used"] = s.scene_model_used;
  if (!s.scene_model_note.empty()) j["scene_model_note"] = s.scene_model_note;
  if (s.scene_model_used) {
    j["static_pixels"] = s.static_pixels;
    j["object_pixels"] = s.object_pixels;
    j["free_pixels"] = s.free_pixels;
    j["objects"] = json::array();
    for (const auto& o : s.objects) {
      const auto& R = o.motion.rotation;
      const auto& t = o.motion.translation;
      j["objects"].push_back(
          {{"label", o.label},
           {"pixels", o.pixels},
           {"correspondences", o.correspondences},
           {"from_lidar", o.from_lidar},
           {"inliers", o.motion.inliers},
           {"rotation",
            {{R(0, 0), R(0, 1), R(0, 2)},
             {R(1, 0), R(1, 1), R(1, 2)},
             {R(2, 0), R(2, 1), R(2, 2)}}},
           {"translation_m", {t.x(), t.y(), t.z()}},
           {"centroid_m", {o.centroid_m.x(), o.centroid_m.y(), o.centroid_m.z()}},
           {"displacement_m", {o.displacement_m.x(), o.displacement_m.y(), o.displacement_m.z()}}});
    }
  }
  j["flow_kept_initial_pixels"] = s.flow_kept_initial_pixels;
  j["flow_rigid_pixels"] = s.flow_rigid_pixels;
  j["border_rigid_pixels"] = s.border_rigid_pixels;
  j["anchor_clamped_pixels"] = s.anchor_clamped_pixels;
  j["photometric_energy_initial"] = s.photometric_energy_initial;
  j["photometric_energy_refined"] = s.photometric_energy_refined;
  j["photometric_guard_used"] = s.photometric_guard_used;
  j["levels"] = json::array();
  for (const auto& l : s.levels)
    j["levels"].push_back({{"level", l.level},
                           {"width", l.width},
                           {"height", l.height},
                           {"parameter_blocks", l.parameter_blocks},
                           {"residual_blocks", l.residual_blocks},
                           {"iterations", l.iterations},
                           {"initial_cost", l.initial_cost},
                           {"final_cost", l.final_cost},
                           {"seconds", l.seconds},
                           {"termination", l.termination}});
  return j;
}

std::string OptionsJson(const PipelineOptions& o) {
  json j;
  for (Method m : o.methods) j["methods"].push_back(MethodName(m));
  j["network"]["threads"] = o.network.num_threads;
  j["conventional"]["densify"] = densify::DensifyMethodName(o.conventional.densify.method);
  j["conventional"]["flow"] = densify::FlowMethodName(o.conventional.flow.method);
  j["anchor_densify"] = densify::DensifyMethodName(o.anchor_densify.method);
  // Every refinement option, so that an ablation run can be told from its outputs.
  const refinement::RefinementOptions& r = o.refinement;
  json& jr = j["refinement"];
  for (const refinement::RefinementField& f : refinement::RefinementFields())
    std::visit([&](auto member) { jr[f.name] = r.*member; }, f.member);
  jr["iterations"] = r.iterations;
  jr["linear_solver"] = r.linear_solver == refinement::LinearSolver::kCgnrJacobi
                            ? "cgnr_jacobi"
                            : "sparse_normal_cholesky";
  j["network_lidar_scale"] = o.network_lidar_scale;
  j["network_free_to_static"] = o.network_free_to_static;
  j["conventional_motion_stereo_gate"] = o.conventional_motion_stereo_gate;
  j["network_lidar_scale_sigma_px"] = o.network_lidar_scale_sigma_px;
  j["compute_3d"] = o.compute_3d;
  j["parallel_refinements"] = o.parallel_refinements;
  j["max_memory_gb"] = o.max_memory_gb;
  return j.dump();
}

Status OutputOptions::Validate() const {
  if (ply_stride < 1)
    return Status::Error("OutputOptions::ply_stride must be >= 1 (got " +
                         std::to_string(ply_stride) + ")");
  if (!(max_depth_m > 0))
    return Status::Error("OutputOptions::max_depth_m must be > 0 (got " +
                         std::to_string(max_depth_m) + ")");
  for (const auto& [v, n] : {std::pair{picture_max_disparity_px, "picture_max_disparity_px"},
                             std::pair{picture_max_flow_px, "picture_max_flow_px"}})
    if (!(v >= 0) || !std::isfinite(v))
      return Status::Error(std::string("OutputOptions::") + n + " must be finite and >= 0 (got " +
                           std::to_string(v) + ")");
  return Status::Ok();
}

Status CheckOutputFolder(const std::string& out) {
  if (out.empty()) return Status::Error("output folder: empty path");
  Status s = MakeDirectories(out);
  if (!s.ok())
    return Status::Error(out + ": output folder cannot be created (" + s.message() + ")");
  // A resumed run after a kill: the killed run's half-written temporaries go.
  RemoveStaleTemporaries(out);
  const std::string probe = out + "/.dlf-write-check";
  s = WriteFileAtomically(probe, std::string("ok\n"));
  if (!s.ok())
    return Status::Error(out + ": output folder cannot be written (" + s.message() + ")");
  std::error_code ec;
  fs::remove(probe, ec);
  return Status::Ok();
}

std::string SummaryPath(const std::string& out, const std::string& id) {
  return out + "/summary/" + id + ".json";
}

Result<double> SummaryMethodSeconds(const std::string& summary_text, Method method) {
  const json summary = json::parse(summary_text, nullptr, /*allow_exceptions=*/false);
  if (summary.is_discarded() || !summary.is_object()) return Status::Error("not a JSON object");
  const auto methods = summary.find("methods");
  if (methods == summary.end() || !methods->is_object())
    return std::numeric_limits<double>::quiet_NaN();
  const auto m = methods->find(MethodName(method));
  if (m == methods->end() || !m->is_object()) return std::numeric_limits<double>::quiet_NaN();
  const auto t = m->find("total_seconds");
  if (t == m->end() || !t->is_number()) return std::numeric_limits<double>::quiet_NaN();
  return t->get<double>();
}

bool FrameOutputsComplete(const std::string& out, const std::string& id,
                          const std::vector<Method>& methods) {
  if (!Exists(SummaryPath(out, id))) return false;
  for (Method m : methods)
    if (!KittiSceneFlowExists(out + "/" + MethodName(m), id)) return false;
  return true;
}

namespace {

// Leaves of a JSON object as "a.b.c" -> value text, without the keys that do not change the
// estimates (threads, the memory cap, what is printed or kept of the solver's reports).
void Flatten(const json& j, const std::string& prefix, std::map<std::string, std::string>* out) {
  if (j.is_object()) {
    for (const auto& [k, v] : j.items())
      if (k != "threads" && k != "num_threads" && k != "max_memory_gb" && k != "verbose" &&
          k != "keep_solver_reports")
        Flatten(v, prefix.empty() ? k : prefix + "." + k, out);
  } else {
    (*out)[prefix] = j.dump();
  }
}

}  // namespace

FrameOutputState CheckFrameOutputs(const std::string& out, const std::string& id,
                                   const PipelineOptions& options, const std::string& model_sha256,
                                   std::string* difference) {
  if (difference) difference->clear();
  if (!FrameOutputsComplete(out, id, options.methods)) return FrameOutputState::kMissing;
  std::vector<unsigned char> bytes;
  if (!ReadFileBytes(SummaryPath(out, id), &bytes).ok()) return FrameOutputState::kMissing;
  const json summary = json::parse(bytes.begin(), bytes.end(), nullptr, false);
  auto other = [&](const std::string& what) {
    if (difference) *difference = what;
    return FrameOutputState::kOtherOptions;
  };
  if (!summary.is_object() || !summary.contains("options"))
    return other("its summary records no options");
  std::map<std::string, std::string> was, now;
  Flatten(summary["options"], "", &was);
  Flatten(json::parse(OptionsJson(options)), "", &now);
  // Every difference is named (one option can imply another, e.g. levels and finest_level).
  std::vector<std::string> changes;
  for (const auto& [key, value] : now) {
    auto it = was.find(key);
    if (it == was.end())
      changes.push_back(key + ": not recorded, now " + value);
    else if (it->second != value)
      changes.push_back(key + ": " + it->second + " -> " + value);
  }
  for (const auto& [key, value] : was)
    if (!now.count(key)) changes.push_back(key + ": " + value + ", now not an option");
  if (!changes.empty()) {
    std::string text;
    for (size_t i = 0; i < changes.size(); ++i) text += (i ? ", " : "") + changes[i];
    return other(text);
  }
  if (!model_sha256.empty()) {
    const json& sha = summary.contains("model_sha256") ? summary["model_sha256"] : json();
    if (!sha.is_string() || sha.get<std::string>() != model_sha256)
      return other("model SHA-256: " + (sha.is_string() ? sha.get<std::string>() : "none") +
                   " -> " + model_sha256);
  }
  return FrameOutputState::kComplete;
}

namespace {

// Colour scales shared by every picture of a frame: the ground truth's range when there is
// one, else the LiDAR's (disparity) and the first estimate's (flow); at least 1 px.
struct PictureScales {
  float max_disp = 1, max_flow = 1;
};

PictureScales ScalesOf(const FrameInput& input, const FrameResult& result, const GroundTruth* gt,
                       const OutputOptions& options) {
  PictureScales s;
  s.max_disp = std::max(1.0f, gt ? MaxFinite(gt->occ.d0) : MaxFinite(input.lidar0.ToRaster()));
  float max_flow = gt ? MaxFinite(gt->occ.u, gt->occ.v) : 0.0f;
  if (max_flow <= 1 && !result.estimates.empty())
    max_flow = MaxFinite(result.estimates[0].flow.u, result.estimates[0].flow.v);
  s.max_flow = std::max(max_flow, 1.0f);
  // Fixed scales: above 1 px, since the colour functions take <= 1 as "per image".
  if (options.picture_max_disparity_px > 0)
    s.max_disp = std::max(1.001f, static_cast<float>(options.picture_max_disparity_px));
  if (options.picture_max_flow_px > 0)
    s.max_flow = std::max(1.001f, static_cast<float>(options.picture_max_flow_px));
  return s;
}

// The colour pictures of one estimate (the scene-flow error map only with ground truth).
struct MethodPictures {
  cv::Mat flow, d0, d1, sf_error;
};

MethodPictures PicturesOf(const SceneFlow& f, const GroundTruth* gt, const PictureScales& s) {
  MethodPictures p;
  p.flow = FlowToColorKitti(f.u, f.v, s.max_flow);
  p.d0 = DisparityToColorKitti(f.d0, s.max_disp);
  p.d1 = DisparityToColorKitti(f.d1, s.max_disp);
  if (gt) p.sf_error = SceneFlowErrorImage(f, gt->occ, gt->noc ? *gt->noc : SceneFlow());
  return p;
}

// The summary's frame-level fields: summary_extra, then size, LiDAR counts and stage times.
Result<json> SummaryHead(const std::string& id, const FrameInput& input, const FrameResult& result,
                         const std::string& summary_extra) {
  json summary;
  if (!summary_extra.empty()) {
    summary = json::parse(summary_extra, nullptr, false);
    if (summary.is_discarded() || !summary.is_object())
      return Status::Error("WriteFrameOutputs: summary_extra is not a JSON object");
  }
  summary["frame"] = id;
  summary["width"] = input.image0.cols;
  summary["height"] = input.image0.rows;
  summary["lidar_points"] = {input.lidar0.points.size(), input.lidar1.points.size()};
  summary["lidar_out_of_range"] = {input.lidar_out_of_range[0], input.lidar_out_of_range[1]};
  summary["lidar_sources"] = {input.lidar_source[0], input.lidar_source[1]};
  summary["lidar_scan_points"] = {input.lidar_scan_points[0], input.lidar_scan_points[1]};
  summary["lidar_scan_in_image"] = {input.lidar_scan_in_image[0], input.lidar_scan_in_image[1]};
  if (input.lidar_alignment)
    summary["lidar_alignment"] = AlignmentCheckJson(*input.lidar_alignment);
  for (const auto& [k, v] : result.stage_seconds) summary["stage_seconds"][k] = v;
  return summary;
}

// The KITTI PNGs and, as the options ask, the PFM and .flo maps of one method.
Status WriteEstimateMaps(FrameWriter& w, const std::string& m, const std::string& id,
                         const SceneFlow& f, const OutputOptions& options) {
  DLF_RETURN_IF_ERROR(w.Write(m + "/" + KittiPlaneFile(KittiPlane::kFlow, id),
                              [&](const std::string& p) { return WriteKittiFlow(p, f.u, f.v); }));
  DLF_RETURN_IF_ERROR(w.Write(m + "/" + KittiPlaneFile(KittiPlane::kDisp0, id),
                              [&](const std::string& p) { return WriteKittiDisparity(p, f.d0); }));
  DLF_RETURN_IF_ERROR(w.Write(m + "/" + KittiPlaneFile(KittiPlane::kDisp1, id),
                              [&](const std::string& p) { return WriteKittiDisparity(p, f.d1); }));
  if (options.write_pfm) {
    cv::Mat flow3;
    cv::merge(std::vector<cv::Mat>{f.u, f.v, cv::Mat::zeros(f.u.size(), CV_32FC1)}, flow3);
    DLF_RETURN_IF_ERROR(w.Write(m + "/pfm/" + id + "_flow.pfm",
                                [&](const std::string& p) { return WritePfm(p, flow3); }));
    DLF_RETURN_IF_ERROR(w.Write(m + "/pfm/" + id + "_disp_0.pfm",
                                [&](const std::string& p) { return WritePfm(p, f.d0); }));
    DLF_RETURN_IF_ERROR(w.Write(m + "/pfm/" + id + "_disp_1.pfm",
                                [&](const std::string& p) { return WritePfm(p, f.d1); }));
  }
  if (options.write_flo)
    DLF_RETURN_IF_ERROR(w.Write(m + "/flo/" + id + "_10.flo",
                                [&](const std::string& p) { return WriteFlo(p, f.u, f.v); }));
  return Status::Ok();
}

Status WriteRgb(FrameWriter& w, const std::string& rel, const cv::Mat& picture) {
  return w.Write(rel, [&](const std::string& p) { return WriteRgbImage(p, picture); });
}

Status WritePictures(FrameWriter& w, const std::string& m, const std::string& id,
                     const MethodPictures& pics) {
  DLF_RETURN_IF_ERROR(WriteRgb(w, m + "/vis/" + id + "_flow.png", pics.flow));
  DLF_RETURN_IF_ERROR(WriteRgb(w, m + "/vis/" + id + "_disp_0.png", pics.d0));
  DLF_RETURN_IF_ERROR(WriteRgb(w, m + "/vis/" + id + "_disp_1.png", pics.d1));
  if (!pics.sf_error.empty())
    DLF_RETURN_IF_ERROR(
        WriteRgb(w, m + "/vis/" + id + "_sf_error.png",
                 WithKeyBelow(pics.sf_error, ErrorColourKey(pics.sf_error.cols, kKeyStripHeight))));
  return Status::Ok();
}

// The scene model: static mask (8-bit, 255 = moves with the camera), motion labels (16-bit:
// 0 free model, 1 static background, k + 1 rigid object k) and, with pictures, its picture.
Status WriteSceneModel(FrameWriter& w, const std::string& m, const std::string& id,
                       const refinement::Summary& r, const cv::Mat& image0,
                       const OutputOptions& options) {
  const cv::Mat& labels = r.motion_labels;
  const cv::Mat& mask = r.static_mask;
  cv::Mat lab16;
  labels.convertTo(lab16, CV_16UC1, 1.0, 1.0);
  DLF_RETURN_IF_ERROR(w.Write(m + "/static_mask/" + id + "_10.png",
                              [&](const std::string& p) { return WriteImageAtomically(p, mask); }));
  DLF_RETURN_IF_ERROR(w.Write(m + "/motion_labels/" + id + "_10.png", [&](const std::string& p) {
    return WriteImageAtomically(p, lab16);
  }));
  if (options.write_pictures)
    DLF_RETURN_IF_ERROR(
        WriteRgb(w, m + "/vis/" + id + "_static.png",
                 WithKeyBelow(SceneModelPicture(image0, r.static_probability, labels),
                              SceneModelKey(image0.cols, kKeyStripHeight))));
  return Status::Ok();
}

// Every file of one method (the layout in output.h).
Status WriteMethodFiles(FrameWriter& w, const std::string& id, const MethodEstimate& e,
                        const FrameInput& input, const MethodPictures& pics,
                        const OutputOptions& options) {
  const std::string m = MethodName(e.method);
  DLF_RETURN_IF_ERROR(WriteEstimateMaps(w, m, id, e.flow, options));
  if (options.write_pictures) DLF_RETURN_IF_ERROR(WritePictures(w, m, id, pics));
  if (options.write_ply) {
    const std::vector<PlyPoint> pts =
        PlyPoints(e, input.image0, options.ply_stride, options.max_depth_m);
    PlyWriteOptions po;
    po.drop_non_finite = true;
    po.write_own_motion = !e.own_motion.empty();
    po.comment = "DeepLiDARFlow-native " + m + " frame " + id +
                 ": camera frame at t (m), motion t->t+1 (m)" +
                 (po.write_own_motion ? ", own motion without the camera's (m)" : "");
    DLF_RETURN_IF_ERROR(w.Write(m + "/ply/" + id + ".ply",
                                [&](const std::string& p) { return WritePly(p, pts, po); }));
  }
  if (e.refinement && e.refinement->scene_model_used)
    DLF_RETURN_IF_ERROR(WriteSceneModel(w, m, id, *e.refinement, input.image0, options));
  return Status::Ok();
}

// A method's entry of the summary: its times, the refinement's summary and, with ground truth,
// the metrics of this frame (the evaluation dlf-run and dlf-batch report, MethodEvaluator).
Result<json> MethodSummary(const std::string& id, const MethodEstimate& e,
                           const FrameResult& result, const FrameInput& input,
                           const GroundTruth* gt, const OutputOptions& options) {
  json jm;
  jm["seconds"] = Num(e.seconds);
  jm["total_seconds"] = Num(result.MethodTotalSeconds(e.method));
  jm["lidar_agreement"] = {{"points", e.lidar_agreement.points},
                           {"disagreeing", e.lidar_agreement.disagreeing},
                           {"disagreeing_percent", Num(e.lidar_agreement.Percent())}};
  if (e.refinement) jm["refinement"] = RefinementSummaryJson(*e.refinement);
  if (gt) {
    EvaluationOptions eo;
    eo.max_depth_m = options.max_depth_m;
    MethodEvaluator ev({e.method}, eo);
    DLF_RETURN_IF_ERROR(ev.Add(e.method, id, e.flow, *gt, input.lidar0, input.camera));
    const json headline = HeadlineJson(ev.Report(e.method).occ);  // named: items() refers to it
    for (const auto& [k, v] : headline.items()) jm["metrics"][k] = v;
    if (!input.lidar0.points.empty()) jm["metrics"]["sparse"] = SparseJson(ev.Sparse(e.method));
  }
  return jm;
}

// The side-by-side panel, with the colour key when the tiles are large enough for it.
Status WritePanelFile(FrameWriter& w, const std::string& id, const cv::Size& image_size,
                      std::vector<PanelTile> tiles, const PictureScales& scales, int columns) {
  PanelOptions po;
  po.columns = columns;
  po.tile_width = std::min(image_size.width, 640);
  po.tile_height = std::max(1, po.tile_width * image_size.height / image_size.width);
  if (po.tile_height >= 40 && po.tile_width >= 2 * po.tile_height)
    tiles.push_back({"colour key",
                     PanelLegend(po.tile_width, po.tile_height, scales.max_flow, scales.max_disp)});
  if (columns == 4)  // ground truth: the error pictures' key too
    tiles.push_back({"scene-flow error key", ErrorColourKey(po.tile_width, po.tile_height)});
  DLF_ASSIGN_OR_RETURN(const cv::Mat panel, MakePanel(tiles, po));
  return w.Write("panel/" + id + ".png",
                 [&](const std::string& p) { return WritePanel(p, panel); });
}

Result<std::string> WriteFrameFiles(FrameWriter& w, const std::string& id, const FrameInput& input,
                                    const FrameResult& result, const GroundTruth* gt,
                                    const OutputOptions& options,
                                    const std::string& summary_extra) {
  DLF_ASSIGN_OR_RETURN(json summary, SummaryHead(id, input, result, summary_extra));
  const PictureScales scales = ScalesOf(input, result, gt, options);
  std::vector<PanelTile> tiles;
  tiles.push_back({"I0", input.image0});
  tiles.push_back({"LiDAR at t (" + std::to_string(input.lidar0.points.size()) + " points)",
                   DrawLidarPoints(input.image0, input.lidar0, scales.max_disp)});
  // With ground truth four columns: I0, LiDAR, the ground-truth flow and d0, then per method
  // flow, d0, d1 and the scene-flow error; without, three (I1 in the first row, no error).
  if (gt) {
    tiles.push_back({"ground-truth flow", FlowToColorKitti(gt->occ.u, gt->occ.v, scales.max_flow)});
    tiles.push_back({"ground-truth d0", DisparityToColorKitti(gt->occ.d0, scales.max_disp)});
  } else {
    tiles.push_back({"I1", input.image1});
  }

  for (const MethodEstimate& e : result.estimates) {
    const MethodPictures pics = PicturesOf(e.flow, gt, scales);
    DLF_RETURN_IF_ERROR(WriteMethodFiles(w, id, e, input, pics, options));
    const std::string label = MethodLabel(e.method);
    tiles.push_back({label + ": flow", pics.flow});
    tiles.push_back({label + ": d0", pics.d0});
    tiles.push_back({label + ": d1", pics.d1});
    if (gt) tiles.push_back({label + ": scene-flow error", pics.sf_error});
    DLF_ASSIGN_OR_RETURN(summary["methods"][MethodName(e.method)],
                         MethodSummary(id, e, result, input, gt, options));
  }
  if (options.write_panel)
    DLF_RETURN_IF_ERROR(
        WritePanelFile(w, id, input.image0.size(), std::move(tiles), scales, gt ? 4 : 3));
  const std::string text = summary.dump(2) + "\n";
  DLF_RETURN_IF_ERROR(w.Write("summary/" + id + ".json",
                              [&](const std::string& p) { return WriteFileAtomically(p, text); }));
  return text;
}

}  // namespace

Result<std::string> WriteFrameOutputs(const std::string& out, const std::string& id,
                                      const FrameInput& input, const FrameResult& result,
                                      const GroundTruth* gt, const OutputOptions& options,
                                      const std::string& summary_extra) {
  DLF_RETURN_IF_ERROR(options.Validate());
  DLF_RETURN_IF_ERROR(ValidateNameComponent(id, "frame id"));
  // Ground truth counts only when all its planes are there.
  const GroundTruth* scored_gt = gt != nullptr && internal::HasAllPlanes(gt->occ) ? gt : nullptr;
  // The summary of an earlier run goes first: until the new one is written last, the frame
  // must not look finished (a kill midway would leave new PNGs under the old summary).
  std::error_code ec;
  fs::remove(SummaryPath(out, id), ec);
  FrameWriter w(out);
  Result<std::string> text =
      WriteFrameFiles(w, id, input, result, scored_gt, options, summary_extra);
  if (!text.ok()) w.RollBack();
  return text;
}

}  // namespace dlf::pipeline
