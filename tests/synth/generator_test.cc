#include <dlf/synth/generator.h>

#include <dlf/core/statistics.h>
#include <dlf/synth/dataset_writer.h>

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstring>

namespace dlf::synth {
namespace {

GeneratorOptions SmallOptions(SceneProfile profile = SceneProfile::kDriving) {
  GeneratorOptions o;
  o.scene = ProfileScene(profile);
  o.scene.width = 320;
  o.scene.height = 96;
  o.lidar.num_points = 500;
  return o;
}

bool SameBytes(const cv::Mat& a, const cv::Mat& b) {
  if (a.size() != b.size() || a.type() != b.type()) return false;
  const size_t row = a.cols * a.elemSize();
  for (int r = 0; r < a.rows; ++r)
    if (std::memcmp(a.ptr(r), b.ptr(r), row) != 0) return false;
  return true;
}

TEST(GeneratorTest, OutputsHaveTheDocumentedShapesAndTypes) {
  auto f = GenerateFrame(7, SmallOptions(SceneProfile::kHard));
  ASSERT_TRUE(f.ok()) << f.message();
  EXPECT_EQ(f->image0.type(), CV_8UC3);
  EXPECT_EQ(f->image1.type(), CV_8UC3);
  EXPECT_EQ(f->image0.size(), cv::Size(320, 96));
  for (const cv::Mat* m : {&f->gt.u, &f->gt.v, &f->gt.d0, &f->gt.d1, &f->disparity1}) {
    EXPECT_EQ(m->type(), CV_32FC1);
    EXPECT_EQ(m->size(), cv::Size(320, 96));
  }
  EXPECT_EQ(f->occluded.type(), CV_8UC1);
  EXPECT_EQ(f->obj_map.type(), CV_8UC1);
  EXPECT_GE(f->objects.size(), 5u);
  EXPECT_LE(f->objects.size(), 30u);
  double max_id = 0;
  cv::minMaxLoc(f->obj_map, nullptr, &max_id);
  EXPECT_LE(max_id, static_cast<double>(f->objects.size()));
  for (size_t i = 0; i < f->objects.size(); ++i)
    EXPECT_EQ(f->objects[i].id, static_cast<int>(i) + 1);
  // Default intrinsics are KITTI's scaled to the width.
  EXPECT_NEAR(f->camera.fx, 721.5377 * 320 / 1242, 1e-9);
  EXPECT_EQ(f->lidar0.points.size(), 500u);
  EXPECT_EQ(f->lidar1.points.size(), 500u);
  // d0 is dense (the background wall leaves no sky).
  EXPECT_EQ(cv::countNonZero(f->gt.d0 == f->gt.d0), 320 * 96);
}

// Empty scene, pure forward camera motion: every value has a closed form.
TEST(GeneratorTest, EmptySceneWithForwardMotionMatchesClosedForm) {
  GeneratorOptions o = SmallOptions(SceneProfile::kHard);
  o.scene.min_objects = o.scene.max_objects = 0;
  o.scene.ego_forward_min = o.scene.ego_forward_max = 1.0;
  o.scene.ego_lateral_max = o.scene.ego_vertical_max = 0;
  o.scene.ego_yaw_max_deg = o.scene.ego_pitch_roll_max_deg = 0;
  auto f = GenerateFrame(11, o);
  ASSERT_TRUE(f.ok()) << f.message();
  const auto& cam = f->camera;
  const double fb = cam.fx * cam.baseline;
  // The top row sees only the wall: one constant disparity d_wall = fb / Z_wall, Z_wall in [60,
  // 100].
  const float d_wall = f->gt.d0.at<float>(0, 0);
  EXPECT_GT(fb / d_wall, 60 - 1e-6);
  EXPECT_LT(fb / d_wall, 100 + 1e-6);
  int ground_rows = 0;
  for (int r = 0; r < 96; ++r) {
    // Ground plane Y = 1.65: Z = fy * 1.65 / (y - cy).
    const double zg = r > cam.cy ? cam.fy * 1.65 / (r - cam.cy) : 1e30;
    const double z = std::min(zg, fb / d_wall);
    if (zg < fb / d_wall) ++ground_rows;
    for (int c = 0; c < 320; c += 7) {
      ASSERT_NEAR(f->gt.d0.at<float>(r, c), fb / z, 1e-4 * fb / z) << r << "," << c;
      // Forward translation by 1 m: x1 - cx = (x - cx) Z / (Z - 1), d1 = fb / (Z - 1).
      ASSERT_NEAR(f->gt.u.at<float>(r, c), (c - cam.cx) / (z - 1), 1e-3) << r << "," << c;
      ASSERT_NEAR(f->gt.v.at<float>(r, c), (r - cam.cy) / (z - 1), 1e-3) << r << "," << c;
      ASSERT_NEAR(f->gt.d1.at<float>(r, c), fb / (z - 1), 1e-4 * fb / z) << r << "," << c;
      ASSERT_EQ(f->obj_map.at<uint8_t>(r, c), 0);
    }
  }
  EXPECT_GT(ground_rows, 10);
  // Expansion pushes border pixels out of the image: those, and only those, are occluded.
  for (int r = 0; r < 96; ++r)
    for (int c = 0; c < 320; ++c) {
      const double x1 = c + f->gt.u.at<float>(r, c), y1 = r + f->gt.v.at<float>(r, c);
      const bool out = std::lround(x1) < 0 || std::lround(x1) > 319 || std::lround(y1) < 0 ||
                       std::lround(y1) > 95;
      ASSERT_EQ(f->occluded.at<uint8_t>(r, c) != 0, out) << r << "," << c;
    }
}

// For every pixel: back-project (x, y, d0), move by the object's motion composed with the
// ego-motion, project into camera t+1 -> (x + u, y + v) and d1.
TEST(GeneratorTest, GroundTruthIsSelfConsistent) {
  for (SceneProfile profile : {SceneProfile::kDriving, SceneProfile::kEasy, SceneProfile::kHard})
    for (uint64_t seed : {1u, 2u, 3u}) {
      auto f = GenerateFrame(seed, SmallOptions(profile));
      ASSERT_TRUE(f.ok()) << f.message();
      const auto& cam = f->camera;
      int checked = 0, moving = 0;
      for (int r = 0; r < 96; ++r)
        for (int c = 0; c < 320; ++c) {
          const float u = f->gt.u.at<float>(r, c);
          if (!std::isfinite(u)) continue;
          const int id = f->obj_map.at<uint8_t>(r, c);
          const Eigen::Vector3d p0 = cam.BackProject(c, r, f->gt.d0.at<float>(r, c));
          const Eigen::Vector4d p1 = f->MotionOf(id) * p0.homogeneous();
          const Eigen::Vector2d x1 = cam.Project(p1.head<3>());
          ASSERT_NEAR(c + u, x1.x(), 2e-3) << "seed " << seed << " pixel " << c << "," << r;
          ASSERT_NEAR(r + f->gt.v.at<float>(r, c), x1.y(), 2e-3)
              << "seed " << seed << " pixel " << c << "," << r;
          const double d1 = cam.DisparityFromDepth(p1.z());
          ASSERT_NEAR(f->gt.d1.at<float>(r, c), d1, 1e-5 * d1 + 1e-6);
          ++checked;
          if (id > 0) ++moving;
        }
      EXPECT_GT(checked, 96 * 320 * 9 / 10);
      EXPECT_GT(moving, 0);
    }
}

// The occlusion flags against an independent depth test on the dense disparity of t+1 at
// the rounded target pixel: decisive cases must agree (edges of surfaces are undecided).
TEST(GeneratorTest, OcclusionFlagsAgreeWithDepthTestAtT1) {
  int decisive = 0, agree = 0, occluded_decisive = 0;
  for (SceneProfile profile : {SceneProfile::kDriving, SceneProfile::kHard})
    for (uint64_t seed : {4u, 5u, 6u}) {
      auto f = GenerateFrame(seed, SmallOptions(profile));
      ASSERT_TRUE(f.ok()) << f.message();
      for (int r = 0; r < 96; ++r)
        for (int c = 0; c < 320; ++c) {
          const float u = f->gt.u.at<float>(r, c);
          const bool occ = f->occluded.at<uint8_t>(r, c) != 0;
          if (!std::isfinite(u)) {
            ASSERT_TRUE(occ);
            continue;
          }
          const long x1 = std::lround(c + u), y1 = std::lround(r + f->gt.v.at<float>(r, c));
          if (x1 < 0 || x1 >= 320 || y1 < 0 || y1 >= 96) {
            ASSERT_TRUE(occ) << "out of the image at t+1 but not flagged";
            continue;
          }
          const float d1 = f->gt.d1.at<float>(r, c);
          const float seen = f->disparity1.at<float>(static_cast<int>(y1), static_cast<int>(x1));
          if (seen > d1 * 1.1f + 0.5f) {  // a clearly nearer surface covers the target
            ++decisive, ++occluded_decisive;
            agree += occ;
          } else if (std::abs(seen - d1) < 0.01f * d1) {  // the same depth is seen there
            ++decisive;
            agree += !occ;
          }
        }
    }
  EXPECT_GT(occluded_decisive, 100);
  EXPECT_GT(agree, decisive * 0.99) << agree << " of " << decisive;
}

TEST(GeneratorTest, SeedsReproduceAndDiffer) {
  GeneratorOptions o = SmallOptions();
  auto a = GenerateFrame(123, o);
  o.num_threads = 3;
  auto b = GenerateFrame(123, o);
  auto c = GenerateFrame(124, o);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  EXPECT_TRUE(SameBytes(a->image0, b->image0));
  EXPECT_TRUE(SameBytes(a->image1, b->image1));
  for (auto [x, y] : {std::pair{&a->gt.u, &b->gt.u},
                      {&a->gt.v, &b->gt.v},
                      {&a->gt.d0, &b->gt.d0},
                      {&a->gt.d1, &b->gt.d1},
                      {&a->disparity1, &b->disparity1}})
    EXPECT_TRUE(SameBytes(*x, *y));
  EXPECT_TRUE(SameBytes(a->occluded, b->occluded));
  EXPECT_TRUE(SameBytes(a->obj_map, b->obj_map));
  ASSERT_EQ(a->lidar0.points.size(), b->lidar0.points.size());
  for (size_t i = 0; i < a->lidar0.points.size(); ++i) {
    EXPECT_EQ(a->lidar0.points[i].x, b->lidar0.points[i].x);
    EXPECT_EQ(a->lidar0.points[i].d, b->lidar0.points[i].d);
  }
  EXPECT_FALSE(SameBytes(a->image0, c->image0));
  EXPECT_FALSE(SameBytes(a->gt.d0, c->gt.d0));
}

TEST(GeneratorTest, TexturesAreNotFlat) {
  for (SceneProfile profile : {SceneProfile::kDriving, SceneProfile::kHard}) {
    GeneratorOptions o = SmallOptions(profile);
    o.photometric.noise_sigma = 0;  // texture only, no sensor noise
    int textured_objects = 0, candidates = 0;
    for (uint64_t seed : {21u, 22u}) {
      auto f = GenerateFrame(seed, o);
      ASSERT_TRUE(f.ok());
      cv::Mat grey;
      cv::cvtColor(f->image0, grey, cv::COLOR_RGB2GRAY);
      cv::Scalar mean, sd;
      cv::meanStdDev(grey, mean, sd);
      EXPECT_GT(sd[0], 15.0);
      // Mean absolute horizontal gradient: texture detail everywhere, not just object edges.
      cv::Mat g;
      grey.convertTo(g, CV_32F);
      const cv::Mat dx = cv::abs(g.colRange(1, g.cols) - g.colRange(0, g.cols - 1));
      EXPECT_GT(cv::mean(dx)[0], 1.0);
      // The static background (ground and wall) is textured too.
      cv::meanStdDev(grey, mean, sd, f->obj_map == 0);
      EXPECT_GT(sd[0], 5.0);
      for (const ObjectInfo& ob : f->objects) {
        const cv::Mat mask = f->obj_map == ob.id;
        if (cv::countNonZero(mask) < 300 || ob.texture == "flat") continue;
        cv::meanStdDev(grey, mean, sd, mask);
        // Hard: every object; driving: most (a far car's fine noise fades below the pixel size).
        if (profile == SceneProfile::kHard) {
          EXPECT_GT(sd[0], 2.0) << "object " << ob.id << " texture " << ob.texture;
        }
        ++candidates;
        textured_objects += sd[0] > 2.0;
      }
    }
    EXPECT_GT(textured_objects, 0) << SceneProfileName(profile);
    EXPECT_GE(2 * textured_objects, candidates) << SceneProfileName(profile);
  }
}

TEST(GeneratorTest, LidarPointsLieOnTheDenseDisparityOfTheirFrame) {
  auto f = GenerateFrame(9, SmallOptions());
  ASSERT_TRUE(f.ok());
  for (const auto* s : {&f->lidar0, &f->lidar1}) {
    const cv::Mat& dense = s == &f->lidar0 ? f->gt.d0 : f->disparity1;
    for (const auto& p : s->points) {
      ASSERT_EQ(p.d, dense.at<float>(static_cast<int>(p.y), static_cast<int>(p.x)));
      ASSERT_NEAR(p.Z, f->camera.DepthFromDisparity(p.d), 1e-4 * p.Z);
      const Eigen::Vector2d px = f->camera.Project(Eigen::Vector3d(p.X, p.Y, p.Z));
      ASSERT_NEAR(px.x(), p.x, 1e-3);
      ASSERT_NEAR(px.y(), p.y, 1e-3);
    }
  }
}

// Raycast LiDAR in an empty scene (ground Y = 1.65 m, wall at constant depth, no ego
// rotation): every hit lies on one of the two planes, on one of the 64 beams seen from the
// sensor position, projects to its pixel and carries d = fx B / Z.
TEST(GeneratorTest, RaycastLidarInEmptySceneHitsThePlanesAlongTheBeams) {
  GeneratorOptions o = SmallOptions(SceneProfile::kHard);
  o.scene.width = 1242;
  o.scene.height = 375;
  o.scene.min_objects = o.scene.max_objects = 0;
  o.scene.ego_yaw_max_deg = o.scene.ego_pitch_roll_max_deg = 0;
  o.lidar.pattern = LidarOptions::Pattern::kRaycast;
  o.lidar.num_points = 3000;
  auto f = GenerateFrame(11, o);
  ASSERT_TRUE(f.ok()) << f.message();
  const auto& cam = f->camera;
  const double z_wall = cam.DepthFromDisparity(f->gt.d0.at<float>(0, 0));
  const Eigen::Vector3d sensor = o.lidar.sensor_in_camera;
  const double step =
      (o.lidar.scan_elevation_max_deg - o.lidar.scan_elevation_min_deg) / (o.lidar.scan_lines - 1);
  ASSERT_GT(f->lidar0.points.size(), 2000u);
  EXPECT_LE(f->lidar0.points.size(), 3090u);
  cv::Mat seen(375, 1242, CV_8UC1, cv::Scalar(0));
  for (const auto& p : f->lidar0.points) {
    const Eigen::Vector3d P(p.X, p.Y, p.Z);
    const bool on_ground = std::abs(P.y() - 1.65) < 1e-4,
               on_wall = std::abs(P.z() - z_wall) < 1e-4 * z_wall;
    ASSERT_TRUE(on_ground || on_wall) << P.transpose();
    const Eigen::Vector3d q = P - sensor;
    const double elevation = std::atan2(-q.y(), std::hypot(q.x(), q.z())) * 180.0 / M_PI;
    const double ring = (o.lidar.scan_elevation_max_deg - elevation) / step;
    ASSERT_NEAR(ring, std::round(ring), 1e-4) << "elevation " << elevation;
    const Eigen::Vector2d px = cam.Project(P);
    ASSERT_LE(std::abs(px.x() - p.x), 0.5 + 1e-6);
    ASSERT_LE(std::abs(px.y() - p.y), 0.5 + 1e-6);
    ASSERT_NEAR(p.d, cam.fx * cam.baseline / p.Z, 1e-4 * p.d);
    ASSERT_EQ(seen.at<uchar>(static_cast<int>(p.y), static_cast<int>(p.x)), 0)
        << "two points on one pixel";
    seen.at<uchar>(static_cast<int>(p.y), static_cast<int>(p.x)) = 1;
  }
}

// With objects, the sensor (8 cm above, 27 cm behind the camera) sees surfaces next to object
// edges that the camera does not see at that pixel: such see-through points must exist, and all
// other points lie on the camera-visible surface.
TEST(GeneratorTest, RaycastLidarHasSeeThroughPointsOnlyBehindForegroundEdges) {
  GeneratorOptions o = SmallOptions();
  o.scene.width = 1242;
  o.scene.height = 375;
  o.lidar.pattern = LidarOptions::Pattern::kRaycast;
  long total = 0, behind = 0, off_surface_in_front = 0;
  for (uint64_t seed : {3u, 4u, 5u}) {
    auto f = GenerateFrame(seed, o);
    ASSERT_TRUE(f.ok()) << f.message();
    for (const auto& p : f->lidar0.points) {
      const float g = f->gt.d0.at<float>(static_cast<int>(p.y), static_cast<int>(p.x));
      ++total;
      if (p.d < g - std::max(1.0f, 0.05f * g)) ++behind;
      if (p.d > g + std::max(1.0f, 0.05f * g)) ++off_surface_in_front;
    }
  }
  EXPECT_GT(behind, 0) << "no see-through point in " << total;
  EXPECT_LT(behind, total / 10);
  // A hit nearer than the camera-visible surface would be a surface the camera's own ray
  // passes through: impossible except within the half-pixel rounding at depth edges.
  EXPECT_LT(off_surface_in_front, total / 100);
  // SimulateLidar has no scene to cast rays in.
  LidarOptions lo;
  lo.pattern = LidarOptions::Pattern::kRaycast;
  const cv::Mat dense(10, 10, CV_32FC1, cv::Scalar(5.0f));
  auto r = SimulateLidar(dense, calib::CameraIntrinsics(), lo, 1);
  EXPECT_FALSE(r.ok());
  EXPECT_NE(r.message().find("raycast"), std::string::npos) << r.message();
  EXPECT_EQ(*ParseLidarPattern("raycast"), LidarOptions::Pattern::kRaycast);
}

TEST(GeneratorTest, NocInvalidatesExactlyTheOccludedPixels) {
  auto f = GenerateFrame(5, SmallOptions());
  ASSERT_TRUE(f.ok());
  const SceneFlow noc = f->Noc();
  EXPECT_EQ(cv::countNonZero(noc.d0 == noc.d0), 96 * 320 - cv::countNonZero(f->occluded));
  EXPECT_GT(cv::countNonZero(f->occluded), 0);
}

TEST(GeneratorTest, PhotometricChangeKeepsGeometry) {
  GeneratorOptions a = SmallOptions(), b = SmallOptions();
  b.photometric.change_probability = 1.0;
  b.photometric.gain_max = 0.5;
  auto fa = GenerateFrame(77, a), fb = GenerateFrame(77, b);
  ASSERT_TRUE(fa.ok() && fb.ok());
  EXPECT_TRUE(SameBytes(fa->gt.u, fb->gt.u));
  EXPECT_TRUE(SameBytes(fa->image0, fb->image0));  // only I1 changes
  EXPECT_FALSE(SameBytes(fa->image1, fb->image1));
}

TEST(GeneratorTest, InvalidOptionsAreRejectedWithAMessage) {
  auto expect_error = [](const GeneratorOptions& o, const std::string& word) {
    auto f = GenerateFrame(1, o);
    ASSERT_FALSE(f.ok());
    EXPECT_NE(f.message().find(word), std::string::npos) << f.message();
  };
  GeneratorOptions o = SmallOptions();
  o.scene.width = 4;
  expect_error(o, "width");
  o = SmallOptions();
  o.scene = ProfileScene(SceneProfile::kHard);
  o.scene.min_objects = 10, o.scene.max_objects = 3;
  expect_error(o, "min_objects");
  o = SmallOptions();
  o.scene.max_objects = 300;
  expect_error(o, "255");
  o = SmallOptions();
  o.scene.low_texture_probability = std::nan("");
  expect_error(o, "low_texture_probability");
  o = SmallOptions();
  o.lidar.num_points = 50;
  expect_error(o, "num_points");
  o = SmallOptions();
  o.photometric.gain_max = 2;
  expect_error(o, "gain_max");
  o = SmallOptions();
  o.scene.kitti_intrinsics = false;
  o.scene.camera.fx = -1;
  expect_error(o, "focal");
  o = SmallOptions(SceneProfile::kHard);
  o.scene.background_distance_min = 30;  // objects up to 45 m would stand behind the wall
  expect_error(o, "object_depth_max");
  o = SmallOptions();
  o.scene.background_distance_min = 30;  // the road's traffic and scenery need room
  expect_error(o, "background_distance_min");
  o = SmallOptions();
  o.scene.driving.lanes_min = 0;
  expect_error(o, "lanes");
  o = SmallOptions();
  o.scene.driving.moving_cars_min = 5, o.scene.driving.moving_cars_max = 2;
  expect_error(o, "moving_cars");
  o = SmallOptions();
  o.scene.driving.motion_scale = 0;
  expect_error(o, "motion_scale");
  o = SmallOptions();
  o.scene.driving.car_speed_max = std::nan("");
  expect_error(o, "car_speed");
  EXPECT_FALSE(ParseSceneProfile("flying").ok());
  EXPECT_NE(ParseSceneProfile("flying").message().find("flying"), std::string::npos);
}

TEST(GeneratorTest, ProfilesParseAndTheDefaultIsDriving) {
  for (SceneProfile p : {SceneProfile::kDriving, SceneProfile::kEasy, SceneProfile::kHard})
    EXPECT_EQ(*ParseSceneProfile(SceneProfileName(p)), p);
  EXPECT_EQ(SceneOptions{}.layout, SceneLayout::kDriving);
  EXPECT_EQ(ProfileScene(SceneProfile::kHard).layout, SceneLayout::kFlyingObjects);
  EXPECT_LT(ProfileScene(SceneProfile::kEasy).driving.motion_scale, 1.0);
}

// The driving layout: the static scenery is background (id 0), every id in obj_map is a listed
// traffic participant with a category, and the background moves exactly with the camera
// (GroundTruthIsSelfConsistent checks the pixels; here the object list).
TEST(GeneratorTest, DrivingScenesHaveTrafficOnTheRoadAndStaticScenery) {
  int moving = 0, parked = 0, frames_with_objects = 0;
  for (uint64_t seed = 30; seed < 36; ++seed) {
    GeneratorOptions o = SmallOptions();
    o.scene.width = 621, o.scene.height = 188;
    auto f = GenerateFrame(seed, o);
    ASSERT_TRUE(f.ok()) << f.message();
    double max_id = 0;
    cv::minMaxLoc(f->obj_map, nullptr, &max_id);
    ASSERT_LE(max_id, static_cast<double>(f->objects.size()));
    // Most pixels are static background (road, scenery, wall), as in driving data.
    EXPECT_GT(cv::countNonZero(f->obj_map == 0), 621 * 188 / 2) << "seed " << seed;
    frames_with_objects += max_id > 0;
    for (const ObjectInfo& ob : f->objects) {
      ASSERT_FALSE(ob.category.empty());
      const Eigen::Matrix4d m = f->MotionOf(ob.id) * f->MotionOf(0).inverse();  // world motion
      const double step = m.block<3, 1>(0, 3).norm();
      // Cars stand on the ground (the box's bottom face at y = camera_height).
      if (ob.category == "car" || ob.category == "van" || ob.category == "parked_car") {
        EXPECT_NEAR(ob.camera_t_from_object(1, 3) + ob.half_extents.y(), o.scene.camera_height,
                    1e-9);
        EXPECT_GT(ob.half_extents.z(), 1.9);  // car-proportioned: long along the road
        EXPECT_LT(ob.half_extents.x(), 1.1);
      }
      if (ob.category == "parked_car") {
        ++parked;
        EXPECT_LT(step, 1e-9);
      }
      if (ob.category == "car" || ob.category == "van") {
        ++moving;
        EXPECT_LE(step, 1.3);  // <= car_speed_max plus the yaw's lever arm
      }
      if (ob.category == "pedestrian") {
        EXPECT_LE(step, 0.25);
      }
    }
  }
  EXPECT_GT(moving, 0);
  EXPECT_GT(parked, 0);
  EXPECT_GT(frames_with_objects, 3);
}

// Ground-truth statistics of the first `frames` full-size test frames of a profile.
GroundTruthStatistics ProfileStatistics(SceneProfile profile, int frames) {
  GeneratorOptions o;
  o.scene = ProfileScene(profile);
  o.lidar.num_points = 100;
  GroundTruthStatisticsAccumulator acc;
  for (int i = 0; i < frames; ++i) {
    auto f = GenerateFrame(SplitSeed(Split::kTest, i), o);
    EXPECT_TRUE(f.ok()) << f.message();
    if (f.ok()) {
      EXPECT_TRUE(acc.Add(f->gt.u, f->gt.v, f->gt.d0, f->gt.d1).ok());
    }
  }
  return acc.Summary();
}

// The driving profile's statistics lie in the ranges of real KITTI 2015 ground truth that the
// driving-data issue sets (20 full-size frames of the test split, as the README reports).
TEST(GeneratorTest, DrivingProfileStatisticsMatchKitti) {
  const GroundTruthStatistics s = ProfileStatistics(SceneProfile::kDriving, 20);
  ASSERT_EQ(s.frames, 20);
  auto in_range = [](double v, double lo, double hi) { return v >= lo && v <= hi; };
  EXPECT_PRED3(in_range, s.flow.p50, 9.0, 17.0);
  EXPECT_PRED3(in_range, s.flow.p90, 28.0, 48.0);
  EXPECT_LE(s.flow.p99, 100.0);
  EXPECT_LE(s.flow_above_100, 0.01);
  EXPECT_LE(s.disparity_change.p50, 2.0);
  EXPECT_LE(s.disparity_change.p90, 7.0);
  EXPECT_PRED3(in_range, s.d0.p50, 20.0, 36.0);
  EXPECT_PRED3(in_range, s.d0.p90, 45.0, 70.0);
  EXPECT_LE(s.d0_above_100, 0.01);
  // The hard profile is far outside them (its median flow is several times KITTI's).
  EXPECT_GT(ProfileStatistics(SceneProfile::kHard, 4).flow.p50, 2 * s.flow.p50);
}

}  // namespace
}  // namespace dlf::synth
