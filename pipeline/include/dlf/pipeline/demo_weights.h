// Random network weights for tests, examples and installation checks when no trained model is
// at hand. The file is a valid DeepLiDARFlow weights file (network/FORMAT.md) whose estimates
// are meaningless; never use it to measure accuracy.
#pragma once

#include <dlf/core/status.h>

#include <cstdint>
#include <string>

namespace dlf::pipeline {

/// Writes random weights (uniform in [-0.3, 0.3], biases in [-0.05, 0.05], deterministic for
/// `seed`) to `path` atomically, with KITTI preprocessing metadata. `small` = true uses tiny
/// channel widths (pyramid 4..8, a forward pass at 96x320 takes milliseconds); false the
/// authors' widths (257 tensors, about 3.7 M parameters). Errors name the path.
Status WriteDemoWeights(const std::string& path, uint64_t seed = 1, bool small = true);

}  // namespace dlf::pipeline
