// dlf-batch: the pipeline over a whole dataset or drive (sequence mode: the model is loaded
// once), resumable and shardable.
//
//   dlf-batch --root DIR --out OUT [--frames ...] [--shard I --num_shards N] [--methods all]
//   dlf-batch --kitti_raw DATE/DATE_drive_NNNN_sync --out OUT [--frames A-B]
//   dlf-batch --rig RIG.json --images DIR --scans DIR --out OUT
//   dlf-batch --root DIR --out OUT --evaluate_only        (the table over every frame, after
//                                                          all shards have finished)
//
// Outputs per frame as dlf-run (dlf/pipeline/output.h). Resumable: a frame whose outputs are
// complete (OUT/summary/ID.json and every method's KITTI PNGs) is skipped unless --force; every
// file is written atomically and the summary last, so an interrupted run leaves no frame that
// looks finished. Shardable: with --shard I --num_shards N (0 <= I < N) this process takes the
// frames at positions p of the sorted selection with p % N == I, so a cluster job array
// (e.g. --shard $SLURM_ARRAY_TASK_ID --num_shards $SLURM_ARRAY_TASK_COUNT) splits a dataset across
// machines with no coordination. Progress (frames done, seconds per frame, ETA) goes to stderr.
// At the end the frames of this run that have ground truth are evaluated from the written PNGs:
// OUT/metrics.md and OUT/metrics.json (OUT/metrics_shard<I>of<N>.* for a shard).
// Before the run, the scans of up to 10 frames spread over the selection are pooled in one
// LiDAR -> camera calibration check (OUT/lidar_alignment.json; a warning when it looks wrong).
// A bad frame stops the run with "dlf-batch: error: frame ID: ..." (exit 1), unless --keep_going,
// which skips it, counts it in the progress line, lists the failed frames at the end and in
// OUT/failed_frames.json (with their errors), and still exits 1.
#include "common/app_util.h"
#include "common/run_support.h"

#include <dlf/core/dataset.h>
#include <dlf/core/file_util.h>
#include <dlf/core/hash.h>
#include <dlf/core/util.h>
#include <dlf/pipeline/output.h>
#include <dlf/pipeline/pipeline.h>

#include <gflags/gflags.h>
#include <nlohmann/json.hpp>

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>

DLF_DEFINE_SOURCE_FLAGS()
DEFINE_string(frames, "",
              "comma-separated frame ids, with --kitti_raw or --rig also ranges A-B (default: "
              "every frame found)");
DEFINE_string(out, "", "output folder");
DEFINE_int32(shard, 0, "index of this shard, 0 <= shard < num_shards");
DEFINE_int32(num_shards, 1, "number of shards the frame list is split into");
DEFINE_bool(force, false, "recompute frames whose outputs are already complete");
DEFINE_bool(keep_going, false, "skip frames that fail (listed at the end; exit status 1)");
DEFINE_bool(evaluate_only, false, "only evaluate the written outputs of every selected frame");
DEFINE_bool(progress, true, "progress bar on stderr");
DEFINE_int32(calibration_check_frames, 10,
             "frames (spread over the selection) whose scans are pooled in one LiDAR -> camera "
             "calibration check before the run (scans loaded through a calibration only; 0: off)");
DLF_DEFINE_PIPELINE_FLAGS(false, true)

namespace {
constexpr const char* kTool = "dlf-batch";
void Check(const dlf::Status& s) {
  if (!s.ok()) dlf::apps::Fail(kTool, s.message());
}
using dlf::Now;
std::string Duration(double s) {
  if (!(s >= 0)) return "?";
  const long t = static_cast<long>(s + 0.5);
  char b[32];
  if (t >= 3600)
    std::snprintf(b, sizeof b, "%ldh%02ldm", t / 3600, (t / 60) % 60);
  else
    std::snprintf(b, sizeof b, "%ldm%02lds", t / 60, t % 60);
  return b;
}

// One progress line: [#####-----] done/total (skipped), s/frame, ETA.
void Progress(int done, int total, int skipped, int failed, int computed, double compute_seconds,
              const std::string& id) {
  if (!FLAGS_progress) return;
  const int width = 30;
  const int filled = total > 0 ? done * width / total : width;
  const double per = computed > 0 ? compute_seconds / computed : -1;
  const int left = total - done;
  const bool tty = isatty(fileno(stderr));
  const std::string failures = failed > 0 ? ", " + std::to_string(failed) + " failed" : "";
  std::fprintf(stderr, "%s[%s%s] %d/%d frames (%d skipped%s)  %s s/frame  ETA %s  %s%s",
               tty ? "\r" : "", std::string(filled, '#').c_str(),
               std::string(width - filled, '-').c_str(), done, total, skipped, failures.c_str(),
               per >= 0 ? std::to_string(per).substr(0, 5).c_str() : "?",
               per >= 0 ? Duration(per * left).c_str() : "?", id.c_str(), tty ? "   " : "\n");
  if (tty && done == total) std::fprintf(stderr, "\n");
  std::fflush(stderr);
}
// OUT/failed_frames[_shardIofN].json: the frames this run could not make, with their errors
// ({"failed": [{"frame": ID, "error": MESSAGE}, ...]}); removed when none failed, so that it
// always describes the latest run.
// "_shard<I>of<N>" in the names of a shard's own files (metrics, failed frames); "" unsharded.
std::string ShardSuffix() {
  return FLAGS_num_shards > 1
             ? "_shard" + std::to_string(FLAGS_shard) + "of" + std::to_string(FLAGS_num_shards)
             : std::string();
}

std::string FailedFramesPath() { return FLAGS_out + "/failed_frames" + ShardSuffix() + ".json"; }

dlf::Status WriteFailedFrames(const std::vector<std::string>& ids,
                              const std::vector<std::string>& messages) {
  const std::string path = FailedFramesPath();
  std::error_code ec;
  if (ids.empty()) {
    std::filesystem::remove(path, ec);
    return dlf::Status::Ok();
  }
  nlohmann::json j;
  j["failed"] = nlohmann::json::array();
  for (size_t i = 0; i < ids.size(); ++i)
    j["failed"].push_back({{"frame", ids[i]}, {"error", messages[i]}});
  const std::string text = j.dump(2) + "\n";
  return dlf::WriteFileAtomically(path, text);
}

// Makes every frame of `ids` whose outputs are missing or were made with other options (or
// another model); with --keep_going a failing frame is recorded in `failed` / `messages`.
void ComputeFrames(const dlf::FrameSource& source, const std::vector<std::string>& ids,
                   const dlf::pipeline::PipelineOptions& options,
                   const dlf::pipeline::OutputOptions& output, std::vector<std::string>* failed,
                   std::vector<std::string>* failure_messages) {
  using dlf::apps::Fail;
  Check(dlf::pipeline::CheckOutputFolder(FLAGS_out));
  std::unique_ptr<dlf::pipeline::Pipeline> pipe;  // loaded on the first frame that needs work
  int skipped = 0, computed = 0;
  // The model's SHA-256 is part of what a finished frame was made with.
  std::string model_sha256;
  if (std::any_of(options.methods.begin(), options.methods.end(), dlf::pipeline::NeedsNetwork)) {
    auto path = dlf::pipeline::ResolveModelPath(options.model_path);
    if (!path.ok()) Fail(kTool, path.message());
    auto sha = dlf::Sha256OfFile(*path);
    if (!sha.ok()) Fail(kTool, sha.message());
    model_sha256 = *sha;
  }
  double compute_seconds = 0;
  for (size_t i = 0; i < ids.size(); ++i) {
    const std::string& id = ids[i];
    if (!FLAGS_force) {
      std::string difference;
      const auto state =
          dlf::pipeline::CheckFrameOutputs(FLAGS_out, id, options, model_sha256, &difference);
      if (state == dlf::pipeline::FrameOutputState::kComplete) {
        ++skipped;
        Progress(static_cast<int>(i) + 1, static_cast<int>(ids.size()), skipped,
                 static_cast<int>(failed->size()), computed, compute_seconds, id);
        continue;
      }
      if (state == dlf::pipeline::FrameOutputState::kOtherOptions) {
        std::fprintf(stderr, "%s: frame %s: outputs made with other options (%s): recomputing\n",
                     kTool, id.c_str(), difference.c_str());
      }
    }
    if (!pipe) {
      auto p = dlf::pipeline::Pipeline::Create(options);
      if (!p.ok()) Fail(kTool, p.message());
      pipe = std::move(*p);
    }
    const double t0 = Now();
    bool has_gt = false;
    dlf::Status s = dlf::apps::CatchAsStatus("frame " + id, [&] {
      return dlf::apps::RunSourceFrame(*pipe, source, id, FLAGS_out, output, nullptr, &has_gt);
    });
    if (!s.ok()) {
      if (!FLAGS_keep_going) Fail(kTool, s.message());
      std::fprintf(stderr, "%s: warning: %s (skipped)\n", kTool, s.message().c_str());
      failed->push_back(id);
      failure_messages->push_back(s.message());
    }
    ++computed;
    compute_seconds += Now() - t0;
    Progress(static_cast<int>(i) + 1, static_cast<int>(ids.size()), skipped,
             static_cast<int>(failed->size()), computed, compute_seconds, id);
  }
}

}  // namespace

static int ToolMain(int argc, char** argv) {
  dlf::apps::ParseFlags(
      "dlf-batch",
      "dlf-batch (--root DIR | --kitti_raw DRIVE_sync | --rig RIG.json --images DIR --scans DIR) "
      "--out OUT [--shard I --num_shards N] [--evaluate_only]",
      &argc, &argv);
  using dlf::apps::Fail;
  if (FLAGS_out.empty()) Fail(kTool, "--out is required");
  if (FLAGS_num_shards < 1)
    Fail(kTool, "--num_shards must be >= 1 (got " + std::to_string(FLAGS_num_shards) + ")");
  if (FLAGS_shard < 0 || FLAGS_shard >= FLAGS_num_shards)
    Fail(kTool, "--shard must be in [0, " + std::to_string(FLAGS_num_shards) + ") (got " +
                    std::to_string(FLAGS_shard) + ")");
  if (FLAGS_evaluate_only && FLAGS_num_shards > 1)
    Fail(kTool, "--evaluate_only covers every frame; drop --shard/--num_shards");

  dlf::pipeline::PipelineOptions options;
  dlf::pipeline::OutputOptions output;
  Check(dlf::apps::MakeOptions(CollectRunFlags(), &options, &output));
  auto src = dlf::OpenFrameSource(CollectSourceSpec());
  if (!src.ok()) Fail(kTool, src.message());
  const dlf::FrameSource& source = **src;
  auto sel = source.Select(dlf::apps::SplitCommaList(FLAGS_frames));
  for (const std::string& w : source.Warnings())
    std::fprintf(stderr, "%s: warning: %s\n", kTool, w.c_str());
  if (!sel.ok()) Fail(kTool, sel.message());
  std::vector<std::string> ids;
  for (size_t i = 0; i < sel->size(); ++i)
    if (static_cast<int>(i % FLAGS_num_shards) == FLAGS_shard) ids.push_back((*sel)[i]);

  dlf::EvaluationOptions eval_options;
  eval_options.max_depth_m = output.max_depth_m;
  dlf::pipeline::MethodEvaluator evaluator(options.methods, eval_options);
  std::vector<std::string> failed, failure_messages;
  if (!FLAGS_evaluate_only) {
    Check(dlf::pipeline::CheckOutputFolder(FLAGS_out));
    Check(dlf::apps::CheckDriveCalibration(
        kTool, ids, FLAGS_calibration_check_frames,
        [&](const std::string& id) { return source.Load(id, /*load_ground_truth=*/false); },
        FLAGS_out + "/lidar_alignment" + ShardSuffix() + ".json"));
  }
  if (!FLAGS_evaluate_only) ComputeFrames(source, ids, options, output, &failed, &failure_messages);
  int gt_frames = 0;
  for (const std::string& id : ids) {
    if (std::find(failed.begin(), failed.end(), id) != failed.end()) continue;
    if (!dlf::pipeline::FrameOutputsComplete(FLAGS_out, id, options.methods))
      Fail(kTool, "frame " + id + ": outputs in " + FLAGS_out +
                      " are incomplete (run dlf-batch without --evaluate_only first)");
    bool has_gt = false;
    Check(dlf::apps::EvaluateWrittenFrame(source, id, FLAGS_out, &evaluator, &has_gt));
    gt_frames += has_gt ? 1 : 0;
  }
  if (gt_frames > 0) {
    auto md = dlf::apps::WriteMetrics(FLAGS_out, evaluator, gt_frames, "metrics" + ShardSuffix());
    if (!md.ok()) Fail(kTool, md.message());
    std::printf("%s", md->c_str());
  } else {
    std::printf("%s: %zu frames, none with ground truth: no evaluation table\n", kTool, ids.size());
  }
  if (!FLAGS_evaluate_only) Check(WriteFailedFrames(failed, failure_messages));
  if (!failed.empty()) {
    std::string list;
    for (const std::string& id : failed) list += (list.empty() ? "" : ",") + id;
    Fail(kTool, std::to_string(failed.size()) + " frame(s) failed: " + list + " (errors in " +
                    FailedFramesPath() + ")");
  }
  return 0;
}

int main(int argc, char** argv) { return dlf::apps::GuardedMain(kTool, argc, argv, ToolMain); }
