// 04: refine an initial scene-flow estimate with the Ceres energy anchored to the LiDAR.
//   04_refine [work_dir]
// The initial estimate is the conventional baseline (MonoLiDAR-Flow); any SceneFlow works.
#include "example_data.h"

int main(int argc, char** argv) {
  (void)argc;
  (void)argv;
  const dlf::synth::SyntheticFrame f = example::MakeFrame(3000002, 2000);
  auto init = dlf::densify::EstimateMonoLidarFlow(f.image0, f.image1, f.lidar0, f.lidar1);
  example::Check(init.status());

  dlf::refinement::RefinementInput in;
  in.image0 = f.image0;
  in.image1 = f.image1;
  in.lidar0 = f.lidar0;
  in.init = init->scene_flow;
  in.camera = f.camera;
  auto d0 = dlf::densify::Densify(f.image0, f.lidar0);  // anchors of d0 ...
  auto d1 = dlf::densify::Densify(f.image1, f.lidar1);  // ... and of d1 (frame t+1 grid)
  example::Check(d0.status());
  example::Check(d1.status());
  in.lidar0_dense = d0->disparity;
  in.lidar0_confidence = d0->confidence;
  in.lidar1_dense = d1->disparity;
  in.lidar1_confidence = d1->confidence;
  dlf::refinement::RefinementOptions o;
  o.levels = 2;
  o.iterations = {5, 3};
  dlf::refinement::Summary summary;
  auto refined = dlf::refinement::Refine(in, o, &summary);
  example::Check(refined.status());
  std::printf("%s", summary.BriefReport().c_str());

  dlf::GroundTruth gt;
  gt.occ = f.gt;
  for (auto [name, sf] :
       {std::pair{"initial", &init->scene_flow}, std::pair{"refined", &*refined}}) {
    dlf::SceneFlowEvaluator ev;
    example::Check(ev.AddFrame("000000", *sf, gt));
    const auto r = ev.Report();
    std::printf("%s: D1 %.2f %%  Fl %.2f %%  SF %.2f %%\n", name,
                r.occ[dlf::Metric::kD1][dlf::Region::kAll].OutlierPercent(),
                r.occ[dlf::Metric::kFl][dlf::Region::kAll].OutlierPercent(),
                r.occ[dlf::Metric::kSF][dlf::Region::kAll].OutlierPercent());
  }
  return 0;
}
