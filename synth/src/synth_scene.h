// Internal: the generator's scene description (surfaces, materials, objects, light) shared by
// the scene builders (scene.cc: common parts and flying objects; driving_scene.cc: road
// scenes), the ray caster (ray_casting.cc), the textures (texture.cc) and the shader
// (shading.cc).
#pragma once

#include <dlf/calib/camera.h>
#include <dlf/synth/generator.h>

#include "synth_geometry.h"
#include "synth_random.h"

#include <cstdint>
#include <vector>

namespace dlf::synth::internal {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDegToRad = kPi / 180.0;

enum class TexKind { kNoise, kStripes, kCheckers, kGradient, kPatches, kFlat, kRoad, kFacade };
const char* TexName(TexKind k);

/// Lane geometry painted by TexKind::kRoad on the ground plane (world x across the road, z
/// along it, metres): lanes between road_left and road_right, pavements outside.
struct RoadMarkings {
  double road_left = -5.25, road_right = 5.25;        // outer edges of the outermost lanes
  double asphalt_left = -5.25, asphalt_right = 5.25;  // with the parking strips, if any
  double lane_width = 3.5;
  int lanes = 3;
  int oncoming_lanes = 1;  // the lanes from road_left; a solid line separates the directions
};

struct Material {
  TexKind kind = TexKind::kNoise;
  float c0[3] = {0.5f, 0.5f, 0.5f}, c1[3] = {0.5f, 0.5f, 0.5f};
  double freq = 1.0;    // cycles per metre of the main pattern
  V3 dir{1, 0, 0};      // stripe / gradient direction (unit), local frame
  double extent = 1.0;  // gradient half-length (m)
  uint32_t seed = 0;
  float detail = 0.15f;    // amplitude of the fine noise layer
  float specular = 0.0f;   // strength of the specular highlight (0 = matte)
  int shininess_log2 = 4;  // exponent 2^k of the highlight
  RoadMarkings road;       // kRoad only
  V3 window{1.2, 1.5, 0};  // kFacade: window grid period (x, y, m) in the object frame
};

struct Object {
  int id = 0;  // value in obj_map: 0 = static scenery (background), else 1..255
  ShapeKind kind = ShapeKind::kSphere;
  V3 he;                       // half extents (see ObjectInfo)
  double bound = 1;            // bounding-sphere radius
  Rigid frame_from_object[2];  // camera_t / camera_t1 from object
  Rigid object_from_frame[2];
  M3 world_R[2];            // rotation world (= camera t) from object at t / t+1
  double zmin[2] = {0, 0};  // nearest possible depth in each frame
  int rect[2][4] = {{0, 0, 0, 0}, {0, 0, 0, 0}};  // tile rect x0, y0, x1, y1 (inclusive)
  Material mat;
};

struct Plane {  // points P with Dot(n, P) == c
  V3 n;
  double c = 0;
};

struct LightPatch {
  V3 centre[2];  // world frame at t and t+1
  V3 inv_radii;
  float factor = 1;
};

struct Scene {
  calib::CameraIntrinsics cam;
  int w = 0, h = 0;
  Rigid c1_from_c0, c0_from_c1;
  Plane ground[2], wall[2];
  Material ground_mat, wall_mat;
  std::vector<Object> objects;  // sorted by nothing; tile lists are sorted by zmin
  std::vector<LightPatch> patches;
  V3 light;  // unit vector towards the light, world frame
  float ambient = 0.4f;
  // Per frame: CSR tile lists of object indices, sorted by zmin.
  int tiles_x = 0, tiles_y = 0;
  std::vector<int> tile_start[2], tile_items[2];
};

/// Rotation by up to about max_rad_* about x, y, z (small-angle quaternion).
M3 SmallRotation(Pcg32& rng, double max_rad_x, double max_rad_y, double max_rad_z);
/// Rotation by exactly `rad` about the camera's y axis (down): a yaw.
M3 YawRotation(double rad);
void RandomColour(Pcg32& rng, float out[3]);
/// A random object material (texture kind from the hard-case probabilities of `o`).
Material RandomMaterial(Pcg32& rng, const SceneOptions& o, double size);
/// Bounding-sphere radius of a shape with half extents `he`.
double BoundingRadius(ShapeKind kind, V3 he);

/// Appends an object: pose camera_t_from_object at t, `motion` (world -> world, the camera-t
/// frame) from t to t+1, so camera_t1_from_object = c1_from_c0 * motion * c0_from_obj. With
/// id > 0 and `infos` set, also appends its ObjectInfo (infos->size() must be id - 1).
void AddObject(Scene& s, ShapeKind kind, V3 he, const Rigid& c0_from_obj, const Rigid& motion,
               const Material& mat, int id, const char* category, std::vector<ObjectInfo>* infos);

/// Ego-motion, ground plane, wall and light of `o` (the common part of both layouts), drawn
/// from `rng` in a fixed order.
void BuildCameraAndPlanes(Pcg32& rng, const SceneOptions& o, Scene& s);
/// The objects of the kFlyingObjects layout, ids 1..K.
void BuildFlyingObjects(Pcg32& rng, const SceneOptions& o, Scene& s,
                        std::vector<ObjectInfo>* infos);
/// Shadow / highlight patches of `o` from `rng`.
void AddLightPatches(Pcg32& rng, const SceneOptions& o, Scene& s);
/// Road, scenery and traffic of the kDriving layout (driving_scene.cc).
void BuildDrivingContent(Pcg32& rng, const SceneOptions& o, Scene& s,
                         std::vector<ObjectInfo>* infos);

}  // namespace dlf::synth::internal
