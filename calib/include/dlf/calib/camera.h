// The camera type in the calib namespace: dlf::CameraIntrinsics (core/camera.h), the one
// camera type of every module.
#pragma once

#include <dlf/core/camera.h>

namespace dlf::calib {

using CameraIntrinsics = ::dlf::CameraIntrinsics;

}  // namespace dlf::calib
