// TensorFlow tensor bundle: the input is split at the first 0x00 0xFF 0x00 0xFF marker into the
// .index table and the data shard (no marker: an index and an empty data file); every tensor
// the index lists is read.
#include <dlf/network/tf_bundle.h>

#include <algorithm>
#include <cstdio>

#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const uint8_t kMarker[4] = {0x00, 0xFF, 0x00, 0xFF};
  const uint8_t* split = std::search(data, data + size, kMarker, kMarker + 4);
  const size_t n_index = static_cast<size_t>(split - data);
  const uint8_t* shard = split == data + size ? data + size : split + 4;
  const std::string prefix = dlf::fuzz::ScratchPath("tf", "");
  dlf::fuzz::WriteScratch("tf", ".index", data, n_index);
  dlf::fuzz::WriteScratch("tf", ".data-00000-of-00001", shard,
                          static_cast<size_t>(data + size - shard));
  auto bundle = dlf::network::TfBundle::Open(prefix);
  if (!bundle.ok()) return 0;
  for (const auto& t : bundle->tensors()) {
    (void)bundle->ReadFloat(t.name);
    (void)bundle->ReadRaw(t.name);
  }
  return 0;
}
