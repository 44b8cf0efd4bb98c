// dlf-synth: writes synthetic scene-flow frames with exact ground truth in the KITTI 2015
// layout (see dlf/synth/dataset_writer.h for the files and dlf/synth/generator.h for the scenes).
//
//   dlf-synth --out DIR --split test --count 20
//       frames 000000 ... 000019 of the fixed test split (seeds 3000000 + i), driving profile
//   dlf-synth --out DIR --split train --count 200 --profile easy
//   dlf-synth --out DIR --split train --first 100 --count 50 --lidar_points 20000 --lidar_pattern
//   scan
//
// Splits: train = seeds 1000000 + i, validation = 2000000 + i, test = 3000000 + i (frame id i).
#include <dlf/synth/dataset_writer.h>

#include <gflags/gflags.h>

#include <cstdio>
#include <string>

#include "common/app_util.h"

DEFINE_string(out, "", "Output dataset root (created if missing)");
DEFINE_string(split, "test", "Split: train, validation or test (fixed seed ranges)");
DEFINE_int64(first, 0, "Index of the first frame in the split (frame id)");
DEFINE_int64(count, 1, "Number of frames to write");
DEFINE_string(profile, "driving",
              "Scene profile: driving (road scenes, KITTI-like motions), easy (the same world, "
              "small motions) or "
              "hard (flying objects with large motions, a stress test)");
DEFINE_int32(width, 1242, "Image width in pixels");
DEFINE_int32(height, 375, "Image height in pixels");
DEFINE_int32(min_objects, 5, "Profile hard: fewest objects per scene (default: the profile's)");
DEFINE_int32(max_objects, 30,
             "Profile hard: most objects per scene, <= 255 (default: the profile's)");
DEFINE_double(ego_forward_max, 1.5,
              "Largest forward camera motion between t and t+1, metres (default: the profile's)");
DEFINE_int32(lidar_points, 5000, "LiDAR points per frame, 100 ... 20000");
DEFINE_string(
    lidar_pattern, "uniform",
    "LiDAR pattern: uniform, scan (rotating multi-beam on the camera-visible surface) or raycast "
    "(the multi-beam sensor ray-cast from its own position: see-through points included)");
DEFINE_double(lidar_range_noise, 0.0, "LiDAR range noise sigma, metres");
DEFINE_double(lidar_outliers, 0.0, "Fraction of LiDAR points replaced by outliers, [0, 1]");
DEFINE_double(photometric_probability, 0.3, "Probability of a brightness / gamma change in I1");
DEFINE_double(noise_sigma, 1.0, "Sensor noise sigma in grey levels (both images)");
DEFINE_int32(threads, 1, "Rendering threads (0 = all cores); the output does not depend on it");
DEFINE_bool(quiet, false, "No progress lines");

namespace {
constexpr const char* kTool = "dlf-synth";
}

static int ToolMain(int argc, char** argv) {
  dlf::apps::ParseFlags(
      "dlf-synth",
      "dlf-synth --out DIR [--split train|validation|test] [--first I] [--count N] ...", &argc,
      &argv);
  if (argc > 1) dlf::apps::Fail(kTool, std::string("unexpected argument '") + argv[1] + "'");
  if (FLAGS_out.empty()) dlf::apps::Fail(kTool, "--out DIR is required");
  auto split = dlf::synth::ParseSplit(FLAGS_split);
  if (!split.ok()) dlf::apps::Fail(kTool, split.message());
  auto pattern = dlf::synth::ParseLidarPattern(FLAGS_lidar_pattern);
  if (!pattern.ok()) dlf::apps::Fail(kTool, pattern.message());

  auto profile = dlf::synth::ParseSceneProfile(FLAGS_profile);
  if (!profile.ok()) dlf::apps::Fail(kTool, profile.message());
  auto given = [](const char* flag) {
    return !gflags::GetCommandLineFlagInfoOrDie(flag).is_default;
  };

  dlf::synth::GeneratorOptions o;
  o.scene = dlf::synth::ProfileScene(*profile);
  o.scene.width = FLAGS_width;
  o.scene.height = FLAGS_height;
  if (given("min_objects") || given("max_objects")) {
    if (o.scene.layout != dlf::synth::SceneLayout::kFlyingObjects)
      dlf::apps::Fail(kTool, "--min_objects / --max_objects apply to --profile hard only");
    o.scene.min_objects = FLAGS_min_objects;
    o.scene.max_objects = FLAGS_max_objects;
  }
  if (given("ego_forward_max")) {
    o.scene.ego_forward_max = FLAGS_ego_forward_max;
    o.scene.ego_forward_min = std::min(o.scene.ego_forward_min, FLAGS_ego_forward_max);
  }
  o.lidar.num_points = FLAGS_lidar_points;
  o.lidar.pattern = *pattern;
  o.lidar.range_noise_sigma = FLAGS_lidar_range_noise;
  o.lidar.outlier_fraction = FLAGS_lidar_outliers;
  o.photometric.change_probability = FLAGS_photometric_probability;
  o.photometric.noise_sigma = FLAGS_noise_sigma;
  o.num_threads = FLAGS_threads;
  if (auto st = o.Validate(); !st.ok()) dlf::apps::Fail(kTool, st.message());

  auto summary = dlf::synth::WriteSyntheticDataset(
      FLAGS_out, *split, FLAGS_first, FLAGS_count, o, [](int64_t done, int64_t total) {
        if (!FLAGS_quiet)
          std::fprintf(stderr, "%s: %lld / %lld frames\n", kTool, static_cast<long long>(done),
                       static_cast<long long>(total));
      });
  if (!summary.ok()) dlf::apps::Fail(kTool, summary.message());
  std::printf(
      "%s: wrote %d frames of split %s (profile %s) to %s (generate %.3f s, write %.3f s)\n", kTool,
      summary->frames_written, dlf::synth::SplitName(*split),
      dlf::synth::SceneProfileName(*profile), FLAGS_out.c_str(), summary->generate_seconds,
      summary->write_seconds);
  return 0;
}

int main(int argc, char** argv) { return dlf::apps::GuardedMain(kTool, argc, argv, ToolMain); }
