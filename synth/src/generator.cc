#include <dlf/synth/generator.h>

#include "ray_casting.h"
#include "shading.h"
#include "synth_geometry.h"
#include "synth_random.h"
#include "synth_scene.h"

#include <algorithm>
#include <cmath>
#include <thread>
#include <utility>
#include <vector>

namespace dlf::synth {

using internal::BuildScene;
using internal::CastRay;
using internal::Exp2Portable;
using internal::Hit;
using internal::Log2Portable;
using internal::Pcg32;
using internal::Photometric;
using internal::RaycastLidar;
using internal::RayDir;
using internal::Scene;
using internal::Shade;
using internal::ToByte;
using internal::V3;

namespace {

template <typename Fn>
void ParallelRows(int rows, int threads, const Fn& fn) {
  if (threads <= 1 || rows < 2 * threads) {
    fn(0, rows);
    return;
  }
  std::vector<std::thread> pool;
  const int chunk = (rows + threads - 1) / threads;
  for (int t = 0; t < threads; ++t) {
    const int r0 = t * chunk, r1 = std::min(rows, r0 + chunk);
    if (r0 < r1) pool.emplace_back([&fn, r0, r1] { fn(r0, r1); });
  }
  for (auto& th : pool) th.join();
}

Status CheckProbability(const char* name, double p) {
  if (!(p >= 0 && p <= 1))
    return Status::Error(std::string("scene options: ") + name + " must be in [0, 1] (got " +
                         std::to_string(p) + ")");
  return Status::Ok();
}
Status CheckRange(const char* name, double lo, double hi, bool positive) {
  if (!std::isfinite(lo) || !std::isfinite(hi) || lo > hi || (positive ? lo <= 0 : lo < 0))
    return Status::Error(std::string("scene options: ") + name + " needs finite " +
                         (positive ? "0 < " : "0 <= ") + "min <= max (got " + std::to_string(lo) +
                         ", " + std::to_string(hi) + ")");
  return Status::Ok();
}

}  // namespace

const char* ShapeKindName(ShapeKind kind) {
  switch (kind) {
    case ShapeKind::kSphere:
      return "sphere";
    case ShapeKind::kBox:
      return "box";
    case ShapeKind::kCylinder:
      return "cylinder";
    case ShapeKind::kSlab:
      return "slab";
    case ShapeKind::kPole:
      return "pole";
  }
  return "?";
}

Result<SceneProfile> ParseSceneProfile(const std::string& name) {
  if (name == "driving") return SceneProfile::kDriving;
  if (name == "easy") return SceneProfile::kEasy;
  if (name == "hard") return SceneProfile::kHard;
  return Status::Error("unknown scene profile '" + name + "' (expected driving, easy or hard)");
}

const char* SceneProfileName(SceneProfile profile) {
  switch (profile) {
    case SceneProfile::kDriving:
      return "driving";
    case SceneProfile::kEasy:
      return "easy";
    case SceneProfile::kHard:
      return "hard";
  }
  return "?";
}

SceneOptions ProfileScene(SceneProfile profile) {
  SceneOptions o;
  switch (profile) {
    case SceneProfile::kDriving:
      break;
    case SceneProfile::kEasy:
      o.ego_forward_max = 0.5;
      o.ego_yaw_max_deg = 0.4;
      o.ego_pitch_roll_max_deg = 0.15;
      o.driving.motion_scale = 0.35;
      o.max_light_patches = 1;
      o.specular_probability = 0.1;
      break;
    case SceneProfile::kHard:  // the generator's scenes before the driving profile existed
      o.layout = SceneLayout::kFlyingObjects;
      o.ego_forward_skewed = false;
      o.ego_lateral_max = 0.15;
      o.ego_yaw_max_deg = 2.0;
      o.ego_pitch_roll_max_deg = 0.5;
      o.max_light_patches = 4;
      break;
  }
  return o;
}

Status DrivingOptions::Validate() const {
  auto count = [](const char* name, int lo, int hi, int max) -> Status {
    if (lo < 0 || hi < lo || hi > max)
      return Status::Error(std::string("driving options: need 0 <= ") + name + "_min <= " + name +
                           "_max <= " + std::to_string(max) + " (got " + std::to_string(lo) + ", " +
                           std::to_string(hi) + ")");
    return Status::Ok();
  };
  DLF_RETURN_IF_ERROR(count("lanes", lanes_min, lanes_max, 6));
  if (lanes_min < 1) return Status::Error("driving options: lanes_min must be >= 1");
  DLF_RETURN_IF_ERROR(count("moving_cars", moving_cars_min, moving_cars_max, 60));
  DLF_RETURN_IF_ERROR(count("parked_cars", parked_cars_min, parked_cars_max, 60));
  DLF_RETURN_IF_ERROR(count("pedestrians", pedestrians_min, pedestrians_max, 60));
  DLF_RETURN_IF_ERROR(count("cyclists", cyclists_min, cyclists_max, 60));
  if (!(lane_width >= 2 && lane_width <= 6))
    return Status::Error("driving options: lane_width must be in [2, 6] m");
  if (!(car_speed_min >= 0 && car_speed_max >= car_speed_min && car_speed_max <= 5))
    return Status::Error("driving options: need 0 <= car_speed_min <= car_speed_max <= 5 m/frame");
  if (!(oncoming_probability >= 0 && oncoming_probability <= 1))
    return Status::Error("driving options: oncoming_probability must be in [0, 1]");
  if (!(car_yaw_rate_max_deg >= 0 && car_yaw_rate_max_deg <= 20))
    return Status::Error("driving options: car_yaw_rate_max_deg must be in [0, 20]");
  if (!(motion_scale > 0 && motion_scale <= 1))
    return Status::Error("driving options: motion_scale must be in (0, 1]");
  return Status::Ok();
}

Status SceneOptions::Validate() const {
  if (layout == SceneLayout::kDriving) {
    DLF_RETURN_IF_ERROR(driving.Validate());
    if (background_distance_min < 40)
      return Status::Error(
          "scene options: the driving layout needs background_distance_min >= 40 m (got " +
          std::to_string(background_distance_min) + ")");
  }
  if (width < 16 || height < 16 || width > 8192 || height > 8192)
    return Status::Error("scene options: width and height must be in [16, 8192] (got " +
                         std::to_string(width) + " x " + std::to_string(height) + ")");
  if (!kitti_intrinsics) DLF_RETURN_IF_ERROR(camera.Validate().WithContext("scene options"));
  if (!std::isfinite(camera_height) || camera_height <= 0)
    return Status::Error("scene options: camera_height must be finite and > 0");
  DLF_RETURN_IF_ERROR(
      CheckRange("background_distance", background_distance_min, background_distance_max, true));
  DLF_RETURN_IF_ERROR(CheckRange("ego_forward", ego_forward_min, ego_forward_max, false));
  DLF_RETURN_IF_ERROR(CheckRange("object_depth", object_depth_min, object_depth_max, true));
  if (layout == SceneLayout::kFlyingObjects && object_depth_max >= background_distance_min)
    return Status::Error("scene options: object_depth_max must be below background_distance_min");
  for (double v : {ego_lateral_max, ego_vertical_max, ego_yaw_max_deg, ego_pitch_roll_max_deg,
                   object_translation_max, object_rotation_max_deg, large_translation_max})
    if (!std::isfinite(v) || v < 0)
      return Status::Error("scene options: motion bounds must be finite and >= 0 (got " +
                           std::to_string(v) + ")");
  if (ego_yaw_max_deg > 45 || ego_pitch_roll_max_deg > 45 || object_rotation_max_deg > 90)
    return Status::Error(
        "scene options: rotation bounds too large (ego <= 45 deg, objects <= 90 deg)");
  if (ego_forward_max >= background_distance_min * 0.5)
    return Status::Error(
        "scene options: ego_forward_max must be below half the background distance");
  if (min_objects < 0 || max_objects < min_objects || max_objects > 255)
    return Status::Error("scene options: need 0 <= min_objects <= max_objects <= 255 (got " +
                         std::to_string(min_objects) + ", " + std::to_string(max_objects) + ")");
  if (min_light_patches < 0 || max_light_patches < min_light_patches || max_light_patches > 64)
    return Status::Error("scene options: need 0 <= min_light_patches <= max_light_patches <= 64");
  DLF_RETURN_IF_ERROR(CheckProbability("large_motion_probability", large_motion_probability));
  DLF_RETURN_IF_ERROR(CheckProbability("static_object_probability", static_object_probability));
  DLF_RETURN_IF_ERROR(CheckProbability("low_texture_probability", low_texture_probability));
  DLF_RETURN_IF_ERROR(
      CheckProbability("repeated_pattern_probability", repeated_pattern_probability));
  DLF_RETURN_IF_ERROR(CheckProbability("thin_structure_probability", thin_structure_probability));
  DLF_RETURN_IF_ERROR(CheckProbability("specular_probability", specular_probability));
  if (low_texture_probability + repeated_pattern_probability > 1)
    return Status::Error(
        "scene options: low_texture_probability + repeated_pattern_probability must be <= 1");
  return Status::Ok();
}

Status PhotometricOptions::Validate() const {
  if (!(change_probability >= 0 && change_probability <= 1))
    return Status::Error("photometric options: change_probability must be in [0, 1]");
  if (!(gain_max >= 0 && gain_max < 1))
    return Status::Error("photometric options: gain_max must be in [0, 1)");
  if (!(gamma_max >= 0 && gamma_max < 1))
    return Status::Error("photometric options: gamma_max must be in [0, 1)");
  if (!(bias_max >= 0 && bias_max <= 255))
    return Status::Error("photometric options: bias_max must be in [0, 255]");
  if (!(noise_sigma >= 0 && noise_sigma <= 64))
    return Status::Error("photometric options: noise_sigma must be in [0, 64]");
  return Status::Ok();
}

Status GeneratorOptions::Validate() const {
  DLF_RETURN_IF_ERROR(scene.Validate());
  DLF_RETURN_IF_ERROR(photometric.Validate());
  DLF_RETURN_IF_ERROR(lidar.Validate());
  if (num_threads < 0 || num_threads > 256)
    return Status::Error("generator options: num_threads must be in [0, 256]");
  return Status::Ok();
}

calib::CameraIntrinsics SceneCamera(const SceneOptions& scene) {
  if (!scene.kitti_intrinsics) return scene.camera;
  calib::CameraIntrinsics c;
  const double sx = scene.width / 1242.0;
  c.fx = c.fy = 721.5377 * sx;
  c.cx = 609.5593 * sx;
  c.cy = 172.854 * (scene.height / 375.0);
  return c;
}

Eigen::Matrix4d DefaultCameraFromVelodyne() {
  // camera x = -velodyne y, camera y = -velodyne z, camera z = velodyne x; the LiDAR sits
  // 0.08 m above (camera -y) and 0.27 m behind (camera -z) the camera.
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.block<3, 3>(0, 0) << 0, -1, 0, 0, 0, -1, 1, 0, 0;
  m.block<3, 1>(0, 3) << 0, -0.08, -0.27;
  return m;
}

Eigen::Matrix4d SyntheticFrame::MotionOf(int id) const {
  if (id == 0) return camera_t1_from_camera_t;
  DLF_CHECK(id >= 1 && id <= static_cast<int>(objects.size()));
  const ObjectInfo& o = objects[id - 1];
  Eigen::Matrix4d inv = Eigen::Matrix4d::Identity();
  inv.block<3, 3>(0, 0) = o.camera_t_from_object.block<3, 3>(0, 0).transpose();
  inv.block<3, 1>(0, 3) = -inv.block<3, 3>(0, 0) * o.camera_t_from_object.block<3, 1>(0, 3);
  return o.camera_t1_from_object * inv;
}

SceneFlow SyntheticFrame::Noc() const {
  SceneFlow n = gt.Clone();
  const cv::Mat mask = occluded != 0;
  for (cv::Mat* m : {&n.u, &n.v, &n.d0, &n.d1}) m->setTo(cv::Scalar(kInvalid), mask);
  return n;
}

namespace {

// The photometric parameters of both frames, from their own random stream (so that scene
// content does not depend on them): sensor noise in both, and with change_probability a gain,
// bias and gamma change in frame t+1.
std::pair<Photometric, Photometric> DrawPhotometric(uint64_t seed, const PhotometricOptions& po) {
  Photometric ph0, ph1;
  Pcg32 rng(internal::Mix64(seed ^ 0x70686f746fULL), 0x3c6ef372ULL);
  ph0.noise = ph1.noise = static_cast<float>(po.noise_sigma);
  ph0.noise_seed = ph1.noise_seed = rng.Next();
  if (rng.Bernoulli(po.change_probability)) {
    ph1.gain = static_cast<float>(rng.Uniform(1 - po.gain_max, 1 + po.gain_max));
    ph1.bias = static_cast<float>(rng.Uniform(-po.bias_max, po.bias_max) / 255.0);
    const double gamma = rng.Uniform(1 - po.gamma_max, 1 + po.gamma_max);
    ph1.use_gamma = gamma != 1.0;
    for (int i = 0; i <= 1024; ++i)
      ph1.gamma_lut[i] =
          i == 0 ? 0.0f : static_cast<float>(Exp2Portable(gamma * Log2Portable(i / 1024.0)));
  }
  return {ph0, ph1};
}

// Frame t: image, ground truth (flow, d0, d1, object map) and occlusion of every pixel.
void RenderFrameT(const Scene& s, const Photometric& ph0, int threads, SyntheticFrame* out) {
  const int w = out->image0.cols, h = out->image0.rows;
  const double fb = s.cam.fx * s.cam.baseline;
  ParallelRows(h, threads, [&](int r0, int r1) {
    for (int r = r0; r < r1; ++r) {
      uint8_t* img = out->image0.ptr<uint8_t>(r);
      float* pu = out->gt.u.ptr<float>(r);
      float* pv = out->gt.v.ptr<float>(r);
      float* pd0 = out->gt.d0.ptr<float>(r);
      float* pd1 = out->gt.d1.ptr<float>(r);
      uint8_t* occ = out->occluded.ptr<uint8_t>(r);
      uint8_t* obj = out->obj_map.ptr<uint8_t>(r);
      for (int c = 0; c < w; ++c) {
        const V3 dir = RayDir(s.cam, c, r);
        const Hit hit = CastRay(s, 0, c, r);
        float rgb[3];
        V3 local;
        Shade(s, 0, hit, dir, rgb, &local);
        for (int k = 0; k < 3; ++k) img[3 * c + k] = ToByte(rgb[k], ph0, c, r, k, 0);
        // Position at t+1 in camera t+1.
        V3 p1;
        if (hit.surface >= 0) {
          p1 = s.objects[hit.surface].frame_from_object[1] * local;
          obj[c] = static_cast<uint8_t>(s.objects[hit.surface].id);
        } else {
          p1 = s.c1_from_c0 * (hit.z * dir);
        }
        pd0[c] = static_cast<float>(fb / hit.z);
        if (!(p1.z > 0.1)) {
          occ[c] = 1;
          continue;
        }
        const double x1 = s.cam.fx * p1.x / p1.z + s.cam.cx, y1 = s.cam.fy * p1.y / p1.z + s.cam.cy;
        pu[c] = static_cast<float>(x1 - c);
        pv[c] = static_cast<float>(y1 - r);
        pd1[c] = static_cast<float>(fb / p1.z);
        const long rx = std::lround(x1), ry = std::lround(y1);
        if (rx < 0 || rx >= w || ry < 0 || ry >= h) {
          occ[c] = 1;
          continue;
        }
        const Hit q = CastRay(s, 1, x1, y1);
        occ[c] = q.z < p1.z * (1.0 - 1e-6) ? 1 : 0;
      }
    }
  });
}

// Frame t+1: image and dense disparity in its own view.
void RenderFrameT1(const Scene& s, const Photometric& ph1, int threads, SyntheticFrame* out) {
  const int w = out->image1.cols, h = out->image1.rows;
  const double fb = s.cam.fx * s.cam.baseline;
  ParallelRows(h, threads, [&](int r0, int r1) {
    for (int r = r0; r < r1; ++r) {
      uint8_t* img = out->image1.ptr<uint8_t>(r);
      float* pd = out->disparity1.ptr<float>(r);
      for (int c = 0; c < w; ++c) {
        const V3 dir = RayDir(s.cam, c, r);
        const Hit hit = CastRay(s, 1, c, r);
        float rgb[3];
        Shade(s, 1, hit, dir, rgb);
        for (int k = 0; k < 3; ++k) img[3 * c + k] = ToByte(rgb[k], ph1, c, r, k, 1);
        pd[c] = static_cast<float>(fb / hit.z);
      }
    }
  });
}

}  // namespace

Result<SyntheticFrame> GenerateFrame(uint64_t seed, const GeneratorOptions& options) {
  DLF_RETURN_IF_ERROR(options.Validate());
  const SceneOptions& so = options.scene;
  SyntheticFrame out;
  out.seed = seed;
  const Scene s = BuildScene(seed, so, &out.objects);
  out.camera = s.cam;
  out.camera_t1_from_camera_t = s.c1_from_c0.ToEigen();
  out.camera_from_velodyne = DefaultCameraFromVelodyne();
  const auto [ph0, ph1] = DrawPhotometric(seed, options.photometric);

  const int w = so.width, h = so.height;
  out.image0 = cv::Mat(h, w, CV_8UC3);
  out.image1 = cv::Mat(h, w, CV_8UC3);
  out.gt = SceneFlow::Create(h, w);
  out.occluded = cv::Mat(h, w, CV_8UC1, cv::Scalar(0));
  out.obj_map = cv::Mat(h, w, CV_8UC1, cv::Scalar(0));
  out.disparity1 = cv::Mat(h, w, CV_32FC1, cv::Scalar(kInvalid));
  const int threads = options.num_threads == 0 ? std::max(1u, std::thread::hardware_concurrency())
                                               : options.num_threads;
  RenderFrameT(s, ph0, threads, &out);
  RenderFrameT1(s, ph1, threads, &out);

  const bool raycast = options.lidar.pattern == LidarOptions::Pattern::kRaycast;
  DLF_ASSIGN_OR_RETURN(
      out.lidar0,
      raycast ? RaycastLidar(s, 0, options.lidar, internal::Mix64(seed) ^ 0x11ULL)
              : SimulateLidar(out.gt.d0, s.cam, options.lidar, internal::Mix64(seed) ^ 0x11ULL));
  DLF_ASSIGN_OR_RETURN(out.lidar1,
                       raycast ? RaycastLidar(s, 1, options.lidar, internal::Mix64(seed) ^ 0x22ULL)
                               : SimulateLidar(out.disparity1, s.cam, options.lidar,
                                               internal::Mix64(seed) ^ 0x22ULL));
  return out;
}

}  // namespace dlf::synth
