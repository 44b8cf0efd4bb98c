#include <dlf/core/dataset.h>
#include <dlf/core/file_util.h>

#include <dlf/core/kitti_png.h>

#include <algorithm>
#include <filesystem>
#include <set>
#include <string>
#include <vector>

namespace dlf {
namespace {

namespace fs = std::filesystem;

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::string SizeText(const cv::Size& s) {
  return std::to_string(s.width) + "x" + std::to_string(s.height);
}

// Error when `m` (read from `path`) does not have the size of the reference image.
Status CheckSize(const std::string& path, const cv::Mat& m, const std::string& ref_path,
                 const cv::Size& ref) {
  if (m.size() == ref) return Status::Ok();
  return Status::Error(path + ": size " + SizeText(m.size()) + " (width x height) differs from " +
                       ref_path + " (" + SizeText(ref) + ")");
}

// Reads an optional disparity PNG into `*out` (left empty when the file is absent).
Status LoadOptionalDisparity(const std::string& path, const std::string& ref_path,
                             const cv::Size& ref, cv::Mat* out, bool* found) {
  if (!IsFile(path)) return Status::Ok();
  DLF_ASSIGN_OR_RETURN(cv::Mat d, ReadKittiDisparity(path));
  DLF_RETURN_IF_ERROR(CheckSize(path, d, ref_path, ref));
  *out = std::move(d);
  *found = true;
  return Status::Ok();
}

Status LoadOptionalFlow(const std::string& path, const std::string& ref_path, const cv::Size& ref,
                        cv::Mat* u, cv::Mat* v, bool* found) {
  if (!IsFile(path)) return Status::Ok();
  DLF_ASSIGN_OR_RETURN(FlowField f, ReadKittiFlow(path));
  DLF_RETURN_IF_ERROR(CheckSize(path, f.u, ref_path, ref));
  *u = std::move(f.u);
  *v = std::move(f.v);
  *found = true;
  return Status::Ok();
}

}  // namespace

Result<Dataset> Dataset::Open(const std::string& root) {
  if (root.empty()) return Status::Error("dataset root: empty path");
  std::error_code ec;
  if (!fs::exists(root, ec)) return Status::Error(root + ": dataset root not found");
  if (!fs::is_directory(root, ec)) return Status::Error(root + ": dataset root is not a folder");
  Dataset ds;
  ds.root_ = root;
  while (ds.root_.size() > 1 && ds.root_.back() == '/') ds.root_.pop_back();
  const std::string images = ds.root_ + "/image_2";
  if (!fs::is_directory(images, ec))
    return Status::Error(images +
                         ": missing; a dataset root needs an image_2/ folder (KITTI 2015 layout)");
  fs::directory_iterator it(images, ec);
  if (ec) return Status::Error(images + ": cannot list the folder (" + ec.message() + ")");
  for (const auto& entry : it) {
    const std::string name = entry.path().filename().string();
    if (!EndsWith(name, "_10.png") || name.size() == 7) continue;
    const std::string id = name.substr(0, name.size() - 7);
    if (IsFile(images + "/" + name) && IsFile(images + "/" + id + "_11.png")) ds.ids_.push_back(id);
  }
  std::sort(ds.ids_.begin(), ds.ids_.end());
  return ds;
}

Result<std::vector<std::string>> Dataset::Select(const std::vector<std::string>& requested) const {
  if (requested.empty()) {
    // Nothing to do is an error, not a silent success.
    if (ids_.empty())
      return Status::Error(
          root_ + ": no frames found (a frame needs image_2/<id>_10.png and image_2/<id>_11.png)");
    return ids_;
  }
  std::set<std::string> seen;
  for (const std::string& id : requested) {
    if (id.empty()) return Status::Error(root_ + ": empty frame id in the selection");
    if (!std::binary_search(ids_.begin(), ids_.end(), id))
      return Status::Error(root_ + ": frame '" + id + "' not found (needs image_2/" + id +
                           "_10.png and image_2/" + id + "_11.png)");
    if (!seen.insert(id).second)
      return Status::Error(root_ + ": frame '" + id + "' is selected twice");
  }
  return requested;
}

std::string Dataset::Path(const std::string& folder, const std::string& id,
                          const std::string& suffix) const {
  return root_ + "/" + folder + "/" + id + suffix;
}

Result<Frame> Dataset::Load(const std::string& id, bool load_ground_truth) const {
  if (!std::binary_search(ids_.begin(), ids_.end(), id))
    return Status::Error(root_ + ": frame '" + id + "' not found (needs image_2/" + id +
                         "_10.png and image_2/" + id + "_11.png)");
  Frame f;
  f.id = id;
  f.root = root_;
  const std::string img0_path = Path("image_2", id, "_10.png");
  const std::string img1_path = Path("image_2", id, "_11.png");
  DLF_ASSIGN_OR_RETURN(cv::Mat img0, ReadRgbImage(img0_path));
  DLF_ASSIGN_OR_RETURN(cv::Mat img1, ReadRgbImage(img1_path));
  f.image0 = std::move(img0);
  f.image1 = std::move(img1);
  f.image0_path = img0_path;
  const cv::Size size0 = f.image0.size();
  DLF_RETURN_IF_ERROR(CheckSize(img1_path, f.image1, img0_path, size0));
  const cv::Size size1 = f.image1.size();

  bool unused = false;
  DLF_RETURN_IF_ERROR(
      LoadOptionalDisparity(Path("lidar_0", id), img0_path, size0, &f.lidar0, &unused));
  DLF_RETURN_IF_ERROR(
      LoadOptionalDisparity(Path("lidar_1", id), img1_path, size1, &f.lidar1, &unused));

  auto path_if_present = [](const std::string& p) { return IsFile(p) ? p : std::string(); };
  f.velodyne0_path = path_if_present(Path("velodyne", id, "_10.bin"));
  f.velodyne1_path = path_if_present(Path("velodyne", id, "_11.bin"));
  f.calib_cam_to_cam_path = path_if_present(Path("calib_cam_to_cam", id, ".txt"));
  f.calib_velo_to_cam_path = path_if_present(Path("calib_velo_to_cam", id, ".txt"));

  if (!load_ground_truth) return f;
  GroundTruth gt;
  bool any = false;
  DLF_RETURN_IF_ERROR(
      LoadOptionalDisparity(Path("disp_occ_0", id), img0_path, size0, &gt.occ.d0, &any));
  DLF_RETURN_IF_ERROR(
      LoadOptionalDisparity(Path("disp_occ_1", id), img0_path, size0, &gt.occ.d1, &any));
  DLF_RETURN_IF_ERROR(
      LoadOptionalFlow(Path("flow_occ", id), img0_path, size0, &gt.occ.u, &gt.occ.v, &any));
  SceneFlow noc;
  bool any_noc = false;
  DLF_RETURN_IF_ERROR(
      LoadOptionalDisparity(Path("disp_noc_0", id), img0_path, size0, &noc.d0, &any_noc));
  DLF_RETURN_IF_ERROR(
      LoadOptionalDisparity(Path("disp_noc_1", id), img0_path, size0, &noc.d1, &any_noc));
  DLF_RETURN_IF_ERROR(
      LoadOptionalFlow(Path("flow_noc", id), img0_path, size0, &noc.u, &noc.v, &any_noc));
  if (any_noc) gt.noc = std::move(noc);
  const std::string obj_path = Path("obj_map", id);
  if (IsFile(obj_path)) {
    DLF_ASSIGN_OR_RETURN(cv::Mat obj, ReadObjectMap(obj_path));
    DLF_RETURN_IF_ERROR(CheckSize(obj_path, obj, img0_path, size0));
    gt.obj_map = std::move(obj);
    any = true;
  }
  if (any || any_noc) f.gt = std::move(gt);
  return f;
}

std::vector<std::string> ListGroundTruthFrames(const std::string& root) {
  std::set<std::string> ids;
  for (const char* sub : {"disp_occ_0", "disp_occ_1", "flow_occ"}) {
    const fs::path dir = fs::path(root) / sub;
    std::error_code ec;
    if (!fs::is_directory(dir, ec)) continue;
    for (const auto& e : fs::directory_iterator(dir, ec)) {
      const std::string name = e.path().filename().string();
      if (name.size() > 7 && EndsWith(name, "_10.png")) ids.insert(name.substr(0, name.size() - 7));
    }
  }
  return {ids.begin(), ids.end()};
}

Result<SceneFlow> ReadOccGroundTruth(const std::string& root, const std::string& id) {
  const std::string d0_path = root + "/disp_occ_0/" + id + "_10.png";
  const std::string d1_path = root + "/disp_occ_1/" + id + "_10.png";
  const std::string fl_path = root + "/flow_occ/" + id + "_10.png";
  SceneFlow gt;
  std::string ref_path;
  cv::Size ref;
  auto read_disp = [&](const std::string& path, cv::Mat* out) -> Status {
    if (!IsFile(path)) return Status::Ok();
    DLF_ASSIGN_OR_RETURN(cv::Mat d, ReadKittiDisparity(path));
    if (ref_path.empty()) ref_path = path, ref = d.size();
    DLF_RETURN_IF_ERROR(CheckSize(path, d, ref_path, ref));
    *out = std::move(d);
    return Status::Ok();
  };
  DLF_RETURN_IF_ERROR(read_disp(d0_path, &gt.d0));
  DLF_RETURN_IF_ERROR(read_disp(d1_path, &gt.d1));
  if (IsFile(fl_path)) {
    DLF_ASSIGN_OR_RETURN(FlowField f, ReadKittiFlow(fl_path));
    if (ref_path.empty()) ref_path = fl_path, ref = f.u.size();
    DLF_RETURN_IF_ERROR(CheckSize(fl_path, f.u, ref_path, ref));
    gt.u = std::move(f.u);
    gt.v = std::move(f.v);
  }
  if (ref_path.empty())
    return Status::Error(root + ": frame " + id + " has no ground truth (none of disp_occ_0/" + id +
                         "_10.png, disp_occ_1/" + id + "_10.png, flow_occ/" + id + "_10.png)");
  return gt;
}

}  // namespace dlf
