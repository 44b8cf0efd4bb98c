#include <dlf/synth/lidar_sim.h>

#include <dlf/calib/projection.h>
#include <dlf/synth/lidar_sampling.h>

#include <cmath>

namespace dlf::synth {

Status LidarOptions::Validate() const {
  if (num_points < 100 || num_points > 20000)
    return Status::Error("lidar options: num_points must be in [100, 20000] (got " +
                         std::to_string(num_points) + ")");
  if (scan_lines < 1) return Status::Error("lidar options: scan_lines must be >= 1");
  if (!std::isfinite(scan_elevation_min_deg) || !std::isfinite(scan_elevation_max_deg) ||
      !(scan_elevation_min_deg < scan_elevation_max_deg) || scan_elevation_min_deg < -89 ||
      scan_elevation_max_deg > 89)
    return Status::Error(
        "lidar options: need -89 <= scan_elevation_min_deg < scan_elevation_max_deg <= 89");
  if (!std::isfinite(range_noise_sigma) || range_noise_sigma < 0)
    return Status::Error("lidar options: range_noise_sigma must be finite and >= 0");
  if (!(outlier_fraction >= 0 && outlier_fraction <= 1))
    return Status::Error("lidar options: outlier_fraction must be in [0, 1]");
  if (!(max_range_m > 0)) return Status::Error("lidar options: max_range_m must be > 0");
  if (!sensor_in_camera.allFinite())
    return Status::Error("lidar options: sensor_in_camera must be finite");
  if (!std::isfinite(outlier_min_disparity) || !std::isfinite(outlier_max_disparity) ||
      !(outlier_min_disparity > 0) || !(outlier_min_disparity < outlier_max_disparity))
    return Status::Error(
        "lidar options: need finite 0 < outlier_min_disparity < outlier_max_disparity");
  return Status::Ok();
}

Result<LidarOptions::Pattern> ParseLidarPattern(const std::string& name) {
  if (name == "uniform") return LidarOptions::Pattern::kUniform;
  if (name == "scan" || name == "scanlines") return LidarOptions::Pattern::kScanLines;
  if (name == "raycast") return LidarOptions::Pattern::kRaycast;
  return Status::Error("unknown LiDAR pattern '" + name + "' (expected uniform, scan or raycast)");
}

Result<SparseDepth> SimulateLidar(const cv::Mat& disparity, const calib::CameraIntrinsics& camera,
                                  const LidarOptions& options, uint64_t seed) {
  DLF_RETURN_IF_ERROR(options.Validate());
  DLF_RETURN_IF_ERROR(camera.Validate());
  if (disparity.empty() || disparity.type() != CV_32FC1)
    return Status::Error("SimulateLidar: disparity must be a non-empty CV_32FC1 map");
  if (options.pattern == LidarOptions::Pattern::kRaycast)
    return Status::Error(
        "SimulateLidar: the raycast pattern needs the scene (synth::GenerateFrame), not a "
        "disparity map");
  SparseDepth depth;
  if (options.pattern == LidarOptions::Pattern::kUniform) {
    DLF_ASSIGN_OR_RETURN(depth,
                         SampleUniform(disparity, static_cast<size_t>(options.num_points), seed));
  } else {
    ScanLineOptions so;
    so.rings = options.scan_lines;
    so.elevation_min_deg = options.scan_elevation_min_deg;
    so.elevation_max_deg = options.scan_elevation_max_deg;
    so.sensor_in_camera = options.sensor_in_camera;
    auto s = SampleScanLines(disparity, camera, so);
    if (!s.ok()) return s.status();
    // Coarsen the azimuth step until about num_points remain (the count falls like 1 / step
    // once a step spans more than a pixel; below that pixels, not firings, limit it).
    for (int iter = 0;
         iter < 8 && s->points.size() > static_cast<size_t>(options.num_points) * 103 / 100;
         ++iter) {
      so.azimuth_step_deg *= static_cast<double>(s->points.size()) / options.num_points;
      s = SampleScanLines(disparity, camera, so);
      if (!s.ok()) return s.status();
    }
    depth = std::move(s).value();
  }
  calib::FillCameraPoints(camera, &depth);
  DLF_RETURN_IF_ERROR(ApplyLidarNoise(options, camera, seed, &depth));
  return depth;
}

Status ApplyLidarNoise(const LidarOptions& options, const calib::CameraIntrinsics& camera,
                       uint64_t seed, SparseDepth* depth) {
  if (options.range_noise_sigma > 0 || options.outlier_fraction > 0) {
    NoiseModel noise;
    noise.range_sigma_m = options.range_noise_sigma;
    noise.outlier_fraction = options.outlier_fraction;
    noise.outlier_min_disparity = options.outlier_min_disparity;
    noise.outlier_max_disparity = options.outlier_max_disparity;
    noise.seed = seed ^ 0x6e6f697365ULL;
    DLF_RETURN_IF_ERROR(ApplyNoise(noise, camera, depth));
  }
  return Status::Ok();
}

}  // namespace dlf::synth
