#include <dlf/pipeline/mapping.h>

#include <Eigen/Dense>

#include <cmath>
#include <cstdio>

namespace dlf::pipeline {

std::vector<PointMotion> PointMotionsAt(const std::vector<Eigen::Vector3d>& points_camera,
                                        const calib::CameraIntrinsics& camera, int width,
                                        int height, const cv::Mat& motion,
                                        const cv::Mat& own_motion,
                                        const Eigen::Matrix3d& lidar_from_camera, double min_depth,
                                        double max_depth) {
  const Eigen::Matrix3f to_lidar = lidar_from_camera.cast<float>();
  std::vector<PointMotion> out(points_camera.size());
  if (motion.empty()) return out;
  for (size_t i = 0; i < points_camera.size(); ++i) {
    const Eigen::Vector3d& p = points_camera[i];
    PointMotion& pm = out[i];
    if (!p.allFinite() || p.z() <= min_depth || p.z() > max_depth) continue;
    const Eigen::Vector2d q = camera.Project(p);
    const long c = std::lround(q.x()), r = std::lround(q.y());
    if (c < 0 || r < 0 || c >= width || r >= height) continue;
    pm.pixel_x = static_cast<int>(c);
    pm.pixel_y = static_cast<int>(r);
    const cv::Vec3f m = motion.at<cv::Vec3f>(pm.pixel_y, pm.pixel_x);
    if (!std::isfinite(m[0]) || !std::isfinite(m[1]) || !std::isfinite(m[2])) continue;
    pm.valid = true;
    pm.motion_camera = Eigen::Vector3f(m[0], m[1], m[2]);
    pm.motion_lidar = to_lidar * pm.motion_camera;
    if (!own_motion.empty()) {
      const cv::Vec3f o = own_motion.at<cv::Vec3f>(pm.pixel_y, pm.pixel_x);
      pm.own_motion_camera = Eigen::Vector3f(o[0], o[1], o[2]);
      pm.own_motion_lidar = to_lidar * pm.own_motion_camera;
    }
  }
  return out;
}

Result<std::unique_ptr<SceneFlowEstimator>> SceneFlowEstimator::Create(const Config& config,
                                                                       const RigCalibration& rig) {
  DLF_RETURN_IF_ERROR(rig.Validate());
  DLF_RETURN_IF_ERROR(
      config.projection.Validate().WithContext("SceneFlowEstimator::Config::projection"));
  if (config.pooled_alignment_frames < 0)
    return Status::Error("SceneFlowEstimator::Config::pooled_alignment_frames must be >= 0 (got " +
                         std::to_string(config.pooled_alignment_frames) + ")");
  DLF_ASSIGN_OR_RETURN(auto p, Pipeline::Create(config.options));
  std::unique_ptr<SceneFlowEstimator> e(new SceneFlowEstimator());
  e->config_ = config;
  e->rig_ = rig;
  e->pipeline_ = std::move(p);
  return e;
}

Result<MappingResult> SceneFlowEstimator::Estimate(const cv::Mat& image0, const cv::Mat& image1,
                                                   const std::vector<Eigen::Vector3d>& scan0,
                                                   const std::vector<Eigen::Vector3d>& scan1,
                                                   ChannelOrder channel_order) {
  if (image0.empty() || image0.type() != CV_8UC3)
    return Status::Error("image0: expected a non-empty CV_8UC3 image");
  const int w = image0.cols, h = image0.rows;
  const Eigen::Matrix3d rot = rig_.camera_from_lidar.topLeftCorner<3, 3>();
  const Eigen::Vector3d trans = rig_.camera_from_lidar.topRightCorner<3, 1>();
  auto to_camera = [&](const std::vector<Eigen::Vector3d>& scan) {
    std::vector<Eigen::Vector3d> c;
    c.reserve(scan.size());
    for (const Eigen::Vector3d& p : scan) c.push_back(rot * p + trans);
    return c;
  };
  const std::vector<Eigen::Vector3d> cam0 = to_camera(scan0);
  MappingResult out;
  FrameInput in;
  in.image0 = image0;
  in.image1 = image1;
  in.channel_order = channel_order;
  in.camera = rig_.camera;
  auto l0 =
      calib::ProjectCameraPoints(cam0, rig_.camera, w, h, config_.projection, &out.projection0);
  if (!l0.ok()) return l0.status().WithContext("scan at t");
  auto l1 = calib::ProjectCameraPoints(to_camera(scan1), rig_.camera, w, h, config_.projection,
                                       &out.projection1);
  if (!l1.ok()) return l1.status().WithContext("scan at t+1");
  in.lidar0 = std::move(*l0);
  in.lidar1 = std::move(*l1);
  if (in.lidar0.points.empty()) return Status::Error("scan at t: no point projects into the image");
  if (in.lidar1.points.empty())
    return Status::Error("scan at t+1: no point projects into the image");
  if (config_.check_alignment) {
    calib::AlignmentPool one;
    DLF_RETURN_IF_ERROR(one.Add(in.image0, in.camera, in.lidar0.points));
    DLF_ASSIGN_OR_RETURN(auto check, one.Check());
    out.alignment0 = check;
    out.alignment_warning = LidarAlignmentWarning("scan at t", check);
    if (!pooled_done_ && config_.pooled_alignment_frames > 1) {
      pool_.Merge(one);
      if (pool_.frames() >= config_.pooled_alignment_frames) {
        DLF_ASSIGN_OR_RETURN(auto pooled, pool_.Check());
        out.pooled_alignment = pooled;
        char what[64];
        std::snprintf(what, sizeof what, "calibration check (first %d frames pooled)",
                      pool_.frames());
        out.pooled_alignment_warning = LidarAlignmentWarning(what, pooled);
        pool_ = calib::AlignmentPool();  // its frames are not needed any more
        pooled_done_ = true;
      }
    }
  }
  DLF_ASSIGN_OR_RETURN(auto fr, pipeline_->Process(in));
  out.frame = std::move(fr);
  for (const MethodEstimate& e : out.frame.estimates) {
    MappingEstimate me;
    me.method = e.method;
    me.flow = e.flow;
    me.ego_motion = e.ego_motion;
    me.static_mask = e.static_mask;
    me.confidence = e.confidence;
    me.pixels = e.motion;
    me.own_motion = e.own_motion;
    if (me.pixels.motion.empty()) {
      DLF_ASSIGN_OR_RETURN(auto m3, calib::SceneFlowTo3D(e.flow, rig_.camera));
      me.pixels = std::move(m3);
    }
    me.point_motion =
        PointMotionsAt(cam0, rig_.camera, w, h, me.pixels.motion, me.own_motion, rot.transpose(),
                       config_.projection.min_depth, config_.projection.max_depth);
    out.estimates.push_back(std::move(me));
  }
  return out;
}

}  // namespace dlf::pipeline
