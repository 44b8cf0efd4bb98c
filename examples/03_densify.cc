// 03: densify sparse LiDAR disparity, guided by the image (edge-preserving interpolation).
//   03_densify [work_dir]
#include "example_data.h"

#include <cmath>

int main(int argc, char** argv) {
  const std::string work = argc > 1 ? argv[1] : ".";
  const dlf::synth::SyntheticFrame f = example::MakeFrame(3000001, 1000);
  for (const char* name : {"geonn", "epic"}) {
    dlf::densify::DensifyOptions o;
    o.method = *dlf::densify::ParseDensifyMethod(name);
    auto d = dlf::densify::Densify(f.image0, f.lidar0, o);
    example::Check(d.status());
    // D1-style outliers against the exact dense ground truth.
    int bad = 0, n = 0;
    for (int r = 0; r < f.gt.d0.rows; ++r)
      for (int c = 0; c < f.gt.d0.cols; ++c) {
        const float gt = f.gt.d0.at<float>(r, c), e = std::abs(d->disparity.at<float>(r, c) - gt);
        ++n;
        bad += e > 3 && e > 0.05 * gt;
      }
    std::printf("%-6s %d points -> dense %dx%d, D1 outliers %.2f %%, %.1f ms\n", name,
                d->diagnostics.used_points, d->disparity.cols, d->disparity.rows, 100.0 * bad / n,
                d->diagnostics.time_ms);
    example::Check(dlf::WritePanel(work + "/dense_" + std::string(name) + ".png",
                                   dlf::DisparityToColorKitti(d->disparity)));
  }
  return 0;
}
