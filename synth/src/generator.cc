#include <dlf/synth/generator.h>

#include "synth_geometry.h"
#include "synth_random.h"
#include "synth_scene.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <thread>
#include <vector>

namespace dlf::synth {

using internal::Dot;
using internal::kDegToRad;
using internal::kPi;
using internal::LightPatch;
using internal::M3;
using internal::Material;
using internal::Norm;
using internal::Normalized;
using internal::Object;
using internal::Pcg32;
using internal::Plane;
using internal::RandomMaterial;
using internal::Rigid;
using internal::Scene;
using internal::SmallRotation;
using internal::TexKind;
using internal::V3;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kTile = 16;
constexpr int kGround = -2, kWall = -1;

// ----------------------------------------------------------------------------- textures

inline float Smooth(float t) { return t * t * (3.0f - 2.0f * t); }
inline float Lerp(float a, float b, float t) { return a + (b - a) * t; }
inline float Clamp01(double v) { return static_cast<float>(v < 0 ? 0 : (v > 1 ? 1 : v)); }

// Trilinear value noise in [0, 1) on the integer lattice.
float ValueNoise(V3 p, uint32_t seed) {
  const double fx = std::floor(p.x), fy = std::floor(p.y), fz = std::floor(p.z);
  const int32_t ix = static_cast<int32_t>(static_cast<int64_t>(fx));
  const int32_t iy = static_cast<int32_t>(static_cast<int64_t>(fy));
  const int32_t iz = static_cast<int32_t>(static_cast<int64_t>(fz));
  const float tx = Smooth(static_cast<float>(p.x - fx));
  const float ty = Smooth(static_cast<float>(p.y - fy));
  const float tz = Smooth(static_cast<float>(p.z - fz));
  using internal::Hash3;
  using internal::HashToUnit;
  const float v000 = HashToUnit(Hash3(ix, iy, iz, seed)),
              v100 = HashToUnit(Hash3(ix + 1, iy, iz, seed));
  const float v010 = HashToUnit(Hash3(ix, iy + 1, iz, seed)),
              v110 = HashToUnit(Hash3(ix + 1, iy + 1, iz, seed));
  const float v001 = HashToUnit(Hash3(ix, iy, iz + 1, seed)),
              v101 = HashToUnit(Hash3(ix + 1, iy, iz + 1, seed));
  const float v011 = HashToUnit(Hash3(ix, iy + 1, iz + 1, seed));
  const float v111 = HashToUnit(Hash3(ix + 1, iy + 1, iz + 1, seed));
  const float a = Lerp(Lerp(v000, v100, tx), Lerp(v010, v110, tx), ty);
  const float b = Lerp(Lerp(v001, v101, tx), Lerp(v011, v111, tx), ty);
  return Lerp(a, b, tz);
}

// Weight of a pattern of `freq` cycles/m at a footprint of `fp` m/pixel: 1 when a cycle spans
// >= 4 pixels, 0 below 2 pixels (crude anti-aliasing, also saves work far away).
inline float Visibility(double freq, double fp) {
  const double c = freq * fp;  // cycles per pixel
  if (c <= 0.25) return 1.0f;
  if (c >= 0.5) return 0.0f;
  return static_cast<float>((0.5 - c) * 4.0);
}

// Fractal noise, `octaves` octaves from `freq`, faded by footprint; mean ~0.5.
float Fbm(V3 p, double freq, int octaves, double fp, uint32_t seed) {
  float sum = 0, norm = 0, amp = 1;
  for (int o = 0; o < octaves; ++o) {
    const float vis = Visibility(freq, fp);
    if (vis <= 0) break;
    sum += amp * vis * ValueNoise(freq * p, seed + 0x632be5abU * static_cast<uint32_t>(o)) +
           amp * (1 - vis) * 0.5f;
    norm += amp;
    amp *= 0.5f;
    freq *= 2.0;
  }
  return norm > 0 ? sum / norm : 0.5f;  // 0.5 when no octave is visible
}

inline double Frac(double v) { return v - std::floor(v); }

// Anti-aliased coverage of a line of half width hw at signed distance `dist` (m), pixel
// footprint fp (m): a box filter of one footprint.
inline float LineCoverage(double dist, double hw, double fp) {
  return Clamp01((hw - std::abs(dist)) / std::max(fp, 1e-6) + 0.5);
}

// TexKind::kRoad on the ground plane (p = world x, 0, z): asphalt with lane lines, pavement
// slabs outside the asphalt.
void EvalRoad(const Material& m, V3 p, double fp, float rgb[3]) {
  const internal::RoadMarkings& r = m.road;
  const float grain = Fbm(p, m.freq, 5, fp, m.seed);
  if (p.x < r.asphalt_left || p.x > r.asphalt_right) {
    // Pavement: slabs of 0.6 m with darker joints.
    const double q = 1.0 / 0.6;
    const double jx = Frac(p.x * q), jz = Frac(p.z * q);
    const double joint = std::min(std::min(jx, 1 - jx), std::min(jz, 1 - jz)) * 0.6;
    const float j = LineCoverage(joint, 0.02, fp) * Visibility(q, fp);
    const float shade = (1.0f + m.detail * (grain - 0.5f) * 2.0f) * (1.0f - 0.35f * j);
    for (int c = 0; c < 3; ++c) rgb[c] = m.c1[c] * shade;
    return;
  }
  const float shade = 1.0f + m.detail * (grain - 0.5f) * 3.0f;
  // Lane boundaries road_left + k * lane_width, k = 0 .. lanes: solid at the road edges and
  // between the two directions, dashed (3 m line, 9 m gap) between lanes of one direction.
  const double kx = (p.x - r.road_left) / r.lane_width;
  const int k = static_cast<int>(std::floor(kx + 0.5));
  float mark = 0;
  if (k >= 0 && k <= r.lanes) {
    const double dist = (kx - k) * r.lane_width;
    const bool solid = k == 0 || k == r.lanes || k == r.oncoming_lanes;
    const bool on_dash = Frac(p.z / 12.0) < 0.25;
    if (solid || on_dash) mark = LineCoverage(dist, 0.075, fp);
  }
  for (int c = 0; c < 3; ++c) rgb[c] = Lerp(m.c0[c] * shade, 0.85f, mark);
}

// TexKind::kFacade on a box (object coordinates): wall colour c0 with a grid of windows c1 on
// the side faces (horizontal coordinate x + z, vertical y).
void EvalFacade(const Material& m, V3 p, double fp, float rgb[3]) {
  const double px = m.window.x, py = m.window.y;
  const double wx = Frac((p.x + p.z) / px), wy = Frac(p.y / py);
  const float vis = Visibility(1.0 / std::min(px, py), fp);
  const float in_x = std::min(LineCoverage((wx - 0.5) * px, 0.3 * px, fp), 1.0f);
  const float in_y = std::min(LineCoverage((wy - 0.5) * py, 0.25 * py, fp), 1.0f);
  const float window = vis * in_x * in_y + (1 - vis) * 0.15f;
  const float grain = Fbm(p, m.freq, 4, fp, m.seed);
  const float shade = 1.0f + m.detail * (grain - 0.5f) * 2.0f;
  for (int c = 0; c < 3; ++c) rgb[c] = Lerp(m.c0[c] * shade, m.c1[c], window);
}

void EvalTexture(const Material& m, V3 p, double fp, float rgb[3]) {
  if (m.kind == TexKind::kRoad) return EvalRoad(m, p, fp, rgb);
  if (m.kind == TexKind::kFacade) return EvalFacade(m, p, fp, rgb);
  float t = 0.5f;  // mix between c0 and c1
  const float* c0 = m.c0;
  const float* c1 = m.c1;
  float cell_rgb[3];
  switch (m.kind) {
    case TexKind::kNoise:
      t = Fbm(p, m.freq, 6, fp, m.seed);
      t = Clamp01((t - 0.5f) * 1.8f + 0.5f);
      break;
    case TexKind::kStripes: {
      const double s = Frac(Dot(p, m.dir) * m.freq);
      const float tri = static_cast<float>(s < 0.5 ? 2 * s : 2 - 2 * s);
      const float sharp = Clamp01((tri - 0.5f) * 5.0f + 0.5f);
      const float vis = Visibility(m.freq, fp);
      t = vis * sharp + (1 - vis) * 0.5f;
      break;
    }
    case TexKind::kCheckers: {
      const double q = m.freq;
      const int64_t s = static_cast<int64_t>(std::floor(p.x * q)) +
                        static_cast<int64_t>(std::floor(p.y * q)) +
                        static_cast<int64_t>(std::floor(p.z * q));
      const float vis = Visibility(q * 0.5, fp);
      t = vis * static_cast<float>(s & 1) + (1 - vis) * 0.5f;
      break;
    }
    case TexKind::kGradient:
      t = Clamp01(0.5 + 0.5 * Dot(p, m.dir) / m.extent);
      break;
    case TexKind::kPatches: {
      const double q = m.freq;
      const uint32_t h = internal::Hash3(static_cast<int32_t>(std::floor(p.x * q)),
                                         static_cast<int32_t>(std::floor(p.y * q)),
                                         static_cast<int32_t>(std::floor(p.z * q)), m.seed);
      const float vis = Visibility(q, fp);
      for (int c = 0; c < 3; ++c) {
        const float cell = static_cast<float>((h >> (8 * c)) & 255u) * (1.0f / 255.0f);
        cell_rgb[c] = vis * cell + (1 - vis) * 0.5f * (m.c0[c] + m.c1[c]);
      }
      c0 = c1 = cell_rgb;
      break;
    }
    case TexKind::kFlat:
    case TexKind::kRoad:
    case TexKind::kFacade:
      t = 0.5f;
      break;
  }
  float detail = 0;
  if (m.detail > 0) {
    // Fine fractal detail from 4x the pattern frequency, as far as the pixel footprint resolves.
    const double f = m.freq * 4.0 + 1.0;
    if (Visibility(f, fp) > 0)
      detail = m.detail * (Fbm(p, f, 4, fp, m.seed ^ 0xa511e9b3U) - 0.5f) * 2.5f;
  }
  for (int c = 0; c < 3; ++c) rgb[c] = Lerp(c0[c], c1[c], t) * (1.0f + detail);
}

// ------------------------------------------------------------------------------ scene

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

struct Hit {
  double z = kInf;  // = ray parameter, since the ray direction has unit z
  int surface = kWall;
};

inline V3 RayDir(const calib::CameraIntrinsics& cam, double px, double py) {
  return {(px - cam.cx) / cam.fx, (py - cam.cy) / cam.fy, 1.0};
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
  Pcg32 rng(internal::Mix64(seed), 0x2545f491ULL);
  internal::BuildCameraAndPlanes(rng, o, s);
  if (o.layout == SceneLayout::kFlyingObjects)
    internal::BuildFlyingObjects(rng, o, s, infos);
  else
    internal::BuildDrivingContent(rng, o, s, infos);
  internal::AddLightPatches(rng, o, s);

  s.tiles_x = (o.width + kTile - 1) / kTile;
  s.tiles_y = (o.height + kTile - 1) / kTile;
  for (int f = 0; f < 2; ++f) {
    for (Object& ob : s.objects) ComputeRect(s, ob, f);
    BuildTiles(s, f);
  }
  return s;
}

// Linear radiance in [0, ~1.5] of the surface point seen by `hit` along `dir` in frame f.
void Shade(const Scene& s, int f, const Hit& hit, V3 dir, float rgb[3], V3* local_out = nullptr) {
  const V3 p_frame = hit.z * dir;
  V3 p_world, n_world, p_tex;
  const Material* mat;
  if (hit.surface >= 0) {
    const Object& ob = s.objects[hit.surface];
    const Rigid& of = ob.object_from_frame[f];
    p_tex = of.t + hit.z * (of.R * dir);
    n_world = ob.world_R[f] * LocalNormal(ob, p_tex);
    p_world = f == 0 ? p_frame : s.c0_from_c1 * p_frame;
    mat = &ob.mat;
  } else {
    p_world = f == 0 ? p_frame : s.c0_from_c1 * p_frame;
    p_tex = hit.surface == kGround ? V3{p_world.x, 0.0, p_world.z} : V3{p_world.x, p_world.y, 0.0};
    n_world = hit.surface == kGround ? V3{0, -1, 0} : V3{0, 0, -1};
    mat = hit.surface == kGround ? &s.ground_mat : &s.wall_mat;
  }
  if (local_out) *local_out = p_tex;
  const V3 cam_world = f == 0 ? V3{} : s.c0_from_c1.t;
  const V3 view = Normalized(cam_world - p_world);
  // Footprint of one pixel on the surface (m), growing at grazing angles.
  const double ndv = std::max(0.05, std::abs(Dot(n_world, view)));
  const double fp = hit.z * Norm(dir) / (s.cam.fx * ndv);
  EvalTexture(*mat, p_tex, fp, rgb);

  const double ndl = Dot(n_world, s.light);
  float shade = s.ambient + (1.0f - s.ambient) * static_cast<float>(ndl > 0 ? ndl : 0);
  for (const LightPatch& lp : s.patches) {
    const V3 q = p_world - lp.centre[f];
    const double e = q.x * q.x * lp.inv_radii.x * lp.inv_radii.x +
                     q.y * q.y * lp.inv_radii.y * lp.inv_radii.y +
                     q.z * q.z * lp.inv_radii.z * lp.inv_radii.z;
    if (e < 1.0) shade *= 1.0f + (lp.factor - 1.0f) * Clamp01((1.0 - e) * 3.0);
  }
  float spec = 0;
  if (mat->specular > 0 && ndl > 0) {
    const V3 half = Normalized(s.light + view);
    double c = Dot(n_world, half);
    if (c > 0) {
      for (int i = 0; i < mat->shininess_log2; ++i) c *= c;
      spec = mat->specular * static_cast<float>(c);
    }
  }
  for (int k = 0; k < 3; ++k) rgb[k] = rgb[k] * shade + spec;
}

// ------------------------------------------------------------- photometric helpers

// log2 and exp2 from +, -, *, / only (frexp / ldexp are exact), for the gamma curve.
double Log2Portable(double x) {
  int e = 0;
  const double m = std::frexp(x, &e);  // x = m * 2^e, m in [0.5, 1)
  const double t = (m - 1.0) / (m + 1.0), t2 = t * t;
  double term = t, sum = 0;
  for (int k = 1; k < 40; k += 2) {
    sum += term / k;
    term *= t2;
  }
  return e + 2.0 * sum / 0.69314718055994530942;
}
double Exp2Portable(double y) {
  const double n = std::floor(y), f = (y - n) * 0.69314718055994530942;
  double term = 1, sum = 1;
  for (int k = 1; k < 25; ++k) {
    term *= f / k;
    sum += term;
  }
  return std::ldexp(sum, static_cast<int>(n));
}

struct Photometric {
  float gain = 1, bias = 0;  // bias in [0, 1] units
  std::array<float, 1025> gamma_lut{};
  bool use_gamma = false;
  float noise = 0;  // sigma in grey levels
  uint32_t noise_seed = 0;
};

uint8_t ToByte(float v01, const Photometric& ph, int x, int y, int c, int frame) {
  float v = v01 * ph.gain + ph.bias;
  v = v < 0 ? 0 : (v > 1 ? 1 : v);
  if (ph.use_gamma) {
    const float pos = v * 1024.0f;
    const int i = std::min(1023, static_cast<int>(pos));
    v = ph.gamma_lut[i] + (ph.gamma_lut[i + 1] - ph.gamma_lut[i]) * (pos - static_cast<float>(i));
  }
  float g = v * 255.0f;
  if (ph.noise > 0) {
    const uint32_t h = internal::Hash3(x, y, frame * 4 + c, ph.noise_seed);
    const uint32_t h2 = internal::Mix32(h ^ 0x68e31da4U);
    const float s = static_cast<float>(h & 0xffffu) + static_cast<float>(h >> 16) +
                    static_cast<float>(h2 & 0xffffu) +
                    static_cast<float>(h2 >> 16);  // 4 uniforms in [0, 65535]
    g += ph.noise * (s * (1.0f / 65536.0f) - 2.0f) * 1.7320508f;
  }
  const long r = std::lround(g);
  return static_cast<uint8_t>(r < 0 ? 0 : (r > 255 ? 255 : r));
}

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

Result<SyntheticFrame> GenerateFrame(uint64_t seed, const GeneratorOptions& options) {
  DLF_RETURN_IF_ERROR(options.Validate());
  const SceneOptions& so = options.scene;
  SyntheticFrame out;
  out.seed = seed;
  const Scene s = BuildScene(seed, so, &out.objects);
  out.camera = s.cam;
  out.camera_t1_from_camera_t = s.c1_from_c0.ToEigen();
  out.camera_from_velodyne = DefaultCameraFromVelodyne();

  // Photometric parameters (their own stream, so scene content does not depend on them).
  Photometric ph0, ph1;
  {
    Pcg32 rng(internal::Mix64(seed ^ 0x70686f746fULL), 0x3c6ef372ULL);
    const PhotometricOptions& po = options.photometric;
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
  }

  const int w = so.width, h = so.height;
  out.image0 = cv::Mat(h, w, CV_8UC3);
  out.image1 = cv::Mat(h, w, CV_8UC3);
  out.gt = SceneFlow::Create(h, w);
  out.occluded = cv::Mat(h, w, CV_8UC1, cv::Scalar(0));
  out.obj_map = cv::Mat(h, w, CV_8UC1, cv::Scalar(0));
  out.disparity1 = cv::Mat(h, w, CV_32FC1, cv::Scalar(kInvalid));
  const double fb = s.cam.fx * s.cam.baseline;
  const int threads = options.num_threads == 0 ? std::max(1u, std::thread::hardware_concurrency())
                                               : options.num_threads;

  // Frame t: image, ground truth, occlusion.
  ParallelRows(h, threads, [&](int r0, int r1) {
    for (int r = r0; r < r1; ++r) {
      uint8_t* img = out.image0.ptr<uint8_t>(r);
      float* pu = out.gt.u.ptr<float>(r);
      float* pv = out.gt.v.ptr<float>(r);
      float* pd0 = out.gt.d0.ptr<float>(r);
      float* pd1 = out.gt.d1.ptr<float>(r);
      uint8_t* occ = out.occluded.ptr<uint8_t>(r);
      uint8_t* obj = out.obj_map.ptr<uint8_t>(r);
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

  // Frame t+1: image and dense disparity in its own view.
  ParallelRows(h, threads, [&](int r0, int r1) {
    for (int r = r0; r < r1; ++r) {
      uint8_t* img = out.image1.ptr<uint8_t>(r);
      float* pd = out.disparity1.ptr<float>(r);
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

  const bool raycast = options.lidar.pattern == LidarOptions::Pattern::kRaycast;
  auto l0 = raycast
                ? RaycastLidar(s, 0, options.lidar, internal::Mix64(seed) ^ 0x11ULL)
                : SimulateLidar(out.gt.d0, s.cam, options.lidar, internal::Mix64(seed) ^ 0x11ULL);
  if (!l0.ok()) return l0.status();
  auto l1 = raycast ? RaycastLidar(s, 1, options.lidar, internal::Mix64(seed) ^ 0x22ULL)
                    : SimulateLidar(out.disparity1, s.cam, options.lidar,
                                    internal::Mix64(seed) ^ 0x22ULL);
  if (!l1.ok()) return l1.status();
  out.lidar0 = std::move(l0).value();
  out.lidar1 = std::move(l1).value();
  return out;
}

}  // namespace dlf::synth
