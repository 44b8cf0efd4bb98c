#include <dlf/core/kitti_raw.h>
#include <dlf/core/file_util.h>

#include <dlf/core/kitti_png.h>
#include <dlf/core/util.h>

#include <algorithm>
#include <filesystem>
#include <set>
#include <system_error>

namespace dlf {
namespace fs = std::filesystem;

namespace {

std::string ImagePath(const std::string& dir, const std::string& stem) { return dir + "/image_02/data/" + stem + ".png"; }
std::string ScanPath(const std::string& dir, const std::string& stem) { return dir + "/velodyne_points/data/" + stem + ".bin"; }

// The frame number of a stem of digits; -1 when it is not one.
long long FrameNumber(const std::string& s) {
  if (s.empty() || s.size() > 12 || !std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; }))
    return -1;
  return std::stoll(s);
}

}  // namespace

Result<KittiRawDrive> KittiRawDrive::Open(const std::string& drive_dir) {
  std::error_code ec;
  if (!fs::is_directory(drive_dir, ec)) return Status::Error(drive_dir + ": not a folder (expected DATE/DATE_drive_NNNN_sync)");
  KittiRawDrive d;
  d.dir_ = fs::path(drive_dir).lexically_normal().string();
  if (!d.dir_.empty() && d.dir_.back() == '/') d.dir_.pop_back();
  for (const char* sub : {"/image_02/data", "/velodyne_points/data"})
    if (!fs::is_directory(d.dir_ + sub, ec)) return Status::Error(d.dir_ + sub + ": folder not found (KITTI raw layout)");
  const fs::path date = fs::path(d.dir_).parent_path();
  d.calib_cam_to_cam_ = (date / "calib_cam_to_cam.txt").string();
  d.calib_velo_to_cam_ = (date / "calib_velo_to_cam.txt").string();
  for (const std::string& c : {d.calib_cam_to_cam_, d.calib_velo_to_cam_})
    if (!IsFile(c)) return Status::Error(c + ": calibration file not found (the drive's date folder must hold it)");
  for (const auto& e : fs::directory_iterator(d.dir_ + "/image_02/data", ec))
    if (e.is_regular_file() && e.path().extension() == ".png") d.stems_.push_back(e.path().stem().string());
  if (ec) return Status::Error(d.dir_ + "/image_02/data: cannot be listed: " + ec.message());
  std::sort(d.stems_.begin(), d.stems_.end());
  if (d.stems_.size() < 2)
    return Status::Error(d.dir_ + "/image_02/data: " + std::to_string(d.stems_.size()) + " image(s); a frame pair needs two");
  for (const std::string& s : d.stems_)
    if (!IsFile(ScanPath(d.dir_, s)))
      return Status::Error(ScanPath(d.dir_, s) + ": scan missing for image " + ImagePath(d.dir_, s) +
                           " (every image needs its velodyne scan)");
  d.ids_.assign(d.stems_.begin(), d.stems_.end() - 1);
  return d;
}

Result<std::vector<std::string>> KittiRawDrive::Select(const std::vector<std::string>& requested) const {
  if (requested.empty()) return ids_;
  std::vector<std::string> out;
  std::set<std::string> seen;
  auto add = [&](const std::string& id) -> Status {
    if (!std::binary_search(ids_.begin(), ids_.end(), id))
      return Status::Error(dir_ + ": frame '" + id + "' is not the first frame of a pair (image_02/data/" + id +
                           ".png and the next image)");
    if (!seen.insert(id).second) return Status::Error(dir_ + ": frame '" + id + "' selected twice");
    out.push_back(id);
    return Status::Ok();
  };
  for (const std::string& r : requested) {
    const size_t dash = r.find('-');
    if (dash == std::string::npos) {
      DLF_RETURN_IF_ERROR(add(r));
      continue;
    }
    const long long a = FrameNumber(r.substr(0, dash)), b = FrameNumber(r.substr(dash + 1));
    if (a < 0 || b < 0 || b < a) return Status::Error("frame range '" + r + "': expected A-B with frame numbers A <= B");
    const size_t before = out.size();
    for (const std::string& id : ids_) {
      const long long n = FrameNumber(id);
      if (n >= a && n <= b) DLF_RETURN_IF_ERROR(add(id));
    }
    if (out.size() == before) return Status::Error(dir_ + ": frame range '" + r + "' holds no frame pair");
  }
  return out;
}

Result<Frame> KittiRawDrive::Load(const std::string& id) const {
  const auto it = std::lower_bound(ids_.begin(), ids_.end(), id);
  if (it == ids_.end() || *it != id) return Status::Error(dir_ + ": frame '" + id + "' is not the first frame of a pair");
  const std::string next = stems_[static_cast<size_t>(it - ids_.begin()) + 1];
  Frame f;
  f.id = id;
  f.root = dir_;
  Result<cv::Mat> i0 = ReadRgbImage(ImagePath(dir_, id));
  if (!i0.ok()) return i0.status();
  Result<cv::Mat> i1 = ReadRgbImage(ImagePath(dir_, next));
  if (!i1.ok()) return i1.status();
  if (i0->size() != i1->size())
    return Status::Error(ImagePath(dir_, next) + ": size " + SizeText(*i1) + " differs from " + ImagePath(dir_, id) +
                         " (" + SizeText(*i0) + ")");
  f.image0 = std::move(*i0);
  f.image1 = std::move(*i1);
  f.velodyne0_path = ScanPath(dir_, id);
  f.velodyne1_path = ScanPath(dir_, next);
  f.calib_cam_to_cam_path = calib_cam_to_cam_;
  f.calib_velo_to_cam_path = calib_velo_to_cam_;
  return f;
}

}  // namespace dlf
