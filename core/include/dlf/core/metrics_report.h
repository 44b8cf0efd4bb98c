// Reporting of the KITTI metrics of core/metrics.h: the KITTI-style text table, JSON (as text
// for files, as nlohmann::json for callers that build documents of their own) and CSV.
#pragma once

#include <dlf/core/metrics.h>

#include <nlohmann/json.hpp>

#include <string>

namespace dlf {

/// The KITTI-style table: rows D1, D2, Fl, SF; columns bg, fg, all for noc and occ (outlier %),
/// then density (occ, all); "-" where a value is not available. Followed by the EPE lines.
std::string FormatKittiTable(const EvaluationReport& report);

/// JSON text. Top-level keys (numbers, percent over all pixels against the occ ground truth;
/// a metric that was not evaluated is absent): "D1", "D2", "Fl", "SF", "SF_EPE" (4D, px),
/// "Fl_EPE" (px), "D1_EPE", "D2_EPE" (px), "num_frames", "interpolate_background",
/// "frames": [{"id", "D1", "D2", "Fl", "SF", "SF_EPE", "Fl_EPE", "D1_EPE", "D2_EPE"}...],
/// and "occ" / "noc": {metric: {region: {"outlier_percent", "outliers", "pixels",
/// "outlier_percent_est", "outliers_est", "pixels_est", "density_percent", "epe"}}}.
/// NaN values (no pixels) are written as null.
std::string ToJson(const EvaluationReport& report);
/// The same document as ToJson, as nlohmann::json.
nlohmann::json ReportJson(const EvaluationReport& report);

/// CSV text with the header
/// frame,gt,metric,region,outliers,pixels,outlier_percent,outliers_est,pixels_est,density_percent,epe
/// one row per frame, ground-truth set, evaluated metric and available region, then the same rows
/// with frame = "total" for the sums. NaN is written as an empty field.
std::string ToCsv(const EvaluationReport& report);

/// The headline numbers of one FrameCounts (occ, all pixels), as the top-level keys of ToJson:
/// "D1", "D1_EPE", "D2", "D2_EPE", "Fl", "Fl_EPE", "SF", "SF_EPE" for the evaluated metrics
/// (NaN as null).
nlohmann::json HeadlineJson(const FrameCounts& counts);

/// JSON object text of sparse counts: {"points", "points_outside", "D1", "D2", "Fl", "SF"
/// (outlier %), "Fl_EPE", "SF_EPE" (px), "SF_3D" (%), "SF_EPE_3D" (m), "evaluated_points"
/// (points with all GT valid)}; NaN as null.
std::string SparseToJson(const SparseCounts& counts);
/// The same object as SparseToJson, as nlohmann::json.
nlohmann::json SparseJson(const SparseCounts& counts);

}  // namespace dlf
