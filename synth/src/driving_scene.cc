// The kDriving layout: a road with lanes and pavements, scenery beside it, traffic on it.
// World frame = camera t (x right, y down, z forward, metres); the road runs along +z, the
// ground is y = +camera_height.
#include "synth_scene.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace dlf::synth::internal {

namespace {

constexpr double kLineHalfWidth = 0.075;  // lane lines 15 cm wide
constexpr double kParkingStripWidth = 2.3;

void SetColour(float out[3], double r, double g, double b) {
  out[0] = static_cast<float>(r), out[1] = static_cast<float>(g), out[2] = static_cast<float>(b);
}

// A grey (or slightly tinted) colour of brightness in [lo, hi].
void GreyColour(Pcg32& rng, double lo, double hi, double tint, float out[3]) {
  const double base = rng.Uniform(lo, hi);
  for (int c = 0; c < 3; ++c)
    out[c] = static_cast<float>(std::clamp(base + rng.Uniform(-tint, tint), 0.0, 1.0));
}

Material RoadMaterial(Pcg32& rng, const RoadMarkings& road) {
  Material m;
  m.kind = TexKind::kRoad;
  m.seed = rng.Next();
  GreyColour(rng, 0.16, 0.32, 0.02, m.c0);  // asphalt
  GreyColour(rng, 0.42, 0.62, 0.04, m.c1);  // pavement
  m.freq = rng.Uniform(1.5, 4.0);
  m.detail = static_cast<float>(rng.Uniform(0.15, 0.3));
  m.road = road;
  return m;
}

Material FacadeMaterial(Pcg32& rng) {
  Material m;
  m.kind = TexKind::kFacade;
  m.seed = rng.Next();
  RandomColour(rng, m.c0);                  // wall
  GreyColour(rng, 0.05, 0.25, 0.05, m.c1);  // glass
  m.window = {rng.Uniform(1.0, 3.0), rng.Uniform(2.6, 3.4), 0.0};
  m.freq = rng.Uniform(0.5, 2.0);
  m.detail = static_cast<float>(rng.Uniform(0.1, 0.25));
  return m;
}

Material VegetationMaterial(Pcg32& rng) {
  Material m;
  m.kind = TexKind::kNoise;
  m.seed = rng.Next();
  const double g = rng.Uniform(0.25, 0.5);
  SetColour(m.c0, g * rng.Uniform(0.3, 0.6), g * rng.Uniform(0.5, 0.8),
            g * rng.Uniform(0.15, 0.35));
  SetColour(m.c1, g * rng.Uniform(0.8, 1.2), g * rng.Uniform(1.3, 1.8), g * rng.Uniform(0.4, 0.8));
  m.freq = rng.Uniform(2.0, 5.0);
  m.detail = static_cast<float>(rng.Uniform(0.2, 0.35));
  return m;
}

Material PlainMaterial(Pcg32& rng, double lo, double hi, double freq) {
  Material m;
  m.kind = TexKind::kNoise;
  m.seed = rng.Next();
  GreyColour(rng, lo, hi, 0.08, m.c0);
  GreyColour(rng, lo, hi, 0.08, m.c1);
  m.freq = freq;
  m.detail = static_cast<float>(rng.Uniform(0.1, 0.25));
  return m;
}

Rigid At(V3 centre, const M3& R = M3{}) { return {R, centre}; }

// Yaw by `rad` (|rad| <= 0.5), turned around (180 degrees more) when `reverse`.
M3 Heading(double rad, bool reverse) {
  M3 r = YawRotation(rad);
  if (!reverse) return r;
  M3 flip;
  flip.m[0][0] = -1, flip.m[2][2] = -1;
  return flip * r;
}

// Static scenery along one side (side = -1 left, +1 right) from x_edge outwards.
void AddSideScenery(Pcg32& rng, const SceneOptions& o, Scene& s, int side, double x_edge,
                    double z_far) {
  const double h = o.camera_height;
  double z = rng.Uniform(-15.0, -5.0);
  while (z < z_far) {
    const double length = rng.Uniform(5.0, 25.0);
    const double len = std::min(length, z_far - z);
    if (len < 1.0) break;
    const double r = rng.Uniform();
    const double setback = rng.Uniform(0.0, 3.0);
    V3 he;
    Material mat;
    if (r < 0.55) {  // building
      he = {rng.Uniform(3.0, 6.0), 0.5 * rng.Uniform(5.0, 16.0), 0.5 * len};
      mat = FacadeMaterial(rng);
    } else if (r < 0.8) {  // hedge or vegetation wall
      he = {rng.Uniform(0.5, 1.5), 0.5 * rng.Uniform(1.0, 4.0), 0.5 * len};
      mat = VegetationMaterial(rng);
    } else {  // fence or garden wall
      he = {0.1, 0.5 * rng.Uniform(0.8, 2.2), 0.5 * len};
      mat = PlainMaterial(rng, 0.35, 0.7, rng.Uniform(1.0, 3.0));
    }
    const V3 centre{side * (x_edge + setback + he.x), h - he.y, z + he.z};
    AddObject(s, ShapeKind::kBox, he, At(centre), Rigid{}, mat, 0, "scenery", nullptr);
    z += len + (rng.Bernoulli(0.35) ? rng.Uniform(2.0, 10.0) : 0.0);
  }
}

// Trees and poles on a pavement between x_in and x_out (absolute values) on one side.
void AddPavementScenery(Pcg32& rng, const SceneOptions& o, Scene& s, int side, double x_in,
                        double x_out, double z_far) {
  const double h = o.camera_height;
  const int trees = rng.UniformInt(0, 6), poles = rng.UniformInt(1, 5);
  for (int k = 0; k < trees; ++k) {
    const double x = side * rng.Uniform(x_in + 0.3, std::max(x_in + 0.4, x_out - 0.3));
    const double z = rng.Uniform(6.0, z_far);
    const double r = rng.Uniform(0.12, 0.25), hh = rng.Uniform(1.0, 2.0);
    AddObject(s, ShapeKind::kCylinder, {r, hh, r}, At({x, h - hh, z}), Rigid{},
              PlainMaterial(rng, 0.2, 0.35, 6.0), 0, "scenery", nullptr);
    const double crown = rng.Uniform(1.2, 2.5);
    AddObject(s, ShapeKind::kSphere, {crown, crown, crown}, At({x, h - 2 * hh - 0.7 * crown, z}),
              Rigid{}, VegetationMaterial(rng), 0, "scenery", nullptr);
  }
  for (int k = 0; k < poles; ++k) {
    const double x = side * (x_in + rng.Uniform(0.2, 0.6));
    const double z = rng.Uniform(6.0, z_far);
    const double r = rng.Uniform(0.05, 0.12), hh = rng.Uniform(1.5, 4.0);
    AddObject(s, ShapeKind::kPole, {r, hh, r}, At({x, h - hh, z}), Rigid{},
              PlainMaterial(rng, 0.3, 0.7, 4.0), 0, "scenery", nullptr);
  }
}

struct Slot {  // an occupied stretch of a lane
  double x, z0, z1;
};

// A z in [z_min, z_max] where a vehicle of half length hl at lane centre x does not overlap
// any slot (2 m gaps); false after 20 tries.
bool FindFreeZ(Pcg32& rng, const std::vector<Slot>& used, double x, double hl, double z_min,
               double z_max, double* z) {
  for (int attempt = 0; attempt < 20; ++attempt) {
    const double c = rng.Uniform(z_min, z_max);
    bool free = true;
    for (const Slot& sl : used)
      if (std::abs(sl.x - x) < 1.5 && c + hl + 2.0 > sl.z0 && c - hl - 2.0 < sl.z1) free = false;
    if (free) {
      *z = c;
      return true;
    }
  }
  return false;
}

V3 CarSize(Pcg32& rng, bool* van) {
  *van = rng.Bernoulli(0.2);
  if (*van) return {rng.Uniform(0.95, 1.05), rng.Uniform(1.0, 1.25), rng.Uniform(2.4, 2.9)};
  return {rng.Uniform(0.82, 0.95), rng.Uniform(0.7, 0.8), rng.Uniform(1.95, 2.35)};
}

// The road and what the traffic placement needs to know about it.
struct Road {
  RoadMarkings marks;
  int ego = 0;  // the camera's lane
  bool park_left = false, park_right = false;
  double pave_left = 0, pave_right = 0;  // pavement widths, m
  double z_traffic = 0;                  // farthest object position, m
  int next_id = 1;                       // next object id
  std::vector<Slot> used;                // occupied stretches of road
};

// Lanes 0..n-1 from the left, the first `oncoming` of them towards the camera; the camera
// drives near the centre of lane `ego`; optional parking strips; the road's material.
Road LayOutRoad(Pcg32& rng, const SceneOptions& o, Scene& s) {
  const DrivingOptions& d = o.driving;
  const double lw = d.lane_width;
  Road road;
  RoadMarkings& m = road.marks;
  m.lanes = rng.UniformInt(d.lanes_min, d.lanes_max);
  m.oncoming_lanes = m.lanes / 2;
  m.lane_width = lw;
  road.ego = rng.UniformInt(m.oncoming_lanes, m.lanes - 1);
  const double offset = rng.Uniform(-0.3, 0.3);
  m.road_left = -(road.ego + 0.5) * lw + offset;
  m.road_right = m.road_left + m.lanes * lw;
  road.park_left = rng.Bernoulli(0.5);
  road.park_right = rng.Bernoulli(0.5);
  m.asphalt_left = m.road_left - (road.park_left ? kParkingStripWidth : 0.0);
  m.asphalt_right = m.road_right + (road.park_right ? kParkingStripWidth : 0.0);
  s.ground_mat = RoadMaterial(rng, m);
  road.pave_left = rng.Uniform(1.5, 4.0);
  road.pave_right = rng.Uniform(1.5, 4.0);
  road.z_traffic = std::min(60.0, s.wall[0].c - 5.0);
  return road;
}

// Moving cars and vans in the lanes, oncoming or ahead.
void AddMovingCars(Pcg32& rng, const SceneOptions& o, Scene& s, Road& road,
                   std::vector<ObjectInfo>* infos) {
  const DrivingOptions& d = o.driving;
  const RoadMarkings& m = road.marks;
  const double ego_forward = s.c0_from_c1.t.z;
  const int moving = rng.UniformInt(d.moving_cars_min, d.moving_cars_max);
  for (int k = 0; k < moving; ++k) {
    bool van = false;
    const V3 he = CarSize(rng, &van);
    const bool oncoming = m.oncoming_lanes > 0 && rng.Bernoulli(d.oncoming_probability);
    const int lane = oncoming ? rng.UniformInt(0, m.oncoming_lanes - 1)
                              : rng.UniformInt(m.oncoming_lanes, m.lanes - 1);
    const double x = m.road_left + (lane + 0.5) * d.lane_width + rng.Uniform(-0.3, 0.3);
    const double speed = rng.Uniform(d.car_speed_min, d.car_speed_max) * d.motion_scale;
    // Cars ahead in the camera's lane keep a distance that the relative motion cannot close.
    // Oncoming cars start 15 m away (closer, their flow exceeds 100 px at the image edge).
    const double z_min = lane == road.ego ? 6.0 + he.z + std::max(0.0, ego_forward - speed)
                                          : (oncoming ? 15.0 : 4.0) + he.z;
    double z = 0;
    if (!FindFreeZ(rng, road.used, x, he.z, z_min, road.z_traffic, &z)) continue;
    road.used.push_back({x, z - he.z, z + he.z});
    const double heading = rng.Uniform(-2.0, 2.0) * kDegToRad;  // off the road's direction
    const double yaw_rate =
        rng.Uniform(-1.0, 1.0) * d.car_yaw_rate_max_deg * kDegToRad * d.motion_scale;
    const V3 centre{x, o.camera_height - he.y, z};
    Rigid motion;
    motion.R = YawRotation(yaw_rate);
    const double dir = oncoming ? -1.0 : 1.0;
    motion.t = centre - motion.R * centre + V3{dir * speed * heading, 0.0, dir * speed};
    AddObject(s, ShapeKind::kBox, he, At(centre, Heading(heading, oncoming)), motion,
              RandomMaterial(rng, o, 2.0), road.next_id++, van ? "van" : "car", infos);
  }
}

// Parked cars in the parking strips or at the road edges.
void AddParkedCars(Pcg32& rng, const SceneOptions& o, Scene& s, Road& road,
                   std::vector<ObjectInfo>* infos) {
  const DrivingOptions& d = o.driving;
  const RoadMarkings& m = road.marks;
  const int parked = rng.UniformInt(d.parked_cars_min, d.parked_cars_max);
  for (int k = 0; k < parked; ++k) {
    bool van = false;
    const V3 he = CarSize(rng, &van);
    const bool left = rng.Bernoulli(0.5);
    const bool strip = left ? road.park_left : road.park_right;
    // In the strip, or without one mostly on the pavement (0.5 m on the road).
    const double inset = strip ? 0.5 * kParkingStripWidth : he.x - 0.5;
    const double x = left ? m.road_left - inset : m.road_right + inset;
    double z = 0;
    if (!FindFreeZ(rng, road.used, x, he.z, 5.0 + he.z, road.z_traffic, &z)) continue;
    road.used.push_back({x, z - he.z, z + he.z});
    const double heading = rng.Uniform(-3.0, 3.0) * kDegToRad;
    AddObject(s, ShapeKind::kBox, he,
              At({x, o.camera_height - he.y, z}, Heading(heading, rng.Bernoulli(0.3))), Rigid{},
              RandomMaterial(rng, o, 2.0), road.next_id++, "parked_car", infos);
  }
}

// Pedestrians on the pavements and cyclists at the right road edge.
void AddPedestriansAndCyclists(Pcg32& rng, const SceneOptions& o, Scene& s, Road& road,
                               std::vector<ObjectInfo>* infos) {
  const DrivingOptions& d = o.driving;
  const RoadMarkings& m = road.marks;
  const double h = o.camera_height;
  const int pedestrians = rng.UniformInt(d.pedestrians_min, d.pedestrians_max);
  for (int k = 0; k < pedestrians; ++k) {
    const bool left = rng.Bernoulli(0.5);
    const double x = left ? m.asphalt_left - rng.Uniform(0.4, road.pave_left - 0.3)
                          : m.asphalt_right + rng.Uniform(0.4, road.pave_right - 0.3);
    const double r = rng.Uniform(0.22, 0.3), hh = rng.Uniform(0.8, 0.95);
    const double z = rng.Uniform(6.0, 40.0);
    const double walk = rng.Uniform(0.03, 0.2) * d.motion_scale * (rng.Bernoulli(0.5) ? 1.0 : -1.0);
    Rigid motion;
    motion.t = {rng.Uniform(-0.05, 0.05) * d.motion_scale, 0.0, walk};
    AddObject(s, ShapeKind::kCylinder, {r, hh, r}, At({x, h - hh, z}), motion,
              RandomMaterial(rng, o, 1.0), road.next_id++, "pedestrian", infos);
  }
  const int cyclists = rng.UniformInt(d.cyclists_min, d.cyclists_max);
  for (int k = 0; k < cyclists; ++k) {
    const V3 he{0.3, 0.85, 0.9};
    const double x = m.road_right - 0.7;
    double z = 0;
    if (!FindFreeZ(rng, road.used, x, he.z, 5.0, 40.0, &z)) continue;
    road.used.push_back({x, z - he.z, z + he.z});
    Rigid motion;
    motion.t = {0.0, 0.0, rng.Uniform(0.3, 0.8) * d.motion_scale};
    AddObject(s, ShapeKind::kBox, he, At({x, h - he.y, z}), motion, RandomMaterial(rng, o, 1.0),
              road.next_id++, "cyclist", infos);
  }
}

}  // namespace

void BuildDrivingContent(Pcg32& rng, const SceneOptions& o, Scene& s,
                         std::vector<ObjectInfo>* infos) {
  const double z_far = s.wall[0].c - 2.0;  // scenery stops before the background wall
  Road road = LayOutRoad(rng, o, s);
  const RoadMarkings& m = road.marks;
  AddSideScenery(rng, o, s, -1, -m.asphalt_left + road.pave_left, z_far);
  AddSideScenery(rng, o, s, +1, m.asphalt_right + road.pave_right, z_far);
  AddPavementScenery(rng, o, s, -1, -m.asphalt_left, -m.asphalt_left + road.pave_left, z_far);
  AddPavementScenery(rng, o, s, +1, m.asphalt_right, m.asphalt_right + road.pave_right, z_far);
  AddMovingCars(rng, o, s, road, infos);
  AddParkedCars(rng, o, s, road, infos);
  AddPedestriansAndCyclists(rng, o, s, road, infos);
}

}  // namespace dlf::synth::internal
