#include "common/frame_inputs.h"

#include <dlf/calib/kitti_calib.h>
#include <dlf/calib/projection.h>
#include <dlf/core/file_util.h>
#include <dlf/core/kitti_png.h>
#include <dlf/core/velodyne.h>

namespace dlf::apps {

Result<calib::CameraIntrinsics> LoadCamera(const Frame& frame, bool* from_file) {
  if (from_file) *from_file = false;
  if (frame.calib_cam_to_cam_path.empty()) return calib::CameraIntrinsics{};
  auto c = calib::ReadKittiCalibration(frame.calib_cam_to_cam_path, frame.calib_velo_to_cam_path);
  if (!c.ok()) return c.status();
  if (from_file) *from_file = true;
  return c->camera;
}

Result<SparseDepth> LoadLidar(const Frame& frame, int time) {
  const cv::Mat& raster = time == 0 ? frame.lidar0 : frame.lidar1;
  const cv::Size size = frame.image0.size();
  if (!raster.empty()) {
    SparseDepth s = SparseDepth::FromRaster(raster);
    auto cam = LoadCamera(frame);
    if (cam.ok()) calib::FillCameraPoints(*cam, &s);
    return s;
  }
  const std::string& scan_path = time == 0 ? frame.velodyne0_path : frame.velodyne1_path;
  if (scan_path.empty())
    return Status::Error("frame " + frame.id + ": no lidar_" + std::to_string(time) + "/" + frame.id +
                         "_10.png and no velodyne/" + frame.id + "_1" + std::to_string(time) + ".bin");
  if (frame.calib_cam_to_cam_path.empty() || frame.calib_velo_to_cam_path.empty())
    return Status::Error(scan_path + ": a velodyne scan needs calib_cam_to_cam/" + frame.id +
                         ".txt and calib_velo_to_cam/" + frame.id + ".txt");
  auto calib = calib::ReadKittiCalibration(frame.calib_cam_to_cam_path, frame.calib_velo_to_cam_path);
  if (!calib.ok()) return calib.status();
  auto scan = ReadVelodyneBin(scan_path);
  if (!scan.ok()) return scan.status();
  auto s = calib::ProjectScan(*scan, *calib, size.width, size.height);
  if (!s.ok()) return s.status().WithContext(scan_path);
  return s;
}

Result<SceneFlow> ReadKittiEstimate(const std::string& dir, const std::string& id, cv::Size expected) {
  const std::string name = "/" + id + "_10.png";
  auto flow = ReadKittiFlow(dir + "/flow" + name);
  if (!flow.ok()) return flow.status();
  auto d0 = ReadKittiDisparity(dir + "/disp_0" + name);
  if (!d0.ok()) return d0.status();
  auto d1 = ReadKittiDisparity(dir + "/disp_1" + name);
  if (!d1.ok()) return d1.status();
  SceneFlow s{flow->u, flow->v, *d0, *d1};
  const std::pair<const cv::Mat*, std::string> planes[] = {
      {&s.u, "/flow"}, {&s.d0, "/disp_0"}, {&s.d1, "/disp_1"}};
  const cv::Size want = expected.empty() ? s.u.size() : expected;
  for (const auto& [m, folder] : planes)
    if (m->size() != want)
      return Status::Error(dir + folder + name + ": size " + std::to_string(m->cols) + "x" + std::to_string(m->rows) +
                           " differs from " + std::to_string(want.width) + "x" + std::to_string(want.height));
  return s;
}

Status WriteKittiEstimate(const std::string& dir, const std::string& id, const SceneFlow& sf) {
  for (const char* f : {"/flow", "/disp_0", "/disp_1"}) DLF_RETURN_IF_ERROR(MakeDirectories(dir + f));
  const std::string name = "/" + id + "_10.png";
  DLF_RETURN_IF_ERROR(WriteKittiFlow(dir + "/flow" + name, sf.u, sf.v));
  DLF_RETURN_IF_ERROR(WriteKittiDisparity(dir + "/disp_0" + name, sf.d0));
  return WriteKittiDisparity(dir + "/disp_1" + name, sf.d1);
}

}  // namespace dlf::apps
