// 01: run the DeepLiDARFlow network on one frame pair.
//   01_network_pair [work_dir] [weights.safetensors]
// Loads the weights once, feeds I0, I1 and the two sparse LiDAR disparity maps, and writes the
// estimate in the KITTI submission format.
#include "example_data.h"

int main(int argc, char** argv) {
  const std::string work = argc > 1 ? argv[1] : ".";
  const dlf::synth::SyntheticFrame f = example::MakeFrame();
  const std::string model = argc > 2 ? argv[2] : example::ModelOrDemo(work);

  auto net = dlf::network::DeepLiDARFlow::Load(model);
  example::Check(net.status());
  // Inputs: RGB images of t and t+1; LiDAR of each time as a sparse disparity raster (0 = none)
  // on that time's own image grid.
  auto sf = (*net)->Estimate(f.image0, f.image1, f.lidar0.ToRaster(), f.lidar1.ToRaster());
  example::Check(sf.status());
  std::printf("scene flow %dx%d: u(48,160) = %.2f px, d0(48,160) = %.2f px (truth %.2f)\n",
              sf->width(), sf->height(), sf->u.at<float>(48, 160), sf->d0.at<float>(48, 160),
              f.gt.d0.at<float>(48, 160));
  example::Check(dlf::WriteKittiFlow(work + "/flow_000000_10.png", sf->u, sf->v));
  example::Check(dlf::WriteKittiDisparity(work + "/disp_0_000000_10.png", sf->d0));
  example::Check(dlf::WriteKittiDisparity(work + "/disp_1_000000_10.png", sf->d1));
  return 0;
}
