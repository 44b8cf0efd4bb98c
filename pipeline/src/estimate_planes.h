// Internal: the checks the output writer and the evaluator share on a SceneFlow's planes.
#pragma once

#include <dlf/core/kitti_png.h>
#include <dlf/core/types.h>

namespace dlf::pipeline::internal {

/// True when all four planes are allocated.
inline bool HasAllPlanes(const SceneFlow& s) {
  return !s.u.empty() && !s.v.empty() && !s.d0.empty() && !s.d1.empty();
}

/// AsStoredInKittiPngs for a complete estimate (four CV_32FC1 planes of one size); anything
/// else is returned as it is (the evaluators report its problem).
inline SceneFlow AsStored(const SceneFlow& s) {
  if (!HasAllPlanes(s)) return s;
  for (const cv::Mat* m : {&s.u, &s.v, &s.d0, &s.d1})
    if (m->type() != CV_32FC1 || m->size() != s.u.size()) return s;
  return AsStoredInKittiPngs(s);
}

}  // namespace dlf::pipeline::internal
