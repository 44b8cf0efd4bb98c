// Internal: the scene model of the refinement (RefinementOptions::scene_model): static
// probability, motion labels (static background, rigid objects, free pixels) and the motions.
#pragma once

#include "level.h"
#include "rigid_costs.h"

#include <dlf/calib/camera.h>
#include <dlf/refinement/ego_motion.h>
#include <dlf/refinement/refinement.h>

#include <array>
#include <vector>

namespace dlf::refinement::internal {

using Pose = std::array<double, 6>;  ///< angle-axis (3), translation (3): camera_t1_from_camera_t
                                     ///< of one label

Pose PoseFromMotion(const EgoMotion& m);
EgoMotion MotionFromPose(const Pose& p);

/// The motion of a camera-t point p that is at p1 (camera t+1) with the camera motion `ego`
/// removed: ego^-1(p1) - p, camera-t coordinates.
inline Eigen::Vector3d OwnDisplacementOfImage(const EgoMotion& ego, const Eigen::Vector3d& p,
                                              const Eigen::Vector3d& p1) {
  return ego.rotation.transpose() * (p1 - ego.translation) - p;
}
/// The same for a point that moves with `motion` (camera_t1_from_object_t).
inline Eigen::Vector3d OwnDisplacement(const EgoMotion& ego, const EgoMotion& motion,
                                       const Eigen::Vector3d& p) {
  return OwnDisplacementOfImage(ego, p, motion.rotation * p + motion.translation);
}

/// The camera of a pyramid level with sx, sy level pixels per full-resolution pixel
/// (pixel centres map as (x + 0.5) s - 0.5; disparities scale with sx, depth is unchanged).
RigidCamera LevelCamera(const calib::CameraIntrinsics& cam, double sx, double sy);

struct SceneModel {
  cv::Mat probability;  ///< CV_32FC1 full resolution, P(static)
  cv::Mat labels;       ///< CV_32SC1 full resolution: 0 static, k >= 1 object k, -1 free
  cv::Mat d0;  ///< CV_32FC1 full resolution: the initial d0 fused with motion stereo (the start of
               ///< static pixels)
  std::vector<Pose> poses;            ///< poses[label]: poses[0] the camera motion
  std::vector<ObjectMotion> objects;  ///< objects[k - 1] of label k
};

/// The scene model of frame t from the full-resolution level (its initial estimate, images
/// and densified t+1 LiDAR), the frame-t LiDAR points and the camera motion.
SceneModel BuildSceneModel(const Level& full, const cv::Mat& image0, const SparseDepth& lidar0,
                           const EgoMotion& ego, const calib::CameraIntrinsics& camera,
                           const RefinementOptions& o);

/// After the finest level: objects whose solved motion is implausible (own speed above
/// o.object_max_speed_m per frame, or the segment centroid's t+1 position moved by more than
/// o.object_max_refit_m from the RANSAC motion's) and single rigid pixels with an absurd induced motion (target more than an image
/// size away, d1 <= 0) take the values of the initial estimate `init` (the coarse levels'
/// correction of these pixels came from the rejected motion) and count as free pixels;
/// surviving objects are renumbered 1..K.
void FinalizeRigidPixels(const SceneFlow& init, const RefinementOptions& o, SceneModel* model,
                         SceneFlow* solved);

/// Labels at a level's size (nearest neighbour).
cv::Mat LabelsAtLevel(const cv::Mat& labels, int w, int h);

/// For every rigid pixel (label >= 0) of a level, replaces u, v, d1 in x (4 per pixel,
/// row-major) by the values its d0 and its label's pose induce.
void InduceRigidFlow(const cv::Mat& labels, const std::vector<Pose>& poses, const RigidCamera& cam,
                     std::vector<double>* x);

}  // namespace dlf::refinement::internal
