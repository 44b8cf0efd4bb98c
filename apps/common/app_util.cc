#include "common/app_util.h"

#include <opencv2/core.hpp>

#include <cstdio>
#include <cstdlib>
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

void Fail(const std::string& tool, const std::string& message) {
  std::fprintf(stderr, "%s: error: %s\n", tool.c_str(), message.c_str());
  std::exit(1);
}

namespace {
const char* g_tool = "dlf";
[[noreturn]] void OnTerminate() {
  std::fprintf(stderr, "%s: error: unexpected failure in a worker thread (no result written for the current item)\n",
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
    Fail(tool, "out of memory (the input is too large for this machine; see --help for the size limits)");
  } catch (const cv::Exception& e) {
    Fail(tool, std::string("OpenCV failed: ") + e.what());
  } catch (const std::exception& e) {
    Fail(tool, std::string("unexpected failure: ") + e.what());
  } catch (...) {
    Fail(tool, "unexpected failure");
  }
}

}  // namespace dlf::apps
