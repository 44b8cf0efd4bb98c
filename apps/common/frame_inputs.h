// What every frame tool needs from a dataset frame: LiDAR of both times as point lists on their
// own image grids, the camera, and KITTI-layout estimate folders (read and write).
#pragma once

#include <dlf/calib/camera.h>
#include <dlf/core/dataset.h>
#include <dlf/core/status.h>
#include <dlf/core/types.h>

#include <string>

namespace dlf::apps {

/// LiDAR of frame t (`time` = 0) or t+1 (`time` = 1): from lidar_<time>/<id>_10.png when the
/// frame has it, otherwise from velodyne/<id>_1<time>.bin projected with the frame's KITTI
/// calibration (z-buffered, image_2 grid of that time). X, Y, Z are filled. Error when neither
/// exists or a file is unreadable.
Result<SparseDepth> LoadLidar(const Frame& frame, int time);

/// The camera of image_2: from calib_cam_to_cam (+ velo_to_cam) when present, otherwise the
/// KITTI-like defaults of calib::CameraIntrinsics (then `*from_file` is false).
Result<calib::CameraIntrinsics> LoadCamera(const Frame& frame, bool* from_file = nullptr);

/// Reads an estimate in the KITTI submission layout: <dir>/flow/<id>_10.png,
/// <dir>/disp_0/<id>_10.png, <dir>/disp_1/<id>_10.png. Invalid pixels are NaN. Errors name the
/// missing or unreadable file and size mismatches with `expected` (when not empty).
Result<SceneFlow> ReadKittiEstimate(const std::string& dir, const std::string& id, cv::Size expected = {});

/// Writes the three PNGs of an estimate atomically (creating the folders).
Status WriteKittiEstimate(const std::string& dir, const std::string& id, const SceneFlow& sf);

}  // namespace dlf::apps
