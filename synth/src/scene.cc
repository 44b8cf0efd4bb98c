// Scene building blocks shared by both layouts, and the kFlyingObjects layout.
#include "synth_scene.h"

#include <algorithm>
#include <cmath>

namespace dlf::synth::internal {

namespace {

inline float Clamp01(double v) { return static_cast<float>(v < 0 ? 0 : (v > 1 ? 1 : v)); }

Plane TransformPlane(const Plane& p, const Rigid& b_from_a) {
  // n . Pa = c, Pa = R^T (Pb - t)  ->  (R n) . Pb = c + (R n) . t
  const V3 nb = b_from_a.R * p.n;
  return {nb, p.c + Dot(nb, b_from_a.t)};
}

double MaxOf(V3 v) { return std::max(v.x, std::max(v.y, v.z)); }

}  // namespace

const char* TexName(TexKind k) {
  switch (k) {
    case TexKind::kNoise:
      return "noise";
    case TexKind::kStripes:
      return "stripes";
    case TexKind::kCheckers:
      return "checkers";
    case TexKind::kGradient:
      return "gradient";
    case TexKind::kPatches:
      return "patches";
    case TexKind::kFlat:
      return "flat";
    case TexKind::kRoad:
      return "road";
    case TexKind::kFacade:
      return "facade";
  }
  return "?";
}

M3 SmallRotation(Pcg32& rng, double max_rad_x, double max_rad_y, double max_rad_z) {
  // Quaternion (1, a, b, c) with half angles: rotation by about 2 * |(a, b, c)| radians.
  const double a = rng.Uniform(-0.5, 0.5) * max_rad_x;
  const double b = rng.Uniform(-0.5, 0.5) * max_rad_y;
  const double c = rng.Uniform(-0.5, 0.5) * max_rad_z;
  return FromQuaternion(1.0, a, b, c);
}

M3 YawRotation(double rad) {
  // Quaternion (cos(rad / 2), 0, sin(rad / 2), 0) from the tangent of the half angle, so that
  // no transcendental function is needed: (1, 0, tan(rad / 2), 0) normalised. For |rad| <= 0.5
  // the truncated series is exact to ~1e-9.
  const double h = 0.5 * rad, h2 = h * h;
  const double tan_h = h * (1.0 + h2 / 3.0 + 2.0 * h2 * h2 / 15.0 + 17.0 * h2 * h2 * h2 / 315.0);
  return FromQuaternion(1.0, 0.0, tan_h, 0.0);
}

void RandomColour(Pcg32& rng, float out[3]) {
  const float base = static_cast<float>(rng.Uniform(0.15, 0.85));
  for (int c = 0; c < 3; ++c) out[c] = Clamp01(base + rng.Uniform(-0.3, 0.3));
}

Material RandomMaterial(Pcg32& rng, const SceneOptions& o, double size) {
  Material m;
  m.seed = rng.Next();
  RandomColour(rng, m.c0);
  RandomColour(rng, m.c1);
  m.dir = Normalized({rng.Normal(), rng.Normal(), rng.Normal()});
  m.extent = size;
  m.detail = static_cast<float>(rng.Uniform(0.05, 0.25));
  const double r = rng.Uniform();
  if (r < o.low_texture_probability) {
    m.kind = TexKind::kFlat;
    m.detail = static_cast<float>(rng.Uniform(0.0, 0.02));
    for (int c = 0; c < 3; ++c) m.c1[c] = m.c0[c];
  } else if (r < o.low_texture_probability + o.repeated_pattern_probability) {
    m.kind = rng.Bernoulli(0.5) ? TexKind::kStripes : TexKind::kCheckers;
    m.detail = static_cast<float>(rng.Uniform(0.0, 0.08));
  } else {
    const int k = rng.UniformInt(0, 2);
    m.kind = k == 0 ? TexKind::kNoise : (k == 1 ? TexKind::kGradient : TexKind::kPatches);
  }
  m.freq = rng.Uniform(0.8, 4.0) / std::max(0.3, std::min(size, 2.0));
  if (rng.Bernoulli(o.specular_probability)) {
    m.specular = static_cast<float>(rng.Uniform(0.3, 0.8));
    m.shininess_log2 = rng.UniformInt(3, 6);
  }
  return m;
}

double BoundingRadius(ShapeKind kind, V3 he) {
  if (kind == ShapeKind::kSphere) return he.x;
  if (kind == ShapeKind::kCylinder || kind == ShapeKind::kPole)
    return std::sqrt(he.x * he.x + he.y * he.y);
  return Norm(he);
}

void AddObject(Scene& s, ShapeKind kind, V3 he, const Rigid& c0_from_obj, const Rigid& motion,
               const Material& mat, int id, const char* category, std::vector<ObjectInfo>* infos) {
  Object ob;
  ob.id = id;
  ob.kind = kind;
  ob.he = he;
  ob.bound = BoundingRadius(kind, he);
  const Rigid c0_from_obj_t1 = motion * c0_from_obj;
  const Rigid c1_from_obj = s.c1_from_c0 * c0_from_obj_t1;
  ob.frame_from_object[0] = c0_from_obj;
  ob.frame_from_object[1] = c1_from_obj;
  ob.object_from_frame[0] = c0_from_obj.Inverse();
  ob.object_from_frame[1] = c1_from_obj.Inverse();
  ob.world_R[0] = c0_from_obj.R;
  ob.world_R[1] = c0_from_obj_t1.R;
  ob.mat = mat;
  s.objects.push_back(ob);
  if (infos && id > 0) {
    ObjectInfo info;
    info.id = id;
    info.kind = kind;
    info.half_extents = Eigen::Vector3d(he.x, he.y, he.z);
    info.camera_t_from_object = c0_from_obj.ToEigen();
    info.camera_t1_from_object = c1_from_obj.ToEigen();
    info.texture = TexName(mat.kind);
    info.category = category;
    infos->push_back(info);
  }
}

void BuildCameraAndPlanes(Pcg32& rng, const SceneOptions& o, Scene& s) {
  // Ego-motion: camera_t_from_camera_t1 = [R_c | t_c].
  Rigid c0_from_c1;
  c0_from_c1.R = SmallRotation(rng, o.ego_pitch_roll_max_deg * kDegToRad,
                               o.ego_yaw_max_deg * kDegToRad, o.ego_pitch_roll_max_deg * kDegToRad);
  const double lateral = rng.Uniform(-1, 1) * o.ego_lateral_max,
               vertical = rng.Uniform(-1, 1) * o.ego_vertical_max;
  double forward = rng.Uniform(o.ego_forward_min, o.ego_forward_max);
  if (o.ego_forward_skewed) {
    // b = mean of four uniforms on [0, 1] (bell-shaped), then b^1.5: median 0.35, 1 % above 0.75.
    const double b = (rng.Uniform() + rng.Uniform() + rng.Uniform() + rng.Uniform()) / 4.0;
    forward = o.ego_forward_min + (o.ego_forward_max - o.ego_forward_min) * b * std::sqrt(b);
  }
  c0_from_c1.t = {lateral, vertical, forward};
  s.c0_from_c1 = c0_from_c1;
  s.c1_from_c0 = c0_from_c1.Inverse();

  s.ground[0] = {{0, 1, 0}, o.camera_height};
  s.wall[0] = {{0, 0, 1}, rng.Uniform(o.background_distance_min, o.background_distance_max)};
  s.ground[1] = TransformPlane(s.ground[0], s.c1_from_c0);
  s.wall[1] = TransformPlane(s.wall[0], s.c1_from_c0);

  s.ground_mat = RandomMaterial(rng, o, 2.0);
  s.ground_mat.kind =
      rng.Bernoulli(o.repeated_pattern_probability) ? TexKind::kStripes : TexKind::kNoise;
  s.ground_mat.dir = {1, 0, 0};  // stripes across x: lane-marking-like lines along the road
  s.ground_mat.freq = rng.Uniform(0.3, 1.5);
  s.ground_mat.specular = 0;
  s.wall_mat = RandomMaterial(rng, o, 20.0);
  s.wall_mat.kind = rng.Bernoulli(0.5) ? TexKind::kPatches : TexKind::kNoise;
  s.wall_mat.freq = rng.Uniform(0.1, 0.5);
  s.wall_mat.detail = static_cast<float>(rng.Uniform(0.15, 0.3));
  s.wall_mat.specular = 0;

  s.light = Normalized({rng.Uniform(-0.6, 0.6), -1.0, rng.Uniform(-0.8, 0.1)});
  s.ambient = static_cast<float>(rng.Uniform(0.3, 0.5));
}

void BuildFlyingObjects(Pcg32& rng, const SceneOptions& o, Scene& s,
                        std::vector<ObjectInfo>* infos) {
  const int n_objects = rng.UniformInt(o.min_objects, o.max_objects);
  for (int k = 0; k < n_objects; ++k) {
    ShapeKind kind;
    V3 he;
    const bool thin = rng.Bernoulli(o.thin_structure_probability);
    if (thin) {
      if (rng.Bernoulli(0.6)) {
        kind = ShapeKind::kPole;
        const double r = rng.Uniform(0.02, 0.08);
        he = {r, rng.Uniform(1.0, 3.0), r};
      } else {
        kind = ShapeKind::kSlab;
        he = {rng.Uniform(0.4, 2.5), rng.Uniform(0.4, 2.5), rng.Uniform(0.01, 0.04)};
      }
    } else {
      switch (rng.UniformInt(0, 3)) {
        case 0: {
          kind = ShapeKind::kSphere;
          const double r = rng.Uniform(0.3, 1.8);
          he = {r, r, r};
          break;
        }
        case 1:
          kind = ShapeKind::kBox;
          he = {rng.Uniform(0.2, 1.8), rng.Uniform(0.2, 1.8), rng.Uniform(0.2, 1.8)};
          break;
        case 2: {
          kind = ShapeKind::kCylinder;
          const double r = rng.Uniform(0.2, 1.0);
          he = {r, rng.Uniform(0.3, 1.8), r};
          break;
        }
        default:
          kind = ShapeKind::kSlab;
          he = {rng.Uniform(0.5, 3.0), rng.Uniform(0.5, 3.0), rng.Uniform(0.05, 0.15)};
          break;
      }
    }
    const double bound = BoundingRadius(kind, he);

    // Pose at t: depth biased towards the camera, anywhere across the (slightly widened) view.
    const double u = rng.Uniform();
    const double z = o.object_depth_min + (o.object_depth_max - o.object_depth_min) * u * u;
    const double px = rng.Uniform(-0.1, 1.1) * o.width, py = rng.Uniform(0.0, 1.0) * o.height;
    V3 centre{(px - s.cam.cx) * z / s.cam.fx, (py - s.cam.cy) * z / s.cam.fy, z};
    const bool upright =
        kind == ShapeKind::kPole || (kind == ShapeKind::kCylinder && rng.Bernoulli(0.5));
    M3 rot = upright ? SmallRotation(rng, 0.2, 2 * kPi, 0.2)
                     : FromQuaternion(rng.Normal(), rng.Normal(), rng.Normal(), rng.Normal());
    if (upright || rng.Bernoulli(0.4)) centre.y = o.camera_height - (upright ? he.y : bound * 0.6);
    centre.z = std::max(centre.z, bound + 1.0);
    const Rigid c0_from_obj{rot, centre};

    // Motion between t and t+1 (world frame, about the object centre); keep the object in
    // front of the camera at t+1, else retry with smaller motions, finally stand still.
    Rigid motion;
    const bool is_static = rng.Bernoulli(o.static_object_probability);
    const bool large = !is_static && rng.Bernoulli(o.large_motion_probability);
    for (int attempt = 0;; ++attempt) {
      motion = Rigid{};  // world -> world, p' = Rm (p - c) + c + tm
      if (!is_static && attempt < 8) {
        const double tmax =
            (large ? o.large_translation_max : o.object_translation_max) / (1 + attempt);
        const double rmax = o.object_rotation_max_deg * kDegToRad;
        const M3 rm = SmallRotation(rng, rmax, rmax, rmax);
        const V3 tm{rng.Uniform(-1, 1) * tmax, rng.Uniform(-1, 1) * tmax * 0.3,
                    rng.Uniform(-1, 1) * tmax};
        motion.R = rm;
        motion.t = centre - rm * centre + tm;
      }
      const Rigid c1_from_obj = s.c1_from_c0 * (motion * c0_from_obj);
      if (c1_from_obj.t.z - bound > 0.5 || attempt >= 8) break;
    }
    Material mat = RandomMaterial(rng, o, MaxOf(he));
    if (thin && mat.kind == TexKind::kFlat) mat.kind = TexKind::kNoise;
    AddObject(s, kind, he, c0_from_obj, motion, mat, k + 1, "object", infos);
  }
}

void AddLightPatches(Pcg32& rng, const SceneOptions& o, Scene& s) {
  const int n_patches = rng.UniformInt(o.min_light_patches, o.max_light_patches);
  for (int k = 0; k < n_patches; ++k) {
    LightPatch p;
    const double z = rng.Uniform(5.0, 40.0);
    const V3 c{(rng.Uniform() * o.width - s.cam.cx) * z / s.cam.fx,
               (rng.Uniform(0.4, 1.0) * o.height - s.cam.cy) * z / s.cam.fy, z};
    p.centre[0] = c;
    p.centre[1] = c + V3{rng.Uniform(-1, 1), rng.Uniform(-0.2, 0.2), rng.Uniform(-1, 1)};
    p.inv_radii = {1.0 / rng.Uniform(0.5, 3.0), 1.0 / rng.Uniform(0.5, 3.0),
                   1.0 / rng.Uniform(0.5, 3.0)};
    p.factor =
        static_cast<float>(rng.Bernoulli(0.6) ? rng.Uniform(0.35, 0.7) : rng.Uniform(1.3, 1.8));
    s.patches.push_back(p);
  }
}

}  // namespace dlf::synth::internal
