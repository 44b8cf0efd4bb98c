#include <dlf/network/safetensors.h>

#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::vector<unsigned char> bytes(data, data + size);
  (void)dlf::network::ParseSafeTensors(bytes, "input.safetensors");
  return 0;
}
