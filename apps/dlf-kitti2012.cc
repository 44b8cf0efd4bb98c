// dlf-kitti2012: real frames with full scene-flow ground truth from the KITTI 2012 stereo/flow
// benchmark (static scenes, the camera moves), as a dataset root in the KITTI 2015 layout that
// every frame tool reads, with LiDAR sampled from the ground truth as in the paper.
//
//   dlf-kitti2012 --src DIR --out DIR [--points 5000 | --lidar scan] [--seed 1] [--frames ID,ID]
//
// --src: a KITTI 2012 training folder (or a part of one, e.g. ../shared/data/kitti-2012-flow):
//   image_0/<id>_10.png, _11.png (left grey images at t and t+1), disp_occ/, disp_noc/,
//   flow_occ/, flow_noc/ (<id>_10.png, KITTI PNG encodings), calib/<id>.txt (P0, P1).
// Writes under --out, per frame:
//   image_2/<id>_10.png, _11.png      the grey images as they are (8-bit, one channel)
//   disp_occ_0/, disp_noc_0/, flow_occ/, flow_noc/   the given ground truth, unchanged
//   disp_occ_1/, disp_noc_1/          d1 of the static scene (dlf/pipeline/static_scene.h)
//   obj_map/                          all 0 (every pixel is static background)
//   lidar_0/  `--points` pixels of disp_occ_0 chosen uniformly (synth::SampleUniform, seed
//             S = seed * 1000003 + 2 * frame number); lidar_1/ the same count of frame t+1's
//             own-grid disparity (seed S + 1); with --lidar scan instead an HDL-64E-like scan
//             of each (synth::SampleScanLines with its defaults, about 20 k points)
//   calib_cam_to_cam/<id>.txt, calib_velo_to_cam/<id>.txt   the camera of P0 / P1 (fx, fy, cx,
//             cy, B = -P1(0,3) / fx), an identity LiDAR mount
//   static_scene/<id>.json           the fitted camera motion and its residuals against the
//             ground-truth flow (median, p90, rms, share rejected), pixel counts, seeds
// and prints one line per frame with the fit's residuals.
#include <dlf/calib/kitti_calib.h>
#include <dlf/core/file_util.h>
#include <dlf/core/kitti_png.h>
#include <dlf/pipeline/static_scene.h>
#include <dlf/synth/lidar_sampling.h>

#include <gflags/gflags.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "common/app_util.h"

DEFINE_string(src, "",
              "KITTI 2012 stereo/flow folder (image_0/, disp_occ/, flow_occ/, calib/ ...)");
DEFINE_string(out, "", "Output dataset root in the KITTI 2015 layout (created if missing)");
DEFINE_int32(points, 5000, "LiDAR points sampled per frame and time, 1 ... 1000000");
DEFINE_string(lidar, "uniform",
              "uniform: --points pixels of the ground truth; scan: an HDL-64E-like scan of it "
              "(synth::SampleScanLines defaults: 64 rings +2 ... -24.8 degrees, 0.08 degrees "
              "azimuth; about 20 k points; --points and --seed unused)");
DEFINE_uint64(seed, 1, "Base seed of the LiDAR sampling");
DEFINE_string(frames, "", "Comma-separated frame ids (default: every id with image_0/<id>_10.png)");

namespace {

constexpr const char* kTool = "dlf-kitti2012";
namespace fs = std::filesystem;
using dlf::apps::Fail;

std::vector<std::string> ListFrames(const std::string& src) {
  std::vector<std::string> ids;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(src + "/image_0", ec)) {
    const std::string name = e.path().filename().string();
    if (name.size() > 7 && name.substr(name.size() - 7) == "_10.png")
      ids.push_back(name.substr(0, name.size() - 7));
  }
  std::sort(ids.begin(), ids.end());
  return ids;
}

dlf::Result<dlf::pipeline::FrameGroundTruth> ReadGroundTruth(const std::string& src,
                                                             const std::string& kind,
                                                             const std::string& id) {
  dlf::pipeline::FrameGroundTruth g;
  DLF_ASSIGN_OR_RETURN(g.disparity,
                       dlf::ReadKittiDisparity(src + "/disp_" + kind + "/" + id + "_10.png"));
  DLF_ASSIGN_OR_RETURN(g.flow, dlf::ReadKittiFlow(src + "/flow_" + kind + "/" + id + "_10.png"));
  if (g.flow.u.size() != g.disparity.size())
    return dlf::Status::Error(src + "/flow_" + kind + "/" + id +
                              "_10.png: size differs from disp_" + kind + "/" + id + "_10.png");
  return g;
}

// A frame number for the seed: the id's digits (KITTI ids are numbers), else its position.
uint64_t FrameNumber(const std::string& id, size_t position) {
  if (!id.empty() && std::all_of(id.begin(), id.end(), ::isdigit) && id.size() < 18)
    return std::stoull(id);
  return position;
}

dlf::Status CopyGrey(const std::string& from, const std::string& to) {
  const cv::Mat grey = cv::imread(from, cv::IMREAD_GRAYSCALE);
  if (grey.empty()) return dlf::Status::Error(from + ": cannot read the image");
  return dlf::WriteRgbImage(to, grey);
}

dlf::Result<nlohmann::json> ConvertFrame(const std::string& id, uint64_t number) {
  const std::string& src = FLAGS_src;
  const std::string& out = FLAGS_out;
  DLF_ASSIGN_OR_RETURN(const dlf::CameraIntrinsics camera,
                       dlf::calib::ReadKittiStereoCamera(src + "/calib/" + id + ".txt"));
  DLF_ASSIGN_OR_RETURN(const auto occ, ReadGroundTruth(src, "occ", id));
  DLF_ASSIGN_OR_RETURN(const auto noc, ReadGroundTruth(src, "noc", id));
  if (noc.disparity.size() != occ.disparity.size())
    return dlf::Status::Error(src + "/disp_noc/" + id + "_10.png: size differs from disp_occ");
  auto scene = dlf::pipeline::CompleteStaticScene(occ, noc, camera);
  if (!scene.ok()) return scene.status().WithContext(src + ", frame " + id);

  const uint64_t seed0 = FLAGS_seed * 1000003ULL + 2 * number;
  const bool scan = FLAGS_lidar == "scan";
  DLF_ASSIGN_OR_RETURN(const auto lidar0,
                       scan ? dlf::synth::SampleScanLines(occ.disparity, camera)
                            : dlf::synth::SampleUniform(occ.disparity, FLAGS_points, seed0));
  DLF_ASSIGN_OR_RETURN(const auto lidar1,
                       scan
                           ? dlf::synth::SampleScanLines(scene->disparity1, camera)
                           : dlf::synth::SampleUniform(scene->disparity1, FLAGS_points, seed0 + 1));

  for (const char* d :
       {"image_2", "disp_occ_0", "disp_occ_1", "disp_noc_0", "disp_noc_1", "flow_occ", "flow_noc",
        "obj_map", "lidar_0", "lidar_1", "calib_cam_to_cam", "calib_velo_to_cam", "static_scene"})
    fs::create_directories(out + "/" + d);
  const std::string name = id + "_10.png";
  DLF_RETURN_IF_ERROR(CopyGrey(src + "/image_0/" + name, out + "/image_2/" + name));
  DLF_RETURN_IF_ERROR(
      CopyGrey(src + "/image_0/" + id + "_11.png", out + "/image_2/" + id + "_11.png"));
  const dlf::SceneFlow& o = scene->gt.occ;
  const dlf::SceneFlow& n = *scene->gt.noc;
  DLF_RETURN_IF_ERROR(dlf::WriteKittiDisparity(out + "/disp_occ_0/" + name, o.d0));
  DLF_RETURN_IF_ERROR(dlf::WriteKittiDisparity(out + "/disp_occ_1/" + name, o.d1));
  DLF_RETURN_IF_ERROR(dlf::WriteKittiDisparity(out + "/disp_noc_0/" + name, n.d0));
  DLF_RETURN_IF_ERROR(dlf::WriteKittiDisparity(out + "/disp_noc_1/" + name, n.d1));
  DLF_RETURN_IF_ERROR(dlf::WriteKittiFlow(out + "/flow_occ/" + name, o.u, o.v));
  DLF_RETURN_IF_ERROR(dlf::WriteKittiFlow(out + "/flow_noc/" + name, n.u, n.v));
  DLF_RETURN_IF_ERROR(dlf::WriteRgbImage(out + "/obj_map/" + name, scene->gt.obj_map));
  DLF_RETURN_IF_ERROR(dlf::WriteKittiDisparity(out + "/lidar_0/" + name, lidar0.ToRaster()));
  DLF_RETURN_IF_ERROR(dlf::WriteKittiDisparity(out + "/lidar_1/" + name, lidar1.ToRaster()));
  DLF_RETURN_IF_ERROR(dlf::calib::WriteKittiCalibration(
      out + "/calib_cam_to_cam/" + id + ".txt", out + "/calib_velo_to_cam/" + id + ".txt", camera,
      Eigen::Matrix4d::Identity(), occ.disparity.cols, occ.disparity.rows));

  const auto& m = scene->motion;
  nlohmann::json j;
  j["id"] = id;
  j["camera"] = {{"fx", camera.fx},
                 {"fy", camera.fy},
                 {"cx", camera.cx},
                 {"cy", camera.cy},
                 {"baseline_m", camera.baseline}};
  j["camera_t1_from_camera_t"] = {
      {"rotation",
       {{m.rotation(0, 0), m.rotation(0, 1), m.rotation(0, 2)},
        {m.rotation(1, 0), m.rotation(1, 1), m.rotation(1, 2)},
        {m.rotation(2, 0), m.rotation(2, 1), m.rotation(2, 2)}}},
      {"translation_m", {m.translation(0), m.translation(1), m.translation(2)}}};
  j["fit"] = {{"points", scene->fit_points}, {"inliers", m.inliers}};
  j["residual_px"] = {{"median", scene->residual_median_px},
                      {"p90", scene->residual_p90_px},
                      {"rms", scene->residual_rms_px},
                      {"rejected_share", scene->rejected_share}};
  j["d1_pixels"] = {{"occ", scene->d1_occ_pixels}, {"noc", scene->d1_noc_pixels}};
  j["lidar"] = {{"points_t", lidar0.points.size()},
                {"points_t1", lidar1.points.size()},
                {"seed_t", seed0},
                {"seed_t1", seed0 + 1},
                {"pattern", FLAGS_lidar}};
  DLF_RETURN_IF_ERROR(
      dlf::WriteFileAtomically(out + "/static_scene/" + id + ".json", j.dump(2) + "\n"));
  std::printf(
      "%s: frame %s: motion fit over %d points (%d inliers), residual median %.3f px, "
      "p90 %.3f, rms %.3f, %.2f %% rejected; t = (%.3f, %.3f, %.3f) m; LiDAR %zu / %zu\n",
      kTool, id.c_str(), scene->fit_points, m.inliers, scene->residual_median_px,
      scene->residual_p90_px, scene->residual_rms_px, 100 * scene->rejected_share, m.translation(0),
      m.translation(1), m.translation(2), lidar0.points.size(), lidar1.points.size());
  return j;
}

int Run() {
  if (FLAGS_src.empty()) Fail(kTool, "--src DIR is required (a KITTI 2012 stereo/flow folder)");
  if (FLAGS_out.empty()) Fail(kTool, "--out DIR is required");
  if (FLAGS_lidar != "uniform" && FLAGS_lidar != "scan")
    Fail(kTool, "--lidar must be uniform or scan, got '" + FLAGS_lidar + "'");
  if (FLAGS_points < 1 || FLAGS_points > 1000000)
    Fail(kTool, "--points must be in [1, 1000000], got " + std::to_string(FLAGS_points));
  std::error_code ec;
  if (!fs::is_directory(FLAGS_src + "/image_0", ec))
    Fail(kTool, FLAGS_src + ": no image_0/ folder (expected a KITTI 2012 stereo/flow folder)");
  const std::vector<std::string> all = ListFrames(FLAGS_src);
  std::vector<std::string> ids = dlf::apps::SplitCommaList(FLAGS_frames);
  if (ids.empty()) ids = all;
  if (ids.empty()) Fail(kTool, FLAGS_src + "/image_0: no <id>_10.png found");
  for (const std::string& id : ids)
    if (!std::binary_search(all.begin(), all.end(), id))
      Fail(kTool, "frame '" + id + "' not found in " + FLAGS_src + "/image_0");
  for (const std::string& id : ids) {
    const size_t pos =
        static_cast<size_t>(std::lower_bound(all.begin(), all.end(), id) - all.begin());
    auto r = ConvertFrame(id, FrameNumber(id, pos));
    if (!r.ok()) Fail(kTool, r.message());
  }
  std::printf("%s: wrote %zu frames to %s\n", kTool, ids.size(), FLAGS_out.c_str());
  return 0;
}

}  // namespace

int ToolMain(int argc, char** argv) {
  dlf::apps::ParseFlags(kTool,
                        "dlf-kitti2012 --src KITTI2012_DIR --out DIR [--points 5000 | --lidar "
                        "scan] [--seed 1] [--frames ID,ID]",
                        &argc, &argv);
  if (argc > 1) Fail(kTool, std::string("unexpected argument '") + argv[1] + "'");
  return Run();
}

int main(int argc, char** argv) { return dlf::apps::GuardedMain(kTool, argc, argv, ToolMain); }
