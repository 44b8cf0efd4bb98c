#include <dlf/core/metrics_report.h>
#include <dlf/pipeline/method_evaluator.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <limits>

#include "estimate_planes.h"

namespace dlf::pipeline {
namespace {

using internal::AsStored;
using internal::HasAllPlanes;
using nlohmann::json;

json Num(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

}  // namespace

MethodEvaluator::MethodEvaluator(std::vector<Method> methods, EvaluationOptions options)
    : methods_(std::move(methods)), options_(options) {
  for (size_t i = 0; i < methods_.size(); ++i) dense_.emplace_back(options_);
  sparse_.resize(methods_.size());
  time_sum_.assign(methods_.size(), 0.0);
  time_count_.assign(methods_.size(), 0);
}

int MethodEvaluator::Index(Method method) const {
  for (size_t i = 0; i < methods_.size(); ++i)
    if (methods_[i] == method) return static_cast<int>(i);
  return -1;
}

Status MethodEvaluator::Add(Method method, const std::string& id,
                            const SceneFlow& estimate_in_memory, const GroundTruth& gt,
                            const SparseDepth& lidar0, const calib::CameraIntrinsics& camera) {
  const int i = Index(method);
  if (i < 0)
    return Status::Error(std::string("MethodEvaluator: method '") + MethodName(method) +
                         "' not evaluated");
  // Scored as the KITTI PNGs store it, so that a run and a later evaluation of its files agree.
  const SceneFlow estimate = AsStored(estimate_in_memory);
  DLF_RETURN_IF_ERROR(dense_[i].AddFrame(id, estimate, gt));
  if (!lidar0.points.empty() && HasAllPlanes(gt.occ) && HasAllPlanes(estimate)) {
    const SceneFlow scored =
        options_.interpolate_background ? InterpolateBackground(estimate) : estimate;
    auto sc = CountSparseErrors(estimate, scored, gt.occ, lidar0, camera, options_.rule,
                                kSceneFlow3dOutlierRule, options_.max_depth_m);
    if (!sc.ok()) return sc.status().WithContext("frame " + id + " (sparse)");
    sparse_[i] += *sc;
  }
  return Status::Ok();
}

void MethodEvaluator::AddTime(Method method, double seconds) {
  const int i = Index(method);
  if (i < 0 || !std::isfinite(seconds)) return;
  time_sum_[i] += seconds;
  ++time_count_[i];
}

EvaluationReport MethodEvaluator::Report(Method method) const {
  const int i = Index(method);
  DLF_CHECK(i >= 0);
  return dense_[i].Report();
}

const SparseCounts& MethodEvaluator::Sparse(Method method) const {
  const int i = Index(method);
  DLF_CHECK(i >= 0);
  return sparse_[i];
}

double MethodEvaluator::MeanSeconds(Method method) const {
  const int i = Index(method);
  if (i < 0 || time_count_[i] == 0) return std::numeric_limits<double>::quiet_NaN();
  return time_sum_[i] / time_count_[i];
}

std::string FormatNumber(double value, int decimals) {
  if (!std::isfinite(value)) return "-";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, value);
  return buf;
}

std::string MethodEvaluator::DenseTable() const {
  std::string t =
      "| method | D1 % | D2 % | Fl % | SF % | SF-EPE px | time s "
      "|\n|---|---:|---:|---:|---:|---:|---:|\n";
  for (Method m : methods_) {
    const EvaluationReport r = Report(m);
    auto pct = [&](Metric k) {
      const MetricCounts& mc = r.occ[k];
      return mc.evaluated ? FormatNumber(mc[Region::kAll].OutlierPercent(), 2) : std::string("-");
    };
    const MetricCounts& sf = r.occ[Metric::kSF];
    t += std::string("| ") + MethodLabel(m) + " | " + pct(Metric::kD1) + " | " + pct(Metric::kD2) +
         " | " + pct(Metric::kFl) + " | " + pct(Metric::kSF) + " | " +
         (sf.evaluated ? FormatNumber(sf[Region::kAll].Epe(), 3) : "-") + " | " +
         FormatNumber(MeanSeconds(m), 2) + " |\n";
  }
  return t;
}

std::string MethodEvaluator::SparseTable() const {
  std::string t =
      "| method | Fl-EPE px | Fl % | SF-EPE-3D m | SF-3D % | points "
      "|\n|---|---:|---:|---:|---:|---:|\n";
  for (Method m : methods_) {
    const SparseCounts& s = Sparse(m);
    const ErrorCounts& fl = s[Metric::kFl];
    t += std::string("| ") + MethodLabel(m) + " | " + FormatNumber(fl.Epe(), 3) + " | " +
         FormatNumber(fl.OutlierPercent(), 2) + " | " + FormatNumber(s.sf3d.Epe(), 3) + " | " +
         FormatNumber(s.sf3d.OutlierPercent(), 2) + " | " + std::to_string(s.sf3d.pixels) + " |\n";
  }
  return t;
}

std::string MethodEvaluator::ToJsonText() const {
  json j = json::object();
  for (Method m : methods_) {
    json& jm = j[MethodName(m)];
    jm["dense"] = ReportJson(Report(m));
    jm["sparse"] = SparseJson(Sparse(m));
    jm["seconds"] = Num(MeanSeconds(m));
  }
  return j.dump(2) + "\n";
}

}  // namespace dlf::pipeline
