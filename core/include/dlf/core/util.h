// Small helpers shared by every module and tool.
#pragma once

#include <opencv2/core.hpp>

#include <chrono>
#include <string>

namespace dlf {

/// Seconds of a monotonic clock (std::chrono::steady_clock): differences are wall-clock
/// durations; the origin is unspecified.
inline double Now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

/// Whether the process allocates with tcmalloc (gperftools; the dlf-* tools link it, or
/// LD_PRELOAD=libtcmalloc_minimal.so.4): its malloc is the one every library resolves to.
/// Decides defaults that trade memory for time only under glibc's malloc
/// (NetworkOptions::release_work_buffers).
bool TcmallocIsTheAllocator();

/// "WxH" of an image, for error messages (e.g. "1242x375").
inline std::string SizeText(const cv::Mat& m) {
  return std::to_string(m.cols) + "x" + std::to_string(m.rows);
}

}  // namespace dlf
