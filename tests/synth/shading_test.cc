// Shading and the photometric response (synth/src/shading.h) against closed forms and the
// standard library.
#include "../../synth/src/shading.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace dlf::synth::internal {
namespace {

Material FlatGrey(float v) {
  Material m;
  m.kind = TexKind::kFlat;
  for (int c = 0; c < 3; ++c) m.c0[c] = m.c1[c] = v;
  m.detail = 0;
  return m;
}

// A camera with f = 100 px at the origin, grey matte ground and wall, ambient 0.3, the light
// up and behind the camera (ground: n . l = 2 / sqrt(5), wall: 1 / sqrt(5)).
Scene LitScene() {
  Scene s;
  s.cam.fx = s.cam.fy = 100;
  s.cam.cx = 64;
  s.cam.cy = 32;
  s.w = 128;
  s.h = 64;
  s.ground_mat = FlatGrey(0.4f);
  s.wall_mat = FlatGrey(0.8f);
  s.light = Normalized({0, -1, -0.5});
  s.ambient = 0.3f;
  return s;
}

TEST(ShadingTest, MatteSurfacesFollowLambertPlusAmbient) {
  const Scene s = LitScene();
  float rgb[3];
  V3 local;
  // Ground point straight below the principal point, 10 m ahead (ray y = 0.165 per metre).
  const V3 dir{0, 0.165, 1};
  Shade(s, 0, Hit{10.0, kGround}, dir, rgb, &local);
  const float ground = 0.4f * (0.3f + 0.7f * static_cast<float>(2 / std::sqrt(5.0)));
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(rgb[c], ground, 1e-6);
  EXPECT_NEAR(local.x, 0, 1e-12);  // texture point (x, 0, z) of the world point
  EXPECT_EQ(local.y, 0);
  EXPECT_NEAR(local.z, 10, 1e-12);
  Shade(s, 0, Hit{50.0, kWall}, {0.1, -0.1, 1}, rgb, &local);
  const float wall = 0.8f * (0.3f + 0.7f * static_cast<float>(1 / std::sqrt(5.0)));
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(rgb[c], wall, 1e-6);
  EXPECT_NEAR(local.x, 5, 1e-12);  // texture point (x, y, 0)
  EXPECT_NEAR(local.y, -5, 1e-12);
  EXPECT_EQ(local.z, 0);
}

TEST(ShadingTest, SurfacesFacingAwayFromTheLightGetOnlyAmbient) {
  Scene s = LitScene();
  s.light = {0, 1, 0};  // from below the ground
  float rgb[3];
  Shade(s, 0, Hit{10.0, kGround}, {0, 0.165, 1}, rgb);
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(rgb[c], 0.4f * 0.3f, 1e-7);
}

TEST(ShadingTest, ObjectsAreShadedWithTheirNormalAndObjectFrameTexturePoint) {
  Scene s = LitScene();
  Material mat = FlatGrey(0.5f);
  AddObject(s, ShapeKind::kBox, {1, 1, 1}, Rigid{M3{}, {0, 0, 10}}, Rigid{}, mat, 1, "box",
            nullptr);
  float rgb[3];
  V3 local;
  Shade(s, 0, Hit{9.0, 0}, {0.05, 0.02, 1}, rgb, &local);  // the near face z = -1
  // Front face normal (0, 0, -1): n . l = 0.5 / sqrt(1.25).
  const float want = 0.5f * (0.3f + 0.7f * static_cast<float>(0.5 / std::sqrt(1.25)));
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(rgb[c], want, 1e-6);
  EXPECT_NEAR(local.x, 0.45, 1e-12);
  EXPECT_NEAR(local.y, 0.18, 1e-12);
  EXPECT_NEAR(local.z, -1, 1e-12);
}

TEST(ShadingTest, LightPatchScalesTheShadeAtItsCentre) {
  Scene s = LitScene();
  float plain[3], dark[3];
  const V3 dir{0, 0.165, 1};
  Shade(s, 0, Hit{10.0, kGround}, dir, plain);
  LightPatch lp;
  lp.centre[0] = lp.centre[1] = 10.0 * dir;
  lp.inv_radii = {1, 1, 1};
  lp.factor = 0.5f;
  s.patches.push_back(lp);
  Shade(s, 0, Hit{10.0, kGround}, dir, dark);
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(dark[c], 0.5f * plain[c], 1e-7);
  // Outside its ellipsoid it has no effect.
  Shade(s, 0, Hit{20.0, kGround}, {0, 0.0825, 1}, dark);  // 10 m from its centre
  s.patches.clear();
  Shade(s, 0, Hit{20.0, kGround}, {0, 0.0825, 1}, plain);
  for (int c = 0; c < 3; ++c) EXPECT_EQ(dark[c], plain[c]);
}

TEST(ShadingTest, SpecularHighlightPeaksInTheMirrorDirection) {
  Scene s = LitScene();
  s.ground_mat.specular = 0.5f;
  s.ground_mat.shininess_log2 = 4;
  const V3 dir{0, 0.165, 1};
  const V3 p = 10.0 * dir, view = Normalized(-1.0 * p), n{0, -1, 0};
  // Light mirrored about the ground normal: half vector = n, highlight = specular.
  s.light = Normalized(2 * Dot(n, view) * n - view);
  float rgb[3];
  Shade(s, 0, Hit{10.0, kGround}, dir, rgb);
  const float diffuse = 0.4f * (0.3f + 0.7f * static_cast<float>(Dot(n, s.light)));
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(rgb[c], diffuse + 0.5f, 1e-5);
  // Light from straight above: far from the mirror direction, the highlight is ~0.
  s.light = {0, -1, 0};
  Shade(s, 0, Hit{10.0, kGround}, dir, rgb);
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(rgb[c], 0.4f, 0.02);
}

TEST(ShadingTest, TheSameWorldPointLooksTheSameFromBothFrames) {
  Scene s = LitScene();
  s.ground_mat.kind = TexKind::kCheckers;
  s.ground_mat.c1[0] = s.ground_mat.c1[1] = s.ground_mat.c1[2] = 0.9f;
  s.ground_mat.freq = 0.25;                 // 4 m cells: resolved at both footprints (~1 m / pixel)
  s.c0_from_c1 = Rigid{M3{}, {0.3, 0, 1}};  // the camera moved 1 m forward, 0.3 m right
  s.c1_from_c0 = s.c0_from_c1.Inverse();
  for (double x : {-2.3, 0.4, 5.1}) {  // cells of both colours
    const V3 p0{x, 1.65, 12.5};        // a ground point, camera-t frame
    const V3 p1 = s.c1_from_c0 * p0;
    float rgb0[3], rgb1[3];
    V3 l0, l1;
    Shade(s, 0, Hit{p0.z, kGround}, (1.0 / p0.z) * p0, rgb0, &l0);
    Shade(s, 1, Hit{p1.z, kGround}, (1.0 / p1.z) * p1, rgb1, &l1);
    EXPECT_NEAR(l1.x, l0.x, 1e-12);
    EXPECT_NEAR(l1.z, l0.z, 1e-12);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(rgb1[c], rgb0[c], 1e-6) << x;
  }
}

TEST(ShadingTest, Log2PortableMatchesStdLog2) {
  std::vector<double> xs = {1e-300, 3e-200, 1e-10, 0.001, 0.1, 0.5,   0.75, 1.0,
                            1.5,    2.0,    3.0,   10.0,  1e5, 1e100, 5e307};
  for (int i = 1; i <= 1024; ++i) xs.push_back(i / 1024.0);  // the gamma table's inputs
  for (double x : xs)
    EXPECT_NEAR(Log2Portable(x), std::log2(x), 1e-12 * std::max(1.0, std::abs(std::log2(x)))) << x;
  for (int k = -1000; k <= 1000; k += 37) EXPECT_NEAR(Log2Portable(std::ldexp(1.0, k)), k, 1e-12);
}

TEST(ShadingTest, Exp2PortableMatchesStdExp2AndIsExactAtIntegers) {
  for (double y = -60; y <= 60; y += 0.173)
    EXPECT_NEAR(Exp2Portable(y), std::exp2(y), 1e-12 * std::exp2(y)) << y;
  for (int k = -1000; k <= 1000; k += 37) EXPECT_EQ(Exp2Portable(k), std::ldexp(1.0, k)) << k;
}

TEST(ShadingTest, Log2AndExp2PortableRoundTrip) {
  for (double x = 1e-6; x < 1e6; x *= 1.37)
    EXPECT_NEAR(Exp2Portable(Log2Portable(x)), x, 1e-12 * x) << x;
  for (double y = -30; y <= 30; y += 0.37)
    EXPECT_NEAR(Log2Portable(Exp2Portable(y)), y, 1e-12 * std::max(1.0, std::abs(y))) << y;
}

TEST(ShadingTest, ToByteMapsZeroAndOneToBlackAndWhite) {
  const Photometric ph;  // identity: gain 1, bias 0, no gamma, no noise
  EXPECT_EQ(ToByte(0.0f, ph, 0, 0, 0, 0), 0);
  EXPECT_EQ(ToByte(1.0f, ph, 0, 0, 0, 0), 255);
  EXPECT_EQ(ToByte(-0.5f, ph, 0, 0, 0, 0), 0);  // clamped
  EXPECT_EQ(ToByte(1.7f, ph, 0, 0, 0, 0), 255);
  EXPECT_EQ(ToByte(0.5f, ph, 0, 0, 0, 0), 128);  // 127.5 rounds away from zero
  for (int k = 0; k <= 255; ++k) ASSERT_EQ(ToByte(k / 255.0f, ph, 3, 4, 1, 0), k) << k;
}

TEST(ShadingTest, ToByteAppliesGainBiasAndGamma) {
  Photometric ph;
  ph.gain = 0.5f;
  ph.bias = 0.25f;
  EXPECT_EQ(ToByte(0.5f, ph, 0, 0, 0, 0), 128);  // 0.5 * 255
  EXPECT_EQ(ToByte(1.0f, ph, 0, 0, 0, 0), 191);  // 0.75 * 255 = 191.25
  EXPECT_EQ(ToByte(0.0f, ph, 0, 0, 0, 0), 64);   // 0.25 * 255 = 63.75
  Photometric g;
  g.use_gamma = true;
  for (int i = 0; i <= 1024; ++i) g.gamma_lut[i] = static_cast<float>((i / 1024.0) * (i / 1024.0));
  EXPECT_EQ(ToByte(0.5f, g, 0, 0, 0, 0), 64);  // 0.25 * 255 = 63.75
  EXPECT_EQ(ToByte(1.0f, g, 0, 0, 0, 0), 255);
  EXPECT_EQ(ToByte(0.0f, g, 0, 0, 0, 0), 0);
  EXPECT_EQ(ToByte(0.3f, g, 0, 0, 0, 0), 23);  // 0.09 * 255 = 22.95 (LUT interpolation)
}

TEST(ShadingTest, ToByteNoiseIsDeterministicWithTheRequestedSigma) {
  Photometric ph;
  ph.noise = 3.0f;
  ph.noise_seed = 99;
  double sum = 0, sum2 = 0;
  int n = 0, same_other_seed = 0;
  Photometric other = ph;
  other.noise_seed = 100;
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x) {
      const int v = ToByte(0.5f, ph, x, y, 0, 0);
      ASSERT_EQ(v, ToByte(0.5f, ph, x, y, 0, 0));
      same_other_seed += v == ToByte(0.5f, other, x, y, 0, 0);
      const double e = v - 127.5;
      sum += e, sum2 += e * e, ++n;
    }
  const double mean = sum / n, sigma = std::sqrt(sum2 / n - mean * mean);
  EXPECT_NEAR(mean, 0.0, 0.2);
  EXPECT_NEAR(sigma, 3.0, 0.2);  // sqrt(9 + 1/12) with the rounding
  EXPECT_LT(same_other_seed, n / 2);
}

}  // namespace
}  // namespace dlf::synth::internal
