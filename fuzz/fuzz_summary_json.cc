// The per-frame summary JSON that dlf-batch --evaluate_only reads back.
#include <dlf/pipeline/output.h>

#include <string>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  for (dlf::pipeline::Method m : dlf::pipeline::AllMethods())
    (void)dlf::pipeline::SummaryMethodSeconds(text, m);
  return 0;
}
