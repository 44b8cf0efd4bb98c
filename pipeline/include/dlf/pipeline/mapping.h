// Library API for mapping pipelines: configure once, call per frame with two images, the two
// LiDAR scans (3D points in the LiDAR frame) and the rig calibration; get every selected
// estimate with the 3D motion of each pixel and of each LiDAR point of time t.
//
//   dlf::pipeline::SceneFlowEstimator::Config config;         // model path, options
//   auto est = dlf::pipeline::SceneFlowEstimator::Create(config, rig);
//   auto r = (*est)->Estimate(rgb0, rgb1, scan0, scan1);      // per frame
//   r->estimates[0].point_motion[i]                            // motion of scan0[i]
//
// Frames: LiDAR points p_in_lidar in metres; rig.camera_from_lidar maps them into the camera
// frame (x right, y down, z forward) of the rectified left camera at the same time. The scans of
// t and t+1 are each taken in the rig's own frame at that time. Motions are expressed in the
// camera frame of time t (and, rotated, in the LiDAR frame of time t), metres per frame pair.
#pragma once

#include <dlf/calib/alignment.h>
#include <dlf/calib/camera.h>
#include <dlf/calib/projection.h>
#include <dlf/calib/rig.h>
#include <dlf/core/status.h>
#include <dlf/pipeline/pipeline.h>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <cmath>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace dlf::pipeline {

/// Camera intrinsics and the LiDAR mount of a rig (calib::CameraLidarRig: one type, one
/// Validate, shared with the rig file's calib::Rig).
using RigCalibration = calib::CameraLidarRig;

/// Motion of one LiDAR point of time t.
struct PointMotion {
  /// True when the point projects into the image (in front of the camera, inside the frame)
  /// and the estimate has a finite 3D motion at its pixel.
  bool valid = false;
  int pixel_x = -1, pixel_y = -1;  ///< the pixel (round of the projection); -1 when outside
  Eigen::Vector3f motion_camera = Eigen::Vector3f::Zero();  ///< camera frame of t, metres
  Eigen::Vector3f motion_lidar = Eigen::Vector3f::Zero();   ///< LiDAR frame of t, metres
  /// The point's own motion, the camera's removed (MethodEstimate::own_motion at its pixel),
  /// camera and LiDAR frames of t, metres; about 0 for a static point. NaN when the estimate
  /// has no own motion (no ego_motion) or the point is not valid.
  Eigen::Vector3f own_motion_camera = Eigen::Vector3f::Constant(std::nanf(""));
  Eigen::Vector3f own_motion_lidar = Eigen::Vector3f::Constant(std::nanf(""));
};

/// The motion of each point of a scan given in the camera frame of t (`points_camera`): its
/// pixel (round of the projection by `camera`, inside width x height, depth in (min_depth,
/// max_depth]) and the per-pixel `motion` and `own_motion` (CV_32FC3, camera frame of t; own
/// motion may be empty) there; the LiDAR-frame vectors through `lidar_from_camera` (a rotation).
std::vector<PointMotion> PointMotionsAt(const std::vector<Eigen::Vector3d>& points_camera,
                                        const calib::CameraIntrinsics& camera, int width,
                                        int height, const cv::Mat& motion,
                                        const cv::Mat& own_motion,
                                        const Eigen::Matrix3d& lidar_from_camera, double min_depth,
                                        double max_depth);

struct MappingEstimate {
  Method method = Method::kNetwork;
  SceneFlow flow;  ///< u, v, d0, d1 on frame t's grid, pixels
  /// As in MethodEstimate (pipeline.h): the refined methods' camera motion t -> t+1 and
  /// static mask (255 static, 0 moving), the conventional method's d0 confidence.
  std::optional<refinement::EgoMotion> ego_motion;
  cv::Mat static_mask, confidence;
  calib::SceneFlow3D pixels;              ///< per-pixel 3D points and motion (camera frame of t)
  cv::Mat own_motion;                     ///< as MethodEstimate::own_motion
  std::vector<PointMotion> point_motion;  ///< one per input point of the time-t scan, same order
};

struct MappingResult {
  std::vector<MappingEstimate> estimates;             ///< in Config::options.methods order
  FrameResult frame;                                  ///< the pipeline's timings and summaries
  calib::ProjectionSummary projection0, projection1;  ///< what happened to the scans' points
  /// The scan at t against image0 (calib::CheckLidarAlignment; Config::check_alignment):
  /// looks_wrong flags a rig that is clearly off for this frame. nullopt when not run.
  std::optional<calib::AlignmentCheck> alignment0;
  /// The warning text for alignment0 when it looks wrong (empty otherwise).
  std::string alignment_warning;
  /// The first Config::pooled_alignment_frames frames' scans at t pooled into one check
  /// (calib::AlignmentPool: it finds smaller errors than one frame): set on the call that
  /// completes the pool, once per estimator; nullopt on every other call.
  std::optional<calib::AlignmentCheck> pooled_alignment;
  /// The warning text for pooled_alignment when it looks wrong (empty otherwise).
  std::string pooled_alignment_warning;
};

class SceneFlowEstimator {
 public:
  struct Config {
    PipelineOptions options;              ///< methods, model path (empty = default model), options
    calib::ProjectionOptions projection;  ///< depth limits of the LiDAR projection
    /// Check the scan at t against image0 on every frame (about 10-60 ms). Default true.
    bool check_alignment = true;
    /// With check_alignment: the first this many frames are also pooled into one check
    /// (MappingResult::pooled_alignment), holding about 5.6 MB per 1242x375 frame until then.
    /// 0 or 1: no pooled check. Default 10; >= 0.
    int pooled_alignment_frames = 10;
  };

  /// Validates the calibration and options and loads the network.
  static Result<std::unique_ptr<SceneFlowEstimator>> Create(const Config& config,
                                                            const RigCalibration& rig);

  /// Estimates one frame pair. image0, image1: CV_8UC3 of one size whose channels are in
  /// `channel_order` (cv::imread gives ChannelOrder::kBgr). scan0, scan1: LiDAR points of t
  /// and t+1 in the LiDAR frame (metres); non-finite points are ignored.
  /// Errors: bad images, a scan with no point inside the image, pipeline errors.
  Result<MappingResult> Estimate(const cv::Mat& image0, const cv::Mat& image1,
                                 const std::vector<Eigen::Vector3d>& scan0,
                                 const std::vector<Eigen::Vector3d>& scan1,
                                 ChannelOrder channel_order);

  const RigCalibration& rig() const { return rig_; }
  Pipeline& pipeline() { return *pipeline_; }

 private:
  SceneFlowEstimator() = default;
  Config config_;
  RigCalibration rig_;
  std::unique_ptr<Pipeline> pipeline_;
  calib::AlignmentPool pool_;  ///< the frames pooled so far (until the pooled check ran)
  bool pooled_done_ = false;
};

}  // namespace dlf::pipeline
