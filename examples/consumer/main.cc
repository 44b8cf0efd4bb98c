// Consumer of the installed package: one include, one target. Generates a small frame, runs the
// conventional method and its refinement through SceneFlowEstimator and prints the motion of
// the first visible LiDAR point. Exit status 0 on success.
#include <dlf/dlf.h>

#include <Eigen/Dense>

#include <cstdio>

int main() {
  dlf::synth::GeneratorOptions g;
  g.scene.width = 192;
  g.scene.height = 64;
  g.scene.max_objects = 5;
  g.lidar.num_points = 600;
  auto f = dlf::synth::GenerateFrame(dlf::synth::SplitSeed(dlf::synth::Split::kTest, 0), g);
  if (!f.ok()) return std::fprintf(stderr, "%s\n", f.message().c_str()), 1;

  dlf::pipeline::RigCalibration rig{f->camera, f->camera_from_velodyne};
  dlf::pipeline::SceneFlowEstimator::Config config;
  config.options.methods = {dlf::pipeline::Method::kConventional,
                            dlf::pipeline::Method::kConventionalRefined};
  config.options.refinement.levels = 2;
  config.options.refinement.iterations = {3, 2};
  auto est = dlf::pipeline::SceneFlowEstimator::Create(config, rig);
  if (!est.ok()) return std::fprintf(stderr, "%s\n", est.message().c_str()), 1;

  const Eigen::Matrix4d lidar_from_camera = rig.camera_from_lidar.inverse();
  std::vector<Eigen::Vector3d> scan0, scan1;
  for (const auto& p : f->lidar0.points)
    scan0.push_back((lidar_from_camera * Eigen::Vector4d(p.X, p.Y, p.Z, 1)).head<3>());
  for (const auto& p : f->lidar1.points)
    scan1.push_back((lidar_from_camera * Eigen::Vector4d(p.X, p.Y, p.Z, 1)).head<3>());
  auto r = (*est)->Estimate(f->image0, f->image1, scan0, scan1, dlf::pipeline::ChannelOrder::kRgb);
  if (!r.ok()) return std::fprintf(stderr, "%s\n", r.message().c_str()), 1;
  for (const auto& e : r->estimates) {
    for (const auto& pm : e.point_motion)
      if (pm.valid) {
        std::printf("%s: first point at pixel (%d, %d) moves (%.3f, %.3f, %.3f) m\n",
                    dlf::pipeline::MethodLabel(e.method), pm.pixel_x, pm.pixel_y,
                    pm.motion_camera.x(), pm.motion_camera.y(), pm.motion_camera.z());
        break;
      }
  }
  auto model = dlf::pipeline::ResolveModelPath();
  std::printf("default model: %s\n", model.ok() ? model->c_str() : model.message().c_str());
  return 0;
}
