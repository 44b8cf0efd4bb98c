#include <dlf/synth/dataset_writer.h>

#include <dlf/calib/kitti_calib.h>
#include <dlf/calib/projection.h>
#include <dlf/core/dataset.h>
#include <dlf/core/kitti_png.h>
#include <dlf/core/metrics.h>
#include <dlf/core/velodyne.h>

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>

#include "common/test_util.h"

namespace dlf::synth {
namespace {

GeneratorOptions SmallOptions() {
  GeneratorOptions o;
  o.scene.width = 320;
  o.scene.height = 96;
  o.lidar.num_points = 400;
  return o;
}

// Largest |a - b| over pixels valid in both; -1 when validity differs somewhere.
double MaxDiff(const cv::Mat& a, const cv::Mat& b) {
  double m = 0;
  for (int r = 0; r < a.rows; ++r)
    for (int c = 0; c < a.cols; ++c) {
      const float x = a.at<float>(r, c), y = b.at<float>(r, c);
      if (std::isfinite(x) != std::isfinite(y)) return -1;
      if (std::isfinite(x)) m = std::max(m, static_cast<double>(std::abs(x - y)));
    }
  return m;
}

TEST(SplitTest, SeedRangesAreFixed) {
  EXPECT_EQ(SplitSeed(Split::kTrain, 0), 1000000u);
  EXPECT_EQ(SplitSeed(Split::kValidation, 5), 2000005u);
  EXPECT_EQ(SplitSeed(Split::kTest, 999999), 3999999u);
  EXPECT_EQ(*ParseSplit("val"), Split::kValidation);
  EXPECT_EQ(*ParseSplit("test"), Split::kTest);
  auto bad = ParseSplit("testing");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.message().find("testing"), std::string::npos);
}

TEST(DatasetWriterTest, RoundTripsThroughTheDatasetReader) {
  const std::string root = testing::MakeTempDir("synth_roundtrip");
  const GeneratorOptions o = SmallOptions();
  int calls = 0;
  auto summary =
      WriteSyntheticDataset(root, Split::kTest, 3, 2, o, [&](int64_t, int64_t) { ++calls; });
  ASSERT_TRUE(summary.ok()) << summary.message();
  EXPECT_EQ(summary->frames_written, 2);
  EXPECT_EQ(calls, 2);

  auto ds = Dataset::Open(root);
  ASSERT_TRUE(ds.ok()) << ds.message();
  ASSERT_EQ(ds->frame_ids(), (std::vector<std::string>{"000003", "000004"}));
  for (int k = 0; k < 2; ++k) {
    const std::string id = ds->frame_ids()[k];
    auto gen = GenerateFrame(SplitSeed(Split::kTest, 3 + k), o);
    ASSERT_TRUE(gen.ok());
    auto frame = ds->Load(id);
    ASSERT_TRUE(frame.ok()) << frame.message();
    EXPECT_EQ(cv::norm(frame->image0, gen->image0, cv::NORM_INF), 0);
    EXPECT_EQ(cv::norm(frame->image1, gen->image1, cv::NORM_INF), 0);
    ASSERT_TRUE(frame->gt.has_value());
    const GroundTruth& gt = *frame->gt;
    // KITTI quantisation: 1/256 px for disparities, 1/64 px for flow (plus rounding slack).
    EXPECT_LE(MaxDiff(gt.occ.d0, gen->gt.d0), 1.0 / 256 + 1e-6);
    EXPECT_GE(MaxDiff(gt.occ.d0, gen->gt.d0), 0);
    EXPECT_LE(MaxDiff(gt.occ.d1, gen->gt.d1), 1.0 / 256 + 1e-6);
    EXPECT_GE(MaxDiff(gt.occ.d1, gen->gt.d1), 0);
    EXPECT_LE(MaxDiff(gt.occ.u, gen->gt.u), 1.0 / 64);
    EXPECT_GE(MaxDiff(gt.occ.u, gen->gt.u), 0);
    ASSERT_TRUE(gt.noc.has_value());
    const SceneFlow noc = gen->Noc();
    EXPECT_GE(MaxDiff(gt.noc->d0, noc.d0), 0);
    EXPECT_GE(MaxDiff(gt.noc->v, noc.v), 0);
    EXPECT_EQ(cv::norm(gt.obj_map, gen->obj_map, cv::NORM_INF), 0);

    // LiDAR rasters: frame t on its grid, frame t+1 on its own grid.
    ASSERT_FALSE(frame->lidar0.empty());
    for (const auto* s : {&gen->lidar0, &gen->lidar1}) {
      const cv::Mat& raster = s == &gen->lidar0 ? frame->lidar0 : frame->lidar1;
      int valid = 0;
      for (int r = 0; r < raster.rows; ++r)
        for (int c = 0; c < raster.cols; ++c)
          valid += std::isfinite(raster.at<float>(r, c)) && raster.at<float>(r, c) > 0;
      EXPECT_EQ(valid, static_cast<int>(s->points.size()));
      for (const auto& p : s->points)
        EXPECT_NEAR(raster.at<float>(static_cast<int>(p.y), static_cast<int>(p.x)), p.d,
                    1.0 / 256 + 1e-6);
    }

    // Velodyne scans through the written calibration land on the same pixels and disparities.
    auto calib =
        calib::ReadKittiCalibration(frame->calib_cam_to_cam_path, frame->calib_velo_to_cam_path);
    ASSERT_TRUE(calib.ok()) << calib.message();
    EXPECT_NEAR(calib->camera.fx, gen->camera.fx, 1e-6);
    EXPECT_NEAR(calib->camera.baseline, gen->camera.baseline, 1e-6);
    for (int t = 0; t < 2; ++t) {
      auto scan = ReadVelodyneBin(t == 0 ? frame->velodyne0_path : frame->velodyne1_path);
      ASSERT_TRUE(scan.ok()) << scan.message();
      const SparseDepth& truth = t == 0 ? gen->lidar0 : gen->lidar1;
      ASSERT_EQ(scan->size(), truth.points.size());
      // In the velodyne frame "up" is +z: points on the ground lie about 1.73 m below the sensor.
      auto projected = calib::ProjectScan(*scan, *calib, 320, 96);
      ASSERT_TRUE(projected.ok()) << projected.message();
      ASSERT_EQ(projected->points.size(), truth.points.size());
      std::map<std::pair<int, int>, float> by_pixel;
      for (const auto& p : truth.points)
        by_pixel[{static_cast<int>(p.x), static_cast<int>(p.y)}] = p.d;
      for (const auto& p : projected->points) {
        auto it =
            by_pixel.find({static_cast<int>(std::lround(p.x)), static_cast<int>(std::lround(p.y))});
        ASSERT_NE(it, by_pixel.end());
        EXPECT_NEAR(p.d, it->second, 1e-3 * it->second);
      }
    }
  }
}

TEST(DatasetWriterTest, GroundTruthScoredAgainstItselfHasNoOutliers) {
  const std::string root = testing::MakeTempDir("synth_selfeval");
  ASSERT_TRUE(WriteSyntheticDataset(root, Split::kValidation, 0, 2, SmallOptions()).ok());
  auto ds = Dataset::Open(root);
  ASSERT_TRUE(ds.ok());
  SceneFlowEvaluator eval;
  for (const std::string& id : ds->frame_ids()) {
    auto f = ds->Load(id);
    ASSERT_TRUE(f.ok()) << f.message();
    ASSERT_TRUE(eval.AddFrame(id, f->gt->occ, *f->gt).ok());
  }
  const EvaluationReport rep = eval.Report();
  for (Metric m : {Metric::kD1, Metric::kD2, Metric::kFl, Metric::kSF}) {
    EXPECT_GT(rep.occ[m][Region::kAll].pixels, 2 * 320 * 96 * 9 / 10);
    EXPECT_EQ(rep.occ[m][Region::kAll].outliers, 0);
    ASSERT_TRUE(rep.noc.has_value());
    EXPECT_EQ((*rep.noc)[m][Region::kAll].outliers, 0);
    EXPECT_GT((*rep.noc)[m][Region::kForeground].pixels, 0);
  }
}

TEST(DatasetWriterTest, WritesTheDocumentedFiles) {
  const std::string root = testing::MakeTempDir("synth_files");
  ASSERT_TRUE(WriteSyntheticDataset(root, Split::kTrain, 0, 1, SmallOptions()).ok());
  for (const char* f :
       {"image_2/000000_10.png", "image_2/000000_11.png", "disp_occ_0/000000_10.png",
        "disp_occ_1/000000_10.png", "disp_noc_0/000000_10.png", "disp_noc_1/000000_10.png",
        "flow_occ/000000_10.png", "flow_noc/000000_10.png", "obj_map/000000_10.png",
        "lidar_0/000000_10.png", "lidar_1/000000_10.png", "velodyne/000000_10.bin",
        "velodyne/000000_11.bin", "calib_cam_to_cam/000000.txt", "calib_velo_to_cam/000000.txt",
        "disp_dense_1/000000_10.png", "synth_meta/000000.json"})
    EXPECT_TRUE(std::filesystem::is_regular_file(root + "/" + f)) << f;
  // No temporary files are left behind.
  for (const auto& e : std::filesystem::recursive_directory_iterator(root)) {
    if (e.is_regular_file()) {
      EXPECT_EQ(e.path().string().find(".tmp"), std::string::npos) << e.path();
    }
  }
}

TEST(DatasetWriterTest, BadArgumentsFailWithAMessageAndWriteNothing) {
  const std::string base = testing::MakeTempDir("synth_bad");
  const GeneratorOptions o = SmallOptions();
  auto r = WriteSyntheticDataset(base + "/a", Split::kTest, -1, 2, o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("outside"), std::string::npos) << r.message();
  r = WriteSyntheticDataset(base + "/a", Split::kTest, 999999, 2, o);
  ASSERT_FALSE(r.ok());
  GeneratorOptions bad = o;
  bad.lidar.num_points = 5;
  r = WriteSyntheticDataset(base + "/a", Split::kTest, 0, 1, bad);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("num_points"), std::string::npos) << r.message();
  EXPECT_FALSE(std::filesystem::exists(base + "/a"));
  // The root exists as a plain file.
  const std::string file = base + "/plain_file";
  std::ofstream(file) << "x";
  r = WriteSyntheticDataset(file, Split::kTest, 0, 1, o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find(file), std::string::npos) << r.message();
}

}  // namespace
}  // namespace dlf::synth
