// Synthetic scene generator with exact scene-flow ground truth, seen by a KITTI-like camera
// that moves between t and t+1. Two scene layouts (SceneLayout), three named profiles
// (SceneProfile, ProfileScene()):
//
// kDriving layout (profiles "driving", the default, and "easy"). A road scene as a car's
// camera sees it: the ground plane Y = +camera_height carries a road (asphalt, dashed lane
// lines, solid edge lines) between pavements; buildings, hedges, fences (boxes), trees (trunk
// + crown) and poles stand beside the road; a far background wall closes the view. Cars and
// vans (car-proportioned boxes) drive in the lanes, along the road, in both directions at
// plausible speeds; parked cars stand at the road edges; pedestrians walk on the pavements and
// cyclists ride at the road edge. The static scenery belongs to the background (object id 0,
// as KITTI's obj_map labels only the traffic); cars, vans, pedestrians and cyclists get ids.
// The "easy" profile is the same world with every motion (ego and objects) scaled down, for a
// curriculum. DrivingOptions holds the counts and speeds.
//
// kFlyingObjects layout (profile "hard", the stress test): FlyingThings3D-style scenes. The
// ground plane and the wall as above, and 5 to 30 objects (ids 1..K): spheres, boxes
// (axis-aligned in their own frame), capped cylinders, thin slabs ("planes") and thin poles,
// each with its own large rigid motion between t and t+1 (up to 0.8 m per axis, 3 m for
// "large" motions, 12 degrees) and a procedural texture defined on object-local 3D coordinates
// (so it moves with the object): value noise at several scales, stripes, checkers, gradients,
// colour patches, or an almost flat colour (low texture).
//
// In both layouts there is no sky: every pixel sees a surface with a finite disparity
// (fx * B / Z, about 4 px at 100 m), so the ground truth is dense. (KITTI leaves the sky
// without ground truth; here the wall stands in for it.) The camera moves between t and t+1
// (mostly forward, like a car). Everything is ray cast analytically, one ray per pixel centre,
// at t (image I0) and at t+1 (image I1).
//
// Ground truth on frame t's grid, for every pixel (x, y) (integer = pixel centre):
//   P0 = the visible surface point (camera-t frame), Z0 its depth, d0 = fx * B / Z0;
//   P1 = camera_t1_from_object * object_from_camera_t * P0 (object motion composed with the
//        ego-motion), d1 = fx * B / Z1, (x + u, y + v) = projection of P1 in camera t+1.
//   occluded = P1 is hidden at t+1 (a ray cast at t+1 through (x + u, y + v) meets a surface
//        nearer than Z1 * (1 - 1e-6)), or (x + u, y + v) lies outside the image, i.e.
//        round(x + u) not in [0, W-1] or round(y + v) not in [0, H-1], or Z1 <= 0.1 m.
//   When Z1 <= 0.1 m (the point passes behind the camera) u, v, d1 are NaN; d0 stays valid.
//   "occ" ground truth (KITTI semantic) = every pixel with a finite value, occluded included;
//   "noc" = the same with occluded pixels set to NaN (Noc() below).
//
// Hard cases on purpose (probabilities in SceneOptions): low-texture objects, repeated patterns
// (stripes, checkers), shadow-like dark patches and highlight-like bright patches that move
// differently from the surfaces (so they break brightness constancy), specular highlights that
// change with the viewpoint, thin poles and slabs, and (kFlyingObjects) large motions.
//
// LiDAR (lidar_sim.h): points sampled from the dense disparity of frame t (on frame t's grid)
// and of frame t+1 (on frame t+1's own grid), with 3D coordinates in that frame's camera; or,
// with the kRaycast pattern, the sensor's beams ray-cast through the scene of that frame from
// the sensor's own position (see-through points included).
//
// Determinism. GenerateFrame(seed, options) is a pure function: the same seed and options give
// the same pixels, planes and points, bit for bit, on every run, for any num_threads, and across
// machines. Guarantee and its basis: all randomness comes from our own PCG32 generator and
// integer hashes (no std:: distributions, no std::random_device); every floating-point value
// that reaches an output is computed with IEEE-754 +, -, *, /, sqrt, floor and comparisons only
// (no libm transcendental functions: rotations come from quaternions, gamma from our own
// polynomial exp2/log2), and dlf_synth is compiled with -ffp-contract=off so no fused
// multiply-add changes a rounding. PNG files written from these pixels are byte-identical when
// the same libpng/zlib versions encode them (the pixel data always are). The LiDAR points
// follow lidar_sim.h: bit-identical everywhere for uniform sampling without noise; the scan
// pattern, the raycast pattern (sin, cos, atan2) and the noise use libm and match for the same
// C library.
#pragma once

#include <dlf/calib/camera.h>
#include <dlf/core/status.h>
#include <dlf/core/types.h>
#include <dlf/synth/lidar_sim.h>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace dlf::synth {

enum class SceneLayout { kDriving, kFlyingObjects };
/// Named option sets: "driving" (the default of every split), "easy" (the driving world with
/// small motions, for a curriculum), "hard" (flying objects with large motions, a stress test).
enum class SceneProfile { kDriving, kEasy, kHard };
/// Parses "driving", "easy" or "hard"; the error names the value.
Result<SceneProfile> ParseSceneProfile(const std::string& name);
const char* SceneProfileName(SceneProfile profile);

/// Traffic and scenery of the kDriving layout. Speeds are metres per frame (KITTI: 10 Hz, so
/// 1 m/frame = 36 km/h); counts are [min, max] drawn uniformly per frame.
struct DrivingOptions {
  int lanes_min = 2, lanes_max = 4;  ///< lanes of the road, [1, 6]. Default [2, 4].
  double lane_width = 3.5;           ///< metres, [2, 6]. Default 3.5.
  /// Moving cars and vans in the lanes, 4 ... 60 m ahead (oncoming: from 15 m). Default [1, 7].
  int moving_cars_min = 1, moving_cars_max = 7;
  /// Speed of the moving cars along the road, metres/frame (same and opposite direction as
  /// the camera). Default [0.3, 1.2] (11 ... 43 km/h).
  double car_speed_min = 0.3, car_speed_max = 1.2;
  double oncoming_probability =
      0.4;  ///< [0, 1]: a moving car drives towards the camera. Default 0.4.
  double car_yaw_rate_max_deg = 1.0;  ///< a moving car's yaw change per frame, degrees. Default 1.
  int parked_cars_min = 0, parked_cars_max = 8;  ///< at the road edges, from 5 m. Default [0, 8].
  int pedestrians_min = 0,
      pedestrians_max = 4;  ///< on the pavements, 0.03 ... 0.2 m/frame. Default [0, 4].
  int cyclists_min = 0,
      cyclists_max = 2;  ///< at the road edge, 0.3 ... 0.8 m/frame. Default [0, 2].
  /// Scales every object speed (not the ego-motion), (0, 1]. Default 1; the "easy" profile 0.35.
  double motion_scale = 1.0;

  Status Validate() const;
};

/// What is in the scene and how it moves. Ranges are [min, max], sampled uniformly per frame.
/// The defaults are the "driving" profile (ProfileScene(SceneProfile::kDriving)).
struct SceneOptions {
  SceneLayout layout = SceneLayout::kDriving;  ///< default kDriving
  DrivingOptions driving;                      ///< kDriving only

  int width = 1242;  ///< image width in pixels (>= 16). Default: KITTI's 1242.
  int height = 375;  ///< image height in pixels (>= 16). Default: KITTI's 375.

  /// When true (default) the intrinsics are KITTI's scaled to the resolution:
  /// fx = fy = 721.5377 * width / 1242, cx = 609.5593 * width / 1242, cy = 172.854 * height / 375,
  /// baseline = calib::CameraIntrinsics{}.baseline (the project-wide virtual baseline).
  /// When false, `camera` is used as given.
  bool kitti_intrinsics = true;
  calib::CameraIntrinsics camera;  ///< used only when kitti_intrinsics is false

  double camera_height = 1.65;  ///< metres above the ground plane (> 0). Default KITTI's 1.65.
  /// Distance of the background wall from the camera at t, metres (0 < min <= max). Default [60,
  /// 100].
  double background_distance_min = 60.0, background_distance_max = 100.0;

  /// Ego-motion of the camera from t to t+1 (metres, degrees). Forward is +Z of camera t.
  /// Defaults: forward [0.0, 1.5] m, lateral |x| <= 0.05 m, vertical |y| <= 0.03 m,
  /// yaw |.| <= 1 deg, pitch and roll |.| <= 0.3 deg ("hard": lateral 0.15 m, yaw 2 deg,
  /// pitch and roll 0.5 deg). Rotations are drawn as small-angle quaternions; the angle bound
  /// is approximate (exact for small angles).
  double ego_forward_min = 0.0, ego_forward_max = 1.5;
  /// When true (default) the forward motion is min + (max - min) * b^1.5 with b the mean of
  /// four uniform draws on [0, 1]: median at 35 % of the range, 1 % above 75 %, as in recorded
  /// drives where the top speed is rare (KITTI 2015's median flow is 12.6 px); false ("hard"):
  /// uniform on [min, max].
  bool ego_forward_skewed = true;
  double ego_lateral_max = 0.05, ego_vertical_max = 0.03;
  double ego_yaw_max_deg = 1.0, ego_pitch_roll_max_deg = 0.3;

  // kFlyingObjects only: the objects and their motions.
  int min_objects = 5;   ///< >= 0. Default 5.
  int max_objects = 30;  ///< >= min_objects, <= 255 (object ids are 8-bit). Default 30.
  /// Depth range (metres) of object centres at t. Default [4, 45].
  double object_depth_min = 4.0, object_depth_max = 45.0;
  /// Object motion between t and t+1: translation per axis |.| <= object_translation_max (m),
  /// rotation angle up to object_rotation_max_deg. Default 0.8 m and 12 deg.
  double object_translation_max = 0.8;
  double object_rotation_max_deg = 12.0;
  /// Probability that an object makes a large motion (translation per axis up to
  /// large_translation_max). Default 0.15 and 3.0 m.
  double large_motion_probability = 0.15;
  double large_translation_max = 3.0;
  /// Probability that an object does not move at all (only the camera moves). Default 0.15.
  double static_object_probability = 0.15;

  // Hard cases (probabilities in [0, 1]), both layouts.
  double low_texture_probability = 0.12;      ///< per object: almost flat colour. Default 0.12.
  double repeated_pattern_probability = 0.2;  ///< per object: stripes or checkers. Default 0.2.
  double thin_structure_probability =
      0.15;  ///< kFlyingObjects: per object, pole or thin slab. Default 0.15.
  /// Number of shadow-like (dark) and highlight-like (bright) patches: soft ellipsoidal
  /// regions of world space that scale the brightness of any surface inside them and move
  /// between t and t+1 independently of the surfaces. Default [0, 3] ("hard": [0, 4]).
  int min_light_patches = 0, max_light_patches = 3;
  /// Per-object probability of a glossy material (specular highlight, view dependent).
  /// Default 0.3.
  double specular_probability = 0.3;

  Status Validate() const;
};

/// Optional photometric change between I0 and I1 and sensor noise.
struct PhotometricOptions {
  /// Probability that I1 gets a global brightness / gamma change. Default 0.3.
  double change_probability = 0.3;
  double gain_max = 0.15;   ///< I1 gain in [1 - gain_max, 1 + gain_max], [0, 1). Default 0.15.
  double bias_max = 10.0;   ///< I1 offset in [-bias_max, bias_max] grey levels, >= 0. Default 10.
  double gamma_max = 0.15;  ///< I1 gamma in [1 - gamma_max, 1 + gamma_max], [0, 1). Default 0.15.
  /// Standard deviation (grey levels, >= 0) of the additive sensor noise added to both images
  /// (independently per pixel and channel, approximately Gaussian). Default 1.0; 0 = none.
  double noise_sigma = 1.0;

  Status Validate() const;
};

struct GeneratorOptions {
  SceneOptions scene;
  PhotometricOptions photometric;
  LidarOptions lidar;  ///< applied to both frames (lidar_sim.h)
  /// Worker threads for rendering (>= 0; 0 = std::thread::hardware_concurrency()). Default 1.
  /// The output does not depend on it.
  int num_threads = 1;

  Status Validate() const;
};

enum class ShapeKind { kSphere, kBox, kCylinder, kSlab, kPole };
const char* ShapeKindName(ShapeKind kind);

/// One object with an id (kDriving: a car, van, pedestrian or cyclist; the static scenery is
/// background and not listed). Points given in the object's own frame (metres).
struct ObjectInfo {
  int id = 0;  ///< 1..255, its value in obj_map
  ShapeKind kind = ShapeKind::kSphere;
  /// Shape size in the object frame (metres): sphere (r, r, r); box half-extents; cylinder
  /// and pole (radius, half-height along object y, radius); slab half-extents (thin along z).
  Eigen::Vector3d half_extents = Eigen::Vector3d::Zero();
  Eigen::Matrix4d camera_t_from_object = Eigen::Matrix4d::Identity();
  Eigen::Matrix4d camera_t1_from_object = Eigen::Matrix4d::Identity();
  std::string texture;  ///< texture kind, for information ("noise", "stripes", ...)
  std::string
      category;  ///< "object" (kFlyingObjects); "car", "van", "parked_car", "pedestrian", "cyclist"
};

/// One generated frame pair with its ground truth. All planes are height x width.
struct SyntheticFrame {
  uint64_t seed = 0;
  calib::CameraIntrinsics camera;  ///< same at t and t+1
  cv::Mat image0, image1;          ///< CV_8UC3, R, G, B
  /// Ground truth on frame t's grid, "occ" semantic (occluded pixels included); CV_32FC1, NaN
  /// = invalid (only where the point passes behind the camera at t+1; d0 is always valid).
  SceneFlow gt;
  /// CV_8UC1 on frame t's grid: 1 = occluded or out of the image at t+1, 0 = visible.
  cv::Mat occluded;
  cv::Mat obj_map;     ///< CV_8UC1, 0 = background (ground, wall, scenery), else object id
  cv::Mat disparity1;  ///< CV_32FC1 dense disparity of frame t+1 in its own view
  SparseDepth lidar0;  ///< LiDAR at t, on frame t's grid, 3D in camera t
  SparseDepth lidar1;  ///< LiDAR at t+1, on frame t+1's grid, 3D in camera t+1
  /// Rigid ego-motion: maps a static point's camera-t coordinates to camera-t+1 coordinates.
  Eigen::Matrix4d camera_t1_from_camera_t = Eigen::Matrix4d::Identity();
  /// KITTI-like virtual LiDAR mount (velodyne x forward, y left, z up, 0.08 m above and
  /// 0.27 m behind the camera), same at t and t+1.
  Eigen::Matrix4d camera_from_velodyne = Eigen::Matrix4d::Identity();
  std::vector<ObjectInfo> objects;  ///< objects[i].id == i + 1

  /// Motion of the surface with object id `id` (0 = static background): camera_t1_from_camera_t
  /// for 0, camera_t1_from_object * object_from_camera_t otherwise. `id` must exist.
  Eigen::Matrix4d MotionOf(int id) const;
  /// "noc" ground truth: gt with the occluded pixels set to NaN in all four planes.
  SceneFlow Noc() const;
};

/// Generates one frame pair. Errors: invalid options.
Result<SyntheticFrame> GenerateFrame(uint64_t seed, const GeneratorOptions& options = {});

/// The scene options of a named profile (see SceneProfile; "driving" equals SceneOptions{}).
SceneOptions ProfileScene(SceneProfile profile);

/// The intrinsics GenerateFrame uses for `scene` (see SceneOptions::kitti_intrinsics).
calib::CameraIntrinsics SceneCamera(const SceneOptions& scene);

/// KITTI-like camera_from_velodyne used by the generator (see SyntheticFrame).
Eigen::Matrix4d DefaultCameraFromVelodyne();

}  // namespace dlf::synth
