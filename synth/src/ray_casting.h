// Internal: ray casting through a Scene (ray_casting.cc): ray-primitive intersections, the
// per-pixel camera rays (with screen-tile lists), rays from any origin (the raycast LiDAR), and
// BuildScene, which assembles a scene and its tile lists. Frames: "frame f" is camera t (f = 0)
// or camera t+1 (f = 1), x right, y down, z forward, metres; pixel (px, py) integer = centre.
#pragma once

#include <dlf/calib/camera.h>
#include <dlf/core/status.h>
#include <dlf/synth/generator.h>
#include <dlf/synth/lidar_sim.h>

#include "synth_geometry.h"
#include "synth_scene.h"

#include <cstdint>
#include <limits>
#include <vector>

namespace dlf::synth::internal {

/// The ray parameter of "no surface".
constexpr double kInf = std::numeric_limits<double>::infinity();
/// Side (pixels) of the square screen tiles of Scene::tile_start / tile_items: tile (tx, ty)
/// holds the pixel centres x in [-0.5 + tx * kTile, -0.5 + (tx + 1) * kTile), likewise y.
constexpr int kTile = 16;
/// Hit::surface of the two planes; objects are >= 0 (indices into Scene::objects).
constexpr int kGround = -2, kWall = -1;

/// The nearest surface along a camera ray (RayDir: unit z, so its depth is its ray parameter).
struct Hit {
  double z = kInf;  // = ray parameter, since the ray direction has unit z
  int surface = kWall;
};

/// Direction (camera frame, z = 1, not normalised) of the ray through pixel (px, py).
inline V3 RayDir(const calib::CameraIntrinsics& cam, double px, double py) {
  return {(px - cam.cx) / cam.fx, (py - cam.cy) / cam.fy, 1.0};
}

/// Entry distance t > 0 of the ray o + t d into the box |x| <= he.x, |y| <= he.y, |z| <= he.z
/// (its own frame), or kInf when the ray misses it, meets it behind o, or starts inside it.
double IntersectBox(V3 o, V3 d, V3 he);
/// Entry distance t > 0 of the ray o + t d into the sphere of radius r about the origin, or
/// kInf (missed, behind o, or o inside).
double IntersectSphere(V3 o, V3 d, double r);
/// Entry distance t > 0 of the ray o + t d into the capped cylinder x^2 + z^2 <= r^2,
/// |y| <= hh (axis y), or kInf (missed, behind o, or o inside).
double IntersectCylinder(V3 o, V3 d, double r, double hh);
/// Outward unit normal (object frame) of the surface of `ob` at p (object frame, on or near
/// the surface): the face of the box / slab, the side or cap of the cylinder / pole.
V3 LocalNormal(const Object& ob, V3 p);

/// Nearest surface of frame f through pixel (px, py) from the camera centre: depth z (m) and
/// the surface (object index, kGround or kWall); uses the tile lists (built by BuildTiles).
Hit CastRay(const Scene& s, int f, double px, double py);
/// Ray parameter t > 0 of the nearest surface (planes and every object) along origin + t * dir
/// in frame f, origin anywhere, dir of any length; kInf if none. Ignores the tile lists.
double CastRayFrom(const Scene& s, int f, V3 origin, V3 dir);
/// LidarOptions::Pattern::kRaycast for frame f: beams fired from o.sensor_in_camera (camera-f
/// frame), hits within o.max_range_m projected with a z-buffer (nearest per pixel; point =
/// pixel, disparity fx * B / Z, camera-f X, Y, Z), azimuth step coarsened from 0.08 deg (up
/// to 8 times) until at most 1.03 * o.num_points remain; then ApplyLidarNoise with `seed`.
/// Errors: invalid options.
Result<SparseDepth> RaycastLidar(const Scene& s, int f, const LidarOptions& o, uint64_t seed);

/// Object::zmin[f] (nearest depth of its bounding sphere; 0 when it reaches z <= 0.05 m) and
/// Object::rect[f] (inclusive tile rectangle enclosing its projection, every tile when it
/// reaches the camera plane, rect[2] = -1 when outside the image); needs s.tiles_x, tiles_y.
void ComputeRect(const Scene& s, Object& ob, int f);
/// Scene::tile_start[f] / tile_items[f] (CSR, per tile the objects whose rect[f] covers it,
/// sorted by zmin[f]) from the objects' rects.
void BuildTiles(Scene& s, int f);
/// The scene of `seed` and `o` (layout, camera, planes, objects, light patches, tile lists of
/// both frames); appends the ObjectInfo of ids 1..K to `infos` if set.
Scene BuildScene(uint64_t seed, const SceneOptions& o, std::vector<ObjectInfo>* infos);

}  // namespace dlf::synth::internal
