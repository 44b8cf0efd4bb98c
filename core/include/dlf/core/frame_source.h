// Frame sources: where a sequence tool gets its frame pairs.
//
//  - a dataset root in the KITTI 2015 layout (dlf::Dataset, core/dataset.h);
//  - a KITTI raw drive, as downloaded from the KITTI raw data page:
//      DATE/calib_cam_to_cam.txt, DATE/calib_velo_to_cam.txt          (the date's calibration)
//      DATE/DATE_drive_NNNN_sync/image_02/data/0000000000.png ...     (left colour camera)
//      DATE/DATE_drive_NNNN_sync/velodyne_points/data/0000000000.bin  (x, y, z, reflectance)
//  - a rig folder: a rig file (calib/rig.h), a folder of images (.png, .jpg, .jpeg, .ppm,
//    .bmp, .tif, .tiff; 8-bit colour or grey) and a folder of scans with the same file stems
//    (.bin, .ply or .pcd; core/lidar_scan.h), e.g. images/000017.png with scans/000017.pcd.
//
// In the last two, frame pair k is (image k, image k + 1) of the images sorted by name, with
// the scans of both: the t+1 LiDAR is frame k+1's own scan, in its own rig frame. A pair's id
// is image k's file stem ("0000000000"). These sources have no ground truth.
#pragma once

#include <dlf/core/dataset.h>
#include <dlf/core/status.h>

#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace dlf {

/// Consecutive image pairs with a scan per image (a KITTI raw drive or a rig folder).
class ImageScanSequence : public FrameSource {
 public:
  /// Opens a KITTI raw drive DRIVE_sync. Errors, naming the path: not a folder, no
  /// image_02/data or velodyne_points/data, no calibration file in the parent (date) folder,
  /// fewer than two images, an image without its scan.
  static Result<ImageScanSequence> OpenKittiRaw(const std::string& drive_dir);

  /// Opens a rig folder: `rig_file` (must exist; it is parsed by the frame loader,
  /// pipeline::MakeFrameInput), the images in `images_dir`, the scans in `scans_dir`.
  /// Errors, naming the path: a missing folder or rig file, fewer than two images, an image
  /// without a scan of the same stem ("fewer scans than images"), two scans of one stem.
  static Result<ImageScanSequence> OpenRigFolder(const std::string& rig_file,
                                                 const std::string& images_dir,
                                                 const std::string& scans_dir);

  /// Ids of the frame pairs: every image but the last, sorted by name.
  const std::vector<std::string>& frame_ids() const override { return ids_; }

  /// Validates a selection: ids, or ranges "A-B" of frame numbers (inclusive; "5-10" takes
  /// 0000000005 ... 0000000010; for stems made of digits). Empty selection = every pair.
  /// Unknown or repeated ids and empty ranges are errors.
  Result<std::vector<std::string>> Select(const std::vector<std::string>& requested) const override;

  /// Loads pair `id`: both images (same size required) and the paths of both scans and of the
  /// calibration; no ground truth (load_ground_truth is ignored).
  Result<Frame> Load(const std::string& id, bool load_ground_truth = true) const override;

  std::string Describe() const override { return what_ + " " + dir_; }
  /// Folder entries that were skipped because they are not regular files or cannot be
  /// inspected (a broken link, a symlink loop), each naming the entry; and, after Select,
  /// each frame range that asked for more pairs than the source holds.
  std::vector<std::string> Warnings() const override { return warnings_; }
  /// The drive folder (KITTI raw) or the images folder (rig folder).
  const std::string& dir() const { return dir_; }

 private:
  // Lists images_dir_ and scans_dir_ (by lower-case extension) and pairs every image with the
  // scan of its stem; an image without one is the error missing(stem, image file name,
  // number of images, number of scans). Fewer than two images is an error.
  Status PairImagesWithScans(const std::vector<std::string>& image_exts,
                             const std::vector<std::string>& scan_exts,
                             const std::function<std::string(const std::string&, const std::string&,
                                                             size_t, size_t)>& missing);

  std::string what_, dir_;
  std::string images_dir_, scans_dir_, image_ext_hint_;
  std::string calib_cam_to_cam_, calib_velo_to_cam_, rig_file_;
  std::vector<std::string> stems_;        // every image, sorted
  std::vector<std::string> image_files_;  // file name of each stem's image
  std::vector<std::string> scan_files_;   // file name of each stem's scan
  std::vector<std::string> ids_;          // stems_ without the last
  mutable std::vector<std::string> warnings_;  // skipped folder entries, short ranges (Select)
};

/// Which source a tool was pointed at: exactly one of `root`, `kitti_raw`, or `rig` with
/// `images` and `scans`.
struct FrameSourceSpec {
  std::string root;       ///< a KITTI-layout dataset root (--root)
  std::string kitti_raw;  ///< a KITTI raw drive folder (--kitti_raw)
  std::string rig;        ///< a rig file (--rig), with
  std::string images;     ///<   its images folder (--images)
  std::string scans;      ///<   and its scans folder (--scans)
};

/// Opens the source the spec names. Errors: none or several sources given, `rig` without
/// `images` and `scans` (or those without `rig`), and every error of the source's Open.
Result<std::unique_ptr<FrameSource>> OpenFrameSource(const FrameSourceSpec& spec);

}  // namespace dlf
