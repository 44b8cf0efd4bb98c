// KITTI-layout estimate folders (read and write) for the frame tools. Frames themselves load
// through pipeline::MakeFrameInput, the one loader.
#pragma once

#include <dlf/calib/camera.h>
#include <dlf/core/dataset.h>
#include <dlf/core/status.h>
#include <dlf/core/types.h>

#include <string>

namespace dlf::apps {

/// Reads an estimate in the KITTI submission layout: <dir>/flow/<id>_10.png,
/// <dir>/disp_0/<id>_10.png, <dir>/disp_1/<id>_10.png. Invalid pixels are NaN. Errors name the
/// missing or unreadable file and size mismatches with `expected` (when not empty).
Result<SceneFlow> ReadKittiEstimate(const std::string& dir, const std::string& id,
                                    cv::Size expected = {});

/// Writes the three PNGs of an estimate atomically (creating the folders).
Status WriteKittiEstimate(const std::string& dir, const std::string& id, const SceneFlow& sf);

}  // namespace dlf::apps
