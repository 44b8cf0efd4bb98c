// Measures the densifiers and the conventional optical-flow methods (densify module).
//
//   dlf-bench-densify [--shared_data DIR] [--counts 100,1000,5000,20000] [--methods epic,fbs,...]
//                     [--flows dis,deepflow,rlof,...] [--synth_root DIR --synth_frames ID,...]
//
// Real data (DIR = ../shared/data): KITTI 2015 frame 000046, its disparity ground truth
// sampled uniformly (seeded) to N points, densified on image_2; D1 (outlier: > 3 px and > 5 %)
// and EPE over every valid ground-truth pixel, and the median wall time of --repeats runs.
// Optical flow on kitti-flow/frame1.png, frame2.png against flow_gt.png: Fl and EPE.
// With --synth_root (a KITTI-layout root with lidar_0, lidar_1 and GT): the whole
// MonoLiDAR-Flow pipeline per densifier x flow method at each N in --synth_counts: D1, D2, Fl,
// SF, SF-EPE (4D end-point error) over pixels with valid GT, and time per frame.
#include "bench_util.h"

#include <dlf/core/dataset.h>
#include <dlf/core/kitti_png.h>
#include <dlf/densify/densify.h>
#include <dlf/densify/mono_lidar_flow.h>
#include <dlf/densify/optical_flow.h>

#include <gflags/gflags.h>

#include "common/app_util.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <sstream>
#include <string>
#include <vector>

DEFINE_string(shared_data, "",
              "folder of the real test files (default: $DLF_SHARED_DATA or ../shared/data)");
DEFINE_string(counts, "100,1000,5000,20000", "LiDAR point counts sampled from the disparity GT");
DEFINE_string(methods, "epic,epic_fgs,fbs,dtnc,nnjbf,geonn",
              "densifiers (epic_fgs = epic with OpenCV's post-processing)");
DEFINE_string(flows, "dis_fast,dis_medium,deepflow,rlof,farneback,pcaflow", "optical-flow methods");
DEFINE_int32(repeats, 3, "timing repeats (median reported)");
DEFINE_uint64(seed, 1, "sampling seed");
DEFINE_string(synth_root, "", "KITTI-layout synthetic test-split root (optional)");
DEFINE_string(synth_frames, "", "frames of --synth_root (default: all)");
DEFINE_string(synth_counts, "5000,100", "LiDAR point counts for the synthetic table");
DEFINE_string(synth_methods, "epic,geonn,fbs", "densifiers for the synthetic table");
DEFINE_string(synth_flows, "dis_medium,rlof,deepflow", "flow methods for the synthetic table");
DEFINE_int32(epic_k, 128, "EPIC neighbours K");
DEFINE_bool(see_through, true, "run the see-through detector in the densifiers");
DEFINE_int32(see_through_radius, -1, "see-through window half size (default: the densify default)");
DEFINE_int32(see_through_quadrants, -1,
             "see-through quadrants needed (default: the densify default)");

namespace {

using Clock = std::chrono::steady_clock;

std::vector<std::string> Split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) out.push_back(item);
  return out;
}

// Uniform seeded sample of N valid (finite, > 0) pixels of `dense`.
dlf::SparseDepth Sample(const cv::Mat& dense, int n, uint64_t seed) {
  std::vector<int> idx;
  for (int r = 0; r < dense.rows; ++r)
    for (int c = 0; c < dense.cols; ++c) {
      const float d = dense.at<float>(r, c);
      if (std::isfinite(d) && d > 0) idx.push_back(r * dense.cols + c);
    }
  std::mt19937_64 rng(seed);
  std::shuffle(idx.begin(), idx.end(), rng);
  idx.resize(std::min<size_t>(idx.size(), size_t(n)));
  dlf::SparseDepth s;
  s.width = dense.cols;
  s.height = dense.rows;
  for (int i : idx)
    s.points.push_back({float(i % dense.cols), float(i / dense.cols),
                        dense.at<float>(i / dense.cols, i % dense.cols)});
  return s;
}

bool Outlier(float err, float gt_mag) { return err > 3.0f && err > 0.05f * gt_mag; }

struct DispStats {
  double outliers = 0, epe = 0, n = 0;
};

void AccumulateDisp(const cv::Mat& est, const cv::Mat& gt, DispStats* s) {
  for (int r = 0; r < gt.rows; ++r)
    for (int c = 0; c < gt.cols; ++c) {
      const float g = gt.at<float>(r, c);
      if (!std::isfinite(g) || g <= 0) continue;
      const float e = std::abs(est.at<float>(r, c) - g);
      s->outliers += Outlier(e, g);
      s->epe += e;
      s->n += 1;
    }
}

using dlf::bench::Median;

dlf::densify::DensifyOptions DensifyOptionsFor(const std::string& name) {
  dlf::densify::DensifyOptions o;
  o.see_through.enabled = FLAGS_see_through;
  if (FLAGS_see_through_radius > 0) o.see_through.radius = FLAGS_see_through_radius;
  if (FLAGS_see_through_quadrants > 0) o.see_through.min_quadrants = FLAGS_see_through_quadrants;
  o.epic_k = FLAGS_epic_k;
  if (name == "epic_fgs") {
    o.method = dlf::densify::DensifyMethod::kEpic;
    o.epic_post_processing = true;
    return o;
  }
  auto m = dlf::densify::ParseDensifyMethod(name);
  if (!m.ok()) {
    std::fprintf(stderr, "%s\n", m.message().c_str());
    std::exit(1);
  }
  o.method = *m;
  return o;
}

dlf::densify::FlowOptions FlowOptionsFor(const std::string& name) {
  dlf::densify::FlowOptions o;
  auto m = dlf::densify::ParseFlowMethod(name);
  if (!m.ok()) {
    std::fprintf(stderr, "%s\n", m.message().c_str());
    std::exit(1);
  }
  o.method = *m;
  return o;
}

void RealDensify(const std::string& dir) {
  auto img = dlf::ReadRgbImage(dir + "/kitti-2015-disparity/image_2_000046_10.png");
  auto gt = dlf::ReadKittiDisparity(dir + "/kitti-2015-disparity/disp_occ_0_000046_10.png");
  if (!img.ok() || !gt.ok()) {
    std::fprintf(stderr, "cannot read the KITTI disparity frame: %s %s\n", img.message().c_str(),
                 gt.message().c_str());
    std::exit(1);
  }
  std::printf(
      "## Densification, KITTI 2015 000046 (1242x375), GT sampled to N points, seed %llu\n\n",
      (unsigned long long)FLAGS_seed);
  std::printf(
      "| method | N | D1 %% | EPE px | time ms | see-through flagged "
      "|\n|---|---|---|---|---|---|\n");
  for (const auto& count : Split(FLAGS_counts)) {
    const int n = std::stoi(count);
    const auto sparse = Sample(*gt, n, FLAGS_seed);
    for (const auto& m : Split(FLAGS_methods)) {
      const auto opt = DensifyOptionsFor(m);
      std::vector<double> times;
      dlf::Result<dlf::densify::DensifyResult> res = dlf::Status::Error("not run");
      for (int k = 0; k < FLAGS_repeats; ++k) {
        const auto t0 = Clock::now();
        res = dlf::densify::Densify(*img, sparse, opt);
        times.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
      }
      if (!res.ok()) {
        std::printf("| %s | %d | error: %s |\n", m.c_str(), n, res.message().c_str());
        continue;
      }
      DispStats s;
      AccumulateDisp(res->disparity, *gt, &s);
      std::printf("| %s | %d | %.2f | %.3f | %.0f | %d |\n", m.c_str(), n, 100.0 * s.outliers / s.n,
                  s.epe / s.n, Median(times), res->diagnostics.see_through);
      std::fflush(stdout);
    }
  }
  std::printf("\n");
}

struct FlowStats {
  double outliers = 0, epe = 0, n = 0;
};

void AccumulateFlow(const cv::Mat& u, const cv::Mat& v, const cv::Mat& gu, const cv::Mat& gv,
                    FlowStats* s) {
  for (int r = 0; r < gu.rows; ++r)
    for (int c = 0; c < gu.cols; ++c) {
      const float a = gu.at<float>(r, c), b = gv.at<float>(r, c);
      if (!std::isfinite(a) || !std::isfinite(b)) continue;
      const float e = std::hypot(u.at<float>(r, c) - a, v.at<float>(r, c) - b);
      s->outliers += Outlier(e, std::hypot(a, b));
      s->epe += e;
      s->n += 1;
    }
}

void RealFlow(const std::string& dir) {
  auto i0 = dlf::ReadRgbImage(dir + "/kitti-flow/frame1.png");
  auto i1 = dlf::ReadRgbImage(dir + "/kitti-flow/frame2.png");
  auto gt = dlf::ReadKittiFlow(dir + "/kitti-flow/flow_gt.png");
  if (!i0.ok() || !i1.ok() || !gt.ok()) {
    std::fprintf(stderr, "cannot read the KITTI flow files\n");
    std::exit(1);
  }
  std::printf("## Optical flow, kitti-flow frame1 -> frame2 (%dx%d)\n\n", i0->cols, i0->rows);
  std::printf("| method | Fl %% | EPE px | time ms |\n|---|---|---|---|\n");
  for (const auto& m : Split(FLAGS_flows)) {
    const auto opt = FlowOptionsFor(m);
    std::vector<double> times;
    dlf::Result<dlf::densify::FlowResult> res = dlf::Status::Error("not run");
    for (int k = 0; k < FLAGS_repeats; ++k) {
      const auto t0 = Clock::now();
      res = dlf::densify::ComputeOpticalFlow(*i0, *i1, opt);
      times.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    }
    if (!res.ok()) {
      std::printf("| %s | error: %s |\n", m.c_str(), res.message().c_str());
      continue;
    }
    FlowStats s;
    AccumulateFlow(res->u, res->v, gt->u, gt->v, &s);
    std::printf("| %s | %.2f | %.3f | %.0f |\n", m.c_str(), 100.0 * s.outliers / s.n, s.epe / s.n,
                Median(times));
    std::fflush(stdout);
  }
  std::printf("\n");
}

// Keeps N of the points of a sparse raster (seeded).
dlf::SparseDepth SubsampleRaster(const cv::Mat& raster, int n, uint64_t seed) {
  return Sample(raster, n, seed);
}

// The frames of `root` named by --synth_frames, with both LiDAR rasters and ground truth
// (exits naming the problem otherwise).
std::vector<dlf::Frame> LoadSynthFrames(const std::string& root) {
  auto ds = dlf::Dataset::Open(root);
  if (!ds.ok()) {
    std::fprintf(stderr, "%s\n", ds.message().c_str());
    std::exit(1);
  }
  auto ids = ds->Select(Split(FLAGS_synth_frames));
  if (!ids.ok()) {
    std::fprintf(stderr, "%s\n", ids.message().c_str());
    std::exit(1);
  }
  std::vector<dlf::Frame> frames;
  for (const auto& id : *ids) {
    auto f = ds->Load(id, true);
    if (!f.ok()) {
      std::fprintf(stderr, "%s\n", f.message().c_str());
      std::exit(1);
    }
    if (f->lidar0.empty() || f->lidar1.empty() || !f->gt) {
      std::fprintf(stderr, "frame %s: needs lidar_0, lidar_1 and ground truth\n", id.c_str());
      std::exit(1);
    }
    frames.push_back(std::move(*f));
  }
  return frames;
}

// See-through detection against the ground truth: a point is see-through when it lies behind
// the camera-visible surface, d < d0_gt - max(1 px, 5 % of d0_gt) (only generator modes that
// ray-cast from the sensor, dlf-synth --lidar_pattern raycast, produce them).
void PrintSeeThroughTable(const std::string& root, const std::vector<dlf::Frame>& frames) {
  long points = 0, truth = 0, flagged = 0, hits = 0;
  for (const auto& f : frames) {
    const dlf::SparseDepth s0 = SubsampleRaster(f.lidar0, 1 << 30, 0);
    dlf::densify::DensifyOptions o = DensifyOptionsFor("geonn");
    o.see_through.enabled = true;
    auto res = dlf::densify::Densify(f.image0, s0, o);
    if (!res.ok()) {
      std::fprintf(stderr, "frame %s: %s\n", f.id.c_str(), res.message().c_str());
      std::exit(1);
    }
    for (const auto& p : s0.points) {
      const int x = static_cast<int>(std::lround(p.x)), y = static_cast<int>(std::lround(p.y));
      const float g = f.gt->occ.d0.at<float>(y, x);
      if (!std::isfinite(g)) continue;
      const bool behind = p.d < g - std::max(1.0f, 0.05f * g);
      const bool flag = res->see_through_mask.at<uchar>(y, x) != 0;
      ++points;
      truth += behind;
      flagged += flag;
      hits += behind && flag;
    }
  }
  std::printf("## See-through detection on %s (%zu frames, all points of lidar_0)\n\n",
              root.c_str(), frames.size());
  std::printf(
      "| points | see-through (GT) | flagged | flagged and see-through | precision %% | recall "
      "%% |\n"
      "|---|---|---|---|---|---|\n");
  std::printf("| %ld | %ld | %ld | %ld | %.1f | %.1f |\n\n", points, truth, flagged, hits,
              flagged ? 100.0 * hits / flagged : 0.0, truth ? 100.0 * hits / truth : 0.0);
}

// Adds frame `f`'s KITTI outliers (D1, D2, Fl, SF) and scene-flow EPE of estimate `e` over
// its pixels with full ground truth to the running sums.
struct SynthSums {
  double d1 = 0, d2 = 0, fl = 0, sf = 0, epe = 0, npx = 0;
};
void AddFrameErrors(const dlf::Frame& f, const dlf::SceneFlow& e, SynthSums* sum) {
  double &d1 = sum->d1, &d2 = sum->d2, &fl = sum->fl, &sf = sum->sf, &epe = sum->epe,
         &npx = sum->npx;
  const auto& g = f.gt->occ;
  for (int r = 0; r < g.height(); ++r)
    for (int c = 0; c < g.width(); ++c) {
      const float gd0 = g.d0.at<float>(r, c), gd1 = g.d1.empty() ? NAN : g.d1.at<float>(r, c);
      const float gu = g.u.empty() ? NAN : g.u.at<float>(r, c),
                  gv = g.v.empty() ? NAN : g.v.at<float>(r, c);
      if (!(std::isfinite(gd0) && std::isfinite(gd1) && std::isfinite(gu) && std::isfinite(gv)))
        continue;
      const float e0 = std::abs(e.d0.at<float>(r, c) - gd0),
                  e1 = std::abs(e.d1.at<float>(r, c) - gd1);
      const float du = e.u.at<float>(r, c) - gu, dv = e.v.at<float>(r, c) - gv;
      const float ef = std::hypot(du, dv);
      const bool o0 = Outlier(e0, gd0), o1 = Outlier(e1, gd1), of = Outlier(ef, std::hypot(gu, gv));
      d1 += o0;
      d2 += o1;
      fl += of;
      sf += (o0 || o1 || of);
      epe += std::sqrt(du * du + dv * dv + e0 * e0 + e1 * e1);
      npx += 1;
    }
}

void Synth(const std::string& root) {
  const std::vector<dlf::Frame> frames = LoadSynthFrames(root);
  PrintSeeThroughTable(root, frames);
  std::printf("## MonoLiDAR-Flow on %s (%zu frames)\n\n", root.c_str(), frames.size());
  std::printf(
      "| N | densifier | flow | D1 %% | D2 %% | Fl %% | SF %% | SF-EPE px | time s/frame |\n"
      "|---|---|---|---|---|---|---|---|---|\n");
  for (const auto& count : Split(FLAGS_synth_counts)) {
    const int n = std::stoi(count);
    for (const auto& dm : Split(FLAGS_synth_methods))
      for (const auto& fm : Split(FLAGS_synth_flows)) {
        dlf::densify::MonoLidarFlowOptions opt;
        opt.densify = DensifyOptionsFor(dm);
        opt.flow = FlowOptionsFor(fm);
        SynthSums sum;
        double time_s = 0;
        for (size_t k = 0; k < frames.size(); ++k) {
          const auto& f = frames[k];
          const auto s0 = SubsampleRaster(f.lidar0, n, FLAGS_seed + k);
          const auto s1 = SubsampleRaster(f.lidar1, n, FLAGS_seed + 1000 + k);
          const auto t0 = Clock::now();
          auto res = dlf::densify::EstimateMonoLidarFlow(f.image0, f.image1, s0, s1, opt);
          time_s += std::chrono::duration<double>(Clock::now() - t0).count();
          if (!res.ok()) {
            std::fprintf(stderr, "frame %s: %s\n", f.id.c_str(), res.message().c_str());
            std::exit(1);
          }
          AddFrameErrors(f, res->scene_flow, &sum);
        }
        std::printf("| %d | %s | %s | %.2f | %.2f | %.2f | %.2f | %.3f | %.2f |\n", n, dm.c_str(),
                    fm.c_str(), 100 * sum.d1 / sum.npx, 100 * sum.d2 / sum.npx,
                    100 * sum.fl / sum.npx, 100 * sum.sf / sum.npx, sum.epe / sum.npx,
                    time_s / frames.size());
        std::fflush(stdout);
      }
  }
}

}  // namespace

int main(int argc, char** argv) {
  dlf::apps::ParseFlags("dlf-bench-densify",
                        "speed and accuracy of the densifiers and the conventional flow methods\n  "
                        "dlf-bench-densify [--shared_data DIR] [--counts N,...] [--methods M,...]",
                        &argc, &argv,
                        /*usage_without_arguments=*/false);
  std::string dir = FLAGS_shared_data;
  if (dir.empty())
    dir = std::getenv("DLF_SHARED_DATA") ? std::getenv("DLF_SHARED_DATA") : "../shared/data";
  if (!FLAGS_methods.empty()) RealDensify(dir);
  if (!FLAGS_flows.empty()) RealFlow(dir);
  if (!FLAGS_synth_root.empty()) Synth(FLAGS_synth_root);
  return 0;
}
