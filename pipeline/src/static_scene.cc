#include <dlf/pipeline/static_scene.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

namespace dlf::pipeline {

Status StaticSceneOptions::Validate() const {
  if (!(fit_inlier_px > 0) || !std::isfinite(fit_inlier_px))
    return Status::Error("StaticSceneOptions: fit_inlier_px must be finite and > 0");
  if (!(max_residual_px > 0) || !std::isfinite(max_residual_px))
    return Status::Error("StaticSceneOptions: max_residual_px must be finite and > 0");
  if (ransac_iterations <= 0)
    return Status::Error("StaticSceneOptions: ransac_iterations must be > 0");
  return Status::Ok();
}

namespace {

bool Finite(float v) { return std::isfinite(v); }

Status CheckPlanes(const FrameGroundTruth& g, const cv::Size& size, const char* name) {
  for (const cv::Mat* m : {&g.disparity, &g.flow.u, &g.flow.v}) {
    if (m->empty() || m->type() != CV_32FC1)
      return Status::Error(std::string("CompleteStaticScene: the ") + name +
                           " planes must be non-empty CV_32FC1");
    if (m->size() != size)
      return Status::Error(std::string("CompleteStaticScene: the ") + name +
                           " planes differ in size from the occ disparity");
  }
  return Status::Ok();
}

// The given u, v, d0 and the rigid d1 where the rigid flow agrees with the measured one.
SceneFlow AcceptedSceneFlow(const FrameGroundTruth& g, const SceneFlow& rigid,
                            double max_residual_px, int* d1_pixels) {
  SceneFlow s{g.flow.u.clone(), g.flow.v.clone(), g.disparity.clone(),
              cv::Mat(g.disparity.size(), CV_32FC1, cv::Scalar(kInvalid))};
  *d1_pixels = 0;
  for (int r = 0; r < s.height(); ++r)
    for (int c = 0; c < s.width(); ++c) {
      const float u = s.u.at<float>(r, c), v = s.v.at<float>(r, c);
      const float ru = rigid.u.at<float>(r, c), rv = rigid.v.at<float>(r, c);
      if (!Finite(u) || !Finite(v) || !Finite(ru) || !Finite(rv) || !Finite(s.d0.at<float>(r, c)))
        continue;
      if (std::hypot(ru - u, rv - v) > max_residual_px) continue;
      s.d1.at<float>(r, c) = rigid.d1.at<float>(r, c);
      ++*d1_pixels;
    }
  return s;
}

// Step 4: forward splat of the accepted d1 to frame t+1's grid, the nearest point winning.
cv::Mat SplatToNextFrame(const SceneFlow& s) {
  cv::Mat out(s.d0.size(), CV_32FC1, cv::Scalar(kInvalid));
  for (int r = 0; r < s.height(); ++r)
    for (int c = 0; c < s.width(); ++c) {
      const float d1 = s.d1.at<float>(r, c);
      if (!(d1 > 0)) continue;
      const long x = std::lround(c + s.u.at<float>(r, c));
      const long y = std::lround(r + s.v.at<float>(r, c));
      if (x < 0 || y < 0 || x >= out.cols || y >= out.rows) continue;
      float& dst = out.at<float>(static_cast<int>(y), static_cast<int>(x));
      if (!(dst >= d1)) dst = d1;  // NaN or farther: replaced
    }
  return out;
}

}  // namespace

Result<StaticScene> CompleteStaticScene(const FrameGroundTruth& occ, const FrameGroundTruth& noc,
                                        const CameraIntrinsics& camera,
                                        const StaticSceneOptions& options) {
  DLF_RETURN_IF_ERROR(options.Validate());
  DLF_RETURN_IF_ERROR(camera.Validate());
  if (occ.disparity.empty())
    return Status::Error("CompleteStaticScene: the occ disparity is empty");
  const cv::Size size = occ.disparity.size();
  DLF_RETURN_IF_ERROR(CheckPlanes(occ, size, "occ"));
  DLF_RETURN_IF_ERROR(CheckPlanes(noc, size, "noc"));

  // Step 1: the camera motion from the noc correspondences.
  SparseDepth points = SparseDepth::FromRaster(noc.disparity);
  const SceneFlow noc_flow{noc.flow.u, noc.flow.v, noc.disparity, cv::Mat()};
  refinement::EgoMotionOptions fit;
  fit.inlier_flow_px = options.fit_inlier_px;
  fit.ransac_iterations = options.ransac_iterations;
  StaticScene out;
  for (const auto& p : points.points)
    if (Finite(noc.flow.u.at<float>(static_cast<int>(p.y), static_cast<int>(p.x))) &&
        Finite(noc.flow.v.at<float>(static_cast<int>(p.y), static_cast<int>(p.x))))
      ++out.fit_points;
  auto motion = refinement::EstimateEgoMotionFromSceneFlow(points, noc_flow, camera, fit);
  if (!motion.ok()) return motion.status().WithContext("CompleteStaticScene");
  out.motion = *motion;

  // Steps 2 and 3, and the residuals of the static model against the measured flow.
  const SceneFlow rigid = refinement::RigidSceneFlow(occ.disparity, out.motion, camera);
  std::vector<double> residuals;
  for (int r = 0; r < size.height; ++r)
    for (int c = 0; c < size.width; ++c) {
      const float u = occ.flow.u.at<float>(r, c), v = occ.flow.v.at<float>(r, c);
      const float ru = rigid.u.at<float>(r, c), rv = rigid.v.at<float>(r, c);
      if (Finite(u) && Finite(v) && Finite(ru) && Finite(rv))
        residuals.push_back(std::hypot(ru - u, rv - v));
    }
  if (!residuals.empty()) {
    double ss = 0;
    size_t rejected = 0;
    for (double e : residuals) {
      ss += e * e;
      rejected += e > options.max_residual_px;
    }
    out.residual_rms_px = std::sqrt(ss / residuals.size());
    out.rejected_share = static_cast<double>(rejected) / residuals.size();
    auto at = [&](double q) {
      const size_t k = std::min(residuals.size() - 1, static_cast<size_t>(q * residuals.size()));
      std::nth_element(residuals.begin(), residuals.begin() + k, residuals.end());
      return residuals[k];
    };
    out.residual_median_px = at(0.5);
    out.residual_p90_px = at(0.9);
  }
  out.gt.occ = AcceptedSceneFlow(occ, rigid, options.max_residual_px, &out.d1_occ_pixels);
  const SceneFlow rigid_noc = refinement::RigidSceneFlow(noc.disparity, out.motion, camera);
  out.gt.noc = AcceptedSceneFlow(noc, rigid_noc, options.max_residual_px, &out.d1_noc_pixels);
  out.gt.obj_map = cv::Mat(size, CV_8UC1, cv::Scalar(0));

  // Step 4.
  out.disparity1 = SplatToNextFrame(out.gt.occ);
  return out;
}

}  // namespace dlf::pipeline
