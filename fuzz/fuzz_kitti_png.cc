// KITTI disparity / flow / object-map PNGs (and any PNG) from untrusted bytes.
#include <dlf/core/kitti_png.h>

#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = dlf::fuzz::WriteScratch("png", ".png", data, size);
  (void)dlf::ReadKittiDisparity(path);
  (void)dlf::ReadKittiFlow(path);
  (void)dlf::ReadObjectMap(path);
  (void)dlf::ReadRgbImage(path);
  return 0;
}
