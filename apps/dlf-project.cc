// dlf-project: projects a velodyne scan into the left colour camera (image_2) of a KITTI
// calibration and writes the sparse disparity (KITTI 16-bit PNG, 0 = no point) and an overlay
// picture of the points, coloured by disparity (KITTI colour map), over the image.
//
//   dlf-project --velodyne velodyne/000000_10.bin --calib_cam_to_cam calib_cam_to_cam/000000.txt
//       --calib_velo_to_cam calib_velo_to_cam/000000.txt --image image_2/000000_10.png
//       --out_disparity lidar_0/000000_10.png --out_overlay overlay.png
//   dlf-project --velodyne 000000.bin --calib calib/000000.txt --image image_2/000000.png ...
//       (odometry / object single-file calibration: P2, P3, R0_rect, Tr_velo_to_cam or Tr)
//
// Without --image, --width and --height give the image size (no overlay then).
#include <dlf/calib/kitti_calib.h>
#include <dlf/calib/projection.h>
#include <dlf/core/kitti_png.h>
#include <dlf/core/velodyne.h>
#include <dlf/core/visualization.h>

#include <gflags/gflags.h>

#include <cmath>
#include <cstdio>
#include <string>

#include "common/app_util.h"

DEFINE_string(velodyne, "", "Velodyne scan (.bin: float32 x, y, z, reflectance records)");
DEFINE_string(calib_cam_to_cam, "", "KITTI calib_cam_to_cam.txt (with --calib_velo_to_cam)");
DEFINE_string(calib_velo_to_cam, "", "KITTI calib_velo_to_cam.txt (with --calib_cam_to_cam)");
DEFINE_string(calib, "", "Single-file odometry/object calibration (instead of the two files)");
DEFINE_string(image, "", "Image of the frame (gives the size; background of the overlay)");
DEFINE_int32(width, 0, "Image width in pixels when --image is not given");
DEFINE_int32(height, 0, "Image height in pixels when --image is not given");
DEFINE_string(out_disparity, "", "Output sparse disparity, KITTI 16-bit PNG");
DEFINE_string(out_overlay, "", "Output overlay picture (PNG; needs --image)");
DEFINE_double(min_depth, 0.1, "Points with camera depth Z <= this (metres) are dropped");
DEFINE_double(max_depth, 0.0, "Points with Z > this (metres) are dropped; 0 = no limit");
DEFINE_int32(radius, 1, "Radius in pixels of the overlay discs");
DEFINE_bool(quiet, false, "No summary line");

DEFINE_bool(allow_empty, false, "write the outputs even when no point projects into the image");

namespace {
constexpr const char* kTool = "dlf-project";
}

static int ToolMain(int argc, char** argv) {
  dlf::apps::ParseFlags("dlf-project",
                        "dlf-project --velodyne FILE (--calib_cam_to_cam FILE --calib_velo_to_cam "
                        "FILE | --calib FILE)\n"
                        "    (--image FILE | --width W --height H) [--out_disparity FILE.png] "
                        "[--out_overlay FILE.png]",
                        &argc, &argv);
  using dlf::apps::Fail;
  if (argc > 1) Fail(kTool, std::string("unexpected argument '") + argv[1] + "'");
  if (FLAGS_velodyne.empty()) Fail(kTool, "--velodyne FILE is required");
  const bool two_files = !FLAGS_calib_cam_to_cam.empty() || !FLAGS_calib_velo_to_cam.empty();
  if (two_files == !FLAGS_calib.empty())
    Fail(kTool, "give either --calib_cam_to_cam and --calib_velo_to_cam, or --calib");
  if (two_files && (FLAGS_calib_cam_to_cam.empty() || FLAGS_calib_velo_to_cam.empty()))
    Fail(kTool, "--calib_cam_to_cam and --calib_velo_to_cam go together");
  if (FLAGS_out_disparity.empty() && FLAGS_out_overlay.empty())
    Fail(kTool, "nothing to write: give --out_disparity and/or --out_overlay");
  if (!FLAGS_out_overlay.empty() && FLAGS_image.empty()) Fail(kTool, "--out_overlay needs --image");
  if (FLAGS_radius < 0) Fail(kTool, "--radius must be >= 0");

  dlf::calib::ProjectionOptions options;
  options.min_depth = FLAGS_min_depth;
  if (FLAGS_max_depth > 0) options.max_depth = FLAGS_max_depth;
  if (auto s = options.Validate(); !s.ok()) Fail(kTool, s.message());

  auto calib =
      two_files ? dlf::calib::ReadKittiCalibration(FLAGS_calib_cam_to_cam, FLAGS_calib_velo_to_cam)
                : dlf::calib::ReadKittiCalibrationSingleFile(FLAGS_calib);
  if (!calib.ok()) Fail(kTool, calib.message());
  auto scan = dlf::ReadVelodyneBin(FLAGS_velodyne);
  if (!scan.ok()) Fail(kTool, scan.message());

  cv::Mat image;
  int width = FLAGS_width, height = FLAGS_height;
  if (!FLAGS_image.empty()) {
    auto im = dlf::ReadRgbImage(FLAGS_image);
    if (!im.ok()) Fail(kTool, im.message());
    image = std::move(im).value();
    width = image.cols;
    height = image.rows;
  } else if (width <= 0 || height <= 0) {
    Fail(kTool, "give --image FILE, or --width and --height (> 0)");
  }
  constexpr long long kMaxPixels = 100'000'000;  // the raster is 4 bytes per pixel
  if (static_cast<long long>(width) * height > kMaxPixels)
    Fail(kTool, "image size " + std::to_string(width) + "x" + std::to_string(height) +
                    " exceeds the limit of " + std::to_string(kMaxPixels) + " pixels");

  dlf::calib::ProjectionSummary summary;
  auto sparse = dlf::calib::ProjectScan(*scan, *calib, width, height, options, &summary);
  if (!sparse.ok()) Fail(kTool, sparse.message());
  if (sparse->points.empty() && !FLAGS_allow_empty)
    Fail(kTool,
         FLAGS_velodyne + ": no point of the " + std::to_string(summary.input) +
             " in the scan projects into the image (--allow_empty writes the empty raster anyway)");

  if (!FLAGS_out_disparity.empty()) {
    cv::Mat raster = sparse->ToRaster();
    // ToRaster marks "no point" with 0; the PNG writer needs NaN there (0 would be stored as
    // valid).
    raster.setTo(cv::Scalar(std::nanf("")), raster == 0);
    if (auto s = dlf::WriteKittiDisparity(FLAGS_out_disparity, raster); !s.ok())
      Fail(kTool, s.message());
  }
  if (!FLAGS_out_overlay.empty()) {
    const cv::Mat overlay = dlf::DrawLidarPoints(image, *sparse, -1.0f, FLAGS_radius);
    if (auto s = dlf::WriteRgbImage(FLAGS_out_overlay, overlay); !s.ok()) Fail(kTool, s.message());
  }
  if (!FLAGS_quiet)
    std::printf(
        "%s: %zu points: %zu kept, %zu behind, %zu too far, %zu outside, %zu occluded, %zu "
        "non-finite"
        " (fx %.4f, B %.6f m, %dx%d)\n",
        kTool, summary.input, summary.kept, summary.behind, summary.too_far, summary.outside,
        summary.occluded, summary.non_finite, calib->camera.fx, calib->camera.baseline, width,
        height);
  return 0;
}

int main(int argc, char** argv) { return dlf::apps::GuardedMain(kTool, argc, argv, ToolMain); }
