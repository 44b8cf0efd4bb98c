// 02: project a LiDAR scan (points in the LiDAR frame) into the camera image.
//   02_project_lidar [work_dir]
// The scan is the generated frame's LiDAR moved into the velodyne frame (x forward, y left,
// z up); projecting it with the mount transform gives back sparse disparities (Z = fx B / d).
#include "example_data.h"

#include <Eigen/Dense>

int main(int argc, char** argv) {
  const std::string work = argc > 1 ? argv[1] : ".";
  const dlf::synth::SyntheticFrame f = example::MakeFrame();
  const Eigen::Matrix4d velodyne_from_camera = f.camera_from_velodyne.inverse();
  std::vector<dlf::VelodynePoint> scan;
  for (const dlf::LidarPoint& p : f.lidar0.points) {
    const Eigen::Vector4d v = velodyne_from_camera * Eigen::Vector4d(p.X, p.Y, p.Z, 1);
    scan.push_back({float(v.x()), float(v.y()), float(v.z()), 1.0f});
  }
  dlf::calib::ProjectionSummary summary;
  auto depth = dlf::calib::ProjectScan(scan, f.camera, f.camera_from_velodyne, f.image0.cols,
                                       f.image0.rows, {}, &summary);
  example::Check(depth.status());
  std::printf("scan of %zu points: %zu kept, %zu behind, %zu outside, %zu occluded\n",
              summary.input, summary.kept, summary.behind, summary.outside, summary.occluded);
  // Each projected point lands on the pixel it was sampled from, with its disparity.
  double max_err = 0;
  for (const dlf::LidarPoint& p : depth->points) {
    const float truth = f.gt.d0.at<float>(int(std::lround(p.y)), int(std::lround(p.x)));
    max_err = std::max(max_err, double(std::abs(p.d - truth)));
  }
  std::printf("largest disparity difference to the ground truth: %.4f px\n", max_err);
  example::Check(dlf::WriteKittiDisparity(work + "/lidar_0_000000_10.png", depth->ToRaster()));
  example::Check(
      dlf::WritePanel(work + "/lidar_overlay.png", dlf::DrawLidarPoints(f.image0, *depth)));
  return max_err < 0.05 ? 0 : 1;
}
