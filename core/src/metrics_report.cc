#include <dlf/core/metrics_report.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

namespace dlf {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

nlohmann::json Num(double x) {
  return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr);
}

std::string CsvNum(double x) {
  if (!std::isfinite(x)) return "";
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.6g", x);
  return buf;
}

constexpr Metric kMetrics[] = {Metric::kD1, Metric::kD2, Metric::kFl, Metric::kSF};
constexpr Region kRegions[] = {Region::kBackground, Region::kForeground, Region::kAll};

// Top-level summary keys of one FrameCounts (occ, all pixels).
void AddHeadline(const FrameCounts& fc, nlohmann::json* j) {
  for (Metric m : kMetrics) {
    const MetricCounts& mc = fc[m];
    if (!mc.evaluated) continue;
    (*j)[MetricName(m)] = Num(mc[Region::kAll].OutlierPercent());
    (*j)[std::string(MetricName(m)) + "_EPE"] = Num(mc[Region::kAll].Epe());
  }
}

nlohmann::json DetailJson(const FrameCounts& fc) {
  nlohmann::json j = nlohmann::json::object();
  for (Metric m : kMetrics) {
    const MetricCounts& mc = fc[m];
    if (!mc.evaluated) continue;
    nlohmann::json jm = nlohmann::json::object();
    for (Region r : kRegions) {
      if (r != Region::kAll && !mc.has_regions()) continue;
      const ErrorCounts& c = mc[r];
      jm[RegionName(r)] = {{"outlier_percent", Num(c.OutlierPercent())},
                           {"outliers", c.outliers},
                           {"pixels", c.pixels},
                           {"outlier_percent_est", Num(c.OutlierPercentEst())},
                           {"outliers_est", c.outliers_est},
                           {"pixels_est", c.pixels_est},
                           {"density_percent", Num(c.DensityPercent())},
                           {"epe", Num(c.Epe())}};
    }
    jm["frames"] = mc.frames;
    j[MetricName(m)] = jm;
  }
  return j;
}

void CsvRows(const std::string& frame, const std::string& gt_name, const FrameCounts& fc,
             std::ostringstream* os) {
  for (Metric m : kMetrics) {
    const MetricCounts& mc = fc[m];
    if (!mc.evaluated) continue;
    for (Region r : kRegions) {
      if (r != Region::kAll && !mc.has_regions()) continue;
      const ErrorCounts& c = mc[r];
      *os << frame << ',' << gt_name << ',' << MetricName(m) << ',' << RegionName(r) << ','
          << c.outliers << ',' << c.pixels << ',' << CsvNum(c.OutlierPercent()) << ','
          << c.outliers_est << ',' << c.pixels_est << ',' << CsvNum(c.DensityPercent()) << ','
          << CsvNum(c.Epe()) << '\n';
    }
  }
}

std::string Cell(double x, int width, int precision) {
  char buf[64];
  if (!std::isfinite(x))
    std::snprintf(buf, sizeof(buf), "%*s", width, "-");
  else
    std::snprintf(buf, sizeof(buf), "%*.*f", width, precision, x);
  return buf;
}

}  // namespace

nlohmann::json HeadlineJson(const FrameCounts& counts) {
  nlohmann::json j = nlohmann::json::object();
  AddHeadline(counts, &j);
  return j;
}

std::string FormatKittiTable(const EvaluationReport& rep) {
  std::ostringstream os;
  os << "KITTI 2015 evaluation: " << rep.frames.size() << " frame(s), background interpolation "
     << (rep.interpolate_background ? "on" : "off") << "\n";
  os << "outliers in % (> 3 px and > 5 %); density = valid estimate pixels / valid GT pixels (occ, "
        "all)\n";
  char head[160];
  std::snprintf(head, sizeof(head), "%-8s |%9s%8s%8s |%9s%8s%8s |%9s\n", "", "noc bg", "fg", "all",
                "occ bg", "fg", "all", "density");
  os << head;
  for (Metric m : kMetrics) {
    const MetricCounts& mo = rep.occ[m];
    char label[16];
    std::snprintf(label, sizeof(label), "  %-6s |", MetricName(m));
    os << label;
    if (!mo.evaluated) {
      os << "   (not evaluated)\n";
      continue;
    }
    const MetricCounts* sets[2] = {rep.noc ? &(*rep.noc)[m] : nullptr, &mo};
    for (const MetricCounts* mc : sets) {
      for (Region r : kRegions) {
        double x = kNaN;
        if (mc && mc->evaluated && (r == Region::kAll || mc->has_regions()))
          x = (*mc)[r].OutlierPercent();
        os << Cell(x, r == Region::kBackground ? 9 : 8, 2);
      }
      os << " |";
    }
    os << Cell(mo[Region::kAll].DensityPercent(), 7, 2) << " %\n";
  }
  auto epe_line = [&](Metric m, const char* label) {
    const MetricCounts& mo = rep.occ[m];
    if (!mo.evaluated) return;
    os << label << Cell(mo[Region::kAll].Epe(), 0, 4) << " px (occ, all)";
    if (rep.noc && (*rep.noc)[m].evaluated)
      os << ", " << Cell((*rep.noc)[m][Region::kAll].Epe(), 0, 4) << " px (noc)";
    os << "\n";
  };
  epe_line(Metric::kSF, "SF-EPE (4D): ");
  epe_line(Metric::kFl, "Fl-EPE:      ");
  epe_line(Metric::kD1, "D1-EPE:      ");
  epe_line(Metric::kD2, "D2-EPE:      ");
  return os.str();
}

nlohmann::json ReportJson(const EvaluationReport& rep) {
  nlohmann::json j = nlohmann::json::object();
  AddHeadline(rep.occ, &j);
  j["num_frames"] = rep.frames.size();
  j["interpolate_background"] = rep.interpolate_background;
  nlohmann::json frames = nlohmann::json::array();
  for (const FrameEvaluation& f : rep.frames) {
    nlohmann::json jf = {{"id", f.id}};
    AddHeadline(f.occ, &jf);
    jf["occ"] = DetailJson(f.occ);
    if (f.noc) jf["noc"] = DetailJson(*f.noc);
    frames.push_back(jf);
  }
  j["frames"] = frames;
  j["occ"] = DetailJson(rep.occ);
  if (rep.noc) j["noc"] = DetailJson(*rep.noc);
  return j;
}

std::string ToJson(const EvaluationReport& rep) { return ReportJson(rep).dump(2) + "\n"; }

std::string ToCsv(const EvaluationReport& rep) {
  std::ostringstream os;
  os << "frame,gt,metric,region,outliers,pixels,outlier_percent,outliers_est,pixels_est,density_"
        "percent,epe\n";
  for (const FrameEvaluation& f : rep.frames) {
    CsvRows(f.id, "occ", f.occ, &os);
    if (f.noc) CsvRows(f.id, "noc", *f.noc, &os);
  }
  CsvRows("total", "occ", rep.occ, &os);
  if (rep.noc) CsvRows("total", "noc", *rep.noc, &os);
  return os.str();
}

nlohmann::json SparseJson(const SparseCounts& sc) {
  return {{"points", sc.points},
          {"points_outside", sc.points_outside},
          {"evaluated_points", sc[Metric::kSF].pixels},
          {"D1", Num(sc[Metric::kD1].OutlierPercent())},
          {"D2", Num(sc[Metric::kD2].OutlierPercent())},
          {"Fl", Num(sc[Metric::kFl].OutlierPercent())},
          {"SF", Num(sc[Metric::kSF].OutlierPercent())},
          {"Fl_EPE", Num(sc[Metric::kFl].Epe())},
          {"SF_EPE", Num(sc[Metric::kSF].Epe())},
          {"SF_3D", Num(sc.sf3d.OutlierPercent())},
          {"SF_EPE_3D", Num(sc.sf3d.Epe())}};
}

std::string SparseToJson(const SparseCounts& sc) { return SparseJson(sc).dump(2) + "\n"; }

}  // namespace dlf
