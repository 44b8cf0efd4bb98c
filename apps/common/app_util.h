// Helpers shared by the dlf-* tools: frame selection over a dataset root, error exits.
#pragma once

#include <string>
#include <vector>

namespace dlf::apps {

/// Splits "000000,000003" into ids. Empty string -> empty list.
std::vector<std::string> SplitCommaList(const std::string& s);

/// Prints "<tool>: error: <message>" to stderr and exits with status 1.
[[noreturn]] void Fail(const std::string& tool, const std::string& message);

}  // namespace dlf::apps
