#include <dlf/calib/kitti_calib.h>

#include <dlf/core/file_util.h>

#include <Eigen/Dense>

#include <charconv>
#include <cmath>
#include <cstdio>
#include <map>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

namespace dlf::calib {
namespace {

// One parsed "KEY: values" file: key -> the raw text after the colon.
struct KeyValueFile {
  std::string path;
  std::map<std::string, std::string> entries;
};

std::string_view Trim(std::string_view s) {
  const char* ws = " \t\r\n";
  const size_t b = s.find_first_not_of(ws);
  if (b == std::string_view::npos) return {};
  const size_t e = s.find_last_not_of(ws);
  return s.substr(b, e - b + 1);
}

Result<KeyValueFile> ReadKeyValueFile(const std::string& path) {
  std::vector<unsigned char> bytes;
  DLF_RETURN_IF_ERROR(ReadFileBytes(path, &bytes));
  KeyValueFile file;
  file.path = path;
  const std::string text(bytes.begin(), bytes.end());
  std::istringstream in(text);
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    const std::string_view l = Trim(line);
    if (l.empty() || l[0] == '#') continue;
    const size_t colon = l.find(':');
    if (colon == std::string_view::npos)
      return Status::Error(path + ": line " + std::to_string(line_no) +
                           ": expected 'KEY: values', found no ':'");
    const std::string key(Trim(l.substr(0, colon)));
    if (key.empty())
      return Status::Error(path + ": line " + std::to_string(line_no) + ": empty key before ':'");
    if (file.entries.count(key))
      return Status::Error(path + ": key '" + key + "' appears twice (line " +
                           std::to_string(line_no) + ")");
    file.entries[key] = std::string(Trim(l.substr(colon + 1)));
  }
  return file;
}

bool Has(const KeyValueFile& f, const std::string& key) { return f.entries.count(key) > 0; }

// Parses exactly `count` finite numbers stored under `key`.
Result<std::vector<double>> GetNumbers(const KeyValueFile& f, const std::string& key, int count) {
  const auto it = f.entries.find(key);
  if (it == f.entries.end()) return Status::Error(f.path + ": missing key '" + key + "'");
  std::vector<double> values;
  std::istringstream in(it->second);
  std::string token;
  while (in >> token) {
    double v = 0;
    const char* first = token.data();
    const char* last = token.data() + token.size();
    if (*first == '+') ++first;  // from_chars rejects a leading '+'
    const auto [ptr, ec] = std::from_chars(first, last, v);
    if (ec != std::errc() || ptr != last || !std::isfinite(v))
      return Status::Error(f.path + ": key '" + key + "': value " +
                           std::to_string(values.size() + 1) + " '" + token +
                           "' is not a finite number");
    values.push_back(v);
  }
  if (static_cast<int>(values.size()) != count)
    return Status::Error(f.path + ": key '" + key + "' has " + std::to_string(values.size()) +
                         " values, expected " + std::to_string(count));
  return values;
}

template <int R, int C>
Result<Eigen::Matrix<double, R, C>> GetMatrix(const KeyValueFile& f, const std::string& key) {
  DLF_ASSIGN_OR_RETURN(auto v, GetNumbers(f, key, R * C));
  Eigen::Matrix<double, R, C> m;
  for (int r = 0; r < R; ++r)
    for (int c = 0; c < C; ++c) m(r, c) = v[r * C + c];
  return m;
}

Status CheckRotation(const Eigen::Matrix3d& r, const std::string& path, const std::string& key) {
  const double orth = (r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  const double det = r.determinant();
  // KITTI prints 6 significant digits, so allow 1e-4 of slack.
  if (orth > 1e-4 || std::abs(det - 1.0) > 1e-4)
    return Status::Error(path + ": key '" + key + "' is not a rotation matrix (|R^T R - I| = " +
                         std::to_string(orth) + ", det = " + std::to_string(det) + ")");
  return Status::Ok();
}

// The camera of a rectified projection P = [K | K t]: its intrinsics (baseline unset) and its
// offset t from the rectified camera-0 frame. Errors: K not [fx 0 cx; 0 fy cy; 0 0 1], fx or
// fy <= 0.
Status RectifiedCamera(const std::string& path, const std::string& key,
                       const Eigen::Matrix<double, 3, 4>& p, CameraIntrinsics* camera,
                       Eigen::Matrix4d* camera_from_rectified) {
  const Eigen::Matrix3d k = p.leftCols<3>();
  if (std::abs(k(0, 1)) > 1e-9 || std::abs(k(1, 0)) > 1e-9 || std::abs(k(2, 0)) > 1e-9 ||
      std::abs(k(2, 1)) > 1e-9 || std::abs(k(2, 2) - 1.0) > 1e-9)
    return Status::Error(path + ": key '" + key +
                         "' is not a rectified projection [fx 0 cx tx; 0 fy cy ty; 0 0 1 tz]");
  camera->fx = k(0, 0);
  camera->fy = k(1, 1);
  camera->cx = k(0, 2);
  camera->cy = k(1, 2);
  if (!(camera->fx > 0) || !(camera->fy > 0))
    return Status::Error(path + ": key '" + key + "' has a non-positive focal length");
  camera_from_rectified->setIdentity();
  camera_from_rectified->topRightCorner<3, 1>() = k.inverse() * p.col(3);
  return Status::Ok();
}

// Builds the calibration from the two projection matrices, the rectifying rotation and the
// velodyne -> (unrectified) camera-0 transform.
Result<KittiCalibration> Derive(const std::string& path, const std::string& p2_key,
                                const std::string& p3_key, const Eigen::Matrix<double, 3, 4>& p2,
                                const Eigen::Matrix<double, 3, 4>& p3,
                                const Eigen::Matrix3d& r_rect,
                                const Eigen::Matrix4d& cam0_from_velodyne) {
  KittiCalibration c;
  c.p_rect_02 = p2;
  c.p_rect_03 = p3;
  c.r_rect_00 = r_rect;
  Eigen::Matrix4d shift2, shift3;
  DLF_RETURN_IF_ERROR(RectifiedCamera(path, p2_key, p2, &c.camera, &shift2));
  DLF_RETURN_IF_ERROR(RectifiedCamera(path, p3_key, p3, &c.camera3, &shift3));
  c.camera.baseline = (p2(0, 3) - p3(0, 3)) / c.camera.fx;
  if (!(c.camera.baseline > 0))
    return Status::Error(path + ": baseline (P2(0,3) - P3(0,3)) / fx = " +
                         std::to_string(c.camera.baseline) + " m is not positive");
  c.camera3.baseline = c.camera.baseline;
  Eigen::Matrix4d rect = Eigen::Matrix4d::Identity();
  rect.topLeftCorner<3, 3>() = r_rect;
  c.rectified_from_velodyne = rect * cam0_from_velodyne;
  c.camera_from_velodyne = shift2 * c.rectified_from_velodyne;
  c.camera3_from_velodyne = shift3 * c.rectified_from_velodyne;
  return c;
}

}  // namespace

Result<KittiCalibration> ReadKittiCalibration(const std::string& cam_to_cam_path,
                                              const std::string& velo_to_cam_path) {
  DLF_ASSIGN_OR_RETURN(auto cam, ReadKeyValueFile(cam_to_cam_path));
  DLF_ASSIGN_OR_RETURN(auto velo, ReadKeyValueFile(velo_to_cam_path));
  DLF_ASSIGN_OR_RETURN(auto p2, GetMatrix<3, 4>(cam, "P_rect_02"));
  DLF_ASSIGN_OR_RETURN(auto p3, GetMatrix<3, 4>(cam, "P_rect_03"));
  DLF_ASSIGN_OR_RETURN(auto r_rect, GetMatrix<3, 3>(cam, "R_rect_00"));
  DLF_RETURN_IF_ERROR(CheckRotation(r_rect, cam_to_cam_path, "R_rect_00"));
  DLF_ASSIGN_OR_RETURN(auto r, GetMatrix<3, 3>(velo, "R"));
  DLF_RETURN_IF_ERROR(CheckRotation(r, velo_to_cam_path, "R"));
  DLF_ASSIGN_OR_RETURN(auto t, GetMatrix<3, 1>(velo, "T"));
  Eigen::Matrix4d cam0_from_velo = Eigen::Matrix4d::Identity();
  cam0_from_velo.topLeftCorner<3, 3>() = r;
  cam0_from_velo.topRightCorner<3, 1>() = t;
  DLF_ASSIGN_OR_RETURN(
      auto c, Derive(cam_to_cam_path, "P_rect_02", "P_rect_03", p2, p3, r_rect, cam0_from_velo));
  if (Has(cam, "S_rect_02")) {
    DLF_ASSIGN_OR_RETURN(auto size, GetNumbers(cam, "S_rect_02", 2));
    for (double v : size)
      if (!(v >= 1 && v <= 1e6) || v != std::floor(v))
        return Status::Error(cam_to_cam_path +
                             ": key 'S_rect_02' must be two positive integers (width height)");
    c.image_width = static_cast<int>(size[0]);
    c.image_height = static_cast<int>(size[1]);
  }
  return c;
}

Result<KittiCalibration> ReadKittiCalibrationSingleFile(const std::string& path) {
  DLF_ASSIGN_OR_RETURN(auto f, ReadKeyValueFile(path));
  DLF_ASSIGN_OR_RETURN(auto p2, GetMatrix<3, 4>(f, "P2"));
  DLF_ASSIGN_OR_RETURN(auto p3, GetMatrix<3, 4>(f, "P3"));
  Eigen::Matrix3d r_rect = Eigen::Matrix3d::Identity();
  if (Has(f, "R0_rect")) {
    DLF_ASSIGN_OR_RETURN(auto r, GetMatrix<3, 3>(f, "R0_rect"));
    DLF_RETURN_IF_ERROR(CheckRotation(r, path, "R0_rect"));
    r_rect = r;
  }
  std::string tr_key;
  if (Has(f, "Tr_velo_to_cam")) {
    tr_key = "Tr_velo_to_cam";
  } else if (Has(f, "Tr")) {
    tr_key = "Tr";
  } else {
    return Status::Error(path + ": missing key 'Tr_velo_to_cam' (or 'Tr')");
  }
  DLF_ASSIGN_OR_RETURN(auto tr, GetMatrix<3, 4>(f, tr_key));
  DLF_RETURN_IF_ERROR(CheckRotation(tr.leftCols<3>(), path, tr_key));
  Eigen::Matrix4d cam0_from_velo = Eigen::Matrix4d::Identity();
  cam0_from_velo.topRows<3>() = tr;
  return Derive(path, "P2", "P3", p2, p3, r_rect, cam0_from_velo);
}

Result<CameraIntrinsics> ReadKittiStereoCamera(const std::string& path, const std::string& left_key,
                                               const std::string& right_key) {
  DLF_ASSIGN_OR_RETURN(auto f, ReadKeyValueFile(path));
  DLF_ASSIGN_OR_RETURN(auto left, GetMatrix<3, 4>(f, left_key));
  DLF_ASSIGN_OR_RETURN(auto right, GetMatrix<3, 4>(f, right_key));
  DLF_ASSIGN_OR_RETURN(auto c, Derive(path, left_key, right_key, left, right,
                                      Eigen::Matrix3d::Identity(), Eigen::Matrix4d::Identity()));
  return c.camera;
}

namespace {

std::string FormatNumbers(const double* v, int n) {
  std::string s;
  char buf[64];
  for (int i = 0; i < n; ++i) {
    std::snprintf(buf, sizeof(buf), "%s%.16e", i ? " " : "", v[i]);
    s += buf;
  }
  return s;
}

template <typename Derived>
std::string RowMajor(const Eigen::MatrixBase<Derived>& m) {
  std::vector<double> v;
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) v.push_back(m(r, c));
  return FormatNumbers(v.data(), static_cast<int>(v.size()));
}

}  // namespace

Status WriteKittiCalibration(const std::string& cam_to_cam_path,
                             const std::string& velo_to_cam_path, const CameraIntrinsics& camera,
                             const Eigen::Matrix4d& camera_from_velodyne, int width, int height) {
  DLF_RETURN_IF_ERROR(camera.Validate().WithContext(cam_to_cam_path));
  if (width <= 0 || height <= 0)
    return Status::Error(cam_to_cam_path + ": image size must be positive (got " +
                         std::to_string(width) + "x" + std::to_string(height) + ")");
  if (!camera_from_velodyne.allFinite())
    return Status::Error(velo_to_cam_path + ": camera_from_velodyne has non-finite entries");
  if (camera_from_velodyne.row(3) != Eigen::RowVector4d(0, 0, 0, 1))
    return Status::Error(velo_to_cam_path + ": camera_from_velodyne's last row is not [0 0 0 1]");
  const Eigen::Matrix3d rot = camera_from_velodyne.topLeftCorner<3, 3>();
  DLF_RETURN_IF_ERROR(CheckRotation(rot, velo_to_cam_path, "R"));
  const Eigen::Matrix3d k = camera.K();
  const Eigen::Matrix3d eye = Eigen::Matrix3d::Identity();
  const double zero5[5] = {0, 0, 0, 0, 0};
  const double size[2] = {static_cast<double>(width), static_cast<double>(height)};

  std::string cam = "calib_time: 01-Jan-2024 00:00:00\n";
  cam += "corner_dist: " + FormatNumbers(zero5, 1) + "\n";
  for (int i = 0; i < 4; ++i) {
    char id[4];
    std::snprintf(id, sizeof(id), "%02d", i);
    const bool right = (i % 2) == 1;
    Eigen::Vector3d t(right ? -camera.baseline : 0.0, 0, 0);
    Eigen::Matrix<double, 3, 4> p;
    p.leftCols<3>() = k;
    p.col(3) = Eigen::Vector3d(right ? -camera.fx * camera.baseline : 0.0, 0, 0);
    cam += std::string("S_") + id + ": " + FormatNumbers(size, 2) + "\n";
    cam += std::string("K_") + id + ": " + RowMajor(k) + "\n";
    cam += std::string("D_") + id + ": " + FormatNumbers(zero5, 5) + "\n";
    cam += std::string("R_") + id + ": " + RowMajor(eye) + "\n";
    cam += std::string("T_") + id + ": " + RowMajor(t) + "\n";
    cam += std::string("S_rect_") + id + ": " + FormatNumbers(size, 2) + "\n";
    cam += std::string("R_rect_") + id + ": " + RowMajor(eye) + "\n";
    cam += std::string("P_rect_") + id + ": " + RowMajor(p) + "\n";
  }

  std::string velo = "calib_time: 01-Jan-2024 00:00:00\n";
  velo += "R: " + RowMajor(rot) + "\n";
  velo += "T: " + RowMajor(Eigen::Vector3d(camera_from_velodyne.topRightCorner<3, 1>())) + "\n";
  velo += "delta_f: " + FormatNumbers(zero5, 2) + "\n";
  velo += "delta_c: " + FormatNumbers(zero5, 2) + "\n";

  DLF_RETURN_IF_ERROR(WriteFileAtomically(cam_to_cam_path, cam));
  return WriteFileAtomically(velo_to_cam_path, velo);
}

}  // namespace dlf::calib
