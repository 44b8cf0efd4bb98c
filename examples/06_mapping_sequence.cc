// 06: a mapping pipeline over a sequence: configure a SceneFlowEstimator once, then per frame pass
// the two images and the two LiDAR scans (LiDAR frame) and use the 3D motion of every scan point,
// here to split the scan into static and moving points.
//   06_mapping_sequence [work_dir] [weights.safetensors]
#include "example_data.h"

#include <Eigen/Dense>

int main(int argc, char** argv) {
  const std::string work = argc > 1 ? argv[1] : ".";
  const dlf::synth::SyntheticFrame first = example::MakeFrame(3000010);

  dlf::pipeline::RigCalibration rig;
  rig.camera = first.camera;
  rig.camera_from_lidar = first.camera_from_velodyne;
  dlf::pipeline::SceneFlowEstimator::Config config;
  config.options.methods = {dlf::pipeline::Method::kNetwork,
                            dlf::pipeline::Method::kConventionalRefined};
  config.options.model_path = argc > 2 ? argv[2] : example::ModelOrDemo(work);
  config.options.refinement.levels = 2;
  config.options.refinement.iterations = {5, 3};
  auto estimator = dlf::pipeline::SceneFlowEstimator::Create(config, rig);
  example::Check(estimator.status());

  const Eigen::Matrix4d lidar_from_camera = rig.camera_from_lidar.inverse();
  auto to_lidar = [&](const dlf::SparseDepth& d) {
    std::vector<Eigen::Vector3d> scan;
    for (const dlf::LidarPoint& p : d.points)
      scan.push_back((lidar_from_camera * Eigen::Vector4d(p.X, p.Y, p.Z, 1)).head<3>());
    return scan;
  };
  for (uint64_t seed = 3000010; seed < 3000013; ++seed) {
    const dlf::synth::SyntheticFrame f = example::MakeFrame(seed);
    auto r = (*estimator)
                 ->Estimate(f.image0, f.image1, to_lidar(f.lidar0), to_lidar(f.lidar1),
                            dlf::pipeline::ChannelOrder::kRgb);
    example::Check(r.status());
    for (const dlf::pipeline::MappingEstimate& e : r->estimates) {
      // The camera itself moves, so "moving" means: motion differs from the ego-motion of a
      // static point by more than 0.2 m (the generator knows the true ego-motion; a mapping
      // system would take it from odometry).
      int moving = 0, valid = 0;
      for (size_t i = 0; i < e.point_motion.size(); ++i) {
        const dlf::pipeline::PointMotion& pm = e.point_motion[i];
        if (!pm.valid) continue;
        ++valid;
        const dlf::LidarPoint& p = f.lidar0.points[i];
        const Eigen::Vector4d p1 = f.camera_t1_from_camera_t * Eigen::Vector4d(p.X, p.Y, p.Z, 1);
        const Eigen::Vector3d static_motion = p1.head<3>() - Eigen::Vector3d(p.X, p.Y, p.Z);
        moving += (pm.motion_camera.cast<double>() - static_motion).norm() > 0.2;
      }
      std::printf("frame %llu %-22s %4d of %4d points moving, %.2f s\n",
                  static_cast<unsigned long long>(seed), dlf::pipeline::MethodLabel(e.method),
                  moving, valid, r->frame.MethodTotalSeconds(e.method));
    }
  }
  return 0;
}
