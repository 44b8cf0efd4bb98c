#include <dlf/core/pfm.h>

#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = dlf::fuzz::WriteScratch("pfm", ".pfm", data, size);
  (void)dlf::ReadPfm(path);
  (void)dlf::ReadPfm(path, false);
  return 0;
}
