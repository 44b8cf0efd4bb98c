#include <dlf/synth/dataset_writer.h>

#include <dlf/calib/kitti_calib.h>
#include <dlf/core/file_util.h>
#include <dlf/core/kitti_png.h>
#include <dlf/core/velodyne.h>

#include <Eigen/LU>
#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <vector>

namespace dlf::synth {

namespace {

constexpr int64_t kSplitSize = 1000000;

// Sparse raster with NaN where there is no point (the KITTI writer stores NaN as invalid).
cv::Mat SparseRaster(const SparseDepth& s) {
  cv::Mat m(s.height, s.width, CV_32FC1, cv::Scalar(kInvalid));
  for (const auto& p : s.points) {
    const int c = static_cast<int>(std::lround(p.x)), r = static_cast<int>(std::lround(p.y));
    if (r >= 0 && r < s.height && c >= 0 && c < s.width) m.at<float>(r, c) = p.d;
  }
  return m;
}

std::vector<VelodynePoint> ToVelodyne(const SparseDepth& s,
                                      const Eigen::Matrix4d& camera_from_velodyne,
                                      const cv::Mat& rgb) {
  const Eigen::Matrix4d velo_from_camera = camera_from_velodyne.inverse();
  std::vector<VelodynePoint> out;
  out.reserve(s.points.size());
  for (const auto& p : s.points) {
    if (!std::isfinite(p.X) || !std::isfinite(p.Y) || !std::isfinite(p.Z)) continue;
    const Eigen::Vector4d q = velo_from_camera * Eigen::Vector4d(p.X, p.Y, p.Z, 1.0);
    const int c = static_cast<int>(std::lround(p.x)), r = static_cast<int>(std::lround(p.y));
    float refl = 0;
    if (r >= 0 && r < rgb.rows && c >= 0 && c < rgb.cols) {
      const cv::Vec3b v = rgb.at<cv::Vec3b>(r, c);
      refl = (v[0] + v[1] + v[2]) / (3.0f * 255.0f);
    }
    out.push_back(
        {static_cast<float>(q.x()), static_cast<float>(q.y()), static_cast<float>(q.z()), refl});
  }
  return out;
}

nlohmann::json MatrixJson(const Eigen::Matrix4d& m) {
  nlohmann::json rows = nlohmann::json::array();
  for (int i = 0; i < 4; ++i) rows.push_back({m(i, 0), m(i, 1), m(i, 2), m(i, 3)});
  return rows;
}

}  // namespace

Result<Split> ParseSplit(const std::string& name) {
  if (name == "train") return Split::kTrain;
  if (name == "validation" || name == "val") return Split::kValidation;
  if (name == "test") return Split::kTest;
  return Status::Error("unknown split '" + name + "' (expected train, validation or test)");
}

const char* SplitName(Split split) {
  switch (split) {
    case Split::kTrain:
      return "train";
    case Split::kValidation:
      return "validation";
    case Split::kTest:
      return "test";
  }
  return "?";
}

uint64_t SplitSeed(Split split, int64_t index) {
  DLF_CHECK(index >= 0 && index < kSplitSize);
  const uint64_t base =
      split == Split::kTrain ? 1000000u : (split == Split::kValidation ? 2000000u : 3000000u);
  return base + static_cast<uint64_t>(index);
}

Status WriteSyntheticFrame(const std::string& root, const std::string& id,
                           const SyntheticFrame& f) {
  DLF_RETURN_IF_ERROR(ValidateNameComponent(id, "WriteSyntheticFrame: frame id"));
  for (const char* d : {"image_2", "disp_occ_0", "disp_occ_1", "flow_occ", "disp_noc_0",
                        "disp_noc_1", "flow_noc", "obj_map", "lidar_0", "lidar_1", "velodyne",
                        "calib_cam_to_cam", "calib_velo_to_cam", "disp_dense_1", "synth_meta"})
    DLF_RETURN_IF_ERROR(MakeDirectories(root + "/" + d));
  auto path = [&](const char* folder, const char* suffix) {
    return root + "/" + folder + "/" + id + suffix;
  };
  DLF_RETURN_IF_ERROR(WriteRgbImage(path("image_2", "_10.png"), f.image0));
  DLF_RETURN_IF_ERROR(WriteRgbImage(path("image_2", "_11.png"), f.image1));
  DLF_RETURN_IF_ERROR(WriteKittiDisparity(path("disp_occ_0", "_10.png"), f.gt.d0));
  DLF_RETURN_IF_ERROR(WriteKittiDisparity(path("disp_occ_1", "_10.png"), f.gt.d1));
  DLF_RETURN_IF_ERROR(WriteKittiFlow(path("flow_occ", "_10.png"), f.gt.u, f.gt.v));
  const SceneFlow noc = f.Noc();
  DLF_RETURN_IF_ERROR(WriteKittiDisparity(path("disp_noc_0", "_10.png"), noc.d0));
  DLF_RETURN_IF_ERROR(WriteKittiDisparity(path("disp_noc_1", "_10.png"), noc.d1));
  DLF_RETURN_IF_ERROR(WriteKittiFlow(path("flow_noc", "_10.png"), noc.u, noc.v));
  DLF_RETURN_IF_ERROR(WriteRgbImage(path("obj_map", "_10.png"), f.obj_map));
  DLF_RETURN_IF_ERROR(WriteKittiDisparity(path("lidar_0", "_10.png"), SparseRaster(f.lidar0)));
  DLF_RETURN_IF_ERROR(WriteKittiDisparity(path("lidar_1", "_10.png"), SparseRaster(f.lidar1)));
  DLF_RETURN_IF_ERROR(WriteKittiDisparity(path("disp_dense_1", "_10.png"), f.disparity1));
  DLF_RETURN_IF_ERROR(WriteVelodyneBin(path("velodyne", "_10.bin"),
                                       ToVelodyne(f.lidar0, f.camera_from_velodyne, f.image0)));
  DLF_RETURN_IF_ERROR(WriteVelodyneBin(path("velodyne", "_11.bin"),
                                       ToVelodyne(f.lidar1, f.camera_from_velodyne, f.image1)));
  DLF_RETURN_IF_ERROR(calib::WriteKittiCalibration(path("calib_cam_to_cam", ".txt"),
                                                   path("calib_velo_to_cam", ".txt"), f.camera,
                                                   f.camera_from_velodyne, f.image0.cols,
                                                   f.image0.rows));
  nlohmann::json meta;
  meta["seed"] = f.seed;
  meta["width"] = f.image0.cols;
  meta["height"] = f.image0.rows;
  meta["camera"] = {{"fx", f.camera.fx},
                    {"fy", f.camera.fy},
                    {"cx", f.camera.cx},
                    {"cy", f.camera.cy},
                    {"baseline", f.camera.baseline}};
  meta["camera_t1_from_camera_t"] = MatrixJson(f.camera_t1_from_camera_t);
  meta["camera_from_velodyne"] = MatrixJson(f.camera_from_velodyne);
  nlohmann::json objects = nlohmann::json::array();
  for (const ObjectInfo& o : f.objects)
    objects.push_back(
        {{"id", o.id},
         {"shape", ShapeKindName(o.kind)},
         {"half_extents", {o.half_extents.x(), o.half_extents.y(), o.half_extents.z()}},
         {"texture", o.texture},
         {"category", o.category},
         {"camera_t_from_object", MatrixJson(o.camera_t_from_object)},
         {"camera_t1_from_object", MatrixJson(o.camera_t1_from_object)}});
  meta["objects"] = objects;
  meta["lidar_points"] = {f.lidar0.points.size(), f.lidar1.points.size()};
  DLF_RETURN_IF_ERROR(
      WriteFileAtomically(root + "/synth_meta/" + id + ".json", meta.dump(1) + "\n"));
  return Status::Ok();
}

Result<DatasetWriteSummary> WriteSyntheticDataset(
    const std::string& root, Split split, int64_t first_index, int64_t count,
    const GeneratorOptions& options, const std::function<void(int64_t, int64_t)>& progress) {
  DLF_RETURN_IF_ERROR(options.Validate());
  if (root.empty()) return Status::Error("WriteSyntheticDataset: the output folder is empty");
  if (first_index < 0 || count < 0 || first_index + count > kSplitSize)
    return Status::Error("WriteSyntheticDataset: frames " + std::to_string(first_index) + " .. " +
                         std::to_string(first_index + count - 1) +
                         " are outside a split's range [0, 999999]");
  std::error_code ec;
  if (std::filesystem::exists(root, ec) && !std::filesystem::is_directory(root, ec))
    return Status::Error(root + ": exists and is not a folder");
  DLF_RETURN_IF_ERROR(MakeDirectories(root));
  RemoveStaleTemporaries(root);  // left by a killed earlier run into the same root
  DatasetWriteSummary summary;
  using Clock = std::chrono::steady_clock;
  for (int64_t i = 0; i < count; ++i) {
    const int64_t index = first_index + i;
    const auto t0 = Clock::now();
    DLF_ASSIGN_OR_RETURN(const SyntheticFrame frame, GenerateFrame(SplitSeed(split, index), options));
    const auto t1 = Clock::now();
    char id[16];
    std::snprintf(id, sizeof(id), "%06lld", static_cast<long long>(index));
    DLF_RETURN_IF_ERROR(WriteSyntheticFrame(root, id, frame));
    const auto t2 = Clock::now();
    summary.generate_seconds += std::chrono::duration<double>(t1 - t0).count();
    summary.write_seconds += std::chrono::duration<double>(t2 - t1).count();
    ++summary.frames_written;
    if (progress) progress(i + 1, count);
  }
  return summary;
}

}  // namespace dlf::synth
