// A dataset root in the KITTI 2015 layout (ARCHITECTURE.md section 4, "Dataset layout").
//
//   image_2/NNNNNN_10.png, image_2/NNNNNN_11.png        (required)
//   lidar_0/NNNNNN_10.png, lidar_1/NNNNNN_10.png        sparse disparity, KITTI disparity PNG
//   velodyne/NNNNNN_10.bin, velodyne/NNNNNN_11.bin      scans, with
//   calib_cam_to_cam/NNNNNN.txt, calib_velo_to_cam/NNNNNN.txt
//   disp_occ_0, disp_occ_1, flow_occ, disp_noc_0, disp_noc_1, flow_noc, obj_map  (GT, optional)
//
// Every optional file is <folder>/<id>_10.png; absent files leave their field empty. A file
// that exists but cannot be read (corrupt, wrong bit depth or channel count) or whose size
// differs from image_2/<id>_10.png is an error naming the file (and both sizes).
#pragma once

#include <dlf/core/status.h>
#include <dlf/core/types.h>

#include <optional>
#include <string>
#include <vector>

namespace dlf {

/// Ground truth of one frame on frame t's grid (KITTI convention), NaN = invalid.
struct GroundTruth {
  SceneFlow occ;  ///< d0 <- disp_occ_0, d1 <- disp_occ_1, u, v <- flow_occ (a plane is empty when
                  ///< its file is absent)
  std::optional<SceneFlow>
      noc;          ///< from disp_noc_0, disp_noc_1, flow_noc when at least one exists (same rule)
  cv::Mat obj_map;  ///< CV_8UC1, 0 = background; empty when absent
};

/// Everything a frame tool may need for one frame.
struct Frame {
  std::string id;          ///< "000046"
  std::string root;        ///< the dataset root it was loaded from (for messages); may be empty
  cv::Mat image0, image1;  ///< CV_8UC3, R, G, B
  cv::Mat lidar0, lidar1;  ///< CV_32FC1 sparse disparity in pixels, NaN = no point (as
                           ///< ReadKittiDisparity gives); lidar0 on image0's grid, lidar1 on
                           ///< image1's; empty when the file is absent
  std::string image0_path;  ///< the file image0 was read from (for messages); may be empty
  /// Scans of t and t+1 in the LiDAR frame (.bin, .ply or .pcd; core/lidar_scan.h); empty when
  /// absent.
  std::string velodyne0_path, velodyne1_path;
  std::string calib_cam_to_cam_path,
      calib_velo_to_cam_path;  ///< KITTI calibration; empty when absent
  std::string
      rig_path;  ///< a rig file (calib/rig.h) instead of KITTI calibration; empty when absent
  std::optional<GroundTruth> gt;  ///< when any GT file exists and GT was requested
};

/// A sequence of frame pairs a tool can run over (a dataset root, a KITTI raw drive, a rig
/// folder; core/frame_source.h opens any of them).
class FrameSource {
 public:
  virtual ~FrameSource() = default;
  /// Ids of every frame pair, sorted.
  virtual const std::vector<std::string>& frame_ids() const = 0;
  /// Validates a user selection (e.g. from --frames); empty = every frame. Errors name the bad
  /// entry.
  virtual Result<std::vector<std::string>> Select(
      const std::vector<std::string>& requested) const = 0;
  /// Loads one frame pair (with its ground truth when the source has it and it is requested).
  virtual Result<Frame> Load(const std::string& id, bool load_ground_truth = true) const = 0;
  /// What was opened, for messages and summaries, e.g. "dataset root /data/kitti".
  virtual std::string Describe() const = 0;
  /// What was noticed while opening and skipped, one message each naming the path (e.g. a
  /// symlink loop in a data folder); tools print them as warnings. Empty by default.
  virtual std::vector<std::string> Warnings() const { return {}; }
};

/// Read-only view of a dataset root.
class Dataset : public FrameSource {
 public:
  /// Opens `root` and lists its frames; fails when it is not a folder or has no image_2/.
  /// A frame id is any file-name prefix X with image_2/X_10.png and image_2/X_11.png.
  static Result<Dataset> Open(const std::string& root);

  const std::string& root() const { return root_; }
  /// Frame ids that have both image_2/<id>_10.png and _11.png, sorted.
  const std::vector<std::string>& frame_ids() const override { return ids_; }
  /// Validates a user selection (e.g. from --frames); empty selection = all frames. Returns the
  /// ids in the order given; an unknown, empty or repeated id is an error, and so is an empty
  /// selection of a dataset without frames (nothing to do).
  Result<std::vector<std::string>> Select(const std::vector<std::string>& requested) const override;

  /// Loads one frame. Checks that every file of the frame has the size of image_2/<id>_10.png
  /// (lidar_1 against _11.png, which itself must match _10.png), and names the file and both
  /// sizes when not. With load_ground_truth = false no GT file is read and `gt` stays empty.
  Result<Frame> Load(const std::string& id, bool load_ground_truth = true) const override;
  std::string Describe() const override { return "dataset root " + root_; }

  /// Path of a file in the root: Path("disp_occ_0", id) -> root/disp_occ_0/<id>_10.png.
  std::string Path(const std::string& folder, const std::string& id,
                   const std::string& suffix = "_10.png") const;

 private:
  std::string root_;
  std::vector<std::string> ids_;
};

/// Frame ids with ground truth in a KITTI-layout folder (image_2/ not needed): the names
/// <id>_10.png in disp_occ_0/, disp_occ_1/ or flow_occ/, sorted, without repeats.
std::vector<std::string> ListGroundTruthFrames(const std::string& root);

/// The "occ" ground truth of one frame from root/disp_occ_0, disp_occ_1, flow_occ (image_2/ not
/// needed; an absent file leaves its planes empty). The first file found is the size
/// reference. Errors: none of the three files exists (the message names the folder and id),
/// a file cannot be read, sizes differ (names both files and sizes).
Result<SceneFlow> ReadOccGroundTruth(const std::string& root, const std::string& id);

}  // namespace dlf
