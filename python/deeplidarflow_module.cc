// Python bindings (pybind11) of the library API: the scene-flow estimator of
// dlf/pipeline/mapping.h, the KITTI readers and writers and the KITTI metrics, on numpy arrays.
//
//   import deeplidarflow as dlf
//   rig = dlf.Rig(fx, fy, cx, cy, baseline, camera_from_lidar)      # 4x4 or 3x4 numpy, metres
//   rig = dlf.Rig.from_kitti("calib_cam_to_cam.txt", "calib_velo_to_cam.txt")  # or from_file
//   est = dlf.SceneFlowEstimator(rig, methods=["conventional", "conventional_refined"])
//   r = est.estimate(img0, img1, scan0, scan1, channel_order="bgr")  # cv2.imread's order
//   r["conventional_refined"]["flow"]                                # HxWx2 float32, pixels
//
// Sequences (a KITTI raw drive, a rig folder or a dataset root), the model loaded once:
//   src = dlf.FrameSource(kitti_raw="2011_09_26/2011_09_26_drive_0005_sync")
//   pipe = dlf.Pipeline(methods=["conventional_refined"])
//   for id in src.ids: r = pipe.process(src, id)    # the same dict per method as estimate()
//
// Array conventions: images H x W x 3 uint8 in the order `channel_order` names (required for
// colour images: "bgr" as OpenCV reads them, "rgb" as PIL / imageio do), or H x W uint8 grey;
// other dtypes are refused (no silent cast); disparities H x W float32 in pixels, NaN = invalid; flow
// H x W x 2 float32 (u, v) in pixels; 3D points and motions H x W x 3 float32 in the camera
// frame of t (x right, y down, z forward, metres); LiDAR scans N x 3 (float32 or float64) in
// the LiDAR frame, metres. Paths are str or os.PathLike. Errors: FileNotFoundError for a
// missing file, OSError when one cannot be read or written, ValueError for bad input (arrays,
// options, file contents), each with the library's message.
#include <dlf/calib/kitti_calib.h>
#include <dlf/calib/rig.h>
#include <dlf/core/frame_source.h>
#include <dlf/core/kitti_png.h>
#include <dlf/core/lidar_scan.h>
#include <dlf/core/metrics.h>
#include <dlf/pipeline/mapping.h>
#include <dlf/pipeline/pipeline.h>
#include <dlf/pipeline/output.h>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace py = pybind11;

namespace {

using FloatArray = py::array_t<float, py::array::c_style | py::array::forcecast>;
using DoubleArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

namespace fs = std::filesystem;

// Bad input (arrays, options, file contents): ValueError.
[[noreturn]] void Raise(const std::string& message) { throw py::value_error(message); }

// A UserWarning (Python's warnings module: shown once per place by default, filterable, an
// error under -W error).
void Warn(const std::string& message) {
  if (PyErr_WarnEx(PyExc_UserWarning, message.c_str(), 1) != 0) throw py::error_already_set();
}

template <typename T>
T Unwrap(dlf::Result<T> r) {
  if (!r.ok()) Raise(r.message());
  return std::move(*r);
}

void Check(const dlf::Status& s) {
  if (!s.ok()) Raise(s.message());
}

// A failed read of `path`: FileNotFoundError when it does not exist, OSError when it cannot be
// opened, else (the bytes are there but wrong) ValueError.
[[noreturn]] void RaiseRead(const fs::path& path, const std::string& message) {
  std::error_code ec;
  if (!fs::exists(path, ec)) {
    PyErr_SetString(PyExc_FileNotFoundError, message.c_str());
    throw py::error_already_set();
  }
  if (!std::ifstream(path, std::ios::binary).good()) {
    PyErr_SetString(PyExc_OSError, message.c_str());
    throw py::error_already_set();
  }
  Raise(message);
}

template <typename T>
T UnwrapRead(dlf::Result<T> r, const fs::path& path) {
  if (!r.ok()) RaiseRead(path, r.message());
  return std::move(*r);
}

// A failed write: OSError.
void CheckWrite(const dlf::Status& s) {
  if (s.ok()) return;
  PyErr_SetString(PyExc_OSError, s.message().c_str());
  throw py::error_already_set();
}

// H x W x C (C = 1 squeezed to H x W) float32 numpy copy of a CV_32FC1 / CV_32FC3 / two planes.
py::array_t<float> ToNumpy(const cv::Mat& m) {
  if (m.empty()) return py::array_t<float>(std::vector<py::ssize_t>{0, 0});
  CV_Assert(m.depth() == CV_32F);
  const int c = m.channels();
  std::vector<py::ssize_t> shape{m.rows, m.cols};
  if (c > 1) shape.push_back(c);
  py::array_t<float> out(shape);
  for (int r = 0; r < m.rows; ++r)
    std::memcpy(out.mutable_data() + static_cast<size_t>(r) * m.cols * c, m.ptr<float>(r),
                sizeof(float) * m.cols * c);
  return out;
}

py::array_t<uint8_t> ImageToNumpy(const cv::Mat& rgb) {
  CV_Assert(rgb.type() == CV_8UC3);
  py::array_t<uint8_t> out(std::vector<py::ssize_t>{rgb.rows, rgb.cols, 3});
  for (int r = 0; r < rgb.rows; ++r)
    std::memcpy(out.mutable_data() + static_cast<size_t>(r) * rgb.cols * 3, rgb.ptr<uint8_t>(r),
                3 * rgb.cols);
  return out;
}

py::array_t<float> FlowToNumpy(const cv::Mat& u, const cv::Mat& v) {
  cv::Mat uv;
  cv::merge(std::vector<cv::Mat>{u, v}, uv);
  return ToNumpy(uv);
}

// Refuses an image-like array with a zero or oversized height or width (cv::Mat holds int
// sizes; an empty plane would reach code that indexes it).
template <typename Array>
void CheckImageSize(const Array& a, const char* what) {
  for (int k = 0; k < 2; ++k)
    if (a.shape(k) <= 0 || a.shape(k) > (1 << 20))
      throw py::value_error(std::string(what) + ": height and width must be in [1, 2^20], got " +
                            "shape (" + std::to_string(a.shape(0)) + ", " +
                            std::to_string(a.shape(1)) + ", ...)");
}

// A CV_32FC1 copy of an H x W float array; `what` names it in errors.
cv::Mat PlaneFromNumpy(const FloatArray& a, const char* what) {
  if (a.ndim() != 2)
    Raise(std::string(what) + ": expected an H x W array, got " + std::to_string(a.ndim()) +
          " dimensions");
  CheckImageSize(a, what);
  cv::Mat m(static_cast<int>(a.shape(0)), static_cast<int>(a.shape(1)), CV_32FC1);
  std::memcpy(m.data, a.data(), sizeof(float) * m.total());
  return m;
}

// u, v planes of an H x W x 2 float array.
void FlowFromNumpy(const FloatArray& a, const char* what, cv::Mat* u, cv::Mat* v) {
  if (a.ndim() != 3 || a.shape(2) != 2)
    Raise(std::string(what) + ": expected an H x W x 2 array (u, v)");
  CheckImageSize(a, what);
  cv::Mat uv(static_cast<int>(a.shape(0)), static_cast<int>(a.shape(1)), CV_32FC2);
  std::memcpy(uv.data, a.data(), sizeof(float) * 2 * uv.total());
  std::vector<cv::Mat> p;
  cv::split(uv, p);
  *u = p[0];
  *v = p[1];
}

using ImageArray = py::array_t<uint8_t, py::array::c_style>;

// A CV_8UC3 copy of an image array: H x W x 3 uint8 (kept in its channel order), or H x W /
// H x W x 1 uint8 grey (replicated to three channels). Any other dtype is refused: casting a
// float image in [0, 1] to uint8 would silently give a black image. `*grey` tells which.
cv::Mat ImageFromNumpy(const py::array& any, const char* what, bool* grey) {
  if (!py::isinstance<py::array_t<uint8_t>>(any))
    Raise(std::string(what) + ": dtype " + py::str(any.dtype()).cast<std::string>() +
          ", expected uint8 (0..255); a float image in [0, 1] becomes "
          "(img * 255).round().astype(numpy.uint8)");
  const ImageArray a = ImageArray::ensure(any);
  const bool g = a.ndim() == 2 || (a.ndim() == 3 && a.shape(2) == 1);
  if (!g && !(a.ndim() == 3 && a.shape(2) == 3))
    Raise(std::string(what) + ": expected an H x W x 3 colour or H x W grey uint8 image");
  CheckImageSize(a, what);
  const int h = static_cast<int>(a.shape(0)), w = static_cast<int>(a.shape(1));
  cv::Mat m;
  if (g) {
    const cv::Mat grey_plane(h, w, CV_8UC1, const_cast<uint8_t*>(a.data()));
    cv::cvtColor(grey_plane, m, cv::COLOR_GRAY2RGB);
  } else {
    m.create(h, w, CV_8UC3);
    std::memcpy(m.data, a.data(), 3 * m.total());
  }
  if (grey) *grey = g;
  return m;
}

// The channel order of colour images: required ("bgr" or "rgb"), ignored for grey ones.
dlf::pipeline::ChannelOrder ChannelOrderOf(const std::optional<std::string>& order, bool grey) {
  if (order && *order != "rgb" && *order != "bgr")
    Raise("channel_order must be 'rgb' or 'bgr', got '" + *order + "'");
  if (!order && !grey)
    Raise("channel_order is required for colour images: 'bgr' for cv2.imread images, 'rgb' "
          "for PIL, imageio or matplotlib images");
  return order && *order == "bgr" ? dlf::pipeline::ChannelOrder::kBgr
                                  : dlf::pipeline::ChannelOrder::kRgb;
}

std::vector<Eigen::Vector3d> ScanFromNumpy(const DoubleArray& a, const char* what) {
  if (a.ndim() != 2 || (a.shape(1) != 3 && a.shape(1) != 4))
    Raise(std::string(what) +
          ": expected an N x 3 (or N x 4 with reflectance) array of LiDAR points");
  std::vector<Eigen::Vector3d> pts(static_cast<size_t>(a.shape(0)));
  const auto u = a.unchecked<2>();
  for (py::ssize_t i = 0; i < a.shape(0); ++i) pts[i] = {u(i, 0), u(i, 1), u(i, 2)};
  return pts;
}

dlf::SceneFlow SceneFlowFromArrays(const FloatArray& flow, const FloatArray& d0,
                                   const FloatArray& d1, const char* what) {
  dlf::SceneFlow s;
  FlowFromNumpy(flow, what, &s.u, &s.v);
  s.d0 = PlaneFromNumpy(d0, what);
  s.d1 = PlaneFromNumpy(d1, what);
  if (s.d0.size() != s.u.size() || s.d1.size() != s.u.size())
    Raise(std::string(what) + ": flow, d0 and d1 must have the same H x W");
  return s;
}

// lidar_points and lidar_disagreeing_percent (NaN without points) of an estimate: how much of
// its own frame-t LiDAR input its d0 disagrees with (dlf::CountLidarAgreement).
void AddLidarAgreement(const dlf::LidarAgreement& a, py::dict* d) {
  (*d)["lidar_points"] = a.points;
  (*d)["lidar_disagreeing_percent"] = a.Percent();
}

// ego_motion (4 x 4 float64 camera_t1_from_camera_t, or None), static_mask (H x W uint8, 255 =
// static, or None), confidence (H x W float32 in [0, 1], or None).
void AddEstimateExtras(const std::optional<dlf::refinement::EgoMotion>& ego,
                       const cv::Mat& static_mask, const cv::Mat& confidence, py::dict* d) {
  if (ego) {
    py::array_t<double> t(std::vector<py::ssize_t>{4, 4});
    auto u = t.mutable_unchecked<2>();
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c)
        u(r, c) = r < 3 && c < 3 ? ego->rotation(r, c)
                  : r < 3        ? ego->translation(r)
                                 : (c == 3 ? 1.0 : 0.0);
    (*d)["ego_motion"] = t;
  } else {
    (*d)["ego_motion"] = py::none();
  }
  if (!static_mask.empty()) {
    py::array_t<uint8_t> m(std::vector<py::ssize_t>{static_mask.rows, static_mask.cols});
    for (int r = 0; r < static_mask.rows; ++r)
      std::memcpy(m.mutable_data() + static_cast<size_t>(r) * static_mask.cols,
                  static_mask.ptr<uint8_t>(r), static_mask.cols);
    (*d)["static_mask"] = m;
  } else {
    (*d)["static_mask"] = py::none();
  }
  (*d)["confidence"] =
      confidence.empty() ? py::object(py::none()) : py::object(ToNumpy(confidence));
}

// flow (H x W x 2), d0, d1 (H x W), points, motion (H x W x 3) of one estimate.
// The depth range of points and motions: > 0 (the PLY's and the 3D metrics' default, 80 m).
double CheckedMaxDepth(double m) {
  if (!(m > 0) || !std::isfinite(m)) Raise("max_depth must be a positive number of metres");
  return m;
}

// flow, d0, d1, points, motion and own_motion (None without a camera motion). As in the PLY:
// points are NaN where d0 is missing or beyond max_depth_m; motions also where d1 is missing
// or the point at t+1 lies beyond max_depth_m (so a valid point can have a NaN motion: on the
// real KITTI 2012 frames 1-2 % of the conventional method's points, none of the network's).
py::dict SceneFlowDict(const dlf::SceneFlow& flow, const dlf::calib::SceneFlow3D& motion,
                       const cv::Mat& own_motion, double max_depth_m) {
  py::dict d;
  d["flow"] = FlowToNumpy(flow.u, flow.v);
  d["d0"] = ToNumpy(flow.d0);
  d["d1"] = ToNumpy(flow.d1);
  cv::Mat points = motion.points_t.clone(), mot = motion.motion.clone(), own = own_motion.clone();
  const float nan = std::nanf("");
  for (int r = 0; r < points.rows; ++r)
    for (int c = 0; c < points.cols; ++c) {
      const cv::Vec3f p = points.at<cv::Vec3f>(r, c), m = mot.at<cv::Vec3f>(r, c);
      const bool near = p[2] <= max_depth_m;  // false for NaN
      if (!near) points.at<cv::Vec3f>(r, c) = cv::Vec3f(nan, nan, nan);
      if (!near || !(p[2] + m[2] <= max_depth_m)) {
        mot.at<cv::Vec3f>(r, c) = cv::Vec3f(nan, nan, nan);
        if (!own.empty()) own.at<cv::Vec3f>(r, c) = cv::Vec3f(nan, nan, nan);
      }
    }
  d["points"] = ToNumpy(points);
  d["motion"] = ToNumpy(mot);
  d["own_motion"] = own.empty() ? py::object(py::none()) : py::object(ToNumpy(own));
  return d;
}

// point_motion, point_own_motion (N x 3 float32, camera frame of t, NaN where not valid),
// point_valid (N bool) and point_pixel (N x 2 int32, x, y; -1 outside) of one estimate.
void AddPointMotions(const std::vector<dlf::pipeline::PointMotion>& points, py::dict* d) {
  const py::ssize_t n = static_cast<py::ssize_t>(points.size());
  py::array_t<float> pm(std::vector<py::ssize_t>{n, 3}), pom(std::vector<py::ssize_t>{n, 3});
  py::array_t<bool> valid(std::vector<py::ssize_t>{n});
  py::array_t<int32_t> pixel(std::vector<py::ssize_t>{n, 2});
  auto pmu = pm.mutable_unchecked<2>();
  auto pomu = pom.mutable_unchecked<2>();
  auto vu = valid.mutable_unchecked<1>();
  auto pxu = pixel.mutable_unchecked<2>();
  for (py::ssize_t i = 0; i < n; ++i) {
    const auto& p = points[i];
    vu(i) = p.valid;
    pxu(i, 0) = p.pixel_x;
    pxu(i, 1) = p.pixel_y;
    for (int k = 0; k < 3; ++k) {
      pmu(i, k) = p.valid ? p.motion_camera[k] : std::nanf("");
      pomu(i, k) = p.valid ? p.own_motion_camera[k] : std::nanf("");
    }
  }
  (*d)["point_motion"] = pm;
  (*d)["point_own_motion"] = pom;
  (*d)["point_valid"] = valid;
  (*d)["point_pixel"] = pixel;
}

class Estimator {
 public:
  Estimator(const dlf::pipeline::RigCalibration& rig, const std::vector<std::string>& methods,
            const fs::path& model, int threads, double max_depth, int pooled_alignment_frames)
      : max_depth_m_(CheckedMaxDepth(max_depth)) {
    dlf::pipeline::SceneFlowEstimator::Config config;
    config.pooled_alignment_frames = pooled_alignment_frames;
    std::string list;
    for (const std::string& m : methods) list += (list.empty() ? "" : ",") + m;
    config.options.methods = Unwrap(dlf::pipeline::ParseMethods(list));
    config.options.model_path = model.string();
    config.options.network.num_threads = threads;
    config.options.refinement.num_threads = threads;
    auto est = dlf::pipeline::SceneFlowEstimator::Create(config, rig);
    if (!est.ok() && !model.empty()) RaiseRead(model, est.message());
    impl_ = Unwrap(std::move(est));
  }

  py::dict Estimate(const py::array& image0, const py::array& image1, const DoubleArray& scan0,
                    const DoubleArray& scan1, const std::optional<std::string>& channel_order) {
    bool grey0 = false, grey1 = false;
    const cv::Mat i0 = ImageFromNumpy(image0, "image0", &grey0),
                  i1 = ImageFromNumpy(image1, "image1", &grey1);
    if (grey0 != grey1) Raise("image0 and image1: one is grey, the other colour");
    const dlf::pipeline::ChannelOrder order = ChannelOrderOf(channel_order, grey0);
    const auto s0 = ScanFromNumpy(scan0, "scan0"), s1 = ScanFromNumpy(scan1, "scan1");
    dlf::pipeline::MappingResult r;
    {
      py::gil_scoped_release release;
      auto res = impl_->Estimate(i0, i1, s0, s1, order);
      if (!res.ok()) {
        py::gil_scoped_acquire acquire;
        Raise(res.message());
      }
      r = std::move(*res);
    }
    if (!r.alignment_warning.empty()) Warn(r.alignment_warning);
    if (!r.pooled_alignment_warning.empty()) Warn(r.pooled_alignment_warning);
    py::dict out;
    for (const auto& e : r.estimates) {
      py::dict d = SceneFlowDict(e.flow, e.pixels, e.own_motion, max_depth_m_);
      AddEstimateExtras(e.ego_motion, e.static_mask, e.confidence, &d);
      AddPointMotions(e.point_motion, &d);
      for (const auto& m : r.frame.estimates)
        if (m.method == e.method) {
          d["seconds"] = m.seconds;
          AddLidarAgreement(m.lidar_agreement, &d);
        }
      out[dlf::pipeline::MethodName(e.method)] = d;
    }
    for (const std::string& line : dlf::pipeline::EstimateWarnings(r.frame)) Warn(line);
    return out;
  }

 private:
  double max_depth_m_;
  std::unique_ptr<dlf::pipeline::SceneFlowEstimator> impl_;
};

// The per-method dict of estimate() / process() for one pipeline estimate.
py::dict EstimateDict(const dlf::pipeline::MethodEstimate& e, double max_depth_m) {
  py::dict d = SceneFlowDict(e.flow, e.motion, e.own_motion, max_depth_m);
  d["seconds"] = e.seconds;
  AddEstimateExtras(e.ego_motion, e.static_mask, e.confidence, &d);
  AddLidarAgreement(e.lidar_agreement, &d);
  return d;
}

// A frame source (core/frame_source.h) for Python.
class PyFrameSource {
 public:
  PyFrameSource(const fs::path& root, const fs::path& kitti_raw, const fs::path& rig,
                const fs::path& images, const fs::path& scans) {
    dlf::FrameSourceSpec spec;
    spec.root = root.string();
    spec.kitti_raw = kitti_raw.string();
    spec.rig = rig.string();
    spec.images = images.string();
    spec.scans = scans.string();
    auto src = dlf::OpenFrameSource(spec);
    if (!src.ok()) {
      for (const std::string& p : {spec.root, spec.kitti_raw, spec.rig, spec.images, spec.scans})
        if (!p.empty() && src.message().find(p) != std::string::npos) RaiseRead(p, src.message());
      Raise(src.message());
    }
    impl_ = std::move(*src);
  }
  std::vector<std::string> ids() const { return impl_->frame_ids(); }
  std::string describe() const { return impl_->Describe(); }
  const dlf::FrameSource& impl() const { return *impl_; }

  // The frame as the pipeline sees it (undistorted images, LiDAR projected to sparse disparity).
  py::dict Load(const std::string& id) const {
    const dlf::Frame f = Unwrap(impl_->Load(id, /*load_ground_truth=*/true));
    const dlf::pipeline::FrameInput in = Unwrap(dlf::pipeline::MakeFrameInput(f));
    for (const std::string& line : dlf::pipeline::FrameInputWarnings(in)) Warn(line);
    py::dict d;
    d["id"] = id;
    d["image0"] = ImageToNumpy(in.image0);
    d["image1"] = ImageToNumpy(in.image1);
    for (int t = 0; t < 2; ++t) {
      cv::Mat raster = (t == 0 ? in.lidar0 : in.lidar1).ToRaster();
      raster.setTo(std::nanf(""), raster == 0);
      d[t == 0 ? "lidar0" : "lidar1"] = ToNumpy(raster);
    }
    d["fx"] = in.camera.fx;
    d["fy"] = in.camera.fy;
    d["cx"] = in.camera.cx;
    d["cy"] = in.camera.cy;
    d["baseline"] = in.camera.baseline;
    // The scans themselves (N x 4: x, y, z in the LiDAR frame, metres, and reflectance) when
    // the frame has scan files, else None.
    for (int t = 0; t < 2; ++t) {
      const std::string& path = t == 0 ? f.velodyne0_path : f.velodyne1_path;
      const char* key = t == 0 ? "scan0" : "scan1";
      if (path.empty()) {
        d[key] = py::none();
        continue;
      }
      const auto pts = UnwrapRead(dlf::ReadLidarScan(path), path);
      py::array_t<float> a(std::vector<py::ssize_t>{static_cast<py::ssize_t>(pts.size()), 4});
      auto u = a.mutable_unchecked<2>();
      for (size_t i = 0; i < pts.size(); ++i) {
        u(i, 0) = pts[i].x;
        u(i, 1) = pts[i].y;
        u(i, 2) = pts[i].z;
        u(i, 3) = pts[i].reflectance;
      }
      d[key] = a;
    }
    if (f.gt) {
      d["gt_flow"] = FlowToNumpy(f.gt->occ.u, f.gt->occ.v);
      d["gt_d0"] = ToNumpy(f.gt->occ.d0);
      d["gt_d1"] = ToNumpy(f.gt->occ.d1);
    }
    return d;
  }

 private:
  std::unique_ptr<dlf::FrameSource> impl_;
};

// The pipeline with its model loaded once, over frames of a FrameSource.
class PyPipeline {
 public:
  PyPipeline(const std::vector<std::string>& methods, const fs::path& model, int threads,
             double max_depth)
      : max_depth_m_(CheckedMaxDepth(max_depth)) {
    dlf::pipeline::PipelineOptions o;
    std::string list;
    for (const std::string& m : methods) list += (list.empty() ? "" : ",") + m;
    o.methods = Unwrap(dlf::pipeline::ParseMethods(list));
    o.model_path = model.string();
    o.network.num_threads = threads;
    o.refinement.num_threads = threads;
    auto pipe = dlf::pipeline::Pipeline::Create(o);
    if (!pipe.ok() && !o.model_path.empty()) RaiseRead(model, pipe.message());
    impl_ = Unwrap(std::move(pipe));
  }
  py::dict Process(const PyFrameSource& source, const std::string& id) {
    const dlf::Frame f = Unwrap(source.impl().Load(id, /*load_ground_truth=*/false));
    const dlf::pipeline::FrameInput in = Unwrap(dlf::pipeline::MakeFrameInput(f));
    for (const std::string& line : dlf::pipeline::FrameInputWarnings(in)) Warn(line);
    dlf::pipeline::FrameResult r;
    {
      py::gil_scoped_release release;
      auto res = impl_->Process(in);
      if (!res.ok()) {
        py::gil_scoped_acquire acquire;
        Raise(res.message());
      }
      r = std::move(*res);
    }
    // The motion of each point of the frame-t scan, when the frame has one and a calibration.
    std::vector<Eigen::Vector3d> scan0;
    Eigen::Matrix3d lidar_from_camera = Eigen::Matrix3d::Identity();
    if (in.camera_from_lidar && !f.velodyne0_path.empty()) {
      const auto pts = UnwrapRead(dlf::ReadLidarScan(f.velodyne0_path), f.velodyne0_path);
      const Eigen::Matrix3d rot = in.camera_from_lidar->topLeftCorner<3, 3>();
      const Eigen::Vector3d trans = in.camera_from_lidar->topRightCorner<3, 1>();
      lidar_from_camera = rot.transpose();
      for (const auto& p : pts) scan0.push_back(rot * Eigen::Vector3d(p.x, p.y, p.z) + trans);
    }
    py::dict out;
    for (const auto& e : r.estimates) {
      py::dict d = EstimateDict(e, max_depth_m_);
      if (!scan0.empty() && !e.motion.motion.empty())
        AddPointMotions(dlf::pipeline::PointMotionsAt(
                            scan0, in.camera, in.image0.cols, in.image0.rows, e.motion.motion,
                            e.own_motion, lidar_from_camera,
                            dlf::calib::ProjectionOptions{}.min_depth, max_depth_m_),
                        &d);
      out[dlf::pipeline::MethodName(e.method)] = d;
    }
    for (const std::string& line : dlf::pipeline::EstimateWarnings(r)) Warn(line);
    return out;
  }
  std::string model() const { return impl_->model_path(); }

 private:
  double max_depth_m_;
  std::unique_ptr<dlf::pipeline::Pipeline> impl_;
};

py::dict Evaluate(const FloatArray& flow, const FloatArray& d0, const FloatArray& d1,
                  const FloatArray& gt_flow, const FloatArray& gt_d0, const FloatArray& gt_d1,
                  bool interpolate_background) {
  dlf::GroundTruth gt;
  gt.occ = SceneFlowFromArrays(gt_flow, gt_d0, gt_d1, "ground truth");
  const dlf::SceneFlow est = SceneFlowFromArrays(flow, d0, d1, "estimate");
  dlf::EvaluationOptions o;
  o.interpolate_background = interpolate_background;
  dlf::SceneFlowEvaluator ev(o);
  Check(ev.AddFrame("frame", est, gt));
  const dlf::EvaluationReport rep = ev.Report();
  py::dict out;
  for (int i = 0; i < dlf::kNumMetrics; ++i) {
    const auto m = static_cast<dlf::Metric>(i);
    const dlf::ErrorCounts& all = rep.occ[m][dlf::Region::kAll];
    out[dlf::MetricName(m)] = all.OutlierPercent();
    out[(std::string(dlf::MetricName(m)) + "_EPE").c_str()] = all.Epe();
  }
  return out;
}

}  // namespace

namespace {

void BindRig(py::module_& m) {
  py::class_<dlf::pipeline::RigCalibration>(
      m, "Rig", "Camera intrinsics (pixels), virtual baseline (m) and LiDAR mount")
      .def(py::init([](double fx, double fy, double cx, double cy, double baseline,
                       const DoubleArray& camera_from_lidar) {
             dlf::pipeline::RigCalibration rig;
             rig.camera.fx = fx;
             rig.camera.fy = fy;
             rig.camera.cx = cx;
             rig.camera.cy = cy;
             rig.camera.baseline = baseline;
             if (camera_from_lidar.ndim() != 2 ||
                 (camera_from_lidar.shape(0) != 4 && camera_from_lidar.shape(0) != 3) ||
                 camera_from_lidar.shape(1) != 4)
               Raise("camera_from_lidar: expected a 4 x 4 or 3 x 4 array [R | t]");
             const auto t = camera_from_lidar.unchecked<2>();
             for (int r = 0; r < camera_from_lidar.shape(0); ++r)
               for (int c = 0; c < 4; ++c) rig.camera_from_lidar(r, c) = t(r, c);
             Check(rig.Validate());
             return rig;
           }),
           py::arg("fx"), py::arg("fy"), py::arg("cx"), py::arg("cy"), py::arg("baseline"),
           py::arg("camera_from_lidar"))
      .def_static(
          "from_file",
          [](const fs::path& path) {
            const dlf::calib::Rig r = UnwrapRead(dlf::calib::ReadRigFile(path.string()), path);
            if (r.HasDistortion())
              Raise(path.string() +
                    ": the rig has lens distortion; SceneFlowEstimator takes undistorted images "
                    "(use FrameSource(rig=..., images=..., scans=...), which undistorts)");
            return dlf::pipeline::RigCalibration{r.camera, r.camera_from_lidar};
          },
          py::arg("path"), "A rig file (the JSON of README 'Your own rig') without distortion")
      .def_static(
          "from_kitti",
          [](const fs::path& cam_to_cam, const fs::path& velo_to_cam) {
            auto k = dlf::calib::ReadKittiCalibration(cam_to_cam.string(), velo_to_cam.string());
            if (!k.ok()) {
              std::error_code ec;
              RaiseRead(fs::exists(cam_to_cam, ec) ? velo_to_cam : cam_to_cam, k.message());
            }
            return dlf::pipeline::RigCalibration{k->camera, k->camera_from_velodyne};
          },
          py::arg("cam_to_cam"), py::arg("velo_to_cam"),
          "KITTI's calib_cam_to_cam.txt and calib_velo_to_cam.txt -> the rig of the rectified "
          "left colour camera (image_2): P_rect_02's intrinsics, the 02-03 baseline, and "
          "camera_from_lidar = [P_rect_02's offset] R_rect_00 velo_to_cam")
      .def_property_readonly("camera_from_lidar",
                             [](const dlf::pipeline::RigCalibration& r) {
                               py::array_t<double> t(std::vector<py::ssize_t>{4, 4});
                               auto u = t.mutable_unchecked<2>();
                               for (int i = 0; i < 4; ++i)
                                 for (int j = 0; j < 4; ++j) u(i, j) = r.camera_from_lidar(i, j);
                               return t;
                             })
      .def_property_readonly("fx",
                             [](const dlf::pipeline::RigCalibration& r) { return r.camera.fx; })
      .def_property_readonly("fy",
                             [](const dlf::pipeline::RigCalibration& r) { return r.camera.fy; })
      .def_property_readonly("cx",
                             [](const dlf::pipeline::RigCalibration& r) { return r.camera.cx; })
      .def_property_readonly("cy",
                             [](const dlf::pipeline::RigCalibration& r) { return r.camera.cy; })
      .def_property_readonly(
          "baseline", [](const dlf::pipeline::RigCalibration& r) { return r.camera.baseline; });
}

void BindEstimator(py::module_& m) {
  py::class_<Estimator>(
      m, "SceneFlowEstimator",
      "Loads the model once; estimate() runs every selected method on one frame pair")
      .def(py::init<const dlf::pipeline::RigCalibration&, const std::vector<std::string>&,
                    const fs::path&, int, double, int>(),
           py::arg("rig"), py::arg("methods") = std::vector<std::string>{"all"},
           py::arg("model") = "", py::arg("threads") = 2,
           py::arg("max_depth") = dlf::pipeline::OutputOptions{}.max_depth_m,
           py::arg("pooled_alignment_frames") =
               dlf::pipeline::SceneFlowEstimator::Config{}.pooled_alignment_frames,
           "pooled_alignment_frames: the first this many frames' scans are also pooled into one "
           "calibration check, warned about once (UserWarning) when it looks wrong; 0: off")
      .def(
          "estimate", &Estimator::Estimate, py::arg("image0"), py::arg("image1"), py::arg("scan0"),
          py::arg("scan1"), py::arg("channel_order") = py::none(),
          "Returns {method: {flow HxWx2, d0 HxW, d1 HxW, points HxWx3, motion HxWx3 (camera "
          "frame of t, m, with the camera's motion; NaN beyond max_depth), own_motion HxWx3 (the "
          "camera's motion removed: about 0 for static points; None without ego_motion), "
          "point_motion and point_own_motion Nx3 (per point of scan0, camera frame of t, m; NaN "
          "where not valid), point_valid N, point_pixel Nx2 (x, y; -1 outside), seconds, ego_motion (4x4 camera_t1_from_camera_t of the refined methods, else None), "
          "static_mask (HxW uint8, 255 = static, with the scene model, else None), confidence (HxW "
          "float32 d0 confidence of the conventional method, else None), lidar_points, "
          "lidar_disagreeing_percent (share of scan0's points in the image that d0 misses by > 3 "
          "px and > 5 %: does the estimate honour its LiDAR; a warning above 5 %)}}");
}

void BindSequences(py::module_& m) {
  py::class_<PyFrameSource>(
      m, "FrameSource",
      "Frame pairs of a dataset root, a KITTI raw drive or a rig folder (give exactly one)")
      .def(py::init<const fs::path&, const fs::path&, const fs::path&, const fs::path&,
                    const fs::path&>(),
           py::arg("root") = "", py::arg("kitti_raw") = "",
           py::arg("rig") = "", py::arg("images") = "",
           py::arg("scans") = "")
      .def_property_readonly("ids", &PyFrameSource::ids, "ids of the frame pairs, sorted")
      .def("describe", &PyFrameSource::describe)
      .def("load", &PyFrameSource::Load, py::arg("id"),
           "The frame as the pipeline sees it: {id, image0, image1 (HxWx3 uint8 RGB, undistorted), "
           "lidar0, "
           "lidar1 (HxW float32 sparse disparity, NaN = no point), fx, fy, cx, cy, baseline, and "
           "gt_flow, "
           "gt_d0, gt_d1 when the source has ground truth, scan0 / scan1 (N x 4 float32: x, y, z in "
           "the LiDAR frame, m, and reflectance) when it has scan files, else None}");
  py::class_<PyPipeline>(m, "Pipeline", "The pipeline with its model loaded once (sequence mode)")
      .def(py::init<const std::vector<std::string>&, const fs::path&, int, double>(),
           py::arg("methods") = std::vector<std::string>{"all"}, py::arg("model") = "",
           py::arg("threads") = 2,
           py::arg("max_depth") = dlf::pipeline::OutputOptions{}.max_depth_m)
      .def_property_readonly("model", &PyPipeline::model,
                             "the weights file in use (empty without a network method)")
      .def("process", &PyPipeline::Process, py::arg("source"), py::arg("id"),
           "Runs frame `id` of `source`: {method: {flow HxWx2, d0, d1 HxW, points, motion HxWx3, "
           "seconds, lidar_points, lidar_disagreeing_percent}}");
}

void BindFilesAndMetrics(py::module_& m) {
  m.def(
      "read_kitti_disparity",
      [](const fs::path& p) {
        return ToNumpy(UnwrapRead(dlf::ReadKittiDisparity(p.string()), p));
      },
      py::arg("path"), "KITTI 16-bit disparity PNG -> H x W float32 pixels, NaN = invalid");
  m.def(
      "read_kitti_flow",
      [](const fs::path& p) {
        const auto f = UnwrapRead(dlf::ReadKittiFlow(p.string()), p);
        return FlowToNumpy(f.u, f.v);
      },
      py::arg("path"), "KITTI flow PNG -> H x W x 2 float32 (u, v) pixels, NaN = invalid");
  m.def(
      "write_kitti_disparity",
      [](const fs::path& p, const FloatArray& d) {
        CheckWrite(dlf::WriteKittiDisparity(p.string(), PlaneFromNumpy(d, "disparity")));
      },
      py::arg("path"), py::arg("disparity"));
  m.def(
      "write_kitti_flow",
      [](const fs::path& p, const FloatArray& f) {
        cv::Mat u, v;
        FlowFromNumpy(f, "flow", &u, &v);
        CheckWrite(dlf::WriteKittiFlow(p.string(), u, v));
      },
      py::arg("path"), py::arg("flow"));
  m.def("evaluate", &Evaluate, py::arg("flow"), py::arg("d0"), py::arg("d1"), py::arg("gt_flow"),
        py::arg("gt_d0"), py::arg("gt_d1"), py::arg("interpolate_background") = true,
        "KITTI 2015 metrics of one frame: D1, D2, Fl, SF outlier % (3 px and 5 %) and their EPEs "
        "(px)");
}

}  // namespace

PYBIND11_MODULE(deeplidarflow, m) {
  m.doc() = "DeepLiDARFlow-native: dense scene flow from a monocular camera and sparse LiDAR";
  m.attr("__version__") = DLF_VERSION;
  BindRig(m);
  BindEstimator(m);
  BindSequences(m);
  BindFilesAndMetrics(m);
}
