#include <dlf/core/ply.h>

#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  (void)dlf::ReadPly(dlf::fuzz::WriteScratch("ply", ".ply", data, size));
  return 0;
}
