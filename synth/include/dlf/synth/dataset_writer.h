// Writes synthetic frames as a dataset in the KITTI 2015 layout (ARCHITECTURE.md section 4),
// so every frame tool reads synthetic data exactly as it reads KITTI.
//
// Per frame id NNNNNN (6 digits):
//   image_2/NNNNNN_10.png, image_2/NNNNNN_11.png     8-bit RGB, I0 and I1
//   disp_occ_0/, disp_occ_1/, flow_occ/ NNNNNN_10.png  GT, all pixels with a value (occluded too)
//   disp_noc_0/, disp_noc_1/, flow_noc/ NNNNNN_10.png  GT without occluded / out-of-image pixels
//   obj_map/NNNNNN_10.png                            uint8, 0 = background (ground, wall)
//   lidar_0/NNNNNN_10.png                            LiDAR at t, sparse disparity on frame t's grid
//   lidar_1/NNNNNN_10.png                            LiDAR at t+1 on frame t+1's own grid
//   velodyne/NNNNNN_10.bin, velodyne/NNNNNN_11.bin   the same points in the velodyne frame of
//                                                    each time (x forward, y left, z up), float32
//                                                    x, y, z, reflectance (= grey value / 255)
//   calib_cam_to_cam/NNNNNN.txt, calib_velo_to_cam/NNNNNN.txt   intrinsics, baseline, mount
//   disp_dense_1/NNNNNN_10.png    extra: dense disparity of frame t+1 in its own view
//   synth_meta/NNNNNN.json        extra: seed, ego-motion, object poses and shapes
// Disparity and flow PNGs use the KITTI encodings of kitti_png.h (disparity quantised to
// 1/256 px by truncation, flow to 1/64 px). Every file is written atomically.
//
// Splits (fixed, by seed): frame index i (0 <= i < 1000000) of a split is generated from seed
//   train:      1000000 + i
//   validation: 2000000 + i
//   test:       3000000 + i
// and written as id i (%06d). So `dlf-synth --out DIR --split test --count 20` always writes the
// same 20 test frames 000000 ... 000019.
#pragma once

#include <dlf/core/status.h>
#include <dlf/synth/generator.h>

#include <cstdint>
#include <functional>
#include <string>

namespace dlf::synth {

enum class Split { kTrain, kValidation, kTest };

/// "train", "validation" (also "val"), "test"; the error names the value.
Result<Split> ParseSplit(const std::string& name);
const char* SplitName(Split split);
/// Seed of frame `index` of `split` (see the table above). index must be in [0, 1000000).
uint64_t SplitSeed(Split split, int64_t index);

/// Writes one generated frame under `root` with id `id` (e.g. "000042"), creating folders.
Status WriteSyntheticFrame(const std::string& root, const std::string& id,
                           const SyntheticFrame& frame);

struct DatasetWriteSummary {
  int frames_written = 0;
  double generate_seconds = 0;  ///< total time spent in GenerateFrame
  double write_seconds = 0;     ///< total time spent encoding and writing files
};

/// Generates and writes frames first_index .. first_index + count - 1 of `split` into `root`.
/// `progress`, when set, is called after each frame with (frames done, count).
/// Errors: invalid options, first_index < 0, count < 0, indices beyond 999999, a root that
/// cannot be created or written (the message names the path).
Result<DatasetWriteSummary> WriteSyntheticDataset(
    const std::string& root, Split split, int64_t first_index, int64_t count,
    const GeneratorOptions& options, const std::function<void(int64_t, int64_t)>& progress = {});

}  // namespace dlf::synth
