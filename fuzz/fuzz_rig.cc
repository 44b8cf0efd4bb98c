#include <dlf/calib/rig.h>

#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  (void)dlf::calib::ReadRigFile(dlf::fuzz::WriteScratch("rig", ".json", data, size));
  return 0;
}
