#include "common/app_util.h"

#include <cstdio>
#include <cstdlib>
#include <sstream>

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

}  // namespace dlf::apps
