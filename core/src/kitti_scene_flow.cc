#include <dlf/core/file_util.h>
#include <dlf/core/kitti_png.h>
#include <dlf/core/kitti_scene_flow.h>
#include <dlf/core/util.h>

namespace dlf {
namespace {

std::string SizeMismatch(const std::string& path, const cv::Mat& m, cv::Size want) {
  return path + ": size " + SizeText(m) + " differs from " + std::to_string(want.width) + "x" +
         std::to_string(want.height);
}

}  // namespace

const char* KittiPlaneFolder(KittiPlane plane) {
  switch (plane) {
    case KittiPlane::kFlow:
      return "flow";
    case KittiPlane::kDisp0:
      return "disp_0";
    case KittiPlane::kDisp1:
      return "disp_1";
  }
  return "?";
}

std::string KittiPlaneFile(KittiPlane plane, const std::string& id) {
  return std::string(KittiPlaneFolder(plane)) + "/" + id + "_10.png";
}

bool KittiSceneFlowExists(const std::string& dir, const std::string& id) {
  for (KittiPlane p : kKittiPlanes)
    if (!IsFile(dir + "/" + KittiPlaneFile(p, id))) return false;
  return true;
}

Result<SceneFlow> ReadKittiSceneFlow(const std::string& dir, const std::string& id,
                                     cv::Size expected) {
  const std::string flow_path = dir + "/" + KittiPlaneFile(KittiPlane::kFlow, id);
  DLF_ASSIGN_OR_RETURN(FlowField flow, ReadKittiFlow(flow_path));
  const cv::Size want = expected.empty() ? flow.u.size() : expected;
  if (flow.u.size() != want) return Status::Error(SizeMismatch(flow_path, flow.u, want));
  SceneFlow s{flow.u, flow.v, {}, {}};
  for (KittiPlane p : {KittiPlane::kDisp0, KittiPlane::kDisp1}) {
    const std::string path = dir + "/" + KittiPlaneFile(p, id);
    DLF_ASSIGN_OR_RETURN(cv::Mat d, ReadKittiDisparity(path));
    if (d.size() != want) return Status::Error(SizeMismatch(path, d, want));
    (p == KittiPlane::kDisp0 ? s.d0 : s.d1) = d;
  }
  return s;
}

Status WriteKittiSceneFlow(const std::string& dir, const std::string& id, const SceneFlow& sf) {
  const cv::Size size = sf.u.size();
  if (sf.v.size() != size || sf.d0.size() != size || sf.d1.size() != size)
    return Status::Error(dir + ": frame " + id + ": the scene-flow planes differ in size");
  for (KittiPlane p : kKittiPlanes)
    DLF_RETURN_IF_ERROR(MakeDirectories(dir + "/" + KittiPlaneFolder(p)));
  DLF_RETURN_IF_ERROR(WriteKittiFlow(dir + "/" + KittiPlaneFile(KittiPlane::kFlow, id), sf.u, sf.v));
  DLF_RETURN_IF_ERROR(
      WriteKittiDisparity(dir + "/" + KittiPlaneFile(KittiPlane::kDisp0, id), sf.d0));
  return WriteKittiDisparity(dir + "/" + KittiPlaneFile(KittiPlane::kDisp1, id), sf.d1);
}

}  // namespace dlf
