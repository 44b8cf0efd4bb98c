// The KITTI 2015 scene-flow submission layout: one estimate of frame ID under a folder DIR is
//
//   DIR/flow/ID_10.png     optical flow (u, v), KITTI flow PNG (kitti_png.h)
//   DIR/disp_0/ID_10.png   disparity at time t on frame t's grid, KITTI disparity PNG
//   DIR/disp_1/ID_10.png   disparity at time t+1 on frame t's grid, KITTI disparity PNG
//
// This is the one place that spells the layout; every tool reads and writes estimates through
// it. Planes are CV_32FC1 in pixels, NaN where invalid (what the PNGs store as invalid).
#pragma once

#include <dlf/core/status.h>
#include <dlf/core/types.h>

#include <opencv2/core.hpp>

#include <string>

namespace dlf {

/// The three files of an estimate.
enum class KittiPlane { kFlow, kDisp0, kDisp1 };
inline constexpr KittiPlane kKittiPlanes[] = {KittiPlane::kFlow, KittiPlane::kDisp0,
                                              KittiPlane::kDisp1};

/// Folder name of a plane: "flow", "disp_0" or "disp_1".
const char* KittiPlaneFolder(KittiPlane plane);

/// Path of a plane's file relative to the estimate folder: "<folder>/<id>_10.png".
std::string KittiPlaneFile(KittiPlane plane, const std::string& id);

/// True when all three files of frame `id` exist under `dir`.
bool KittiSceneFlowExists(const std::string& dir, const std::string& id);

/// Reads the three PNGs of frame `id` under `dir`. Errors name the missing or unreadable file,
/// and a plane whose size differs from `expected` (when not empty) or from the flow's.
Result<SceneFlow> ReadKittiSceneFlow(const std::string& dir, const std::string& id,
                                     cv::Size expected = {});

/// Writes the three PNGs of frame `id` under `dir` (creating the folders), each atomically.
/// The planes must all have one size; nothing is written otherwise.
Status WriteKittiSceneFlow(const std::string& dir, const std::string& id, const SceneFlow& sf);

}  // namespace dlf
