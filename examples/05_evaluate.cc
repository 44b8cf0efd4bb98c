// 05: evaluate an estimate against ground truth with the KITTI 2015 definitions, densely and at
// the LiDAR points (3D metrics).
//   05_evaluate [work_dir]
#include "example_data.h"

#include <dlf/core/metrics_report.h>

int main(int argc, char** argv) {
  const std::string work = argc > 1 ? argv[1] : ".";
  const dlf::synth::SyntheticFrame f = example::MakeFrame(3000003, 1000);
  auto est = dlf::densify::EstimateMonoLidarFlow(f.image0, f.image1, f.lidar0, f.lidar1);
  example::Check(est.status());

  dlf::GroundTruth gt;
  gt.occ = f.gt;
  gt.noc = f.Noc();
  gt.obj_map = f.obj_map;
  dlf::SceneFlowEvaluator ev;
  example::Check(ev.AddFrame("000000", est->scene_flow, gt));
  std::printf("%s\n", dlf::FormatKittiTable(ev.Report()).c_str());

  const dlf::CameraIntrinsics& cam = f.camera;
  auto sparse = dlf::CountSparseErrors(est->scene_flow, est->scene_flow, f.gt, f.lidar0, cam);
  example::Check(sparse.status());
  std::printf("at the %lld LiDAR points: Fl-EPE %.3f px, SF-EPE-3D %.3f m, SF-3D %.2f %%\n",
              static_cast<long long>(sparse->points), (*sparse)[dlf::Metric::kFl].Epe(),
              sparse->sf3d.Epe(), sparse->sf3d.OutlierPercent());
  example::Check(dlf::WritePanel(work + "/sf_error.png",
                                 dlf::SceneFlowErrorImage(est->scene_flow, f.gt, f.Noc())));
  return 0;
}
