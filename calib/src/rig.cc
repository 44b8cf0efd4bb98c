#include <dlf/calib/rig.h>

#include <dlf/core/file_util.h>

#include <Eigen/LU>
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <set>

namespace dlf::calib {
namespace {

using nlohmann::json;

const char* TypeName(const json& j) { return j.type_name(); }

Result<double> Number(const json& obj, const std::string& key, const std::string& where) {
  if (!obj.contains(key)) return Status::Error(where + key + ": missing");
  const json& v = obj.at(key);
  if (!v.is_number()) return Status::Error(where + key + ": expected a number, got " + TypeName(v));
  const double d = v.get<double>();
  if (!std::isfinite(d)) return Status::Error(where + key + ": not a finite number");
  return d;
}

Result<int> PositiveInt(const json& obj, const std::string& key, const std::string& where) {
  if (!obj.contains(key)) return Status::Error(where + key + ": missing");
  const json& v = obj.at(key);
  if (!v.is_number_integer() || v.get<long long>() <= 0 || v.get<long long>() > 1000000)
    return Status::Error(where + key + ": expected an integer in [1, 1000000]");
  return static_cast<int>(v.get<long long>());
}

Status CheckRotation(const Eigen::Matrix3d& r) {
  const double orth = (r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  const double det = r.determinant();
  if (!(orth <= 1e-4) || !(std::abs(det - 1.0) <= 1e-4))
    return Status::Error("camera_from_lidar: the 3x3 block is not a rotation (|R^T R - I| = " +
                         std::to_string(orth) + ", det = " + std::to_string(det) + ")");
  return Status::Ok();
}

}  // namespace

bool Rig::HasDistortion() const {
  for (double d : distortion)
    if (d != 0) return true;
  return false;
}

Status CameraLidarRig::Validate() const {
  DLF_RETURN_IF_ERROR(camera.Validate().WithContext("camera"));
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j)
      if (!std::isfinite(camera_from_lidar(i, j)))
        return Status::Error("camera_from_lidar: not a finite number");
  if ((camera_from_lidar.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-12)
    return Status::Error("camera_from_lidar: the last row must be 0 0 0 1");
  return CheckRotation(camera_from_lidar.topLeftCorner<3, 3>());
}

Status Rig::Validate() const {
  if (width <= 0 || height <= 0) return Status::Error("camera.width / camera.height: must be > 0");
  const size_t n = distortion.size();
  if (n != 0 && n != 4 && n != 5 && n != 8)
    return Status::Error("camera.distortion: expected 4, 5 or 8 coefficients, got " +
                         std::to_string(n));
  for (double d : distortion)
    if (!std::isfinite(d)) return Status::Error("camera.distortion: not a finite number");
  return CameraLidarRig::Validate();
}

Result<Rig> ReadRigFile(const std::string& path) {
  std::vector<unsigned char> bytes;
  DLF_RETURN_IF_ERROR(ReadFileBytes(path, &bytes));
  // JSON lets a key repeat (the last value wins); a rig file must not: the parser callback
  // keeps the keys seen in each open object and reports the first repeat.
  std::vector<std::set<std::string>> open_objects;
  std::string duplicate;
  const json::parser_callback_t check = [&](int, json::parse_event_t event, json& parsed) {
    if (event == json::parse_event_t::object_start) {
      open_objects.emplace_back();
    } else if (event == json::parse_event_t::object_end) {
      if (!open_objects.empty()) open_objects.pop_back();
    } else if (event == json::parse_event_t::key && !open_objects.empty() && duplicate.empty()) {
      const std::string key = parsed.get<std::string>();
      if (!open_objects.back().insert(key).second) duplicate = key;
    }
    return true;
  };
  json j = json::parse(bytes.begin(), bytes.end(), check, /*allow_exceptions=*/false);
  if (j.is_discarded()) return Status::Error(path + ": not valid JSON");
  if (!duplicate.empty())
    return Status::Error(path + ": key '" + duplicate + "' appears twice in one object");
  if (!j.is_object()) return Status::Error(path + ": expected a JSON object at the top level");
  const std::string where = path + ": ";
  for (const auto& [key, value] : j.items()) {
    (void)value;
    if (key != "camera" && key != "camera_from_lidar" && key != "baseline_m")
      return Status::Error(where + "unknown key '" + key +
                           "' (expected camera, camera_from_lidar, baseline_m)");
  }
  if (!j.contains("camera")) return Status::Error(where + "camera: missing");
  const json& cam = j.at("camera");
  if (!cam.is_object()) return Status::Error(where + "camera: expected an object");
  for (const auto& [key, value] : cam.items()) {
    (void)value;
    static const std::set<std::string> known = {"width", "height", "fx",        "fy",
                                                "cx",    "cy",     "distortion"};
    if (!known.count(key))
      return Status::Error(where + "camera." + key +
                           ": unknown key (expected width, height, fx, fy, cx, cy, distortion)");
  }
  Rig rig;
  const std::string cw = where + "camera.";
  DLF_ASSIGN_OR_RETURN(rig.width, PositiveInt(cam, "width", cw));
  DLF_ASSIGN_OR_RETURN(rig.height, PositiveInt(cam, "height", cw));
  double* dst[4] = {&rig.camera.fx, &rig.camera.fy, &rig.camera.cx, &rig.camera.cy};
  const char* names[4] = {"fx", "fy", "cx", "cy"};
  for (int i = 0; i < 4; ++i) {
    DLF_ASSIGN_OR_RETURN(*dst[i], Number(cam, names[i], cw));
  }
  if (cam.contains("distortion")) {
    const json& d = cam.at("distortion");
    if (!d.is_array()) return Status::Error(cw + "distortion: expected a list of numbers");
    for (const json& v : d) {
      if (!v.is_number())
        return Status::Error(cw + "distortion: expected numbers, got " + TypeName(v));
      rig.distortion.push_back(v.get<double>());
    }
  }
  if (!j.contains("camera_from_lidar")) return Status::Error(where + "camera_from_lidar: missing");
  const json& t = j.at("camera_from_lidar");
  if (!t.is_array() || (t.size() != 3 && t.size() != 4))
    return Status::Error(where + "camera_from_lidar: expected 3 or 4 rows of 4 numbers");
  for (size_t r = 0; r < t.size(); ++r) {
    if (!t[r].is_array() || t[r].size() != 4)
      return Status::Error(where + "camera_from_lidar: row " + std::to_string(r) +
                           " is not a list of 4 numbers");
    for (size_t c = 0; c < 4; ++c) {
      if (!t[r][c].is_number())
        return Status::Error(where + "camera_from_lidar: row " + std::to_string(r) +
                             ": expected numbers, got " + TypeName(t[r][c]));
      rig.camera_from_lidar(static_cast<int>(r), static_cast<int>(c)) = t[r][c].get<double>();
    }
  }
  if (j.contains("baseline_m")) {
    DLF_ASSIGN_OR_RETURN(rig.camera.baseline, Number(j, "baseline_m", where));
  } else {
    rig.camera.baseline = rig.camera.fx > 0 ? kKittiFocalBaseline / rig.camera.fx : 0;
  }
  DLF_RETURN_IF_ERROR(rig.Validate().WithContext(path));
  return rig;
}

Status WriteRigFile(const std::string& path, const Rig& rig) {
  DLF_RETURN_IF_ERROR(rig.Validate().WithContext(path));
  auto num = [](double v) {
    char b[40];
    std::snprintf(b, sizeof b, "%.17g", v);
    return std::string(b);
  };
  std::string s = "{\n  \"camera\": {\n";
  s += "    \"width\": " + std::to_string(rig.width) +
       ", \"height\": " + std::to_string(rig.height) + ",\n";
  s += "    \"fx\": " + num(rig.camera.fx) + ", \"fy\": " + num(rig.camera.fy) + ",\n";
  s += "    \"cx\": " + num(rig.camera.cx) + ", \"cy\": " + num(rig.camera.cy);
  if (!rig.distortion.empty()) {
    s += ",\n    \"distortion\": [";
    for (size_t i = 0; i < rig.distortion.size(); ++i)
      s += (i ? ", " : "") + num(rig.distortion[i]);
    s += "]";
  }
  s += "\n  },\n  \"camera_from_lidar\": [";
  for (int r = 0; r < 3; ++r) {
    s += r ? ",\n                        [" : "[";
    for (int c = 0; c < 4; ++c) s += (c ? ", " : "") + num(rig.camera_from_lidar(r, c));
    s += "]";
  }
  s += "],\n  \"baseline_m\": " + num(rig.camera.baseline) + "\n}\n";
  return WriteFileAtomically(path, s);
}

Result<Rig> RigFromKitti(const KittiCalibration& kitti, int camera, int width, int height) {
  if (camera != 2 && camera != 3)
    return Status::Error(
        "camera " + std::to_string(camera) +
        ": only the rectified colour cameras 2 (left) and 3 (right) are supported");
  Rig rig;
  rig.width = width > 0 ? width : kitti.image_width;
  rig.height = height > 0 ? height : kitti.image_height;
  if (rig.width <= 0 || rig.height <= 0)
    return Status::Error(
        "the calibration has no image size (S_rect_02): give the image width and height");
  rig.camera = camera == 2 ? kitti.camera : kitti.camera3;
  rig.camera_from_lidar = camera == 2 ? kitti.camera_from_velodyne : kitti.camera3_from_velodyne;
  DLF_RETURN_IF_ERROR(rig.Validate());
  return rig;
}

}  // namespace dlf::calib
