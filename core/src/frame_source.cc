#include <dlf/core/frame_source.h>

#include <dlf/core/file_util.h>
#include <dlf/core/kitti_png.h>
#include <dlf/core/lidar_scan.h>
#include <dlf/core/util.h>

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <functional>
#include <map>
#include <set>
#include <system_error>

namespace dlf {
namespace fs = std::filesystem;

namespace {

// The frame number of a stem of digits; -1 when it is not one.
long long FrameNumber(const std::string& s) {
  if (s.empty() || s.size() > 12 ||
      !std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; }))
    return -1;
  return std::stoll(s);
}

std::string LowerExt(const fs::path& p) {
  std::string e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return std::tolower(c); });
  return e;
}

std::string Normal(const std::string& dir) {
  std::string d = fs::path(dir).lexically_normal().string();
  while (d.size() > 1 && d.back() == '/') d.pop_back();
  return d;
}

// Files of `dir` whose lower-case extension is in `exts`, by stem. Two files of one stem are
// an error.
// Entries that are not regular files, or whose type cannot be read (a symlink loop, a broken
// link), are skipped; those with a wanted extension get a message in `warnings`.
Status ListByStem(const std::string& dir, const std::vector<std::string>& exts,
                  std::map<std::string, std::string>* out, std::vector<std::string>* warnings) {
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    std::error_code type_ec;
    const bool regular = e.is_regular_file(type_ec);
    if (!regular) {
      const bool wanted =
          std::find(exts.begin(), exts.end(), LowerExt(e.path())) != exts.end();
      if (type_ec || (wanted && !e.is_directory(type_ec)))
        warnings->push_back(e.path().string() + ": skipped, not a regular file" +
                            (type_ec ? " (" + type_ec.message() + ")" : std::string()));
      continue;
    }
    if (std::find(exts.begin(), exts.end(), LowerExt(e.path())) == exts.end()) continue;
    const std::string stem = e.path().stem().string();
    const std::string name = e.path().filename().string();
    auto [it, inserted] = out->emplace(stem, name);
    if (!inserted)
      return Status::Error(dir + ": two files of stem '" + stem + "' (" + it->second + ", " + name +
                           "); keep one");
  }
  if (ec) return Status::Error(dir + ": cannot be listed: " + ec.message());
  return Status::Ok();
}

}  // namespace

Result<ImageScanSequence> ImageScanSequence::OpenKittiRaw(const std::string& drive_dir) {
  std::error_code ec;
  if (!fs::is_directory(drive_dir, ec))
    return Status::Error(drive_dir + ": not a folder (expected DATE/DATE_drive_NNNN_sync)");
  ImageScanSequence s;
  s.what_ = "KITTI raw drive";
  s.dir_ = Normal(drive_dir);
  s.images_dir_ = s.dir_ + "/image_02/data";
  s.scans_dir_ = s.dir_ + "/velodyne_points/data";
  for (const std::string& sub : {s.images_dir_, s.scans_dir_})
    if (!fs::is_directory(sub, ec))
      return Status::Error(sub + ": folder not found (KITTI raw layout)");
  const fs::path date = fs::path(s.dir_).parent_path();
  s.calib_cam_to_cam_ = (date / "calib_cam_to_cam.txt").string();
  s.calib_velo_to_cam_ = (date / "calib_velo_to_cam.txt").string();
  for (const std::string& c : {s.calib_cam_to_cam_, s.calib_velo_to_cam_})
    if (!IsFile(c))
      return Status::Error(c +
                           ": calibration file not found (the drive's date folder must hold it)");
  DLF_RETURN_IF_ERROR(s.PairImagesWithScans(
      {".png"}, {".bin"}, [&](const std::string& stem, const std::string& name, size_t, size_t) {
        return s.scans_dir_ + "/" + stem + ".bin: scan missing for image " + s.images_dir_ + "/" +
               name + " (every image needs its velodyne scan)";
      }));
  return s;
}

Result<ImageScanSequence> ImageScanSequence::OpenRigFolder(const std::string& rig_file,
                                                           const std::string& images_dir,
                                                           const std::string& scans_dir) {
  std::error_code ec;
  if (!IsFile(rig_file)) return Status::Error(rig_file + ": rig file not found");
  for (const std::string& d : {images_dir, scans_dir})
    if (!fs::is_directory(d, ec)) return Status::Error(d + ": not a folder");
  ImageScanSequence s;
  s.what_ = "rig folder";
  s.dir_ = Normal(images_dir);
  s.images_dir_ = s.dir_;
  s.scans_dir_ = Normal(scans_dir);
  s.rig_file_ = rig_file;
  DLF_RETURN_IF_ERROR(s.PairImagesWithScans(
      {".png", ".jpg", ".jpeg", ".ppm", ".bmp", ".tif", ".tiff"}, LidarScanExtensions(),
      [&](const std::string& stem, const std::string& name, size_t n_images, size_t n_scans) {
        return s.scans_dir_ + ": no scan " + stem + ".bin, .ply or .pcd for image " +
               s.images_dir_ + "/" + name + " (" + std::to_string(n_scans) + " scans for " +
               std::to_string(n_images) + " images; every image needs its scan)";
      }));
  return s;
}

Status ImageScanSequence::PairImagesWithScans(
    const std::vector<std::string>& image_exts, const std::vector<std::string>& scan_exts,
    const std::function<std::string(const std::string&, const std::string&, size_t, size_t)>&
        missing) {
  std::map<std::string, std::string> images, scans;
  DLF_RETURN_IF_ERROR(ListByStem(images_dir_, image_exts, &images, &warnings_));
  DLF_RETURN_IF_ERROR(ListByStem(scans_dir_, scan_exts, &scans, &warnings_));
  if (images.size() < 2)
    return Status::Error(images_dir_ + ": " + std::to_string(images.size()) +
                         " image(s); a frame pair needs two");
  for (const auto& [stem, name] : images) {
    auto it = scans.find(stem);
    if (it == scans.end()) return Status::Error(missing(stem, name, images.size(), scans.size()));
    stems_.push_back(stem);
    image_files_.push_back(name);
    scan_files_.push_back(it->second);
  }
  ids_.assign(stems_.begin(), stems_.end() - 1);
  return Status::Ok();
}

Result<std::vector<std::string>> ImageScanSequence::Select(
    const std::vector<std::string>& requested) const {
  if (requested.empty()) return ids_;
  std::vector<std::string> out;
  std::set<std::string> seen;
  auto add = [&](const std::string& id) -> Status {
    if (!std::binary_search(ids_.begin(), ids_.end(), id))
      return Status::Error(dir_ + ": frame '" + id +
                           "' is not the first frame of a pair (an image and the next one)");
    if (!seen.insert(id).second) return Status::Error(dir_ + ": frame '" + id + "' selected twice");
    out.push_back(id);
    return Status::Ok();
  };
  for (const std::string& r : requested) {
    const size_t dash = r.find('-');
    if (dash == std::string::npos || std::binary_search(ids_.begin(), ids_.end(), r)) {
      DLF_RETURN_IF_ERROR(add(r));
      continue;
    }
    const long long a = FrameNumber(r.substr(0, dash)), b = FrameNumber(r.substr(dash + 1));
    if (a < 0 || b < 0 || b < a)
      return Status::Error("frame range '" + r + "': expected A-B with frame numbers A <= B");
    const size_t before = out.size();
    for (const std::string& id : ids_) {
      const long long n = FrameNumber(id);
      if (n >= a && n <= b) DLF_RETURN_IF_ERROR(add(id));
    }
    if (out.size() == before)
      return Status::Error(dir_ + ": frame range '" + r + "' holds no frame pair");
    if (static_cast<long long>(out.size() - before) < b - a + 1)
      warnings_.push_back(dir_ + ": frame range '" + r + "' asks for " +
                          std::to_string(b - a + 1) + " frame pairs, the source has " +
                          std::to_string(out.size() - before) + " of them (" + out[before] +
                          (out.size() - before > 1 ? " to " + out.back() : "") + ")");
  }
  return out;
}

Result<Frame> ImageScanSequence::Load(const std::string& id, bool /*load_ground_truth*/) const {
  const auto it = std::lower_bound(ids_.begin(), ids_.end(), id);
  if (it == ids_.end() || *it != id)
    return Status::Error(dir_ + ": frame '" + id + "' is not the first frame of a pair");
  const size_t k = static_cast<size_t>(it - ids_.begin());
  const std::string path0 = images_dir_ + "/" + image_files_[k],
                    path1 = images_dir_ + "/" + image_files_[k + 1];
  Frame f;
  f.id = id;
  f.root = dir_;
  DLF_ASSIGN_OR_RETURN(f.image0, ReadRgbImage(path0));
  DLF_ASSIGN_OR_RETURN(f.image1, ReadRgbImage(path1));
  if (f.image0.size() != f.image1.size())
    return Status::Error(path1 + ": size " + SizeText(f.image1) + " differs from " + path0 + " (" +
                         SizeText(f.image0) + ")");
  f.image0_path = path0;
  f.velodyne0_path = scans_dir_ + "/" + scan_files_[k];
  f.velodyne1_path = scans_dir_ + "/" + scan_files_[k + 1];
  f.calib_cam_to_cam_path = calib_cam_to_cam_;
  f.calib_velo_to_cam_path = calib_velo_to_cam_;
  f.rig_path = rig_file_;
  return f;
}

Result<std::unique_ptr<FrameSource>> OpenFrameSource(const FrameSourceSpec& spec) {
  const bool rig_part = !spec.rig.empty() || !spec.images.empty() || !spec.scans.empty();
  const int given = int(!spec.root.empty()) + int(!spec.kitti_raw.empty()) + int(rig_part);
  if (given != 1)
    return Status::Error(
        "give exactly one frame source: root (a dataset root), kitti_raw (a KITTI raw drive), or "
        "rig (a rig file) with images and scans (folders)");
  if (!spec.root.empty()) {
    DLF_ASSIGN_OR_RETURN(auto d, Dataset::Open(spec.root));
    return std::unique_ptr<FrameSource>(new Dataset(std::move(d)));
  }
  if (!spec.kitti_raw.empty()) {
    DLF_ASSIGN_OR_RETURN(ImageScanSequence s, ImageScanSequence::OpenKittiRaw(spec.kitti_raw));
    return std::unique_ptr<FrameSource>(new ImageScanSequence(std::move(s)));
  }
  if (spec.rig.empty() || spec.images.empty() || spec.scans.empty())
    return Status::Error(
        "a rig folder needs rig (a rig file), images and scans (folders) together");
  DLF_ASSIGN_OR_RETURN(auto s, ImageScanSequence::OpenRigFolder(spec.rig, spec.images, spec.scans));
  return std::unique_ptr<FrameSource>(new ImageScanSequence(std::move(s)));
}

}  // namespace dlf
