#include "common/app_util.h"

#include <gflags/gflags.h>
#include <opencv2/core.hpp>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <iterator>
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

namespace {

// The usage line and the tool's own flags (those defined in a file named <tool>.cc: its own,
// where DLF_DEFINE_PIPELINE_FLAGS puts the shared pipeline flags too), sorted by name, in
// gflags' "-name (help) type: T default: V" form, without the build machine's source path.
void PrintHelp(const char* tool, const char* usage, std::FILE* to) {
  std::fprintf(to, "%s: %s\n\n  Flags:\n", tool, usage);
  std::vector<gflags::CommandLineFlagInfo> flags;
  gflags::GetAllFlags(&flags);
  const std::string own = std::string("/") + tool + ".cc";
  for (const gflags::CommandLineFlagInfo& f : flags) {
    const std::string& file = f.filename;
    if (file.size() < own.size() || file.compare(file.size() - own.size(), own.size(), own) != 0)
      continue;
    const std::string quote = f.type == "string" ? "\"" : "";
    std::fprintf(to, "    -%s (%s) type: %s default: %s%s%s\n", f.name.c_str(),
                 f.description.c_str(), f.type.c_str(), quote.c_str(), f.default_value.c_str(),
                 quote.c_str());
  }
}

}  // namespace

void ParseFlags(const char* tool, const char* usage, int* argc, char*** argv,
                bool usage_without_arguments) {
  gflags::SetVersionString(DLF_VERSION);
  gflags::SetUsageMessage(usage);
  for (int i = 1; i < *argc; ++i) {
    const char* a = (*argv)[i];
    // gflags' own help forms would print every flag with the build machine's source path.
    static const char* const kHelp[] = {"--help",    "-help",       "--helpfull",
                                        "-helpfull", "--helpshort", "-helpshort"};
    if (std::any_of(std::begin(kHelp), std::end(kHelp),
                    [a](const char* h) { return std::strcmp(a, h) == 0; })) {
      PrintHelp(tool, usage, stdout);
      std::exit(0);
    }
  }
  if (*argc == 1 && usage_without_arguments) {  // nothing asked: say how to ask
    PrintHelp(tool, usage, stderr);
    std::exit(1);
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
