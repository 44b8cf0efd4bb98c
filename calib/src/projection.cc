#include <dlf/calib/projection.h>

#include <algorithm>
#include <cmath>
#include <string>

namespace dlf::calib {

Status ProjectionOptions::Validate() const {
  if (!std::isfinite(min_depth) || !(min_depth > 0))
    return Status::Error("ProjectionOptions: min_depth must be finite and > 0 (got " +
                         std::to_string(min_depth) + ")");
  if (std::isnan(max_depth) || !(max_depth > min_depth))
    return Status::Error("ProjectionOptions: max_depth must be > min_depth (got " +
                         std::to_string(max_depth) + ")");
  return Status::Ok();
}

Result<SparseDepth> ProjectCameraPoints(const std::vector<Eigen::Vector3d>& points_in_camera,
                                        const CameraIntrinsics& camera, int width, int height,
                                        const ProjectionOptions& options,
                                        ProjectionSummary* summary) {
  DLF_RETURN_IF_ERROR(options.Validate());
  DLF_RETURN_IF_ERROR(camera.Validate());
  if (width <= 0 || height <= 0)
    return Status::Error("ProjectCameraPoints: image size must be positive (got " +
                         std::to_string(width) + " x " + std::to_string(height) + ")");
  ProjectionSummary s;
  s.input = points_in_camera.size();
  // Per pixel: index of the nearest point so far (-1 = none).
  std::vector<int> best(static_cast<size_t>(width) * height, -1);
  std::vector<LidarPoint> candidates;
  candidates.reserve(points_in_camera.size() / 4);
  std::vector<size_t> pixel_of;  // pixel index of each candidate
  std::vector<double> depth_of;  // exact depth of each candidate
  for (const Eigen::Vector3d& p : points_in_camera) {
    if (!p.allFinite()) {
      ++s.non_finite;
      continue;
    }
    if (p.z() <= options.min_depth) {
      ++s.behind;
      continue;
    }
    if (p.z() > options.max_depth) {
      ++s.too_far;
      continue;
    }
    const Eigen::Vector2d px = camera.Project(p);
    // Reject far-out projections before rounding (lround of huge values is undefined).
    if (!(px.x() > -1.0 && px.x() < width + 1.0 && px.y() > -1.0 && px.y() < height + 1.0)) {
      ++s.outside;
      continue;
    }
    const long c = std::lround(px.x()), r = std::lround(px.y());
    if (c < 0 || c >= width || r < 0 || r >= height) {
      ++s.outside;
      continue;
    }
    LidarPoint lp;
    lp.x = static_cast<float>(options.snap_to_pixel_centres ? double(c) : px.x());
    lp.y = static_cast<float>(options.snap_to_pixel_centres ? double(r) : px.y());
    lp.d = static_cast<float>(camera.DisparityFromDepth(p.z()));
    lp.X = static_cast<float>(p.x());
    lp.Y = static_cast<float>(p.y());
    lp.Z = static_cast<float>(p.z());
    const size_t pix = static_cast<size_t>(r) * width + c;
    int& slot = best[pix];
    if (slot >= 0) {
      ++s.occluded;
      // Keep the nearer one; on equal depth the earlier point stays.
      if (p.z() < depth_of[slot]) {
        candidates[slot] = lp;
        depth_of[slot] = p.z();
      }
      continue;
    }
    slot = static_cast<int>(candidates.size());
    candidates.push_back(lp);
    pixel_of.push_back(pix);
    depth_of.push_back(p.z());
  }
  SparseDepth out;
  out.width = width;
  out.height = height;
  std::vector<size_t> order(candidates.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(),
            [&](size_t a, size_t b) { return pixel_of[a] < pixel_of[b]; });
  out.points.reserve(order.size());
  for (size_t i : order) out.points.push_back(candidates[i]);
  s.kept = out.points.size();
  if (summary) *summary = s;
  return out;
}

Result<SparseDepth> ProjectScan(const std::vector<VelodynePoint>& scan,
                                const CameraIntrinsics& camera,
                                const Eigen::Matrix4d& camera_from_velodyne, int width, int height,
                                const ProjectionOptions& options, ProjectionSummary* summary) {
  if (!camera_from_velodyne.allFinite())
    return Status::Error("ProjectScan: camera_from_velodyne has non-finite entries");
  const Eigen::Matrix3d r = camera_from_velodyne.topLeftCorner<3, 3>();
  const Eigen::Vector3d t = camera_from_velodyne.topRightCorner<3, 1>();
  std::vector<Eigen::Vector3d> cam;
  cam.reserve(scan.size());
  for (const VelodynePoint& p : scan) cam.push_back(r * Eigen::Vector3d(p.x, p.y, p.z) + t);
  return ProjectCameraPoints(cam, camera, width, height, options, summary);
}

Result<SparseDepth> ProjectScan(const std::vector<VelodynePoint>& scan,
                                const KittiCalibration& calib, int width, int height,
                                const ProjectionOptions& options, ProjectionSummary* summary) {
  return ProjectScan(scan, calib.camera, calib.camera_from_velodyne, width, height, options,
                     summary);
}

void FillCameraPoints(const CameraIntrinsics& camera, SparseDepth* depth) {
  for (LidarPoint& p : depth->points) {
    if (!(p.d > 0) || !std::isfinite(p.d) || !std::isfinite(p.x) || !std::isfinite(p.y)) {
      p.X = p.Y = p.Z = kInvalid;
      continue;
    }
    const Eigen::Vector3d q = camera.BackProject(p.x, p.y, p.d);
    p.X = static_cast<float>(q.x());
    p.Y = static_cast<float>(q.y());
    p.Z = static_cast<float>(q.z());
  }
}

}  // namespace dlf::calib
