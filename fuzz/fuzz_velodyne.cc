#include <dlf/core/velodyne.h>

#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  (void)dlf::ReadVelodyneBin(dlf::fuzz::WriteScratch("velo", ".bin", data, size));
  return 0;
}
