// Shared by the libFuzzer targets: the readers under test take paths, so each input is written
// to a per-process scratch file first (in /dev/shm when it exists: no disk traffic).
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <string>

namespace dlf::fuzz {

inline std::string ScratchPath(const char* tag, const char* ext) {
  static const std::string dir = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
  return dir + "/dlf_fuzz_" + tag + "_" + std::to_string(getpid()) + ext;
}

inline std::string WriteScratch(const char* tag, const char* ext, const uint8_t* data,
                                size_t size) {
  const std::string path = ScratchPath(tag, ext);
  if (std::FILE* f = std::fopen(path.c_str(), "wb")) {
    if (size > 0) std::fwrite(data, 1, size, f);
    std::fclose(f);
  }
  return path;
}

}  // namespace dlf::fuzz
