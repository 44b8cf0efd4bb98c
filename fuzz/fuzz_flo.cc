#include <dlf/core/flo.h>

#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  (void)dlf::ReadFlo(dlf::fuzz::WriteScratch("flo", ".flo", data, size));
  return 0;
}
