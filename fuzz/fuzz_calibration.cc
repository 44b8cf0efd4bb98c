// KITTI calibration files: the input is split at the first 0x00 byte into calib_cam_to_cam and
// calib_velo_to_cam (no 0x00: both get the whole input); the single-file (odometry/object)
// format reads the whole input.
#include <dlf/calib/kitti_calib.h>

#include <algorithm>

#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const uint8_t* split = std::find(data, data + size, uint8_t{0});
  const size_t n0 = split == data + size ? size : static_cast<size_t>(split - data);
  const uint8_t* second = split == data + size ? data : split + 1;
  const size_t n1 = split == data + size ? size : static_cast<size_t>(data + size - second);
  const std::string cam = dlf::fuzz::WriteScratch("cam", ".txt", data, n0);
  const std::string velo = dlf::fuzz::WriteScratch("velo", ".txt", second, n1);
  (void)dlf::calib::ReadKittiCalibration(cam, velo);
  (void)dlf::calib::ReadKittiCalibrationSingleFile(
      dlf::fuzz::WriteScratch("single", ".txt", data, size));
  return 0;
}
