// Evaluation of the pipeline's methods over frames, shared by dlf-run, dlf-batch and the
// per-frame summaries: dense KITTI metrics against the occ (and noc) ground truth and sparse
// metrics at the frame-t LiDAR points, every estimate scored as its KITTI PNGs store it.
#pragma once

#include <dlf/calib/camera.h>
#include <dlf/core/dataset.h>
#include <dlf/core/metrics.h>
#include <dlf/core/status.h>
#include <dlf/core/types.h>
#include <dlf/pipeline/pipeline.h>

#include <string>
#include <vector>

namespace dlf::pipeline {

/// Evaluation of several methods over frames (dense KITTI metrics against occ/noc ground truth,
/// and sparse metrics at the frame-t LiDAR points).
class MethodEvaluator {
 public:
  explicit MethodEvaluator(std::vector<Method> methods, EvaluationOptions options = {});
  /// Adds one frame's estimate of `method`, scored as its KITTI PNGs store it
  /// (AsStoredInKittiPngs: flow to 1/64 px, disparity to 1/256 px), so that every tool reports
  /// the same numbers for the same estimate, from memory or from its files. `lidar0` and
  /// `camera` drive the sparse metrics (skipped when lidar0 has no points or the ground truth
  /// lacks a plane).
  Status Add(Method method, const std::string& id, const SceneFlow& estimate, const GroundTruth& gt,
             const SparseDepth& lidar0, const calib::CameraIntrinsics& camera);
  /// Adds the wall time of one frame of `method` (seconds; for the time column).
  void AddTime(Method method, double seconds);

  const std::vector<Method>& methods() const { return methods_; }
  EvaluationReport Report(Method method) const;
  const SparseCounts& Sparse(Method method) const;
  /// Mean seconds per frame of AddTime calls (NaN when none).
  double MeanSeconds(Method method) const;

  /// Markdown table: | method | D1 | D2 | Fl | SF | SF-EPE | time |, outlier % (all pixels,
  /// occ ground truth, after background interpolation), SF-EPE in px, time in s per frame.
  std::string DenseTable() const;
  /// Markdown table of the sparse metrics at the LiDAR points:
  /// | method | Fl-EPE | Fl | SF-EPE-3D | SF-3D | (px, %, m, %).
  std::string SparseTable() const;
  /// JSON object {method: {"dense": ToJson(report), "sparse": SparseToJson, "seconds"}}.
  std::string ToJsonText() const;

 private:
  int Index(Method method) const;
  std::vector<Method> methods_;
  EvaluationOptions options_;
  std::vector<SceneFlowEvaluator> dense_;
  std::vector<SparseCounts> sparse_;
  std::vector<double> time_sum_;
  std::vector<int> time_count_;
};

/// Formats a number for the Markdown tables ("-" for NaN), with `decimals` decimals.
std::string FormatNumber(double value, int decimals);

}  // namespace dlf::pipeline
