// dlf-run: the whole pipeline (network, network + refined, conventional, conventional + refined)
// on frame pairs, with every output of pipeline/output.h.
//
//   dlf-run --root DIR [--frames ID,...] --out OUT [--methods all] [--model FILE]
//   dlf-run --kitti_raw DATE/DATE_drive_NNNN_sync [--frames A-B,...] --out OUT
//   dlf-run --rig RIG.json --images DIR --scans DIR [--frames ...] --out OUT
//   dlf-run --image0 A.png --image1 B.png (--lidar0 D0.png --lidar1 D1.png |
//           --velodyne0 S0.bin --velodyne1 S1.bin --calib_cam_to_cam C.txt --calib_velo_to_cam
//           V.txt)
//           [--id 000000] --out OUT
//
// Dataset mode reads the KITTI-layout root of ARCHITECTURE.md section 4 (image_2, lidar_0 /
// lidar_1 or velodyne + calibration, optional ground truth). With ground truth, prints the
// metrics table and writes OUT/metrics.md and OUT/metrics.json. The network weights default to
// the embedded default model (see dlf/pipeline/pipeline.h for where it is looked for).
// Bad input (missing files, mismatched sizes, unreadable calibration, empty LiDAR, an output
// folder that cannot be written) ends with one line "dlf-run: error: ..." and exit status 1;
// all inputs are checked before anything is written, and a frame is written completely or not
// at all.
//   dlf-run --write_demo_weights FILE   writes random demo weights (for tests and CI) and exits.
#include "common/app_util.h"
#include "common/run_support.h"

#include <dlf/core/dataset.h>
#include <dlf/core/file_util.h>
#include <dlf/core/frame_source.h>
#include <dlf/core/kitti_png.h>
#include <dlf/core/util.h>
#include <dlf/pipeline/demo_weights.h>
#include <dlf/pipeline/output.h>
#include <dlf/pipeline/pipeline.h>

#include <gflags/gflags.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <functional>

DLF_DEFINE_SOURCE_FLAGS()
DEFINE_string(frames, "",
              "comma-separated frame ids, with --kitti_raw or --rig also ranges A-B of frame "
              "numbers (default: every frame)");
DEFINE_string(out, "", "output folder");
DEFINE_string(image0, "", "explicit input: image at t");
DEFINE_string(image1, "", "explicit input: image at t+1");
DEFINE_string(lidar0, "", "explicit input: sparse disparity PNG of t (KITTI encoding)");
DEFINE_string(lidar1, "", "explicit input: sparse disparity PNG of t+1 (on frame t+1's grid)");
DEFINE_string(velodyne0, "", "explicit input: velodyne scan of t (.bin)");
DEFINE_string(velodyne1, "", "explicit input: velodyne scan of t+1 (.bin)");
DEFINE_string(calib_cam_to_cam, "", "explicit input: KITTI calib_cam_to_cam file");
DEFINE_string(calib_velo_to_cam, "", "explicit input: KITTI calib_velo_to_cam file");
DEFINE_string(id, "000000", "explicit input: frame id used for the output names");
DEFINE_bool(quiet, false, "no per-frame lines");
DEFINE_int32(calibration_check_frames, 10,
             "with several frames: frames (spread over them) whose scans are pooled in one "
             "LiDAR -> camera calibration check (OUT/lidar_alignment.json; scans loaded through "
             "a calibration only; 0: off)");
DEFINE_string(write_demo_weights, "",
              "write random demo weights (small widths; meaningless estimates, for tests and CI) "
              "to this file and exit");
DLF_DEFINE_PIPELINE_FLAGS(false, false)

namespace {
constexpr const char* kTool = "dlf-run";
namespace fs = std::filesystem;
void Check(const dlf::Status& s) {
  if (!s.ok()) dlf::apps::Fail(kTool, s.message());
}
using dlf::Now;
using dlf::SizeText;

dlf::Result<cv::Mat> ReadRaster(const std::string& path, const cv::Size& size) {
  DLF_ASSIGN_OR_RETURN(cv::Mat r, dlf::ReadKittiDisparity(path));
  if (r.size() != size)
    return dlf::Status::Error(path + ": size " + SizeText(r) + " differs from the image size " +
                              std::to_string(size.width) + "x" + std::to_string(size.height));
  return r;
}

// The explicit-files mode: one Frame from the flags.
dlf::Result<dlf::Frame> ExplicitFrame() {
  dlf::Frame f;
  if (auto st = dlf::ValidateNameComponent(FLAGS_id, "--id"); !st.ok()) return st;
  f.id = FLAGS_id;
  if (FLAGS_image0.empty() || FLAGS_image1.empty())
    return dlf::Status::Error("explicit inputs need --image0 and --image1");
  DLF_ASSIGN_OR_RETURN(auto i0, dlf::ReadRgbImage(FLAGS_image0));
  DLF_ASSIGN_OR_RETURN(auto i1, dlf::ReadRgbImage(FLAGS_image1));
  if (i0.size() != i1.size())
    return dlf::Status::Error(FLAGS_image1 + ": size " + SizeText(i1) + " differs from " +
                              FLAGS_image0 + " (" + SizeText(i0) + ")");
  f.image0 = i0;
  f.image1 = i1;
  const bool rasters = !FLAGS_lidar0.empty() || !FLAGS_lidar1.empty();
  const bool scans = !FLAGS_velodyne0.empty() || !FLAGS_velodyne1.empty();
  if (rasters == scans)
    return dlf::Status::Error(
        "give the LiDAR either as --lidar0/--lidar1 or as --velodyne0/--velodyne1");
  if (rasters) {
    if (FLAGS_lidar0.empty() || FLAGS_lidar1.empty())
      return dlf::Status::Error("--lidar0 and --lidar1 go together");
    DLF_ASSIGN_OR_RETURN(auto l0, ReadRaster(FLAGS_lidar0, i0.size()));
    DLF_ASSIGN_OR_RETURN(auto l1, ReadRaster(FLAGS_lidar1, i0.size()));
    f.lidar0 = l0;
    f.lidar1 = l1;
  } else {
    if (FLAGS_velodyne0.empty() || FLAGS_velodyne1.empty())
      return dlf::Status::Error("--velodyne0 and --velodyne1 go together");
    if (FLAGS_calib_cam_to_cam.empty() || FLAGS_calib_velo_to_cam.empty())
      return dlf::Status::Error("velodyne scans need --calib_cam_to_cam and --calib_velo_to_cam");
    f.velodyne0_path = FLAGS_velodyne0;
    f.velodyne1_path = FLAGS_velodyne1;
  }
  if (!FLAGS_calib_cam_to_cam.empty()) {
    if (FLAGS_calib_velo_to_cam.empty())
      return dlf::Status::Error("--calib_cam_to_cam needs --calib_velo_to_cam");
    f.calib_cam_to_cam_path = FLAGS_calib_cam_to_cam;
    f.calib_velo_to_cam_path = FLAGS_calib_velo_to_cam;
  }
  return f;
}
}  // namespace

static int ToolMain(int argc, char** argv) {
  dlf::apps::ParseFlags("dlf-run",
                        "dlf-run --root DIR [--frames ID,...] --out OUT   or   dlf-run --kitti_raw "
                        "DRIVE_sync [--frames A-B] --out OUT   or   "
                        "dlf-run --rig RIG.json --images DIR --scans DIR --out OUT   or   "
                        "dlf-run --image0 .. --image1 .. --lidar0 .. --lidar1 .. --out OUT",
                        &argc, &argv);
  using dlf::apps::Fail;
  if (!FLAGS_write_demo_weights.empty()) {
    Check(dlf::pipeline::WriteDemoWeights(FLAGS_write_demo_weights));
    return 0;
  }
  if (FLAGS_out.empty()) Fail(kTool, "--out is required");
  const bool explicit_mode = !FLAGS_image0.empty() || !FLAGS_image1.empty();
  const dlf::FrameSourceSpec spec = CollectSourceSpec();
  const bool source_mode = !spec.root.empty() || !spec.kitti_raw.empty() || !spec.rig.empty() ||
                           !spec.images.empty() || !spec.scans.empty();
  if (explicit_mode == source_mode)
    Fail(kTool,
         "give one of --root, --kitti_raw, --rig (with --images, --scans) or --image0/--image1");

  dlf::pipeline::PipelineOptions options;
  dlf::pipeline::OutputOptions output;
  Check(dlf::apps::MakeOptions(CollectRunFlags(), &options, &output));
  if (FLAGS_calibration_check_frames < 0)
    Fail(kTool, "--calibration_check_frames must be >= 0 (got " +
                    std::to_string(FLAGS_calibration_check_frames) + ")");

  // One loader for every input mode; every frame is loaded and checked before anything is written.
  std::unique_ptr<dlf::FrameSource> source;
  std::vector<std::string> ids;
  std::function<dlf::Result<dlf::Frame>(const std::string&)> load;
  if (explicit_mode) {
    ids.push_back(FLAGS_id);
    load = [](const std::string&) { return ExplicitFrame(); };
  } else {
    auto s = dlf::OpenFrameSource(spec);
    if (!s.ok()) Fail(kTool, s.message());
    source = std::move(*s);
    auto sel = source->Select(dlf::apps::SplitCommaList(FLAGS_frames));
    for (const std::string& w : source->Warnings())
      std::fprintf(stderr, "%s: warning: %s\n", kTool, w.c_str());
    if (!sel.ok()) Fail(kTool, sel.message());
    ids = *sel;
    load = [&](const std::string& id) { return source->Load(id, /*load_ground_truth=*/true); };
  }
  for (const std::string& id : ids) {
    auto frame = load(id);
    if (!frame.ok()) Fail(kTool, frame.message());
    auto in = dlf::pipeline::MakeFrameInput(*frame);
    if (!in.ok()) Fail(kTool, "frame " + id + ": " + in.message());
    Check(in->Validate().WithContext("frame " + id));
    // One pair with a scan too sparse in depth edges to judge alone: say so, and how to check.
    if (ids.size() == 1 && in->lidar_alignment && !in->lidar_alignment->checked)
      std::fprintf(stderr,
                   "%s: note: frame %s: the LiDAR -> camera calibration is not checked: the scan "
                   "at t has %d depth-edge points and %d gap contours, too few to judge alone; "
                   "several frames of the drive (--frames A-B) are pooled into one check\n",
                   kTool, id.c_str(), in->lidar_alignment->edge_points,
                   in->lidar_alignment->gaps.contours);
  }
  auto pipe = dlf::pipeline::Pipeline::Create(options);
  if (!pipe.ok()) Fail(kTool, pipe.message());
  Check(dlf::pipeline::CheckOutputFolder(FLAGS_out));
  if (ids.size() > 1)
    Check(dlf::apps::CheckDriveCalibration(kTool, ids, FLAGS_calibration_check_frames, load,
                                           FLAGS_out + "/lidar_alignment.json"));

  dlf::EvaluationOptions eval_options;
  eval_options.max_depth_m = output.max_depth_m;
  dlf::pipeline::MethodEvaluator evaluator(options.methods, eval_options);
  int gt_frames = 0;
  for (const std::string& id : ids) {
    const double t0 = Now();
    bool has_gt = false;
    auto frame = load(id);
    if (!frame.ok()) Fail(kTool, frame.message());
    Check(dlf::apps::RunFrame(**pipe, *frame, FLAGS_out, output, &evaluator, &has_gt));
    gt_frames += has_gt ? 1 : 0;
    if (!FLAGS_quiet) std::printf("%s: frame %s done in %.2f s\n", kTool, id.c_str(), Now() - t0);
  }
  if (gt_frames > 0) {
    auto md = dlf::apps::WriteMetrics(FLAGS_out, evaluator, gt_frames);
    if (!md.ok()) Fail(kTool, md.message());
    std::printf("%s%s", FLAGS_quiet ? "" : "\n", md->c_str());
  }
  return 0;
}

int main(int argc, char** argv) { return dlf::apps::GuardedMain(kTool, argc, argv, ToolMain); }
