#include <dlf/calib/scene_flow_3d.h>
#include <dlf/core/util.h>

#include <cmath>
#include <string>

namespace dlf::calib {
namespace {

bool Positive(float d) { return std::isfinite(d) && d > 0; }

using dlf::SizeText;

const cv::Vec3f kNan3(kInvalid, kInvalid, kInvalid);

}  // namespace

Result<SceneFlow3D> SceneFlowTo3D(const SceneFlow& flow, const CameraIntrinsics& camera) {
  DLF_RETURN_IF_ERROR(camera.Validate());
  if (flow.empty()) return Status::Error("SceneFlowTo3D: the scene flow is empty");
  const cv::Mat* planes[4] = {&flow.u, &flow.v, &flow.d0, &flow.d1};
  const char* names[4] = {"u", "v", "d0", "d1"};
  for (int i = 0; i < 4; ++i) {
    if (planes[i]->type() != CV_32FC1)
      return Status::Error(std::string("SceneFlowTo3D: plane ") + names[i] + " is not CV_32FC1");
    if (planes[i]->size() != flow.u.size())
      return Status::Error(std::string("SceneFlowTo3D: plane ") + names[i] + " is " +
                           SizeText(*planes[i]) + ", u is " + SizeText(flow.u));
  }
  const int h = flow.height(), w = flow.width();
  SceneFlow3D out;
  out.points_t = cv::Mat(h, w, CV_32FC3, cv::Scalar::all(kInvalid));
  out.points_t1 = out.points_t.clone();
  out.motion = out.points_t.clone();
  for (int r = 0; r < h; ++r) {
    const float* u = flow.u.ptr<float>(r);
    const float* v = flow.v.ptr<float>(r);
    const float* d0 = flow.d0.ptr<float>(r);
    const float* d1 = flow.d1.ptr<float>(r);
    cv::Vec3f* p0 = out.points_t.ptr<cv::Vec3f>(r);
    cv::Vec3f* p1 = out.points_t1.ptr<cv::Vec3f>(r);
    cv::Vec3f* m = out.motion.ptr<cv::Vec3f>(r);
    for (int c = 0; c < w; ++c) {
      const bool ok0 = Positive(d0[c]);
      const bool ok1 = Positive(d1[c]) && std::isfinite(u[c]) && std::isfinite(v[c]);
      Eigen::Vector3d a, b;
      if (ok0) {
        a = camera.BackProject(c, r, d0[c]);
        p0[c] = cv::Vec3f(float(a.x()), float(a.y()), float(a.z()));
      }
      if (ok1) {
        b = camera.BackProject(c + double(u[c]), r + double(v[c]), d1[c]);
        p1[c] = cv::Vec3f(float(b.x()), float(b.y()), float(b.z()));
      }
      if (ok0 && ok1) {
        const Eigen::Vector3d mm = b - a;
        m[c] = cv::Vec3f(float(mm.x()), float(mm.y()), float(mm.z()));
      }
    }
  }
  return out;
}

Result<SceneFlow> SceneFlowFrom3D(const cv::Mat& points_t, const cv::Mat& motion,
                                  const CameraIntrinsics& camera) {
  DLF_RETURN_IF_ERROR(camera.Validate());
  if (points_t.empty()) return Status::Error("SceneFlowFrom3D: points_t is empty");
  if (points_t.type() != CV_32FC3 || motion.type() != CV_32FC3)
    return Status::Error("SceneFlowFrom3D: points_t and motion must be CV_32FC3");
  if (points_t.size() != motion.size())
    return Status::Error("SceneFlowFrom3D: points_t is " + SizeText(points_t) + ", motion is " +
                         SizeText(motion));
  const int h = points_t.rows, w = points_t.cols;
  SceneFlow out = SceneFlow::Create(h, w);
  for (int r = 0; r < h; ++r) {
    const cv::Vec3f* p0 = points_t.ptr<cv::Vec3f>(r);
    const cv::Vec3f* m = motion.ptr<cv::Vec3f>(r);
    float* u = out.u.ptr<float>(r);
    float* v = out.v.ptr<float>(r);
    float* d0 = out.d0.ptr<float>(r);
    float* d1 = out.d1.ptr<float>(r);
    for (int c = 0; c < w; ++c) {
      const Eigen::Vector3d a(p0[c][0], p0[c][1], p0[c][2]);
      if (!a.allFinite() || !(a.z() > 0)) continue;
      d0[c] = static_cast<float>(camera.DisparityFromDepth(a.z()));
      const Eigen::Vector3d mm(m[c][0], m[c][1], m[c][2]);
      if (!mm.allFinite() || !(a.z() + mm.z() > 0)) continue;
      const Eigen::Vector4d f = SceneFlowFromMotion(camera, c, r, a, mm);
      u[c] = static_cast<float>(f[0]);
      v[c] = static_cast<float>(f[1]);
      d1[c] = static_cast<float>(f[3]);
    }
  }
  return out;
}

}  // namespace dlf::calib
