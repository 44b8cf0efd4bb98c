// Helpers shared by the dlf-* tools: frame selection over a dataset root, error exits.
#pragma once

#include <dlf/core/status.h>

#include <functional>
#include <string>
#include <vector>

namespace dlf::apps {

/// Splits "000000,000003" into ids. Empty string -> empty list.
std::vector<std::string> SplitCommaList(const std::string& s);

/// Prints "<tool>: error: <message>" to stderr and exits with status 1.
[[noreturn]] void Fail(const std::string& tool, const std::string& message);

/// Runs a tool's body so that no failure aborts the process: an exception that escapes
/// `body` (std::bad_alloc, cv::Exception, any std::exception) and std::terminate (an exception
/// in a worker thread) end in "<tool>: error: ..." on stderr and exit status 1.
/// Calls `fn`; an exception it throws becomes an error Status "<context>: ..." (so that a batch
/// run with --keep_going can skip the item instead of ending).
Status CatchAsStatus(const std::string& context, const std::function<Status()>& fn);

int GuardedMain(const char* tool, int argc, char** argv, int (*body)(int, char**));

/// gflags parsing for a dlf-* tool: `--version` prints "<tool> version <project version>",
/// `--help` lists the tool's own flags only (not glog's and gflags' internals, and no source
/// path), and the usage line is `usage`. Without any argument the same help goes to stderr
/// with exit status 1, unless `usage_without_arguments` is false (tools that run on their
/// defaults). Removes the parsed flags from argc / argv.
void ParseFlags(const char* tool, const char* usage, int* argc, char*** argv,
                bool usage_without_arguments = true);

}  // namespace dlf::apps
