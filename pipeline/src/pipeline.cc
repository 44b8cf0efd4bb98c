#include <dlf/core/file_util.h>
#include <dlf/core/hash.h>
#include <dlf/core/util.h>
#include <dlf/pipeline/pipeline.h>

#include <dlfcn.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <dlf/calib/kitti_calib.h>
#include <dlf/calib/projection.h>
#include <dlf/calib/rig.h>
#include <dlf/core/lidar_scan.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <set>
#include <sstream>

#ifndef DLF_INSTALL_PREFIX
#define DLF_INSTALL_PREFIX "/usr/local"
#endif
#ifndef DLF_SOURCE_MODELS_DIR
#define DLF_SOURCE_MODELS_DIR ""
#endif

namespace dlf::pipeline {
namespace {

namespace fs = std::filesystem;

using dlf::Now;

using dlf::SizeText;

constexpr const char* kModelDir = "share/deeplidarflow/models";
// File names of the default model, tried in this order in every location.
constexpr const char* kModelNames[] = {"default.safetensors", "deeplidarflow-default.safetensors"};

}  // namespace

const char* MethodName(Method method) {
  switch (method) {
    case Method::kNetwork:
      return "network";
    case Method::kNetworkRefined:
      return "network_refined";
    case Method::kConventional:
      return "conventional";
    case Method::kConventionalRefined:
      return "conventional_refined";
  }
  return "?";
}

const char* MethodLabel(Method method) {
  switch (method) {
    case Method::kNetwork:
      return "network";
    case Method::kNetworkRefined:
      return "network + refined";
    case Method::kConventional:
      return "conventional";
    case Method::kConventionalRefined:
      return "conventional + refined";
  }
  return "?";
}

std::vector<Method> AllMethods() {
  return {Method::kNetwork, Method::kNetworkRefined, Method::kConventional,
          Method::kConventionalRefined};
}

bool NeedsNetwork(Method method) {
  return method == Method::kNetwork || method == Method::kNetworkRefined;
}

Result<std::vector<Method>> ParseMethods(const std::string& comma_list) {
  if (comma_list == "all") return AllMethods();
  std::vector<Method> out;
  std::stringstream ss(comma_list);
  std::string item;
  std::set<std::string> seen;
  const std::string valid = "network, network_refined, conventional, conventional_refined or all";
  if (comma_list.empty()) return Status::Error("methods: empty list (expected " + valid + ")");
  while (std::getline(ss, item, ',')) {
    if (item.empty()) return Status::Error("methods: empty entry in '" + comma_list + "'");
    if (!seen.insert(item).second) return Status::Error("methods: '" + item + "' given twice");
    bool found = false;
    for (Method m : AllMethods())
      if (item == MethodName(m)) {
        out.push_back(m);
        found = true;
      }
    if (!found)
      return Status::Error("methods: unknown method '" + item + "' (expected " + valid + ")");
  }
  if (!comma_list.empty() && comma_list.back() == ',')
    return Status::Error("methods: empty entry in '" + comma_list + "'");
  return out;
}

namespace {
// Folder of the loaded file (executable or shared object) that holds this function.
std::string FolderOfThisCode() {
  Dl_info info{};
  if (dladdr(reinterpret_cast<const void*>(&FolderOfThisCode), &info) == 0 ||
      info.dli_fname == nullptr)
    return "";
  std::error_code ec;
  const fs::path p = fs::canonical(info.dli_fname, ec);
  return ec ? "" : p.parent_path().string();
}
}  // namespace

std::vector<std::string> DefaultModelCandidates() {
  std::vector<std::string> c;
  if (const char* env = std::getenv("DLF_MODEL"); env != nullptr && *env != '\0') c.push_back(env);
  std::vector<std::string> dirs;
  auto add_ancestors = [&](const fs::path& start) {
    fs::path p = start;
    for (int up = 0; up < 5 && !p.empty(); ++up, p = p.parent_path()) {
      const std::string d = (p / kModelDir).lexically_normal().string();
      if (std::find(dirs.begin(), dirs.end(), d) == dirs.end()) dirs.push_back(d);
      if (p == p.root_path()) break;
    }
  };
  if (const std::string lib = FolderOfThisCode(); !lib.empty()) add_ancestors(lib);
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) add_ancestors(exe.parent_path());
  const std::string configured =
      (fs::path(DLF_INSTALL_PREFIX) / kModelDir).lexically_normal().string();
  if (std::find(dirs.begin(), dirs.end(), configured) == dirs.end()) dirs.push_back(configured);
  for (const std::string& d : dirs)
    for (const char* name : kModelNames) c.push_back(d + "/" + name);
  return c;
}

Result<std::string> ResolveModelPath(const std::string& explicit_path) {
  if (!explicit_path.empty()) {
    if (!IsFile(explicit_path))
      return Status::Error(explicit_path + ": model file does not exist or is not a file");
    return explicit_path;
  }
  if (const char* env = std::getenv("DLF_MODEL"); env != nullptr && *env != '\0') {
    if (!IsFile(env))
      return Status::Error(std::string("DLF_MODEL=") + env + ": model file does not exist");
    return std::string(env);
  }
  std::string tried;
  for (const std::string& p : DefaultModelCandidates()) {
    if (IsFile(p)) return p;
    tried += (tried.empty() ? "" : ", ") + p;
  }
  return Status::Error("no default model found (tried " + tried +
                       "); name one with --model / PipelineOptions::model_path or $DLF_MODEL");
}

double EstimatePeakMemoryBytes(int width, int height, const PipelineOptions& options) {
  bool network = false;
  for (Method m : options.methods)
    network = network || m == Method::kNetwork || m == Method::kNetworkRefined;
  const double per_pixel = network ? 4.5 * 1024 : 3.0 * 1024;
  return 0.3 * 1024 * 1024 * 1024 +
         per_pixel * static_cast<double>(width) * static_cast<double>(height);
}

Status PipelineOptions::Validate() const {
  if (!(max_memory_gb > 0 && max_memory_gb <= 1024))
    return Status::Error("PipelineOptions::max_memory_gb must be in (0, 1024] (got " +
                         std::to_string(max_memory_gb) + ")");
  if (methods.empty()) return Status::Error("PipelineOptions::methods: empty");
  std::set<Method> seen;
  for (Method m : methods)
    if (!seen.insert(m).second)
      return Status::Error(std::string("PipelineOptions::methods: '") + MethodName(m) +
                           "' given twice");
  DLF_RETURN_IF_ERROR(network.Validate().WithContext("PipelineOptions::network"));
  DLF_RETURN_IF_ERROR(conventional.Validate().WithContext("PipelineOptions::conventional"));
  DLF_RETURN_IF_ERROR(anchor_densify.Validate().WithContext("PipelineOptions::anchor_densify"));
  DLF_RETURN_IF_ERROR(refinement.Validate().WithContext("PipelineOptions::refinement"));
  if (!(network_lidar_scale_sigma_px >= 0) || !std::isfinite(network_lidar_scale_sigma_px))
    return Status::Error("PipelineOptions::network_lidar_scale_sigma_px must be >= 0 (got " +
                         std::to_string(network_lidar_scale_sigma_px) + ")");
  return Status::Ok();
}

Status FrameInput::Validate() const {
  for (const auto& [m, name] :
       {std::pair<const cv::Mat*, const char*>{&image0, "image0"}, {&image1, "image1"}}) {
    if (m->empty()) return Status::Error(std::string(name) + ": empty image");
    if (m->type() != CV_8UC3)
      return Status::Error(std::string(name) + ": expected an 8-bit 3-channel image");
  }
  if (image0.size() != image1.size())
    return Status::Error("image sizes differ: image0 " + SizeText(image0) + ", image1 " +
                         SizeText(image1));
  if (image0.cols < kMinImageSide || image0.rows < kMinImageSide)
    return Status::Error("image size " + SizeText(image0) + " is below the minimum of " +
                         std::to_string(kMinImageSide) + " px per side");
  for (const auto& [l, name] :
       {std::pair<const SparseDepth*, const char*>{&lidar0, "lidar0"}, {&lidar1, "lidar1"}}) {
    if (l->width != image0.cols || l->height != image0.rows)
      return Status::Error(std::string(name) + ": LiDAR image size " + std::to_string(l->width) +
                           "x" + std::to_string(l->height) + " differs from the image size " +
                           SizeText(image0));
    int inside = 0;
    for (const LidarPoint& p : l->points)
      if (std::isfinite(p.d) && p.d > 0 && p.x > -0.5f && p.y > -0.5f && p.x < l->width - 0.5f &&
          p.y < l->height - 0.5f)
        ++inside;
    if (inside == 0)
      return Status::Error(std::string(name) + ": empty LiDAR (no valid point inside the image)");
  }
  return camera.Validate();
}

const MethodEstimate* FrameResult::Find(Method method) const {
  for (const MethodEstimate& e : estimates)
    if (e.method == method) return &e;
  return nullptr;
}

Result<std::unique_ptr<Pipeline>> Pipeline::Create(const PipelineOptions& options) {
  DLF_RETURN_IF_ERROR(options.Validate());
  std::unique_ptr<Pipeline> p(new Pipeline());
  p->options_ = options;
  bool need_net = false;
  for (Method m : options.methods) need_net = need_net || NeedsNetwork(m);
  if (need_net) {
    DLF_ASSIGN_OR_RETURN(auto path, ResolveModelPath(options.model_path));
    DLF_ASSIGN_OR_RETURN(auto net, network::DeepLiDARFlow::Load(path, options.network));
    p->model_path_ = path;
    DLF_ASSIGN_OR_RETURN(p->model_sha256_, Sha256OfFile(path));
    p->net_ = std::move(net);
  }
  return p;
}

void MarkInvalidDisparities(SceneFlow* flow) {
  for (cv::Mat* m : {&flow->d0, &flow->d1}) {
    if (m->empty()) continue;
    for (int r = 0; r < m->rows; ++r) {
      float* p = m->ptr<float>(r);
      for (int c = 0; c < m->cols; ++c)
        if (!(p[c] > 0.0f) || !std::isfinite(p[c])) p[c] = std::numeric_limits<float>::quiet_NaN();
    }
  }
}

Result<FrameResult> Pipeline::Process(const FrameInput& given) {
  DLF_RETURN_IF_ERROR(given.Validate());
  // Every stage works on R, G, B.
  FrameInput converted;
  if (given.channel_order == ChannelOrder::kBgr) {
    converted = given;
    cv::cvtColor(given.image0, converted.image0, cv::COLOR_BGR2RGB);
    cv::cvtColor(given.image1, converted.image1, cv::COLOR_BGR2RGB);
    converted.channel_order = ChannelOrder::kRgb;
  }
  const FrameInput& input = given.channel_order == ChannelOrder::kBgr ? converted : given;
  const double need_bytes = EstimatePeakMemoryBytes(input.image0.cols, input.image0.rows, options_);
  const double gib = 1024.0 * 1024.0 * 1024.0;
  if (need_bytes > options_.max_memory_gb * gib) {
    char msg[256];
    std::snprintf(
        msg, sizeof(msg),
        "image size %dx%d needs about %.2f GiB, above the limit of %.2f GiB (max_memory_gb; tools: "
        "--max_memory_gb)",
        input.image0.cols, input.image0.rows, need_bytes / gib, options_.max_memory_gb);
    return Status::Error(msg);
  }
  const double t_start = Now();
  FrameResult result;
  bool need_net = false, need_conv = false, need_refine = false;
  for (Method m : options_.methods) {
    need_net = need_net || NeedsNetwork(m);
    need_conv = need_conv || m == Method::kConventional || m == Method::kConventionalRefined;
    need_refine = need_refine || m == Method::kNetworkRefined || m == Method::kConventionalRefined;
  }
  std::map<Method, MethodEstimate> done;
  if (need_net) {
    DLF_CHECK(net_ != nullptr);
    const double t0 = Now();
    auto sf = net_->Estimate(input.image0, input.image1, input.lidar0.ToRaster(),
                             input.lidar1.ToRaster());
    if (!sf.ok()) return sf.status().WithContext("network");
    MethodEstimate& e = done[Method::kNetwork];
    e.method = Method::kNetwork;
    e.flow = std::move(*sf);
    e.seconds = Now() - t0;
    result.stage_seconds["network"] = e.seconds;
  }
  if (need_conv) {
    const double t0 = Now();
    auto r = densify::EstimateMonoLidarFlow(input.image0, input.image1, input.lidar0, input.lidar1,
                                            options_.conventional);
    if (!r.ok()) return r.status().WithContext("conventional");
    MethodEstimate& e = done[Method::kConventional];
    e.method = Method::kConventional;
    e.flow = std::move(r->scene_flow);
    e.confidence = r->confidence0;
    e.seconds = Now() - t0;
    result.stage_seconds["conventional"] = e.seconds;
  }
  if (need_refine) {
    const double t0 = Now();
    refinement::RefinementInput in;
    in.image0 = input.image0;
    in.image1 = input.image1;
    in.lidar0 = input.lidar0;
    in.camera = input.camera;
    auto d0 = densify::Densify(input.image0, input.lidar0, options_.anchor_densify);
    if (!d0.ok()) return d0.status().WithContext("densify anchors (lidar0)");
    auto d1 = densify::Densify(input.image1, input.lidar1, options_.anchor_densify);
    if (!d1.ok()) return d1.status().WithContext("densify anchors (lidar1)");
    in.lidar0_dense = d0->disparity;
    in.lidar0_confidence = d0->confidence;
    in.lidar1_dense = d1->disparity;
    in.lidar1_confidence = d1->confidence;
    result.anchor0 = d0->diagnostics;
    result.anchor1 = d1->diagnostics;
    result.stage_seconds["densify_anchors"] = Now() - t0;
    for (auto [refined, base] : {std::pair{Method::kNetworkRefined, Method::kNetwork},
                                 std::pair{Method::kConventionalRefined, Method::kConventional}}) {
      bool wanted = false;
      for (Method m : options_.methods) wanted = wanted || m == refined;
      if (!wanted) continue;
      const double t1 = Now();
      in.init = done.at(base).flow;
      if (refined == Method::kNetworkRefined && options_.network_lidar_scale) {
        auto scale = densify::LidarScaleCorrection(in.init.d0, input.lidar0,
                                                   options_.network_lidar_scale_sigma_px);
        if (!scale.ok()) return scale.status().WithContext("network d0 scale to the LiDAR");
        in.init = in.init.Clone();
        in.init.d0 = in.init.d0.mul(*scale);
        in.init.d1 = in.init.d1.mul(*scale);
      }
      refinement::Summary summary;
      auto r = refinement::Refine(in, options_.refinement, &summary);
      if (!r.ok()) return r.status().WithContext(std::string("refinement of ") + MethodName(base));
      MethodEstimate& e = done[refined];
      e.method = refined;
      e.flow = std::move(*r);
      e.seconds = Now() - t1;
      e.refinement = summary;
      if (summary.ego_motion_used) e.ego_motion = summary.ego_motion;
      e.static_mask = summary.static_mask;
      result.stage_seconds[MethodName(refined)] = e.seconds;
    }
  }
  const double t3 = Now();
  for (Method m : options_.methods) {
    MethodEstimate e = done.at(m);
    MarkInvalidDisparities(&e.flow);
    if (options_.compute_3d) {
      auto m3 = calib::SceneFlowTo3D(e.flow, input.camera);
      if (!m3.ok())
        return m3.status().WithContext(std::string("3D scene flow of ") + MethodName(m));
      e.motion = std::move(*m3);
    }
    result.estimates.push_back(std::move(e));
  }
  if (options_.compute_3d) result.stage_seconds["motion_3d"] = Now() - t3;
  result.stage_seconds["total"] = Now() - t_start;
  return result;
}

namespace {

// Drops the points of `depth` outside `range` (Z from X, Y, Z when filled, else from d).
int DropOutOfRange(const calib::CameraIntrinsics& camera, const LidarRange& range,
                   SparseDepth* depth) {
  const size_t before = depth->points.size();
  auto bad = [&](const LidarPoint& p) {
    const double z = std::isfinite(p.Z) ? static_cast<double>(p.Z) : camera.DepthFromDisparity(p.d);
    return !std::isfinite(p.d) || !(p.d > 0) || !std::isfinite(z) || z < range.min_depth_m ||
           z > range.max_depth_m;
  };
  depth->points.erase(std::remove_if(depth->points.begin(), depth->points.end(), bad),
                      depth->points.end());
  return static_cast<int>(before - depth->points.size());
}

// Plausibility checks of a calibration against the images: what passes them can still be
// wrong, what fails them cannot be right (docs/robustness.md).

// A field of view outside [1, 170] degrees (e.g. a focal length of 1e-9 px) or a principal
// point far outside the image.
Status CheckFieldOfView(const CameraIntrinsics& cam, int w, int h, const std::string& calib) {
  constexpr double kPi = 3.14159265358979323846;
  const double fov_x = 2 * std::atan(w / (2 * cam.fx)) * 180 / kPi;
  const double fov_y = 2 * std::atan(h / (2 * cam.fy)) * 180 / kPi;
  char msg[320];
  if (!(fov_x >= 1 && fov_x <= 170 && fov_y >= 1 && fov_y <= 170)) {
    std::snprintf(msg, sizeof(msg),
                  ": fx = %g, fy = %g px give a %.3g x %.3g degree field of view for %dx%d images "
                  "(plausible: 1 to 170 degrees); is the calibration for these images?",
                  cam.fx, cam.fy, fov_x, fov_y, w, h);
    return Status::Error(calib + msg);
  }
  if (!(cam.cx >= -0.5 * w && cam.cx <= 1.5 * w && cam.cy >= -0.5 * h && cam.cy <= 1.5 * h)) {
    std::snprintf(msg, sizeof(msg),
                  ": principal point (%g, %g) lies far outside the %dx%d image; is the "
                  "calibration for these images?",
                  cam.cx, cam.cy, w, h);
    return Status::Error(calib + msg);
  }
  return Status::Ok();
}

// The calibration's own image size (KITTI S_rect_02) against the images; a few pixels of
// difference (KITTI's frames vary by up to 4 px) are accepted, a share above 5 % is not.
Status CheckCalibratedSize(const Frame& frame, int calib_w, int calib_h) {
  if (calib_w <= 0 || calib_h <= 0) return Status::Ok();
  const int w = frame.image0.cols, h = frame.image0.rows;
  if (std::abs(w - calib_w) <= 0.05 * calib_w && std::abs(h - calib_h) <= 0.05 * calib_h)
    return Status::Ok();
  const std::string image_name =
      frame.image0_path.empty() ? "frame " + frame.id + "'s images" : frame.image0_path;
  return Status::Error(image_name + ": size " + SizeText(frame.image0) + " differs from S_rect_02 " +
                       std::to_string(calib_w) + "x" + std::to_string(calib_h) + " of " +
                       frame.calib_cam_to_cam_path + " (the calibration is for other images)");
}

// An undistortion that maps less than half of the output image to inside the input (e.g. a
// distortion coefficient of 1e10: an all-black image).
Status CheckUndistortionMaps(const cv::Mat& map_x, const cv::Mat& map_y, const std::string& rig) {
  size_t inside = 0;
  for (int r = 0; r < map_x.rows; ++r) {
    const float* mx = map_x.ptr<float>(r);
    const float* my = map_y.ptr<float>(r);
    for (int c = 0; c < map_x.cols; ++c)
      inside += mx[c] >= 0 && mx[c] <= map_x.cols - 1 && my[c] >= 0 && my[c] <= map_x.rows - 1;
  }
  const double share = static_cast<double>(inside) / static_cast<double>(map_x.total());
  if (share >= 0.5) return Status::Ok();
  char msg[200];
  std::snprintf(msg, sizeof(msg),
                ": the distortion maps only %.1f %% of the undistorted image inside the image "
                "(need 50 %%); are camera.distortion's coefficients right?",
                100 * share);
  return Status::Error(rig + msg);
}

}  // namespace

Result<FrameInput> MakeFrameInput(const Frame& frame, const LidarRange& range) {
  if (!(range.min_depth_m > 0 && range.max_depth_m > range.min_depth_m &&
        range.max_dropped_share >= 0 && range.max_dropped_share <= 1))
    return Status::Error(
        "LiDAR range: need 0 < min_depth_m < max_depth_m and max_dropped_share in [0, 1]");
  FrameInput in;
  in.image0 = frame.image0;
  in.image1 = frame.image1;
  // The LiDAR -> camera transform of the scans, when the frame has a calibration.
  std::optional<Eigen::Matrix4d> camera_from_lidar;
  std::string calib_name;
  if (!frame.rig_path.empty()) {
    if (!frame.calib_cam_to_cam_path.empty())
      return Status::Error(frame.rig_path +
                           ": a frame takes a rig file or KITTI calibration files, not both");
    DLF_ASSIGN_OR_RETURN(const calib::Rig rig, calib::ReadRigFile(frame.rig_path));
    const std::string image_name =
        frame.image0_path.empty() ? "frame " + frame.id + "'s images" : frame.image0_path;
    if (frame.image0.cols != rig.width || frame.image0.rows != rig.height)
      return Status::Error(image_name + ": size " + SizeText(frame.image0) +
                           " differs from the rig file " + frame.rig_path +
                           " (camera.width x camera.height = " + std::to_string(rig.width) + "x" +
                           std::to_string(rig.height) + ")");
    if (rig.HasDistortion()) {
      // Undistort both images onto the pinhole camera of the same K (bilinear), so that the
      // estimates and the projected LiDAR share one distortion-free grid.
      cv::Mat k = (cv::Mat_<double>(3, 3) << rig.camera.fx, 0, rig.camera.cx, 0, rig.camera.fy,
                   rig.camera.cy, 0, 0, 1);
      cv::Mat map_x, map_y;
      cv::initUndistortRectifyMap(k, cv::Mat(rig.distortion), cv::Mat(), k, frame.image0.size(),
                                  CV_32FC1, map_x, map_y);
      DLF_RETURN_IF_ERROR(CheckUndistortionMaps(map_x, map_y, frame.rig_path));
      cv::remap(frame.image0, in.image0, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
      cv::remap(frame.image1, in.image1, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
    }
    in.camera = rig.camera;
    camera_from_lidar = rig.camera_from_lidar;
    calib_name = frame.rig_path;
  } else if (!frame.calib_cam_to_cam_path.empty()) {
    if (frame.calib_velo_to_cam_path.empty())
      return Status::Error(frame.calib_cam_to_cam_path + ": calib_velo_to_cam/" + frame.id +
                           ".txt is missing");
    DLF_ASSIGN_OR_RETURN(auto c, calib::ReadKittiCalibration(frame.calib_cam_to_cam_path, frame.calib_velo_to_cam_path));
    DLF_RETURN_IF_ERROR(CheckCalibratedSize(frame, c.image_width, c.image_height));
    in.camera = c.camera;
    camera_from_lidar = c.camera_from_velodyne;
    calib_name = frame.calib_cam_to_cam_path;
  }
  const int w = frame.image0.cols, h = frame.image0.rows;
  if (!calib_name.empty()) DLF_RETURN_IF_ERROR(CheckFieldOfView(in.camera, w, h, calib_name));
  for (int t = 0; t < 2; ++t) {
    const cv::Mat& raster = t == 0 ? frame.lidar0 : frame.lidar1;
    SparseDepth& out = t == 0 ? in.lidar0 : in.lidar1;
    const std::string raster_name =
        frame.root.empty()
            ? "lidar_" + std::to_string(t) + "/" + frame.id + "_10.png"
            : frame.root + "/lidar_" + std::to_string(t) + "/" + frame.id + "_10.png";
    std::string source;
    if (!raster.empty()) {
      out = SparseDepth::FromRaster(raster);
      calib::FillCameraPoints(in.camera, &out);
      source = raster_name;
    } else {
      const std::string& scan_path = t == 0 ? frame.velodyne0_path : frame.velodyne1_path;
      if (scan_path.empty())
        return Status::Error("frame " + frame.id + ": no LiDAR for time t" + (t == 0 ? "" : "+1") +
                             " (neither " + raster_name + " nor velodyne/" + frame.id + "_1" +
                             std::to_string(t) + ".bin)");
      if (!camera_from_lidar)
        return Status::Error(scan_path + ": a velodyne scan needs calib_cam_to_cam/" + frame.id +
                             ".txt and calib_velo_to_cam/" + frame.id + ".txt");
      DLF_ASSIGN_OR_RETURN(auto scan, ReadLidarScan(scan_path));
      auto s = calib::ProjectScan(scan, in.camera, *camera_from_lidar, w, h);
      if (!s.ok()) return s.status().WithContext(scan_path);
      out = std::move(*s);
      source = scan_path;
    }
    if (out.points.empty())
      return Status::Error(source + ": empty LiDAR (no point inside the image" +
                           (calib_name.empty()
                                ? std::string(")")
                                : "; is camera_from_lidar of " + calib_name + " right?)"));
    const size_t total = out.points.size();
    in.lidar_out_of_range[t] = DropOutOfRange(in.camera, range, &out);
    if (in.lidar_out_of_range[t] > range.max_dropped_share * static_cast<double>(total) ||
        out.points.empty()) {
      char msg[160];
      std::snprintf(msg, sizeof(msg),
                    "%d of %zu LiDAR points lie outside the plausible depth range [%g, %g] m",
                    in.lidar_out_of_range[t], total, range.min_depth_m, range.max_depth_m);
      return Status::Error(source + ": " + msg + " (wrong encoding or calibration?)");
    }
  }
  return in;
}

}  // namespace dlf::pipeline

namespace dlf::pipeline {

double FrameResult::MethodTotalSeconds(Method method) const {
  auto get = [&](const std::string& k) {
    auto it = stage_seconds.find(k);
    return it == stage_seconds.end() ? std::numeric_limits<double>::quiet_NaN() : it->second;
  };
  switch (method) {
    case Method::kNetwork:
      return get("network");
    case Method::kConventional:
      return get("conventional");
    case Method::kNetworkRefined:
      return get("network") + get("densify_anchors") + get("network_refined");
    case Method::kConventionalRefined:
      return get("conventional") + get("densify_anchors") + get("conventional_refined");
  }
  return std::numeric_limits<double>::quiet_NaN();
}

}  // namespace dlf::pipeline
