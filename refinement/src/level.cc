#include "level.h"

#include <algorithm>
#include <cmath>

namespace dlf::refinement::internal {

cv::Mat ToGrey01(const cv::Mat& rgb) {
  cv::Mat g, f;
  cv::cvtColor(rgb, g, cv::COLOR_RGB2GRAY);
  g.convertTo(f, CV_32F, 1.0 / 255.0);
  return f;
}

cv::Mat ResizeTo(const cv::Mat& m, int w, int h, int interp) {
  if (m.cols == w && m.rows == h) return m.clone();
  cv::Mat o;
  cv::resize(m, o, cv::Size(w, h), 0, 0, interp);
  return o;
}

SceneFlow ResizeFlow(const SceneFlow& s, int w, int h, int interp) {
  const double fx = double(w) / s.width(), fy = double(h) / s.height();
  SceneFlow o;
  o.u = ResizeTo(s.u, w, h, interp) * fx;
  o.v = ResizeTo(s.v, w, h, interp) * fy;
  o.d0 = ResizeTo(s.d0, w, h, interp) * fx;
  o.d1 = ResizeTo(s.d1, w, h, interp) * fx;
  return o;
}

void Gradients(const cv::Mat& g, cv::Mat* gx, cv::Mat* gy) {
  cv::Sobel(g, *gx, CV_32F, 1, 0, 1, 0.5, 0, cv::BORDER_REPLICATE);
  cv::Sobel(g, *gy, CV_32F, 0, 1, 1, 0.5, 0, cv::BORDER_REPLICATE);
}

// Per-pixel photometric weight in {0, 1}: 0 when the target leaves the image or another pixel
// with a larger d1 (nearer at t+1) lands on the same target pixel.
cv::Mat OcclusionWeights(const std::vector<double>& x, int w, int h, double margin) {
  cv::Mat zbuf(h, w, CV_32FC1, cv::Scalar(-1e30f));
  std::vector<int> target(static_cast<size_t>(w) * h, -1);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      const size_t i = static_cast<size_t>(r) * w + c;
      const double tc = c + x[4 * i], tr = r + x[4 * i + 1];
      const int ic = static_cast<int>(std::lround(tc)), ir = static_cast<int>(std::lround(tr));
      if (tc < 0 || tr < 0 || tc > w - 1 || tr > h - 1) continue;
      target[i] = ir * w + ic;
      float& z = zbuf.at<float>(ir, ic);
      z = std::max(z, static_cast<float>(x[4 * i + 3]));
    }
  cv::Mat wgt(h, w, CV_32FC1, cv::Scalar(0.0f));
  for (size_t i = 0; i < target.size(); ++i) {
    if (target[i] < 0) continue;
    const float z = reinterpret_cast<const float*>(zbuf.data)[target[i]];
    reinterpret_cast<float*>(wgt.data)[i] = x[4 * i + 3] < z - margin ? 0.0f : 1.0f;
  }
  return wgt;
}

cv::Mat NonFiniteMask(const cv::Mat& m) {
  cv::Mat bad(m.size(), CV_8UC1);
  ParallelRows(m.rows, [&](int r) {
    for (int c = 0; c < m.cols; ++c)
      bad.at<uchar>(r, c) = std::isfinite(m.at<float>(r, c)) ? 0 : 255;
  });
  return bad;
}

cv::Mat LidarDistanceMap(const SparseDepth& lidar, int w, int h) {
  cv::Mat seeds(h, w, CV_8UC1, cv::Scalar(255)), dist;
  for (const LidarPoint& q : lidar.points) {
    const int qc = static_cast<int>(std::lround(q.x)), qr = static_cast<int>(std::lround(q.y));
    if (qc >= 0 && qr >= 0 && qc < w && qr < h && q.d > 0) seeds.at<uchar>(qr, qc) = 0;
  }
  cv::distanceTransform(seeds, dist, cv::DIST_L2, cv::DIST_MASK_5);
  return dist;
}

cv::Mat WindowMean(const cv::Mat& m, int radius) {
  if (radius <= 0) return m.clone();
  cv::Mat out;
  cv::boxFilter(m, out, -1, cv::Size(2 * radius + 1, 2 * radius + 1), cv::Point(-1, -1), true,
                cv::BORDER_REPLICATE);
  return out;
}

cv::Mat FiniteRigidFlow(const SceneFlow& rigid, cv::Mat* u, cv::Mat* v) {
  const cv::Mat bad = NonFiniteMask(rigid.u) | NonFiniteMask(rigid.v) | NonFiniteMask(rigid.d1);
  *u = rigid.u.clone();
  *v = rigid.v.clone();
  u->setTo(0.0f, bad);
  v->setTo(0.0f, bad);
  return bad;
}

void SampleD1AtTargets(const Level& L, const cv::Mat& u, const cv::Mat& v, cv::Mat* d1,
                       cv::Mat* conf) {
  cv::Mat mx, my;
  TargetMaps(u, v, &mx, &my);
  cv::remap(L.d1dense, *d1, mx, my, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  cv::remap(L.d1conf, *conf, mx, my, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0));
}

// Sampling maps of the flow's targets, (c + u, r + v), for cv::remap.
void TargetMaps(const cv::Mat& u, const cv::Mat& v, cv::Mat* mx, cv::Mat* my) {
  mx->create(u.size(), CV_32FC1);
  my->create(u.size(), CV_32FC1);
  ParallelRows(u.rows, [&](int r) {
    for (int c = 0; c < u.cols; ++c) {
      mx->at<float>(r, c) = c + u.at<float>(r, c);
      my->at<float>(r, c) = r + v.at<float>(r, c);
    }
  });
}

// Per-pixel photometric cost of the flow (u, v) on level L, the data term of the energy
// without its Jacobian: sum over (brightness * normaliser, gamma * gradient x, gamma * gradient
// y) of the Cauchy loss of scale a. Targets outside I1 cost as much as three residuals at the
// loss scale (a mismatch of about one normalised grey level).
cv::Mat PhotometricCostMap(const Level& L, const cv::Mat& u, const cv::Mat& v,
                           const RefinementOptions& o) {
  const int w = L.w, h = L.h;
  cv::Mat mx, my;
  TargetMaps(u, v, &mx, &my);
  cv::Mat i1, gx1, gy1;
  cv::remap(L.grey1, i1, mx, my, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  cv::remap(L.gx1, gx1, mx, my, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  cv::remap(L.gy1, gy1, mx, my, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  const double a2 = o.photometric_loss_scale * o.photometric_loss_scale;
  auto rho = [a2](double e) { return a2 * std::log1p(e * e / a2); };
  const double outside = 3 * rho(o.photometric_loss_scale);
  const double zeta2 = o.photometric_zeta * o.photometric_zeta;
  cv::Mat cost(h, w, CV_32FC1);
  ParallelRows(h, [&](int r) {
    for (int c = 0; c < w; ++c) {
      const float tc = mx.at<float>(r, c), tr = my.at<float>(r, c);
      if (!(tc >= 0 && tr >= 0 && tc <= w - 1 && tr <= h - 1)) {
        cost.at<float>(r, c) = static_cast<float>(outside);
        continue;
      }
      const double gx = L.gx0.at<float>(r, c), gy = L.gy0.at<float>(r, c);
      const double n = 1.0 / std::sqrt(gx * gx + gy * gy + zeta2);
      const double e0 = n * (i1.at<float>(r, c) - L.grey0.at<float>(r, c));
      const double e1 = o.gradient_weight * (gx1.at<float>(r, c) - gx);
      const double e2 = o.gradient_weight * (gy1.at<float>(r, c) - gy);
      cost.at<float>(r, c) = static_cast<float>(rho(e0) + rho(e1) + rho(e2));
    }
  });
  return cost;
}

}  // namespace dlf::refinement::internal
