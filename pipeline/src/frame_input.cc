// A loaded Frame -> FrameInput: calibration, undistortion, LiDAR projection and the
// plausibility checks of both (pipeline.h: FrameInput::Validate, MakeFrameInput).
#include <dlf/calib/kitti_calib.h>
#include <dlf/calib/projection.h>
#include <dlf/calib/rig.h>
#include <dlf/core/lidar_scan.h>
#include <dlf/core/util.h>
#include <dlf/pipeline/pipeline.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <optional>

namespace dlf::pipeline {

using dlf::SizeText;

Status FrameInput::Validate() const {
  for (const auto& [m, name] :
       {std::pair<const cv::Mat*, const char*>{&image0, "image0"}, {&image1, "image1"}}) {
    if (m->empty()) return Status::Error(std::string(name) + ": empty image");
    if (m->type() != CV_8UC3)
      return Status::Error(std::string(name) + ": expected an 8-bit 3-channel image");
  }
  if (image0.size() != image1.size())
    return Status::Error("image sizes differ: image0 " + SizeText(image0) + ", image1 " +
                         SizeText(image1));
  if (image0.cols < kMinImageSide || image0.rows < kMinImageSide)
    return Status::Error("image size " + SizeText(image0) + " is below the minimum of " +
                         std::to_string(kMinImageSide) + " px per side");
  for (const auto& [l, name] :
       {std::pair<const SparseDepth*, const char*>{&lidar0, "lidar0"}, {&lidar1, "lidar1"}}) {
    if (l->width != image0.cols || l->height != image0.rows)
      return Status::Error(std::string(name) + ": LiDAR image size " + std::to_string(l->width) +
                           "x" + std::to_string(l->height) + " differs from the image size " +
                           SizeText(image0));
    int inside = 0;
    for (const LidarPoint& p : l->points)
      if (std::isfinite(p.d) && p.d > 0 && p.x > -0.5f && p.y > -0.5f && p.x < l->width - 0.5f &&
          p.y < l->height - 0.5f)
        ++inside;
    if (inside == 0)
      return Status::Error(std::string(name) + ": empty LiDAR (no valid point inside the image)");
  }
  return camera.Validate();
}

namespace {

// Drops the points of `depth` outside `range` (Z from X, Y, Z when filled, else from d).
int DropOutOfRange(const calib::CameraIntrinsics& camera, const LidarRange& range,
                   SparseDepth* depth) {
  const size_t before = depth->points.size();
  auto bad = [&](const LidarPoint& p) {
    const double z = std::isfinite(p.Z) ? static_cast<double>(p.Z) : camera.DepthFromDisparity(p.d);
    return !std::isfinite(p.d) || !(p.d > 0) || !std::isfinite(z) || z < range.min_depth_m ||
           z > range.max_depth_m;
  };
  depth->points.erase(std::remove_if(depth->points.begin(), depth->points.end(), bad),
                      depth->points.end());
  return static_cast<int>(before - depth->points.size());
}

// Plausibility checks of a calibration against the images: what passes them can still be
// wrong, what fails them cannot be right (docs/robustness.md).

// A field of view outside [1, 170] degrees (e.g. a focal length of 1e-9 px) or a principal
// point far outside the image.
Status CheckFieldOfView(const CameraIntrinsics& cam, int w, int h, const std::string& calib) {
  constexpr double kPi = 3.14159265358979323846;
  const double fov_x = 2 * std::atan(w / (2 * cam.fx)) * 180 / kPi;
  const double fov_y = 2 * std::atan(h / (2 * cam.fy)) * 180 / kPi;
  char msg[320];
  if (!(fov_x >= 1 && fov_x <= 170 && fov_y >= 1 && fov_y <= 170)) {
    std::snprintf(msg, sizeof(msg),
                  ": fx = %g, fy = %g px give a %.3g x %.3g degree field of view for %dx%d images "
                  "(plausible: 1 to 170 degrees); is the calibration for these images?",
                  cam.fx, cam.fy, fov_x, fov_y, w, h);
    return Status::Error(calib + msg);
  }
  if (!(cam.cx >= -0.5 * w && cam.cx <= 1.5 * w && cam.cy >= -0.5 * h && cam.cy <= 1.5 * h)) {
    std::snprintf(msg, sizeof(msg),
                  ": principal point (%g, %g) lies far outside the %dx%d image; is the "
                  "calibration for these images?",
                  cam.cx, cam.cy, w, h);
    return Status::Error(calib + msg);
  }
  return Status::Ok();
}

// The calibration's own image size (KITTI S_rect_02) against the images; a few pixels of
// difference (KITTI's frames vary by up to 4 px) are accepted, a share above 5 % is not.
Status CheckCalibratedSize(const Frame& frame, int calib_w, int calib_h) {
  if (calib_w <= 0 || calib_h <= 0) return Status::Ok();
  const int w = frame.image0.cols, h = frame.image0.rows;
  if (std::abs(w - calib_w) <= 0.05 * calib_w && std::abs(h - calib_h) <= 0.05 * calib_h)
    return Status::Ok();
  const std::string image_name =
      frame.image0_path.empty() ? "frame " + frame.id + "'s images" : frame.image0_path;
  return Status::Error(image_name + ": size " + SizeText(frame.image0) +
                       " differs from S_rect_02 " + std::to_string(calib_w) + "x" +
                       std::to_string(calib_h) + " of " + frame.calib_cam_to_cam_path +
                       " (the calibration is for other images)");
}

// An undistortion that maps less than half of the output image to inside the input (e.g. a
// distortion coefficient of 1e10: an all-black image).
Status CheckUndistortionMaps(const cv::Mat& map_x, const cv::Mat& map_y, const std::string& rig) {
  size_t inside = 0;
  for (int r = 0; r < map_x.rows; ++r) {
    const float* mx = map_x.ptr<float>(r);
    const float* my = map_y.ptr<float>(r);
    for (int c = 0; c < map_x.cols; ++c)
      inside += mx[c] >= 0 && mx[c] <= map_x.cols - 1 && my[c] >= 0 && my[c] <= map_x.rows - 1;
  }
  const double share = static_cast<double>(inside) / static_cast<double>(map_x.total());
  if (share >= 0.5) return Status::Ok();
  char msg[200];
  std::snprintf(msg, sizeof(msg),
                ": the distortion maps only %.1f %% of the undistorted image inside the image "
                "(need 50 %%); are camera.distortion's coefficients right?",
                100 * share);
  return Status::Error(rig + msg);
}

}  // namespace

Result<FrameInput> MakeFrameInput(const Frame& frame, const LidarRange& range) {
  if (!(range.min_depth_m > 0 && range.max_depth_m > range.min_depth_m &&
        range.max_dropped_share >= 0 && range.max_dropped_share <= 1))
    return Status::Error(
        "LiDAR range: need 0 < min_depth_m < max_depth_m and max_dropped_share in [0, 1]");
  FrameInput in;
  in.image0 = frame.image0;
  in.image1 = frame.image1;
  // The LiDAR -> camera transform of the scans, when the frame has a calibration.
  std::optional<Eigen::Matrix4d> camera_from_lidar;
  std::string calib_name;
  if (!frame.rig_path.empty()) {
    if (!frame.calib_cam_to_cam_path.empty())
      return Status::Error(frame.rig_path +
                           ": a frame takes a rig file or KITTI calibration files, not both");
    DLF_ASSIGN_OR_RETURN(const calib::Rig rig, calib::ReadRigFile(frame.rig_path));
    const std::string image_name =
        frame.image0_path.empty() ? "frame " + frame.id + "'s images" : frame.image0_path;
    if (frame.image0.cols != rig.width || frame.image0.rows != rig.height)
      return Status::Error(image_name + ": size " + SizeText(frame.image0) +
                           " differs from the rig file " + frame.rig_path +
                           " (camera.width x camera.height = " + std::to_string(rig.width) + "x" +
                           std::to_string(rig.height) + ")");
    if (rig.HasDistortion()) {
      // Undistort both images onto the pinhole camera of the same K (bilinear), so that the
      // estimates and the projected LiDAR share one distortion-free grid.
      cv::Mat k = (cv::Mat_<double>(3, 3) << rig.camera.fx, 0, rig.camera.cx, 0, rig.camera.fy,
                   rig.camera.cy, 0, 0, 1);
      cv::Mat map_x, map_y;
      cv::initUndistortRectifyMap(k, cv::Mat(rig.distortion), cv::Mat(), k, frame.image0.size(),
                                  CV_32FC1, map_x, map_y);
      DLF_RETURN_IF_ERROR(CheckUndistortionMaps(map_x, map_y, frame.rig_path));
      cv::remap(frame.image0, in.image0, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
      cv::remap(frame.image1, in.image1, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
    }
    in.camera = rig.camera;
    camera_from_lidar = rig.camera_from_lidar;
    calib_name = frame.rig_path;
  } else if (!frame.calib_cam_to_cam_path.empty()) {
    if (frame.calib_velo_to_cam_path.empty())
      return Status::Error(frame.calib_cam_to_cam_path + ": calib_velo_to_cam/" + frame.id +
                           ".txt is missing");
    DLF_ASSIGN_OR_RETURN(auto c, calib::ReadKittiCalibration(frame.calib_cam_to_cam_path,
                                                             frame.calib_velo_to_cam_path));
    DLF_RETURN_IF_ERROR(CheckCalibratedSize(frame, c.image_width, c.image_height));
    in.camera = c.camera;
    camera_from_lidar = c.camera_from_velodyne;
    calib_name = frame.calib_cam_to_cam_path;
  }
  const int w = frame.image0.cols, h = frame.image0.rows;
  if (!calib_name.empty()) DLF_RETURN_IF_ERROR(CheckFieldOfView(in.camera, w, h, calib_name));
  in.camera_from_lidar = camera_from_lidar;
  for (int t = 0; t < 2; ++t) {
    const cv::Mat& raster = t == 0 ? frame.lidar0 : frame.lidar1;
    SparseDepth& out = t == 0 ? in.lidar0 : in.lidar1;
    const std::string raster_name =
        frame.root.empty()
            ? "lidar_" + std::to_string(t) + "/" + frame.id + "_10.png"
            : frame.root + "/lidar_" + std::to_string(t) + "/" + frame.id + "_10.png";
    std::string source;
    const std::string& scan_path = t == 0 ? frame.velodyne0_path : frame.velodyne1_path;
    if (!raster.empty()) {
      out = SparseDepth::FromRaster(raster);
      calib::FillCameraPoints(in.camera, &out);
      source = raster_name;
      in.lidar_other_ignored[t] = !scan_path.empty();
    } else {
      if (scan_path.empty())
        return Status::Error("frame " + frame.id + ": no LiDAR for time t" + (t == 0 ? "" : "+1") +
                             " (neither " + raster_name + " nor velodyne/" + frame.id + "_1" +
                             std::to_string(t) + ".bin)");
      if (!camera_from_lidar)
        return Status::Error(scan_path + ": a velodyne scan needs calib_cam_to_cam/" + frame.id +
                             ".txt and calib_velo_to_cam/" + frame.id + ".txt");
      DLF_ASSIGN_OR_RETURN(auto scan, ReadLidarScan(scan_path));
      calib::ProjectionSummary projected;
      auto s = calib::ProjectScan(scan, in.camera, *camera_from_lidar, w, h, {}, &projected);
      if (!s.ok()) return s.status().WithContext(scan_path);
      out = std::move(*s);
      source = scan_path;
      in.lidar_scan_points[t] = static_cast<long long>(projected.input);
      in.lidar_scan_in_image[t] = static_cast<long long>(projected.kept + projected.occluded);
      if (t == 0) {
        auto check = calib::CheckLidarAlignment(in.image0, in.camera, out.points);
        if (!check.ok()) return check.status().WithContext(scan_path);
        in.lidar_alignment = *check;
      }
    }
    in.lidar_source[t] = source;
    if (out.points.empty())
      return Status::Error(source + ": empty LiDAR (no point inside the image" +
                           (calib_name.empty()
                                ? std::string(")")
                                : "; is camera_from_lidar of " + calib_name + " right?)"));
    const size_t total = out.points.size();
    in.lidar_out_of_range[t] = DropOutOfRange(in.camera, range, &out);
    if (in.lidar_out_of_range[t] > range.max_dropped_share * static_cast<double>(total) ||
        out.points.empty()) {
      char msg[160];
      std::snprintf(msg, sizeof(msg),
                    "%d of %zu LiDAR points lie outside the plausible depth range [%g, %g] m",
                    in.lidar_out_of_range[t], total, range.min_depth_m, range.max_depth_m);
      return Status::Error(source + ": " + msg + " (wrong encoding or calibration?)");
    }
  }
  return in;
}

std::string LidarAlignmentWarning(const std::string& source, const calib::AlignmentCheck& a) {
  if (!a.looks_wrong) return "";
  const bool gaps = a.GapsDecide();
  char msg[160];
  std::snprintf(msg, sizeof msg, "%s %.0f %% better",
                gaps ? "the scan's contours between its rings match the image's horizontal edges"
                     : "the scan's depth edges match the image's edges",
                100.0 * ((gaps ? a.gaps.gain : a.gain) - 1.0));
  char gain[96];
  std::snprintf(gain, sizeof gain, " %s; below %.1f %% would be noise)",
                gaps ? "gap contours" : "depth-edge points",
                100.0 * ((gaps ? a.gaps.warn_threshold : a.warn_threshold) - 1.0));
  return source + ": " + msg + " after " + a.BestPerturbationText() + " (" +
         std::to_string(gaps ? a.gaps.contours : a.edge_points) + gain +
         ": the LiDAR -> camera calibration looks wrong "
         "(from KITTI's files it needs R_rect_00 and P_rect_02's offset: dlf-rig writes it)";
}

std::vector<std::string> FrameInputWarnings(const FrameInput& input) {
  std::vector<std::string> w;
  for (int t = 0; t < 2; ++t) {
    const std::string time = t == 0 ? "t" : "t+1";
    if (input.lidar_other_ignored[t])
      w.push_back("time " + time + " has a LiDAR raster and a velodyne scan; using the raster " +
                  input.lidar_source[t] + " (remove it to use the scan)");
    if (input.lidar_out_of_range[t] > 0)
      w.push_back(std::to_string(input.lidar_out_of_range[t]) + " LiDAR point(s) of time " + time +
                  " outside the plausible depth range dropped");
    const long long n = input.lidar_scan_points[t], in_image = input.lidar_scan_in_image[t];
    if (n > 0 && static_cast<double>(in_image) < kMinScanShareInImage * static_cast<double>(n)) {
      char share[32];
      std::snprintf(share, sizeof share, "%.2f %%", 100.0 * static_cast<double>(in_image) / n);
      w.push_back(input.lidar_source[t] + ": only " + std::to_string(in_image) + " of " +
                  std::to_string(n) + " scan points (" + share +
                  ") project into the image; is camera_from_lidar right (LiDAR frame -> camera "
                  "frame: x right, y down, z forward)?");
    }
  }
  if (input.lidar_alignment && input.lidar_alignment->looks_wrong)
    w.push_back(LidarAlignmentWarning(input.lidar_source[0], *input.lidar_alignment));
  return w;
}

}  // namespace dlf::pipeline
