#include "common/frame_inputs.h"

#include <dlf/calib/kitti_calib.h>
#include <dlf/calib/projection.h>
#include <dlf/core/file_util.h>
#include <dlf/core/kitti_png.h>
#include <dlf/core/velodyne.h>

namespace dlf::apps {

Result<SceneFlow> ReadKittiEstimate(const std::string& dir, const std::string& id,
                                    cv::Size expected) {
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
      return Status::Error(dir + folder + name + ": size " + std::to_string(m->cols) + "x" +
                           std::to_string(m->rows) + " differs from " + std::to_string(want.width) +
                           "x" + std::to_string(want.height));
  return s;
}

Status WriteKittiEstimate(const std::string& dir, const std::string& id, const SceneFlow& sf) {
  for (const char* f : {"/flow", "/disp_0", "/disp_1"})
    DLF_RETURN_IF_ERROR(MakeDirectories(dir + f));
  const std::string name = "/" + id + "_10.png";
  DLF_RETURN_IF_ERROR(WriteKittiFlow(dir + "/flow" + name, sf.u, sf.v));
  DLF_RETURN_IF_ERROR(WriteKittiDisparity(dir + "/disp_0" + name, sf.d0));
  return WriteKittiDisparity(dir + "/disp_1" + name, sf.d1);
}

}  // namespace dlf::apps
