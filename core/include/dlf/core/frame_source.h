// A KITTI raw drive, as downloaded from the KITTI raw data page:
//
//   DATE/calib_cam_to_cam.txt, DATE/calib_velo_to_cam.txt         (the date's calibration)
//   DATE/DATE_drive_NNNN_sync/image_02/data/0000000000.png ...     (left colour camera)
//   DATE/DATE_drive_NNNN_sync/velodyne_points/data/0000000000.bin  (x, y, z, reflectance float32)
//
// Frame pair k is (image k, image k + 1) with the scans of both: the t+1 LiDAR is frame k+1's
// own scan, in its own rig frame. A pair's id is frame k's file stem ("0000000000").
#pragma once

#include <dlf/core/dataset.h>
#include <dlf/core/status.h>

#include <string>
#include <vector>

namespace dlf {

class KittiRawDrive {
 public:
  /// Opens DRIVE_sync. Errors, naming the path: not a folder, no image_02/data or
  /// velodyne_points/data, no calibration file in the parent (date) folder, fewer than two
  /// images, an image without its scan.
  static Result<KittiRawDrive> Open(const std::string& drive_dir);

  const std::string& drive_dir() const { return dir_; }
  /// Ids of the frame pairs: every image but the last, sorted by name.
  const std::vector<std::string>& frame_ids() const { return ids_; }

  /// Validates a selection: ids, or ranges "A-B" of frame numbers (inclusive; "5-10" takes
  /// 0000000005 ... 0000000010). Empty selection = every pair. Unknown or repeated ids and
  /// empty ranges are errors.
  Result<std::vector<std::string>> Select(const std::vector<std::string>& requested) const;

  /// Loads pair `id`: both images (same size required) and the paths of both scans and of the
  /// date's calibration files; no ground truth.
  Result<Frame> Load(const std::string& id) const;

 private:
  std::string dir_, calib_cam_to_cam_, calib_velo_to_cam_;
  std::vector<std::string> stems_;  // every image, sorted
  std::vector<std::string> ids_;    // stems_ without the last
};

}  // namespace dlf
