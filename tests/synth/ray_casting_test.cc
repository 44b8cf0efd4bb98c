// Ray casting through the generator's scenes (synth/src/ray_casting.h) against analytic
// intersections and a brute-force caster.
#include "../../synth/src/ray_casting.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace dlf::synth::internal {
namespace {

constexpr int kW = 128, kH = 64;

// A 128 x 64 camera (f = 100 px, principal point at pixel (64, 32)) that does not move, the
// ground 1.65 m below it and the wall at 50 m: no objects, no tile lists yet.
Scene EmptyScene() {
  Scene s;
  s.cam.fx = s.cam.fy = 100;
  s.cam.cx = 64;
  s.cam.cy = 32;
  s.cam.baseline = 0.5;
  s.w = kW;
  s.h = kH;
  for (int f = 0; f < 2; ++f) {
    s.ground[f] = {{0, 1, 0}, 1.65};
    s.wall[f] = {{0, 0, 1}, 50.0};
  }
  return s;
}

void BuildTileLists(Scene& s) {
  s.tiles_x = (s.w + kTile - 1) / kTile;
  s.tiles_y = (s.h + kTile - 1) / kTile;
  for (int f = 0; f < 2; ++f) {
    for (Object& ob : s.objects) ComputeRect(s, ob, f);
    BuildTiles(s, f);
  }
}

Rigid At(V3 t) { return Rigid{M3{}, t}; }

// Entry distance of o + t d into the sphere |x - c| <= r: the smaller root of the quadratic.
double SphereEntry(V3 o, V3 d, V3 c, double r) {
  const V3 oc = o - c;
  const double a = Dot(d, d), b = 2 * Dot(oc, d), k = Dot(oc, oc) - r * r;
  return (-b - std::sqrt(b * b - 4 * a * k)) / (2 * a);
}

TEST(RayCastingTest, BoxIsEnteredAtTheAnalyticDistance) {
  const V3 he{1, 2, 3};
  // Along the optical axis from 10 m in front of the centre: the near face, 10 - 3 m away.
  EXPECT_DOUBLE_EQ(IntersectBox({0, 0, -10}, {0, 0, 1}, he), 7.0);
  // A direction of length 2 halves the parameter.
  EXPECT_DOUBLE_EQ(IntersectBox({0, 0, -10}, {0, 0, 2}, he), 3.5);
  // Slightly oblique, still through the near face at z = -3 (x = 0.7 there).
  EXPECT_DOUBLE_EQ(IntersectBox({0, 0, -10}, {0.1, 0, 1}, he), 7.0);
  // Along x into the side face at x = -1.
  EXPECT_DOUBLE_EQ(IntersectBox({-5, 0.5, 0.5}, {1, 0, 0}, he), 4.0);
  // Beside the box, too steep, behind the origin, origin inside: missed.
  EXPECT_EQ(IntersectBox({5, 0, -10}, {0, 0, 1}, he), kInf);
  EXPECT_EQ(IntersectBox({0, 0, -10}, {0.5, 0, 1}, he), kInf);  // leaves |x| <= 1 at t = 2
  EXPECT_EQ(IntersectBox({0, 0, 10}, {0, 0, 1}, he), kInf);
  EXPECT_EQ(IntersectBox({0, 0, 0}, {0, 0, 1}, he), kInf);
}

TEST(RayCastingTest, SphereIsEnteredAtDistanceMinusRadius) {
  for (double r : {0.3, 1.0, 2.5})
    for (double z : {5.0, 20.0, 80.0}) {
      EXPECT_NEAR(IntersectSphere({0, 0, -z}, {0, 0, 1}, r), z - r, 1e-12 * z);
      EXPECT_NEAR(IntersectSphere({0, 0, -z}, {0, 0, 4}, r), (z - r) / 4, 1e-12 * z);
    }
  // Off-axis: the chord at 0.6 from the centre enters 0.8 before the centre plane.
  EXPECT_NEAR(IntersectSphere({0.6, 0, -10}, {0, 0, 1}, 1.0), 9.2, 1e-12);
  EXPECT_EQ(IntersectSphere({1.5, 0, -10}, {0, 0, 1}, 1.0), kInf);  // beside it
  EXPECT_EQ(IntersectSphere({0, 0, 10}, {0, 0, 1}, 1.0), kInf);     // behind
  EXPECT_EQ(IntersectSphere({0, 0, 0.5}, {0, 0, 1}, 1.0), kInf);    // inside
}

TEST(RayCastingTest, CylinderIsEnteredThroughItsSideOrCap) {
  const double r = 1.0, hh = 2.0;
  EXPECT_NEAR(IntersectCylinder({0, 0, -10}, {0, 0, 1}, r, hh), 9.0, 1e-12);  // side
  // A horizontal, off-axis, oblique ray at y = 1.5: the circle of radius r in the xz plane.
  EXPECT_NEAR(IntersectCylinder({0.3, 1.5, -10}, {0.02, 0, 1}, r, hh),
              SphereEntry({0.3, 0, -10}, {0.02, 0, 1}, {}, r), 1e-12);
  EXPECT_DOUBLE_EQ(IntersectCylinder({0.5, 10, 0}, {0, -1, 0}, r, hh), 8.0);  // top cap
  EXPECT_DOUBLE_EQ(IntersectCylinder({0.5, -10, 0}, {0, 1, 0}, r, hh), 8.0);  // bottom cap
  EXPECT_EQ(IntersectCylinder({2, 10, 0}, {0, -1, 0}, r, hh), kInf);          // parallel, outside
  EXPECT_EQ(IntersectCylinder({0, 3, -10}, {0, 0, 1}, r, hh), kInf);          // above the cap
  EXPECT_EQ(IntersectCylinder({0, 0, 0}, {0, 0, 1}, r, hh), kInf);            // inside
}

TEST(RayCastingTest, LocalNormalIsTheOutwardFaceNormal) {
  Object box;
  box.kind = ShapeKind::kBox;
  box.he = {1, 2, 3};
  auto expect = [](V3 n, V3 want) {
    EXPECT_NEAR(n.x, want.x, 1e-12);
    EXPECT_NEAR(n.y, want.y, 1e-12);
    EXPECT_NEAR(n.z, want.z, 1e-12);
  };
  expect(LocalNormal(box, {1, 0.5, 0.5}), {1, 0, 0});
  expect(LocalNormal(box, {0.2, -2, 1}), {0, -1, 0});
  expect(LocalNormal(box, {0.2, 0.5, -3}), {0, 0, -1});
  Object sphere;
  sphere.kind = ShapeKind::kSphere;
  sphere.he = {2, 2, 2};
  expect(LocalNormal(sphere, {0, 0, -2}), {0, 0, -1});
  expect(LocalNormal(sphere, {1.2, 1.6, 0}), {0.6, 0.8, 0});
  Object cyl;
  cyl.kind = ShapeKind::kCylinder;
  cyl.he = {1, 2, 1};
  expect(LocalNormal(cyl, {0.6, 0.5, -0.8}), {0.6, 0, -0.8});  // side
  expect(LocalNormal(cyl, {0.2, 2, 0.1}), {0, 1, 0});          // top cap
}

TEST(RayCastingTest, CastRayFindsTheNearestSurfaceAndItsDepth) {
  Scene s = EmptyScene();
  Material mat;
  // A 2 m cube 10 m ahead (index 0), a sphere of radius 3 at 20 m (index 1), both moving +2 m
  // along x between t and t+1.
  AddObject(s, ShapeKind::kBox, {1, 1, 1}, At({0, 0, 10}), At({2, 0, 0}), mat, 1, "box", nullptr);
  AddObject(s, ShapeKind::kSphere, {3, 3, 3}, At({0, 0, 20}), At({2, 0, 0}), mat, 2, "sphere",
            nullptr);
  BuildTileLists(s);

  Hit h = CastRay(s, 0, 64, 32);  // the optical axis: the cube's near face
  EXPECT_EQ(h.surface, 0);
  EXPECT_EQ(s.objects[h.surface].id, 1);
  EXPECT_DOUBLE_EQ(h.z, 9.0);
  h = CastRay(s, 0, 75, 32);  // x = 0.99 at z = 9: still the cube
  EXPECT_EQ(h.surface, 0);
  EXPECT_DOUBLE_EQ(h.z, 9.0);
  h = CastRay(s, 0, 78, 32);  // past the cube, into the sphere
  EXPECT_EQ(h.surface, 1);
  EXPECT_NEAR(h.z, SphereEntry({}, RayDir(s.cam, 78, 32), {0, 0, 20}, 3), 1e-9);
  h = CastRay(s, 0, 0, 0);  // up and left: the wall
  EXPECT_EQ(h.surface, kWall);
  EXPECT_DOUBLE_EQ(h.z, 50.0);
  h = CastRay(s, 0, 64, 63);  // down: the ground, Z = fy * 1.65 / (y - cy)
  EXPECT_EQ(h.surface, kGround);
  EXPECT_NEAR(h.z, 100 * 1.65 / 31, 1e-12);

  // At t+1 the cube has moved to x in [1, 3]: the axis sees the sphere, x = 2 sees the cube.
  h = CastRay(s, 1, 64, 32);
  EXPECT_EQ(h.surface, 1);
  EXPECT_NEAR(h.z, SphereEntry({}, {0, 0, 1}, {2, 0, 20}, 3), 1e-9);
  h = CastRay(s, 1, 64 + 100 * 2.0 / 9, 32);
  EXPECT_EQ(h.surface, 0);
  EXPECT_NEAR(h.z, 9.0, 1e-12);
}

TEST(RayCastingTest, ComputeRectBoundsTheProjectionAndFlagsObjectsOutsideTheImage) {
  Scene s = EmptyScene();
  Material mat;
  AddObject(s, ShapeKind::kBox, {1, 1, 1}, At({0, 0, 10}), Rigid{}, mat, 1, "in", nullptr);
  AddObject(s, ShapeKind::kBox, {1, 1, 1}, At({100, 0, 10}), Rigid{}, mat, 2, "out", nullptr);
  AddObject(s, ShapeKind::kBox, {1, 1, 1}, At({0, 0, 0.5}), Rigid{}, mat, 3, "near", nullptr);
  BuildTileLists(s);
  const Object& in = s.objects[0];
  EXPECT_DOUBLE_EQ(in.zmin[0], 10 - std::sqrt(3.0));
  // Its projection spans about x 64 +- 21, y 32 +- 21: tiles 2..5 by 0..3 at least.
  EXPECT_LE(in.rect[0][0], 2);
  EXPECT_GE(in.rect[0][2], 5);
  EXPECT_LE(in.rect[0][1], 0);
  EXPECT_GE(in.rect[0][3], 3);
  EXPECT_EQ(s.objects[1].rect[0][2], -1);  // fully outside: in no tile
  const Object& near = s.objects[2];       // reaches the camera plane: every tile
  EXPECT_EQ(near.zmin[0], 0);
  EXPECT_EQ(near.rect[0][0], 0);
  EXPECT_EQ(near.rect[0][1], 0);
  EXPECT_EQ(near.rect[0][2], s.tiles_x - 1);
  EXPECT_EQ(near.rect[0][3], s.tiles_y - 1);
}

TEST(RayCastingTest, TileListsAreSortedByDepthAndMatchTheRects) {
  SceneOptions o = ProfileScene(SceneProfile::kHard);
  o.width = 160;
  o.height = 64;
  const Scene s = BuildScene(3, o, nullptr);
  ASSERT_GT(s.objects.size(), 0u);
  for (int f = 0; f < 2; ++f) {
    ASSERT_EQ(s.tile_start[f].size(), static_cast<size_t>(s.tiles_x * s.tiles_y + 1));
    for (int t = 0; t < s.tiles_x * s.tiles_y; ++t) {
      const int tx = t % s.tiles_x, ty = t / s.tiles_x;
      for (int i = s.tile_start[f][t]; i < s.tile_start[f][t + 1]; ++i) {
        const Object& ob = s.objects[s.tile_items[f][i]];
        EXPECT_TRUE(tx >= ob.rect[f][0] && tx <= ob.rect[f][2] && ty >= ob.rect[f][1] &&
                    ty <= ob.rect[f][3]);
        if (i > s.tile_start[f][t]) {
          EXPECT_LE(s.objects[s.tile_items[f][i - 1]].zmin[f], ob.zmin[f]);
        }
      }
    }
  }
}

// The tile lists are only an acceleration: through every pixel, CastRay finds the depth that
// testing every surface finds.
TEST(RayCastingTest, CastRayAgreesWithBruteForceEverywhere) {
  for (SceneProfile profile : {SceneProfile::kHard, SceneProfile::kDriving}) {
    SceneOptions o = ProfileScene(profile);
    o.width = 320;
    o.height = 96;
    std::vector<ObjectInfo> infos;
    const Scene s = BuildScene(5, o, &infos);
    ASSERT_GT(s.objects.size(), 0u);
    int on_objects = 0;
    for (int f = 0; f < 2; ++f)
      for (int y = 0; y < o.height; ++y)
        for (int x = 0; x < o.width; ++x) {
          const Hit h = CastRay(s, f, x, y);
          ASSERT_EQ(h.z, CastRayFrom(s, f, {0, 0, 0}, RayDir(s.cam, x, y)))
              << "frame " << f << " pixel " << x << "," << y;
          on_objects += h.surface >= 0;
        }
    EXPECT_GT(on_objects, 0);
  }
}

TEST(RayCastingTest, CastRayFromAnyOriginMeetsThePlanesAnalytically) {
  const Scene s = EmptyScene();
  // From 1 m above the camera straight down: the ground 2.65 m below.
  EXPECT_NEAR(CastRayFrom(s, 0, {3, -1, 7}, {0, 1, 0}), 2.65, 1e-12);
  // From 10 m ahead towards the wall, 40 m on; a direction of length 2 halves it.
  EXPECT_NEAR(CastRayFrom(s, 0, {0, 0, 10}, {0, 0, 2}), 20.0, 1e-12);
  // Upwards and parallel to the wall: nothing.
  EXPECT_EQ(CastRayFrom(s, 0, {0, 0, 0}, {0, -1, 0}), kInf);
}

TEST(RayCastingTest, RaycastLidarPointsLieOnTheSurfacesTheyProjectTo) {
  Scene s = EmptyScene();
  Material mat;
  AddObject(s, ShapeKind::kBox, {1, 1, 1}, At({0, 0, 10}), Rigid{}, mat, 1, "box", nullptr);
  BuildTileLists(s);
  LidarOptions o;
  o.pattern = LidarOptions::Pattern::kRaycast;
  o.num_points = 500;
  auto d = RaycastLidar(s, 0, o, 1);
  ASSERT_TRUE(d.ok()) << d.message();
  EXPECT_EQ(d->width, kW);
  EXPECT_EQ(d->height, kH);
  ASSERT_GT(d->points.size(), 100u);
  EXPECT_LE(d->points.size(), 515u);
  int on_box = 0;
  for (const LidarPoint& p : d->points) {
    // Projects to its pixel, disparity fx * B / Z.
    EXPECT_NEAR(p.x, 100 * p.X / p.Z + 64, 0.5 + 1e-3);
    EXPECT_NEAR(p.y, 100 * p.Y / p.Z + 32, 0.5 + 1e-3);
    EXPECT_EQ(p.x, std::round(p.x));  // on the pixel grid
    EXPECT_NEAR(p.d, 100 * 0.5 / p.Z, 1e-4 * p.d);
    // On the ground (Y = 1.65), the wall (Z = 50) or the cube's surface.
    const bool ground = std::abs(p.Y - 1.65) < 1e-4, wall = std::abs(p.Z - 50) < 1e-3;
    const double m = std::max({std::abs(p.X), std::abs(p.Y), std::abs(p.Z - 10)});
    const bool box = std::abs(m - 1) < 1e-4;
    EXPECT_TRUE(ground || wall || box) << p.X << "," << p.Y << "," << p.Z;
    on_box += box;
  }
  EXPECT_GT(on_box, 0);
  o.num_points = 5;  // out of range
  EXPECT_FALSE(RaycastLidar(s, 0, o, 1).ok());
}

}  // namespace
}  // namespace dlf::synth::internal
