// The generator's procedural textures (synth/src/texture.h) against their documented ranges
// and closed forms.
#include "../../synth/src/texture.h"

#include "../../synth/src/synth_random.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace dlf::synth::internal {
namespace {

// Points spread over [-50, 50)^3 (negative coordinates included: floor, not truncation).
std::vector<V3> SamplePoints(int n) {
  Pcg32 rng(42);
  std::vector<V3> p(n);
  for (V3& v : p) v = {rng.Uniform(-50, 50), rng.Uniform(-50, 50), rng.Uniform(-50, 50)};
  return p;
}

Material Flat(float r, float g, float b) {
  Material m;
  m.kind = TexKind::kFlat;
  m.c0[0] = m.c1[0] = r;
  m.c0[1] = m.c1[1] = g;
  m.c0[2] = m.c1[2] = b;
  m.detail = 0;
  return m;
}

TEST(TextureTest, ValueNoiseEqualsTheLatticeHashAtLatticePoints) {
  for (uint32_t seed : {0u, 7u, 0xdeadbeefU})
    for (int x = -3; x <= 3; ++x)
      for (int y = -3; y <= 3; ++y)
        for (int z = -3; z <= 3; ++z)
          ASSERT_EQ(ValueNoise({double(x), double(y), double(z)}, seed),
                    HashToUnit(Hash3(x, y, z, seed)))
              << x << "," << y << "," << z << " seed " << seed;
}

TEST(TextureTest, ValueNoiseIsInRangeDeterministicAndContinuous) {
  float lo = 1, hi = 0;
  double sum = 0;
  const std::vector<V3> pts = SamplePoints(20000);
  for (const V3& p : pts) {
    const float v = ValueNoise(p, 5);
    ASSERT_GE(v, 0.0f);
    ASSERT_LT(v, 1.0f);
    ASSERT_EQ(v, ValueNoise(p, 5));  // a pure function of (p, seed)
    // Continuous: smoothstep interpolation has slope <= 1.5 per unit, so a 1e-6 step moves it
    // by far less than 1e-4 (also across the cell faces at negative coordinates).
    ASSERT_NEAR(ValueNoise(p + V3{1e-6, -1e-6, 1e-6}, 5), v, 1e-4);
    lo = std::min(lo, v), hi = std::max(hi, v);
    sum += v;
  }
  EXPECT_LT(lo, 0.1f);
  EXPECT_GT(hi, 0.9f);
  EXPECT_NEAR(sum / pts.size(), 0.5, 0.02);
  for (double x : {-2.0, -1.0, 0.0, 1.0})  // across integer cell boundaries
    EXPECT_NEAR(ValueNoise({x - 1e-9, 0.3, 0.7}, 9), ValueNoise({x + 1e-9, 0.3, 0.7}, 9), 1e-6);
  // Another seed is another field.
  int same = 0;
  for (const V3& p : pts) same += ValueNoise(p, 5) == ValueNoise(p, 6);
  EXPECT_LT(same, 100);
}

TEST(TextureTest, FbmIsInRangeWithMeanOneHalfAndDeterministic) {
  double sum = 0;
  const std::vector<V3> pts = SamplePoints(5000);
  for (const V3& p : pts) {
    const float v = Fbm(p, 0.7, 6, 0.0, 11);
    ASSERT_GE(v, 0.0f);
    ASSERT_LE(v, 1.0f);
    ASSERT_EQ(v, Fbm(p, 0.7, 6, 0.0, 11));
    sum += v;
  }
  EXPECT_NEAR(sum / pts.size(), 0.5, 0.02);
}

TEST(TextureTest, FbmOfOneVisibleOctaveIsTheValueNoise) {
  for (const V3& p : SamplePoints(200)) ASSERT_EQ(Fbm(p, 2.0, 1, 0.0, 3), ValueNoise(2.0 * p, 3));
}

TEST(TextureTest, FbmFadesToOneHalfBelowThePixelFootprint) {
  // 1 cycle/m at 1 m/pixel: one cycle per pixel, far below the 2-pixel cut-off.
  for (const V3& p : SamplePoints(200)) ASSERT_EQ(Fbm(p, 1.0, 6, 1.0, 3), 0.5f);
  // Finer footprints keep the pattern: it varies.
  float lo = 1, hi = 0;
  for (const V3& p : SamplePoints(200)) {
    const float v = Fbm(p, 1.0, 6, 0.01, 3);
    lo = std::min(lo, v), hi = std::max(hi, v);
  }
  EXPECT_GT(hi - lo, 0.3f);
}

TEST(TextureTest, LineCoverageIsOneOnTheLineAndZeroFarFromIt) {
  const double hw = 0.075, fp = 0.01;
  EXPECT_EQ(LineCoverage(0.0, hw, fp), 1.0f);
  EXPECT_EQ(LineCoverage(0.05, hw, fp), 1.0f);
  EXPECT_NEAR(LineCoverage(hw, hw, fp), 0.5f, 1e-6);  // the edge: half the footprint covered
  EXPECT_NEAR(LineCoverage(-hw, hw, fp), 0.5f, 1e-6);
  EXPECT_EQ(LineCoverage(0.2, hw, fp), 0.0f);
  EXPECT_EQ(LineCoverage(-5.0, hw, fp), 0.0f);
  // Monotone in |dist|, symmetric.
  float prev = 1;
  for (double d = 0; d < 0.2; d += 0.001) {
    const float c = LineCoverage(d, hw, fp);
    ASSERT_LE(c, prev);
    ASSERT_EQ(c, LineCoverage(-d, hw, fp));
    prev = c;
  }
  // A footprint of 0 is a hard step.
  EXPECT_EQ(LineCoverage(0.0749, hw, 0.0), 1.0f);
  EXPECT_EQ(LineCoverage(0.0751, hw, 0.0), 0.0f);
}

TEST(TextureTest, FlatCheckersAndGradientGiveTheirColours) {
  float rgb[3];
  Material flat = Flat(0.2f, 0.4f, 0.6f);
  EvalTexture(flat, {3.1, -7.2, 0.4}, 0.001, rgb);
  EXPECT_FLOAT_EQ(rgb[0], 0.2f);
  EXPECT_FLOAT_EQ(rgb[1], 0.4f);
  EXPECT_FLOAT_EQ(rgb[2], 0.6f);

  Material ch = Flat(0.1f, 0.1f, 0.1f);
  ch.kind = TexKind::kCheckers;
  ch.c1[0] = ch.c1[1] = ch.c1[2] = 0.9f;
  ch.freq = 1.0;                                 // unit cells
  EvalTexture(ch, {0.5, 0.5, 0.5}, 0.001, rgb);  // cell (0, 0, 0): even
  EXPECT_FLOAT_EQ(rgb[0], 0.1f);
  EvalTexture(ch, {1.5, 0.5, 0.5}, 0.001, rgb);  // cell (1, 0, 0): odd
  EXPECT_FLOAT_EQ(rgb[0], 0.9f);
  EvalTexture(ch, {-0.5, 0.5, 0.5}, 0.001, rgb);  // cell (-1, 0, 0): odd
  EXPECT_FLOAT_EQ(rgb[0], 0.9f);
  EvalTexture(ch, {1.5, 1.5, 0.5}, 0.001, rgb);  // cell (1, 1, 0): even
  EXPECT_FLOAT_EQ(rgb[0], 0.1f);
  EvalTexture(ch, {1.5, 0.5, 0.5}, 10.0, rgb);  // unresolved: the mean
  EXPECT_FLOAT_EQ(rgb[0], 0.5f);

  Material gr = ch;
  gr.kind = TexKind::kGradient;
  gr.dir = {1, 0, 0};
  gr.extent = 2.0;
  EvalTexture(gr, {-2.0, 5, 5}, 0.001, rgb);
  EXPECT_FLOAT_EQ(rgb[0], 0.1f);
  EvalTexture(gr, {0.0, 5, 5}, 0.001, rgb);
  EXPECT_FLOAT_EQ(rgb[0], 0.5f);
  EvalTexture(gr, {1.0, 5, 5}, 0.001, rgb);
  EXPECT_FLOAT_EQ(rgb[0], 0.7f);
  EvalTexture(gr, {30.0, 5, 5}, 0.001, rgb);  // clamped beyond the extent
  EXPECT_FLOAT_EQ(rgb[0], 0.9f);
}

TEST(TextureTest, StripesFadeToTheMeanColourBelowThePixelFootprint) {
  Material st = Flat(0.0f, 0.0f, 0.0f);
  st.kind = TexKind::kStripes;
  st.c1[0] = st.c1[1] = st.c1[2] = 1.0f;
  st.dir = {1, 0, 0};
  st.freq = 2.0;  // 0.5 m period
  float rgb[3];
  EvalTexture(st, {0.0, 0, 0}, 0.001, rgb);  // s = 0: tri = 0 -> c0
  EXPECT_FLOAT_EQ(rgb[0], 0.0f);
  EvalTexture(st, {0.25, 0, 0}, 0.001, rgb);  // s = 0.5: tri = 1 -> c1
  EXPECT_FLOAT_EQ(rgb[0], 1.0f);
  EvalTexture(st, {0.25, 0, 0}, 1.0, rgb);  // 2 cycles per pixel: invisible
  EXPECT_FLOAT_EQ(rgb[0], 0.5f);
}

TEST(TextureTest, RoadHasLaneLinesDashesAndPavementJoints) {
  Material road = Flat(0.3f, 0.3f, 0.3f);  // asphalt c0
  road.kind = TexKind::kRoad;
  road.c1[0] = road.c1[1] = road.c1[2] = 0.6f;  // pavement
  road.freq = 3.0;
  const RoadMarkings& r = road.road;  // defaults: 3 lanes of 3.5 m from -5.25, 1 oncoming
  const double fp = 0.002;
  float rgb[3];
  // Mid-lane: plain asphalt (no detail layer).
  EvalTexture(road, {r.road_left + 0.5 * r.lane_width, 0, 4.0}, fp, rgb);
  EXPECT_FLOAT_EQ(rgb[0], 0.3f);
  // Solid lines: the road edges and the direction separator, at any z.
  for (double z : {1.0, 6.0, 47.0}) {
    for (double x : {r.road_left, r.road_left + r.lane_width, r.road_right}) {
      EvalTexture(road, {x, 0, z}, fp, rgb);
      EXPECT_NEAR(rgb[1], 0.85f, 1e-6) << x << "," << z;
    }
  }
  // Dashed line between the two same-direction lanes: 3 m painted, 9 m gap.
  const double dashed = r.road_left + 2 * r.lane_width;
  EvalTexture(road, {dashed, 0, 1.0}, fp, rgb);
  EXPECT_NEAR(rgb[0], 0.85f, 1e-6);
  EvalTexture(road, {dashed, 0, 6.0}, fp, rgb);
  EXPECT_FLOAT_EQ(rgb[0], 0.3f);
  // Pavement beyond the asphalt: slab colour, darker (x 0.65) on the 0.6 m joints.
  EvalTexture(road, {6.3, 0, 0.3}, fp, rgb);
  EXPECT_FLOAT_EQ(rgb[2], 0.6f);
  EvalTexture(road, {6.0, 0, 0.3}, fp, rgb);
  EXPECT_NEAR(rgb[2], 0.6f * 0.65f, 1e-6);
}

TEST(TextureTest, DetailNoiseStaysWithinItsAmplitude) {
  Material m = Flat(0.5f, 0.5f, 0.5f);
  m.detail = 0.2f;
  m.freq = 1.0;
  m.seed = 77;
  float lo = 10, hi = -10;
  for (const V3& p : SamplePoints(2000)) {
    float rgb[3];
    EvalTexture(m, p, 0.001, rgb);
    ASSERT_EQ(rgb[0], rgb[1]);
    lo = std::min(lo, rgb[0]), hi = std::max(hi, rgb[0]);
  }
  // rgb = 0.5 * (1 + detail * (Fbm - 0.5) * 2.5), Fbm in [0, 1].
  EXPECT_GE(lo, 0.5f * (1 - 1.25f * 0.2f) - 1e-6f);
  EXPECT_LE(hi, 0.5f * (1 + 1.25f * 0.2f) + 1e-6f);
  EXPECT_GT(hi - lo, 0.05f);  // and it is there
}

}  // namespace
}  // namespace dlf::synth::internal
