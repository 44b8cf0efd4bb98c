#include "common/app_util.h"

#include <gflags/gflags.h>
#include <opencv2/core.hpp>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <new>
#include <sstream>

#include <unistd.h>

namespace dlf::apps {

std::vector<std::string> SplitCommaList(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) out.push_back(item);
  return out;
}

void ParseFlags(const char* tool, const char* usage, int* argc, char*** argv) {
  gflags::SetVersionString(DLF_VERSION);
  gflags::SetUsageMessage(usage);
  for (int i = 1; i < *argc; ++i) {
    const char* a = (*argv)[i];
    if (std::strcmp(a, "--help") == 0 || std::strcmp(a, "-help") == 0 ||
        std::strcmp(a, "--helpfull") == 0) {
      // Flags defined in files whose path contains the tool's name: its own .cc (the shared
      // pipeline flags are defined there too, by DLF_DEFINE_PIPELINE_FLAGS).
      gflags::ShowUsageWithFlagsRestrict((*argv)[0], (std::string(tool) + ".cc").c_str());
      std::exit(0);
    }
  }
  gflags::ParseCommandLineFlags(argc, argv, true);
}

void Fail(const std::string& tool, const std::string& message) {
  std::fprintf(stderr, "%s: error: %s\n", tool.c_str(), message.c_str());
  std::exit(1);
}

namespace {
const char* g_tool = "dlf";
[[noreturn]] void OnTerminate() {
  std::fprintf(
      stderr,
      "%s: error: unexpected failure in a worker thread (no result written for the current item)\n",
      g_tool);
  std::fflush(stderr);
  _exit(1);
}
}  // namespace

Status CatchAsStatus(const std::string& context, const std::function<Status()>& fn) {
  try {
    return fn();
  } catch (const std::bad_alloc&) {
    return Status::Error(context + ": out of memory");
  } catch (const std::exception& e) {
    return Status::Error(context + ": unexpected failure: " + e.what());
  }
}

int GuardedMain(const char* tool, int argc, char** argv, int (*body)(int, char**)) {
  g_tool = tool;
  std::set_terminate(OnTerminate);
  try {
    return body(argc, argv);
  } catch (const std::bad_alloc&) {
    Fail(tool,
         "out of memory (the input is too large for this machine; see --help for the size limits)");
  } catch (const cv::Exception& e) {
    Fail(tool, std::string("OpenCV failed: ") + e.what());
  } catch (const std::exception& e) {
    Fail(tool, std::string("unexpected failure: ") + e.what());
  } catch (...) {
    Fail(tool, "unexpected failure");
  }
}

}  // namespace dlf::apps
