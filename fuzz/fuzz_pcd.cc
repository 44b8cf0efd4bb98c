#include <dlf/core/lidar_scan.h>

#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  (void)dlf::ReadPcd(dlf::fuzz::WriteScratch("pcd", ".pcd", data, size));
  return 0;
}
