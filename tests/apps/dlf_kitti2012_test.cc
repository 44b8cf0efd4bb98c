// dlf-kitti2012 on the real KITTI 2012 frames in ../shared/data: a dataset root every frame tool
// reads, the given ground truth unchanged, a camera-motion fit that explains the measured flow,
// LiDAR of the requested size, and errors that name the problem.
#include <dlf/core/dataset.h>
#include <dlf/core/kitti_png.h>

#include "apps/tool_fixture.h"

#include <nlohmann/json.hpp>

#include <cmath>

namespace dlf::tooltest {
namespace {

// NaN-aware equality of two float planes.
bool SamePlane(const cv::Mat& a, const cv::Mat& b) {
  if (a.size() != b.size()) return false;
  for (int r = 0; r < a.rows; ++r)
    for (int c = 0; c < a.cols; ++c) {
      const float x = a.at<float>(r, c), y = b.at<float>(r, c);
      if (std::isfinite(x) != std::isfinite(y) || (std::isfinite(x) && x != y)) return false;
    }
  return true;
}

TEST(DlfKitti2012Test, RealFramesBecomeAScorableDatasetRoot) {
  DLF_REQUIRE_SHARED_DATA("kitti-2012-flow");
  const std::string src = shared_dir + "/kitti-2012-flow";
  const std::string dir = testing::MakeTempDir("dlf_kitti2012");
  const ToolRun r = RunTool("dlf-kitti2012",
                            "--src " + src + " --out " + dir +
                                "/real --points 1000 --frames "
                                "000027,000151",
                            dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  auto ds = Dataset::Open(dir + "/real");
  ASSERT_TRUE(ds.ok()) << ds.message();
  EXPECT_EQ(ds->frame_ids(), (std::vector<std::string>{"000027", "000151"}));
  for (const std::string id : {"000027", "000151"}) {
    auto f = ds->Load(id);
    ASSERT_TRUE(f.ok()) << f.message();
    ASSERT_TRUE(f->gt.has_value());
    // The given ground truth, unchanged.
    auto d0 = ReadKittiDisparity(src + "/disp_occ/" + id + "_10.png");
    auto fl = ReadKittiFlow(src + "/flow_noc/" + id + "_10.png");
    ASSERT_TRUE(d0.ok() && fl.ok());
    EXPECT_TRUE(SamePlane(f->gt->occ.d0, *d0));
    ASSERT_TRUE(f->gt->noc.has_value());
    EXPECT_TRUE(SamePlane(f->gt->noc->u, fl->u));
    // d1 exists for almost every pixel with a flow (the scene is static), and it is a
    // disparity at t+1: within the range of d0 and positive.
    int flow_px = 0, d1_px = 0;
    for (int y = 0; y < f->gt->occ.u.rows; ++y)
      for (int x = 0; x < f->gt->occ.u.cols; ++x) {
        if (!std::isfinite(f->gt->occ.u.at<float>(y, x)) ||
            !std::isfinite(f->gt->occ.d0.at<float>(y, x)))
          continue;
        ++flow_px;
        const float d1 = f->gt->occ.d1.at<float>(y, x);
        if (std::isfinite(d1)) {
          ++d1_px;
          EXPECT_GT(d1, 0.0f);
        }
      }
    EXPECT_GT(flow_px, 50000);
    EXPECT_GT(d1_px, 0.95 * flow_px) << d1_px << " of " << flow_px;
    // LiDAR of the requested size at both times, on each frame's own grid.
    EXPECT_EQ(cv::countNonZero(f->lidar0 > 0), 1000);
    EXPECT_EQ(cv::countNonZero(f->lidar1 > 0), 1000);
    EXPECT_FALSE(f->calib_cam_to_cam_path.empty());
    // The fit: the static model explains the measured flow to well below a pixel.
    const auto j = nlohmann::json::parse(ReadText(dir + "/real/static_scene/" + id + ".json"));
    EXPECT_LT(j["residual_px"]["median"].get<double>(), 0.5) << j.dump();
    EXPECT_LT(j["residual_px"]["rejected_share"].get<double>(), 0.05) << j.dump();
    EXPECT_NEAR(j["camera"]["baseline_m"].get<double>(), 0.537, 0.01);
    const auto& t = j["camera_t1_from_camera_t"]["translation_m"];
    EXPECT_LT(std::hypot(t[0].get<double>(), t[1].get<double>(), t[2].get<double>()), 3.0);
  }
  // The same seed gives the same LiDAR; another seed another.
  auto lidar_with_seed = [&](const std::string& name, int seed) {
    const ToolRun r = RunTool("dlf-kitti2012",
                              "--src " + src + " --out " + dir + "/" + name +
                                  " --points 1000 --frames 000027 --seed " + std::to_string(seed),
                              dir);
    EXPECT_EQ(r.rc, 0) << r.err;
    return testing::ReadBytes(dir + "/" + name + "/lidar_0/000027_10.png");
  };
  const auto first = testing::ReadBytes(dir + "/real/lidar_0/000027_10.png");
  EXPECT_EQ(first, lidar_with_seed("again", 1));
  EXPECT_NE(first, lidar_with_seed("other", 2));
}

// --lidar scan: an HDL-64E-like scan of the ground truth instead of uniform points. Its points
// are ground-truth pixels, about 20 k, on rings 4-6 px apart: in a column, a point rarely has
// one in the row just below (a uniform sample of that size would, for about one point in six).
TEST(DlfKitti2012Test, ScanLidarIsRingsOfTheGroundTruth) {
  DLF_REQUIRE_SHARED_DATA("kitti-2012-flow");
  const std::string src = shared_dir + "/kitti-2012-flow";
  const std::string dir = testing::MakeTempDir("dlf_kitti2012_scan");
  const ToolRun r =
      RunTool("dlf-kitti2012",
              "--src " + src + " --out " + dir + "/real --lidar scan --frames 000027", dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  auto lidar = ReadKittiDisparity(dir + "/real/lidar_0/000027_10.png");
  auto gt = ReadKittiDisparity(src + "/disp_occ/000027_10.png");
  ASSERT_TRUE(lidar.ok() && gt.ok());
  int points = 0, below = 0;
  for (int y = 0; y < lidar->rows; ++y)
    for (int x = 0; x < lidar->cols; ++x) {
      const float d = lidar->at<float>(y, x);
      if (!(d > 0)) continue;
      ++points;
      EXPECT_EQ(d, gt->at<float>(y, x)) << x << ", " << y;
      if (y + 1 < lidar->rows && lidar->at<float>(y + 1, x) > 0) ++below;
    }
  EXPECT_GT(points, 10000);
  EXPECT_LT(points, 30000);
  EXPECT_LT(below, points / 20) << below << " of " << points;
  const auto j = nlohmann::json::parse(ReadText(dir + "/real/static_scene/000027.json"));
  EXPECT_EQ(j["lidar"]["pattern"], "scan");
  EXPECT_EQ(j["lidar"]["points_t"].get<int>(), points);
  const ToolRun bad =
      RunTool("dlf-kitti2012",
              "--src " + src + " --out " + dir + "/bad --lidar rings --frames 000027", dir);
  EXPECT_EQ(bad.rc, 1);
  EXPECT_NE(bad.err.find("--lidar must be uniform or scan, got 'rings'"), std::string::npos)
      << bad.err;
}

TEST(DlfKitti2012Test, BadInputNamesTheProblem) {
  const std::string dir = testing::MakeTempDir("dlf_kitti2012_bad");
  ToolRun r = RunTool("dlf-kitti2012", "--src " + dir + " --out " + dir + "/o", dir);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("no image_0/"), std::string::npos) << r.err;
  fs::create_directories(dir + "/image_0");
  testing::WriteBytes(dir + "/image_0/000001_10.png", {1, 2, 3});
  r = RunTool("dlf-kitti2012", "--src " + dir + " --out " + dir + "/o", dir);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("calib/000001.txt"), std::string::npos) << r.err;
  r = RunTool("dlf-kitti2012", "--src " + dir + " --out " + dir + "/o --frames 000002", dir);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("'000002' not found"), std::string::npos) << r.err;
  r = RunTool("dlf-kitti2012", "--src " + dir + " --out " + dir + "/o --points 0", dir);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("--points"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace dlf::tooltest
