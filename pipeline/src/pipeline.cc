// Pipeline: options, the model, and Process (the four methods on one frame pair). Method
// names are in methods.cc, the default model's discovery in model_path.cc, the frame loader in
// frame_input.cc.
#include <dlf/core/hash.h>
#include <dlf/core/util.h>
#include <dlf/pipeline/pipeline.h>

#include "worker.h"

#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdio>
#include <future>
#include <limits>
#include <map>
#include <set>
#include <utility>
#include <vector>

namespace dlf::pipeline {

using dlf::Now;

double EstimatePeakMemoryBytes(int width, int height, const PipelineOptions& options) {
  bool network = false;
  for (Method m : options.methods) network = network || NeedsNetwork(m);
  const double per_pixel = network ? 4.5 * 1024 : 3.0 * 1024;
  return 0.3 * 1024 * 1024 * 1024 +
         per_pixel * static_cast<double>(width) * static_cast<double>(height);
}

Status PipelineOptions::Validate() const {
  if (!(max_memory_gb > 0 && max_memory_gb <= 1024))
    return Status::Error("PipelineOptions::max_memory_gb must be in (0, 1024] (got " +
                         std::to_string(max_memory_gb) + ")");
  if (methods.empty()) return Status::Error("PipelineOptions::methods: empty");
  std::set<Method> seen;
  for (Method m : methods)
    if (!seen.insert(m).second)
      return Status::Error(std::string("PipelineOptions::methods: '") + MethodName(m) +
                           "' given twice");
  DLF_RETURN_IF_ERROR(network.Validate().WithContext("PipelineOptions::network"));
  DLF_RETURN_IF_ERROR(conventional.Validate().WithContext("PipelineOptions::conventional"));
  DLF_RETURN_IF_ERROR(anchor_densify.Validate().WithContext("PipelineOptions::anchor_densify"));
  DLF_RETURN_IF_ERROR(refinement.Validate().WithContext("PipelineOptions::refinement"));
  if (!(network_lidar_scale_sigma_px >= 0) || !std::isfinite(network_lidar_scale_sigma_px))
    return Status::Error("PipelineOptions::network_lidar_scale_sigma_px must be >= 0 (got " +
                         std::to_string(network_lidar_scale_sigma_px) + ")");
  return Status::Ok();
}

const MethodEstimate* FrameResult::Find(Method method) const {
  for (const MethodEstimate& e : estimates)
    if (e.method == method) return &e;
  return nullptr;
}

Pipeline::~Pipeline() = default;

Result<std::unique_ptr<Pipeline>> Pipeline::Create(const PipelineOptions& options) {
  DLF_RETURN_IF_ERROR(options.Validate());
  std::unique_ptr<Pipeline> p(new Pipeline());
  p->options_ = options;
  bool need_net = false;
  for (Method m : options.methods) need_net = need_net || NeedsNetwork(m);
  if (need_net) {
    DLF_ASSIGN_OR_RETURN(auto path, ResolveModelPath(options.model_path));
    DLF_ASSIGN_OR_RETURN(auto net, network::DeepLiDARFlow::Load(path, options.network));
    p->model_path_ = path;
    DLF_ASSIGN_OR_RETURN(p->model_sha256_, Sha256OfFile(path));
    p->net_ = std::move(net);
  }
  return p;
}

void MarkInvalidDisparities(SceneFlow* flow) {
  for (cv::Mat* m : {&flow->d0, &flow->d1}) {
    if (m->empty()) continue;
    for (int r = 0; r < m->rows; ++r) {
      float* p = m->ptr<float>(r);
      for (int c = 0; c < m->cols; ++c)
        if (!(p[c] > 0.0f) || !std::isfinite(p[c])) p[c] = std::numeric_limits<float>::quiet_NaN();
    }
  }
}

namespace {

// The frame in R, G, B order (every stage works on it): `given` itself, or a converted copy.
const FrameInput& InRgb(const FrameInput& given, FrameInput* converted) {
  if (given.channel_order != ChannelOrder::kBgr) return given;
  *converted = given;
  cv::cvtColor(given.image0, converted->image0, cv::COLOR_BGR2RGB);
  cv::cvtColor(given.image1, converted->image1, cv::COLOR_BGR2RGB);
  converted->channel_order = ChannelOrder::kRgb;
  return *converted;
}

Status CheckMemory(const FrameInput& input, const PipelineOptions& options) {
  const double need_bytes = EstimatePeakMemoryBytes(input.image0.cols, input.image0.rows, options);
  const double gib = 1024.0 * 1024.0 * 1024.0;
  if (need_bytes <= options.max_memory_gb * gib) return Status::Ok();
  char msg[256];
  std::snprintf(
      msg, sizeof(msg),
      "image size %dx%d needs about %.2f GiB, above the limit of %.2f GiB (max_memory_gb; tools: "
      "--max_memory_gb)",
      input.image0.cols, input.image0.rows, need_bytes / gib, options.max_memory_gb);
  return Status::Error(msg);
}

// R^T (P1 - t) - P0 per pixel: the motion of the point itself, the camera's removed.
cv::Mat OwnMotion(const calib::SceneFlow3D& m, const refinement::EgoMotion& ego) {
  const Eigen::Matrix3f rt = ego.rotation.transpose().cast<float>();
  const Eigen::Vector3f t = ego.translation.cast<float>();
  cv::Mat out(m.motion.size(), CV_32FC3);
  for (int r = 0; r < out.rows; ++r)
    for (int c = 0; c < out.cols; ++c) {
      const cv::Vec3f p0 = m.points_t.at<cv::Vec3f>(r, c), d = m.motion.at<cv::Vec3f>(r, c);
      const Eigen::Vector3f a(p0[0], p0[1], p0[2]), b = a + Eigen::Vector3f(d[0], d[1], d[2]);
      const Eigen::Vector3f own = rt * (b - t) - a;
      out.at<cv::Vec3f>(r, c) = cv::Vec3f(own.x(), own.y(), own.z());
    }
  return out;
}

bool Wants(const PipelineOptions& options, Method method) {
  for (Method m : options.methods)
    if (m == method) return true;
  return false;
}

}  // namespace

Status Pipeline::RunNetwork(const FrameInput& input, std::map<Method, MethodEstimate>* done,
                            FrameResult* result) const {
  DLF_CHECK(net_ != nullptr);
  const double t0 = Now();
  auto sf =
      net_->Estimate(input.image0, input.image1, input.lidar0.ToRaster(), input.lidar1.ToRaster());
  if (!sf.ok()) return sf.status().WithContext("network");
  MethodEstimate& e = (*done)[Method::kNetwork];
  e.method = Method::kNetwork;
  e.flow = std::move(*sf);
  e.seconds = Now() - t0;
  result->stage_seconds["network"] = e.seconds;
  return Status::Ok();
}

Status Pipeline::RunConventional(const FrameInput& input, std::map<Method, MethodEstimate>* done,
                                 FrameResult* result) const {
  const double t0 = Now();
  auto r = densify::EstimateMonoLidarFlow(input.image0, input.image1, input.lidar0, input.lidar1,
                                          options_.conventional);
  if (!r.ok()) return r.status().WithContext("conventional");
  MethodEstimate& e = (*done)[Method::kConventional];
  e.method = Method::kConventional;
  e.flow = std::move(r->scene_flow);
  e.confidence = r->confidence0;
  e.seconds = Now() - t0;
  result->stage_seconds["conventional"] = e.seconds;
  return Status::Ok();
}

Result<refinement::RefinementInput> Pipeline::DensifyAnchors(const FrameInput& input,
                                                             FrameResult* result) const {
  const double t0 = Now();
  refinement::RefinementInput in;
  in.image0 = input.image0;
  in.image1 = input.image1;
  in.lidar0 = input.lidar0;
  in.camera = input.camera;
  auto d0 = densify::Densify(input.image0, input.lidar0, options_.anchor_densify);
  if (!d0.ok()) return d0.status().WithContext("densify anchors (lidar0)");
  auto d1 = densify::Densify(input.image1, input.lidar1, options_.anchor_densify);
  if (!d1.ok()) return d1.status().WithContext("densify anchors (lidar1)");
  in.lidar0_dense = d0->disparity;
  in.lidar0_confidence = d0->confidence;
  in.lidar1_dense = d1->disparity;
  in.lidar1_confidence = d1->confidence;
  result->anchor0 = d0->diagnostics;
  result->anchor1 = d1->diagnostics;
  result->stage_seconds["densify_anchors"] = Now() - t0;
  return in;
}

Result<MethodEstimate> Pipeline::RunRefined(Method refined, const SceneFlow& init,
                                            const FrameInput& input,
                                            refinement::RefinementInput in) const {
  const double t1 = Now();
  in.init = init;
  if (refined == Method::kNetworkRefined && options_.network_lidar_scale) {
    auto scale = densify::LidarScaleCorrection(in.init.d0, input.lidar0,
                                               options_.network_lidar_scale_sigma_px);
    if (!scale.ok()) return scale.status().WithContext("network d0 scale to the LiDAR");
    in.init = in.init.Clone();
    in.init.d0 = in.init.d0.mul(*scale);
    in.init.d1 = in.init.d1.mul(*scale);
  }
  refinement::RefinementOptions ro = options_.refinement;
  if (refined == Method::kNetworkRefined && !options_.network_free_to_static)
    ro.free_to_static = false;
  if (refined == Method::kConventionalRefined && !options_.conventional_motion_stereo_gate)
    ro.motion_stereo_photometric_gate = false;
  refinement::Summary summary;
  auto r = refinement::Refine(in, ro, &summary);
  if (!r.ok())
    return r.status().WithContext(
        std::string("refinement of ") +
        MethodName(refined == Method::kNetworkRefined ? Method::kNetwork : Method::kConventional));
  MethodEstimate e;
  e.method = refined;
  e.flow = std::move(*r);
  e.seconds = Now() - t1;
  if (summary.ego_motion_used) e.ego_motion = summary.ego_motion;
  e.static_mask = summary.static_mask;
  e.refinement = std::move(summary);
  return e;
}

Result<FrameResult> Pipeline::Process(const FrameInput& given) {
  DLF_RETURN_IF_ERROR(given.Validate());
  FrameInput converted;
  const FrameInput& input = InRgb(given, &converted);
  DLF_RETURN_IF_ERROR(CheckMemory(input, options_));
  const double t_start = Now();
  FrameResult result;
  bool need_net = false, need_conv = false, need_refine = false;
  for (Method m : options_.methods) {
    need_net = need_net || NeedsNetwork(m);
    need_conv = need_conv || m == Method::kConventional || m == Method::kConventionalRefined;
    need_refine = need_refine || m == Method::kNetworkRefined || m == Method::kConventionalRefined;
  }
  std::map<Method, MethodEstimate> done;
  if (need_net) DLF_RETURN_IF_ERROR(RunNetwork(input, &done, &result));
  if (need_conv) DLF_RETURN_IF_ERROR(RunConventional(input, &done, &result));
  if (need_refine) {
    DLF_ASSIGN_OR_RETURN(refinement::RefinementInput in, DensifyAnchors(input, &result));
    std::vector<std::pair<Method, Method>> jobs;  // (refined, base)
    for (auto job : {std::pair{Method::kNetworkRefined, Method::kNetwork},
                     std::pair{Method::kConventionalRefined, Method::kConventional}})
      if (Wants(options_, job.first)) jobs.push_back(job);
    std::vector<Result<MethodEstimate>> refined(jobs.size(), Status::Error("not run"));
    auto run = [&](size_t k) {
      refined[k] = RunRefined(jobs[k].first, done.at(jobs[k].second).flow, input, in);
    };
    if (jobs.size() == 2 && options_.parallel_refinements) {
      // The first refinement on the pipeline's worker thread, the second in this one.
      if (!worker_) worker_ = std::make_unique<internal::Worker>();
      std::future<void> first = worker_->Submit([&] { run(0); });
      try {
        run(1);
      } catch (...) {
        first.wait();  // the job uses this frame's locals
        throw;
      }
      first.get();
    } else {
      for (size_t k = 0; k < jobs.size(); ++k) run(k);
    }
    for (size_t k = 0; k < jobs.size(); ++k) {
      if (!refined[k].ok()) return refined[k].status();
      result.stage_seconds[MethodName(jobs[k].first)] = refined[k]->seconds;
      done[jobs[k].first] = std::move(*refined[k]);
    }
  }
  const double t3 = Now();
  for (Method m : options_.methods) {
    MethodEstimate e = done.at(m);
    MarkInvalidDisparities(&e.flow);
    auto agreement = CountLidarAgreement(e.flow.d0, input.lidar0);
    if (!agreement.ok())
      return agreement.status().WithContext(std::string("LiDAR agreement of ") + MethodName(m));
    e.lidar_agreement = *agreement;
    if (options_.compute_3d) {
      auto m3 = calib::SceneFlowTo3D(e.flow, input.camera);
      if (!m3.ok())
        return m3.status().WithContext(std::string("3D scene flow of ") + MethodName(m));
      e.motion = std::move(*m3);
      if (e.ego_motion) e.own_motion = OwnMotion(e.motion, *e.ego_motion);
    }
    result.estimates.push_back(std::move(e));
  }
  if (options_.compute_3d) result.stage_seconds["motion_3d"] = Now() - t3;
  result.stage_seconds["total"] = Now() - t_start;
  return result;
}

std::string LidarDisagreementWarning(const std::string& what, const LidarAgreement& a) {
  if (!(a.Percent() > kMaxLidarDisagreementPercent)) return "";
  char text[320];
  std::snprintf(text, sizeof text,
                "%s: d0 is off its own LiDAR input at %.1f %% of the %lld points of time t "
                "(error > 3 px and > 5 %%; a model that honours its LiDAR stays below %.0f %%)",
                what.c_str(), a.Percent(), static_cast<long long>(a.points),
                kMaxLidarDisagreementPercent);
  return text;
}

std::vector<std::string> EstimateWarnings(const FrameResult& result) {
  std::vector<std::string> w;
  for (const MethodEstimate& e : result.estimates) {
    std::string line = LidarDisagreementWarning(MethodName(e.method), e.lidar_agreement);
    if (line.empty()) continue;
    if (e.method == Method::kNetwork)
      line +=
          ": its depth is not as accurate as the LiDAR; network_refined anchors it to the "
          "points";
    w.push_back(line);
  }
  return w;
}

double FrameResult::MethodTotalSeconds(Method method) const {
  auto get = [&](const std::string& k) {
    auto it = stage_seconds.find(k);
    return it == stage_seconds.end() ? std::numeric_limits<double>::quiet_NaN() : it->second;
  };
  switch (method) {
    case Method::kNetwork:
      return get("network");
    case Method::kConventional:
      return get("conventional");
    case Method::kNetworkRefined:
      return get("network") + get("densify_anchors") + get("network_refined");
    case Method::kConventionalRefined:
      return get("conventional") + get("densify_anchors") + get("conventional_refined");
  }
  return std::numeric_limits<double>::quiet_NaN();
}

}  // namespace dlf::pipeline
