// RefinementOptions by name: one table binds each scalar field to its name, for command-line
// overrides (--refine NAME=VALUE,...), summaries and ablations.
#include <dlf/refinement/refinement.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <sstream>

namespace dlf::refinement {

const std::vector<RefinementField>& RefinementFields() {
  static const std::vector<RefinementField> fields = {
      {"photometric_weight", &RefinementOptions::photometric_weight},
      {"gradient_weight", &RefinementOptions::gradient_weight},
      {"photometric_zeta", &RefinementOptions::photometric_zeta},
      {"photometric_loss_scale", &RefinementOptions::photometric_loss_scale},
      {"anchor_d0_weight", &RefinementOptions::anchor_d0_weight},
      {"anchor_d0_loss_scale", &RefinementOptions::anchor_d0_loss_scale},
      {"anchor_d0_dense_weight", &RefinementOptions::anchor_d0_dense_weight},
      {"anchor_d1_weight", &RefinementOptions::anchor_d1_weight},
      {"anchor_d1_loss_scale", &RefinementOptions::anchor_d1_loss_scale},
      {"anchor_d1_moves_flow", &RefinementOptions::anchor_d1_moves_flow},
      {"smooth_weight", &RefinementOptions::smooth_weight},
      {"smooth_flow_weight", &RefinementOptions::smooth_flow_weight},
      {"smooth_alpha", &RefinementOptions::smooth_alpha},
      {"smooth_beta", &RefinementOptions::smooth_beta},
      {"smooth_flow_loss_scale", &RefinementOptions::smooth_flow_loss_scale},
      {"smooth_disp_loss_scale", &RefinementOptions::smooth_disp_loss_scale},
      {"smooth_scene_flow_scale", &RefinementOptions::smooth_scene_flow_scale},
      {"prior_weight", &RefinementOptions::prior_weight},
      {"occlusion_disparity_margin", &RefinementOptions::occlusion_disparity_margin},
      {"use_ego_motion", &RefinementOptions::use_ego_motion},
      {"ego_motion_weight", &RefinementOptions::ego_motion_weight},
      {"ego_motion_inlier_px", &RefinementOptions::ego_motion_inlier_px},
      {"ego_motion_photometric", &RefinementOptions::ego_motion_photometric},
      {"ego_motion_photometric_below", &RefinementOptions::ego_motion_photometric_below},
      {"ego_motion_photometric_polish", &RefinementOptions::ego_motion_photometric_polish},
      {"border_rigid_px", &RefinementOptions::border_rigid_px},
      {"border_rigid_min_flow_px", &RefinementOptions::border_rigid_min_flow_px},
      {"border_rigid_max_lidar_distance_px",
       &RefinementOptions::border_rigid_max_lidar_distance_px},
      {"scene_model", &RefinementOptions::scene_model},
      {"static_prior_logodds", &RefinementOptions::static_prior_logodds},
      {"static_flow_px", &RefinementOptions::static_flow_px},
      {"static_disparity_px", &RefinementOptions::static_disparity_px},
      {"static_photometric_scale", &RefinementOptions::static_photometric_scale},
      {"static_explained_scale", &RefinementOptions::static_explained_scale},
      {"static_smoothing", &RefinementOptions::static_smoothing},
      {"rigid_objects", &RefinementOptions::rigid_objects},
      {"object_static_speed_m", &RefinementOptions::object_static_speed_m},
      {"object_max_speed_m", &RefinementOptions::object_max_speed_m},
      {"object_max_refit_m", &RefinementOptions::object_max_refit_m},
      {"motion_stereo_photometric_gate", &RefinementOptions::motion_stereo_photometric_gate},
      {"motion_stereo_gate_min_confidence", &RefinementOptions::motion_stereo_gate_min_confidence},
      {"motion_stereo_gate_max_lidar_distance_px",
       &RefinementOptions::motion_stereo_gate_max_lidar_distance_px},
      {"object_min_photometric_gain", &RefinementOptions::object_min_photometric_gain},
      {"free_to_static", &RefinementOptions::free_to_static},
      {"free_to_static_min_confidence", &RefinementOptions::free_to_static_min_confidence},
      {"free_to_static_min_probability", &RefinementOptions::free_to_static_min_probability},
      {"ground_is_static_m", &RefinementOptions::ground_is_static_m},
      {"object_min_pixels", &RefinementOptions::object_min_pixels},
      {"object_min_lidar_points", &RefinementOptions::object_min_lidar_points},
      {"object_inlier_px", &RefinementOptions::object_inlier_px},
      {"object_min_inlier_fraction", &RefinementOptions::object_min_inlier_fraction},
      {"min_ego_inlier_fraction", &RefinementOptions::min_ego_inlier_fraction},
      {"min_parallax_px", &RefinementOptions::min_parallax_px},
      {"solve_motions", &RefinementOptions::solve_motions},
      {"flow_selection", &RefinementOptions::flow_selection},
      {"flow_selection_radius", &RefinementOptions::flow_selection_radius},
      {"flow_selection_rigid", &RefinementOptions::flow_selection_rigid},
      {"flow_selection_rigid_disparity_px", &RefinementOptions::flow_selection_rigid_disparity_px},
      {"photometric_guard", &RefinementOptions::photometric_guard},
      {"levels", &RefinementOptions::levels},
      {"finest_level", &RefinementOptions::finest_level},
      {"unsolved_d0_from_anchors", &RefinementOptions::unsolved_d0_from_anchors},
      {"anchor_d0_tolerance_px", &RefinementOptions::anchor_d0_tolerance_px},
      {"max_linear_iterations", &RefinementOptions::max_linear_iterations},
      {"function_tolerance", &RefinementOptions::function_tolerance},
      {"num_threads", &RefinementOptions::num_threads},
      {"time_budget_seconds", &RefinementOptions::time_budget_seconds},
      {"verbose", &RefinementOptions::verbose},
      {"keep_solver_reports", &RefinementOptions::keep_solver_reports},
  };
  return fields;
}

namespace {

std::string Text(double v) {
  std::ostringstream s;
  s.precision(17);
  s << v;
  return s.str();
}

}  // namespace

std::string RefinementFieldValue(const RefinementOptions& o, const RefinementField& f) {
  return std::visit(
      [&](auto member) -> std::string {
        const auto v = o.*member;
        if constexpr (std::is_same_v<decltype(v), const bool>)
          return v ? "true" : "false";
        else if constexpr (std::is_same_v<decltype(v), const int>)
          return std::to_string(v);
        else
          return Text(static_cast<double>(v));
      },
      f.member);
}

Status SetRefinementOption(const std::string& name, const std::string& value,
                           RefinementOptions* o) {
  for (const RefinementField& f : RefinementFields()) {
    if (name != f.name) continue;
    auto bad = [&](const char* what) {
      return Status::Error("refinement option '" + name + "': '" + value + "' is not " + what);
    };
    return std::visit(
        [&](auto member) -> Status {
          using T = std::remove_reference_t<decltype(o->*member)>;
          if constexpr (std::is_same_v<T, bool>) {
            if (value == "true" || value == "1")
              o->*member = true;
            else if (value == "false" || value == "0")
              o->*member = false;
            else
              return bad("true or false");
          } else {
            errno = 0;
            char* end = nullptr;
            if constexpr (std::is_same_v<T, int>) {
              const long v = std::strtol(value.c_str(), &end, 10);
              if (value.empty() || *end != 0 || errno != 0 || v < -1000000000L || v > 1000000000L)
                return bad("an integer");
              o->*member = static_cast<int>(v);
            } else {
              const double v = std::strtod(value.c_str(), &end);
              if (value.empty() || *end != 0 || errno != 0 || !std::isfinite(v))
                return bad("a finite number");
              o->*member = static_cast<T>(v);
            }
          }
          return Status::Ok();
        },
        f.member);
  }
  return Status::Error("unknown refinement option '" + name + "' (see RefinementFields())");
}

Status SetRefinementOptions(const std::string& list, RefinementOptions* o) {
  std::stringstream ss(list);
  std::string item;
  while (std::getline(ss, item, ',')) {
    if (item.empty()) continue;
    const size_t eq = item.find('=');
    if (eq == std::string::npos || eq == 0)
      return Status::Error("refinement options: '" + item + "' is not NAME=VALUE");
    DLF_RETURN_IF_ERROR(SetRefinementOption(item.substr(0, eq), item.substr(eq + 1), o));
  }
  return o->Validate();
}

}  // namespace dlf::refinement
