// dlf-rig: writes the rig file (README "Your own rig") of a KITTI calibration, so that a user
// does not assemble camera_from_lidar by hand (velo_to_cam alone, without R_rect_00 and camera
// 2's offset in P_rect_02, runs without an error and triples D1).
//
//   dlf-rig --calib_cam_to_cam calib_cam_to_cam.txt --calib_velo_to_cam calib_velo_to_cam.txt
//       [--camera 2] [--width W --height H | --image image_2/000000_10.png] --out rig.json
//   dlf-rig --calib calib/000000.txt ...     (odometry / object single-file calibration)
//
// The image size comes from --width/--height, else from --image, else from S_rect_02.
#include <dlf/calib/kitti_calib.h>
#include <dlf/calib/rig.h>

#include <gflags/gflags.h>
#include <opencv2/imgcodecs.hpp>

#include <cstdio>
#include <string>

#include "common/app_util.h"

DEFINE_string(calib_cam_to_cam, "", "KITTI calib_cam_to_cam.txt (with --calib_velo_to_cam)");
DEFINE_string(calib_velo_to_cam, "", "KITTI calib_velo_to_cam.txt (with --calib_cam_to_cam)");
DEFINE_string(calib, "", "Single-file odometry/object calibration (instead of the two files)");
DEFINE_int32(camera, 2, "Rectified colour camera: 2 (left, image_2) or 3 (right, image_3)");
DEFINE_int32(width, 0, "Image width in pixels (0: from --image or S_rect_02)");
DEFINE_int32(height, 0, "Image height in pixels (0: from --image or S_rect_02)");
DEFINE_string(image, "", "An image of the camera (gives the size when --width/--height are 0)");
DEFINE_string(out, "", "Output rig file (JSON)");
DEFINE_bool(quiet, false, "No summary line");

namespace {
constexpr const char* kTool = "dlf-rig";
}

static int ToolMain(int argc, char** argv) {
  dlf::apps::ParseFlags(kTool,
                        "dlf-rig (--calib_cam_to_cam FILE --calib_velo_to_cam FILE | --calib FILE) "
                        "[--camera 2|3] [--width W --height H | --image FILE] --out rig.json",
                        &argc, &argv);
  using dlf::apps::Fail;
  if (argc > 1) Fail(kTool, std::string("unexpected argument '") + argv[1] + "'");
  const bool two_files = !FLAGS_calib_cam_to_cam.empty() || !FLAGS_calib_velo_to_cam.empty();
  if (two_files == !FLAGS_calib.empty())
    Fail(kTool, "give either --calib_cam_to_cam and --calib_velo_to_cam, or --calib");
  if (two_files && (FLAGS_calib_cam_to_cam.empty() || FLAGS_calib_velo_to_cam.empty()))
    Fail(kTool, "--calib_cam_to_cam and --calib_velo_to_cam go together");
  if (FLAGS_out.empty()) Fail(kTool, "--out FILE.json is required");
  if ((FLAGS_width > 0) != (FLAGS_height > 0) || FLAGS_width < 0 || FLAGS_height < 0)
    Fail(kTool, "--width and --height go together and must be > 0");

  auto kitti =
      two_files ? dlf::calib::ReadKittiCalibration(FLAGS_calib_cam_to_cam, FLAGS_calib_velo_to_cam)
                : dlf::calib::ReadKittiCalibrationSingleFile(FLAGS_calib);
  if (!kitti.ok()) Fail(kTool, kitti.message());
  const std::string source = two_files ? FLAGS_calib_cam_to_cam : FLAGS_calib;

  int width = FLAGS_width, height = FLAGS_height;
  if (width == 0 && !FLAGS_image.empty()) {
    const cv::Mat im = cv::imread(FLAGS_image, cv::IMREAD_UNCHANGED);
    if (im.empty()) Fail(kTool, FLAGS_image + ": cannot read the image");
    width = im.cols;
    height = im.rows;
  }
  if (width > 0 && kitti->image_width > 0 &&
      (width != kitti->image_width || height != kitti->image_height))
    std::fprintf(stderr,
                 "%s: warning: image size %dx%d differs from S_rect_02 %dx%d of %s (the "
                 "calibration may be for other images)\n",
                 kTool, width, height, kitti->image_width, kitti->image_height, source.c_str());

  auto rig = dlf::calib::RigFromKitti(*kitti, FLAGS_camera, width, height);
  if (!rig.ok()) Fail(kTool, source + ": " + rig.message());
  if (auto s = dlf::calib::WriteRigFile(FLAGS_out, *rig); !s.ok()) Fail(kTool, s.message());
  if (!FLAGS_quiet) {
    const Eigen::Vector3d t = rig->camera_from_lidar.topRightCorner<3, 1>();
    std::printf(
        "%s: wrote %s: camera %d, %dx%d, fx %.4f fy %.4f cx %.4f cy %.4f px, baseline %.4f m, "
        "LiDAR origin in the camera frame (%.4f, %.4f, %.4f) m\n",
        kTool, FLAGS_out.c_str(), FLAGS_camera, rig->width, rig->height, rig->camera.fx,
        rig->camera.fy, rig->camera.cx, rig->camera.cy, rig->camera.baseline, t.x(), t.y(), t.z());
  }
  return 0;
}

int main(int argc, char** argv) { return dlf::apps::GuardedMain(kTool, argc, argv, ToolMain); }
