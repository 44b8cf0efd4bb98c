// Ray casting through the generator's scenes, and their assembly (ray_casting.h).
#include "ray_casting.h"

#include "synth_random.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace dlf::synth::internal {

namespace {

// Entry distance of the ray o + t d (object coordinates) into the object, or +inf.
double IntersectLocal(const Object& ob, V3 o, V3 d) {
  switch (ob.kind) {
    case ShapeKind::kSphere:
      return IntersectSphere(o, d, ob.he.x);
    case ShapeKind::kBox:
    case ShapeKind::kSlab:
      return IntersectBox(o, d, ob.he);
    case ShapeKind::kCylinder:
    case ShapeKind::kPole:
      return IntersectCylinder(o, d, ob.he.x, ob.he.y);
  }
  return kInf;
}

// A ray from the camera centre of frame f: the centre in object coordinates is of.t, the
// direction of.R * dir (same parameter t).
double IntersectObject(const Object& ob, int f, V3 dir) {
  const Rigid& of = ob.object_from_frame[f];
  return IntersectLocal(ob, of.t, of.R * dir);
}

}  // namespace

// Ray-primitive entry distance along the ray o + t d (t > 0), or +inf.
double IntersectBox(V3 o, V3 d, V3 he) {
  double tn = -kInf, tf = kInf;
  const double oo[3] = {o.x, o.y, o.z}, dd[3] = {d.x, d.y, d.z}, hh[3] = {he.x, he.y, he.z};
  for (int i = 0; i < 3; ++i) {
    if (dd[i] == 0.0) {
      if (oo[i] < -hh[i] || oo[i] > hh[i]) return kInf;
      continue;
    }
    const double inv = 1.0 / dd[i];
    double t0 = (-hh[i] - oo[i]) * inv, t1 = (hh[i] - oo[i]) * inv;
    if (t0 > t1) std::swap(t0, t1);
    tn = std::max(tn, t0);
    tf = std::min(tf, t1);
  }
  return (tn <= tf && tn > 0) ? tn : kInf;
}

double IntersectSphere(V3 o, V3 d, double r) {
  const double a = Dot(d, d), b = Dot(o, d), c = Dot(o, o) - r * r;
  const double disc = b * b - a * c;
  if (disc < 0) return kInf;
  const double t = (-b - std::sqrt(disc)) / a;
  return t > 0 ? t : kInf;
}

double IntersectCylinder(V3 o, V3 d, double r, double hh) {
  double t0 = -kInf, t1 = kInf;
  const double a = d.x * d.x + d.z * d.z, b = o.x * d.x + o.z * d.z,
               c = o.x * o.x + o.z * o.z - r * r;
  if (a == 0.0) {
    if (c > 0) return kInf;
  } else {
    const double disc = b * b - a * c;
    if (disc < 0) return kInf;
    const double s = std::sqrt(disc);
    t0 = (-b - s) / a;
    t1 = (-b + s) / a;
  }
  double ty0 = -kInf, ty1 = kInf;
  if (d.y == 0.0) {
    if (o.y < -hh || o.y > hh) return kInf;
  } else {
    ty0 = (-hh - o.y) / d.y;
    ty1 = (hh - o.y) / d.y;
    if (ty0 > ty1) std::swap(ty0, ty1);
  }
  const double tn = std::max(t0, ty0), tf = std::min(t1, ty1);
  return (tn <= tf && tn > 0) ? tn : kInf;
}

V3 LocalNormal(const Object& ob, V3 p) {
  switch (ob.kind) {
    case ShapeKind::kSphere:
      return Normalized(p);
    case ShapeKind::kBox:
    case ShapeKind::kSlab: {
      const double ax = std::abs(p.x) / ob.he.x, ay = std::abs(p.y) / ob.he.y,
                   az = std::abs(p.z) / ob.he.z;
      if (ax >= ay && ax >= az) return {p.x < 0 ? -1.0 : 1.0, 0, 0};
      if (ay >= az) return {0, p.y < 0 ? -1.0 : 1.0, 0};
      return {0, 0, p.z < 0 ? -1.0 : 1.0};
    }
    case ShapeKind::kCylinder:
    case ShapeKind::kPole: {
      const double radial = std::sqrt(p.x * p.x + p.z * p.z) / ob.he.x;
      if (std::abs(p.y) / ob.he.y > radial) return {0, p.y < 0 ? -1.0 : 1.0, 0};
      return Normalized({p.x, 0, p.z});
    }
  }
  return {0, 0, -1};
}

Hit CastRay(const Scene& s, int f, double px, double py) {
  const V3 dir = RayDir(s.cam, px, py);
  Hit hit;
  const double dg = Dot(s.ground[f].n, dir);
  if (dg != 0.0) {
    const double t = s.ground[f].c / dg;
    if (t > 0) hit = {t, kGround};
  }
  const double dw = Dot(s.wall[f].n, dir);
  if (dw != 0.0) {
    const double t = s.wall[f].c / dw;
    if (t > 0 && t < hit.z) hit = {t, kWall};
  }
  int tx = static_cast<int>(std::floor((px + 0.5) / kTile)),
      ty = static_cast<int>(std::floor((py + 0.5) / kTile));
  tx = std::clamp(tx, 0, s.tiles_x - 1);
  ty = std::clamp(ty, 0, s.tiles_y - 1);
  const int tile = ty * s.tiles_x + tx;
  const std::vector<int>& items = s.tile_items[f];
  for (int i = s.tile_start[f][tile]; i < s.tile_start[f][tile + 1]; ++i) {
    const Object& ob = s.objects[items[i]];
    if (ob.zmin[f] >= hit.z) break;
    const double t = IntersectObject(ob, f, dir);
    if (t < hit.z) hit = {t, items[i]};
  }
  return hit;
}

// Nearest surface along origin + t * dir (t > 0) in frame f, origin anywhere (not only the
// camera centre): every object is tested (the tile lists assume rays through the camera centre).
double CastRayFrom(const Scene& s, int f, V3 origin, V3 dir) {
  double best = kInf;
  for (const Plane* pl : {&s.ground[f], &s.wall[f]}) {
    const double dn = Dot(pl->n, dir);
    if (dn == 0.0) continue;
    const double t = (pl->c - Dot(pl->n, origin)) / dn;
    if (t > 0 && t < best) best = t;
  }
  for (const Object& ob : s.objects) {
    const Rigid& of = ob.object_from_frame[f];
    best = std::min(best, IntersectLocal(ob, of * origin, of.R * dir));
  }
  return best;
}

// LidarOptions::Pattern::kRaycast for frame f: beams fired from the sensor, hits projected
// into the camera with a z-buffer (nearest per pixel), azimuth step coarsened until about
// num_points land in the image (as lidar_sim.cc does for the scan pattern).
Result<SparseDepth> RaycastLidar(const Scene& s, int f, const LidarOptions& o, uint64_t seed) {
  DLF_RETURN_IF_ERROR(o.Validate());
  constexpr double kDeg = 3.14159265358979323846 / 180.0;
  const V3 sensor{o.sensor_in_camera[0], o.sensor_in_camera[1], o.sensor_in_camera[2]};
  const double fb = s.cam.fx * s.cam.baseline;
  // Azimuths that can reach the image: its horizontal field of view plus 15 degrees.
  const double half_fov =
      std::max(std::atan2(s.cam.cx + 0.5, s.cam.fx), std::atan2(s.w - 0.5 - s.cam.cx, s.cam.fx));
  const double az_max = half_fov + 15.0 * kDeg;
  auto fire = [&](double step_deg) {
    std::vector<float> zbuf(static_cast<size_t>(s.w) * s.h, std::numeric_limits<float>::infinity());
    std::vector<V3> pts(zbuf.size());
    const double step = step_deg * kDeg;
    const long n_az = static_cast<long>(std::floor(az_max / step));
    for (int ring = 0; ring < o.scan_lines; ++ring) {
      const double el =
          (o.scan_lines > 1 ? o.scan_elevation_max_deg -
                                  ring * (o.scan_elevation_max_deg - o.scan_elevation_min_deg) /
                                      (o.scan_lines - 1)
                            : o.scan_elevation_max_deg) *
          kDeg;
      for (long k = -n_az; k <= n_az; ++k) {
        const double az = k * step;
        const V3 dir{std::cos(el) * std::sin(az), -std::sin(el), std::cos(el) * std::cos(az)};
        const double t = CastRayFrom(s, f, sensor, dir);
        if (!(t < kInf) || t > o.max_range_m) continue;
        const V3 p = sensor + t * dir;
        if (!(p.z > 0.1)) continue;
        const long x = std::lround(s.cam.fx * p.x / p.z + s.cam.cx),
                   y = std::lround(s.cam.fy * p.y / p.z + s.cam.cy);
        if (x < 0 || x >= s.w || y < 0 || y >= s.h) continue;
        const size_t i = static_cast<size_t>(y) * s.w + x;
        if (p.z < zbuf[i]) {
          zbuf[i] = static_cast<float>(p.z);
          pts[i] = p;
        }
      }
    }
    SparseDepth d;
    d.width = s.w;
    d.height = s.h;
    for (size_t i = 0; i < zbuf.size(); ++i) {
      if (!std::isfinite(zbuf[i])) continue;
      LidarPoint lp;
      lp.x = static_cast<float>(i % s.w);
      lp.y = static_cast<float>(i / s.w);
      lp.d = static_cast<float>(fb / pts[i].z);
      lp.X = static_cast<float>(pts[i].x);
      lp.Y = static_cast<float>(pts[i].y);
      lp.Z = static_cast<float>(pts[i].z);
      d.points.push_back(lp);
    }
    return d;
  };
  double step = 0.08;
  SparseDepth depth = fire(step);
  for (int iter = 0;
       iter < 8 && depth.points.size() > static_cast<size_t>(o.num_points) * 103 / 100; ++iter) {
    step *= static_cast<double>(depth.points.size()) / o.num_points;
    depth = fire(step);
  }
  DLF_RETURN_IF_ERROR(ApplyLidarNoise(o, s.cam, seed, &depth));
  return depth;
}

// Screen rectangle (in tiles) of an object's bounding sphere in frame f.
void ComputeRect(const Scene& s, Object& ob, int f) {
  const V3 c = ob.frame_from_object[f].t;
  const double r = ob.bound;
  ob.zmin[f] = c.z - r;
  int* rect = ob.rect[f];
  if (c.z - r <= 0.05) {  // touches the camera plane: the whole image
    rect[0] = 0, rect[1] = 0, rect[2] = s.tiles_x - 1, rect[3] = s.tiles_y - 1;
    ob.zmin[f] = 0;
    return;
  }
  double x0 = kInf, x1 = -kInf, y0 = kInf, y1 = -kInf;
  for (int k = 0; k < 8; ++k) {
    const V3 p{c.x + ((k & 1) ? r : -r), c.y + ((k & 2) ? r : -r), c.z + ((k & 4) ? r : -r)};
    const double px = s.cam.fx * p.x / p.z + s.cam.cx, py = s.cam.fy * p.y / p.z + s.cam.cy;
    x0 = std::min(x0, px), x1 = std::max(x1, px), y0 = std::min(y0, py), y1 = std::max(y1, py);
  }
  // Cube corners enclose the sphere, so this box encloses its projection. Tiles cover
  // [-0.5 + k * kTile, -0.5 + (k + 1) * kTile); one pixel of slack for rounding.
  auto tile_of = [](double v) { return static_cast<int>(std::floor((v + 0.5) / kTile)); };
  rect[0] = std::max(0, tile_of(x0 - 1));
  rect[1] = std::max(0, tile_of(y0 - 1));
  rect[2] = std::min(s.tiles_x - 1, tile_of(x1 + 1));
  rect[3] = std::min(s.tiles_y - 1, tile_of(y1 + 1));
  if (x1 < -1.5 || y1 < -1.5 || x0 > s.w + 0.5 || y0 > s.h + 0.5) rect[2] = -1;  // fully outside
}

void BuildTiles(Scene& s, int f) {
  std::vector<int> order(s.objects.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int>(i);
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return s.objects[a].zmin[f] < s.objects[b].zmin[f]; });
  const int n = s.tiles_x * s.tiles_y;
  std::vector<int> count(n + 1, 0);
  for (int i : order) {
    const int* r = s.objects[i].rect[f];
    for (int ty = r[1]; ty <= r[3]; ++ty)
      for (int tx = r[0]; tx <= r[2]; ++tx) ++count[ty * s.tiles_x + tx + 1];
  }
  for (int t = 0; t < n; ++t) count[t + 1] += count[t];
  s.tile_start[f] = count;
  s.tile_items[f].assign(count[n], 0);
  std::vector<int> fill(count.begin(), count.end() - 1);
  for (int i : order) {
    const int* r = s.objects[i].rect[f];
    for (int ty = r[1]; ty <= r[3]; ++ty)
      for (int tx = r[0]; tx <= r[2]; ++tx) s.tile_items[f][fill[ty * s.tiles_x + tx]++] = i;
  }
}

Scene BuildScene(uint64_t seed, const SceneOptions& o, std::vector<ObjectInfo>* infos) {
  Scene s;
  s.cam = SceneCamera(o);
  s.w = o.width;
  s.h = o.height;
  Pcg32 rng(Mix64(seed), 0x2545f491ULL);
  BuildCameraAndPlanes(rng, o, s);
  if (o.layout == SceneLayout::kFlyingObjects)
    BuildFlyingObjects(rng, o, s, infos);
  else
    BuildDrivingContent(rng, o, s, infos);
  AddLightPatches(rng, o, s);

  s.tiles_x = (o.width + kTile - 1) / kTile;
  s.tiles_y = (o.height + kTile - 1) / kTile;
  for (int f = 0; f < 2; ++f) {
    for (Object& ob : s.objects) ComputeRect(s, ob, f);
    BuildTiles(s, f);
  }
  return s;
}

}  // namespace dlf::synth::internal
