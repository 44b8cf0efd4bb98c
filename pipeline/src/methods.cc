// Method names, labels and lists (pipeline.h).
#include <dlf/pipeline/pipeline.h>

#include <set>
#include <sstream>

namespace dlf::pipeline {

const char* MethodName(Method method) {
  switch (method) {
    case Method::kNetwork:
      return "network";
    case Method::kNetworkRefined:
      return "network_refined";
    case Method::kConventional:
      return "conventional";
    case Method::kConventionalRefined:
      return "conventional_refined";
  }
  return "?";
}

const char* MethodLabel(Method method) {
  switch (method) {
    case Method::kNetwork:
      return "network";
    case Method::kNetworkRefined:
      return "network + refined";
    case Method::kConventional:
      return "conventional";
    case Method::kConventionalRefined:
      return "conventional + refined";
  }
  return "?";
}

std::vector<Method> AllMethods() {
  return {Method::kNetwork, Method::kNetworkRefined, Method::kConventional,
          Method::kConventionalRefined};
}

bool NeedsNetwork(Method method) {
  return method == Method::kNetwork || method == Method::kNetworkRefined;
}

Result<std::vector<Method>> ParseMethods(const std::string& comma_list) {
  if (comma_list == "all") return AllMethods();
  std::vector<Method> out;
  std::stringstream ss(comma_list);
  std::string item;
  std::set<std::string> seen;
  const std::string valid = "network, network_refined, conventional, conventional_refined or all";
  if (comma_list.empty()) return Status::Error("methods: empty list (expected " + valid + ")");
  while (std::getline(ss, item, ',')) {
    if (item.empty()) return Status::Error("methods: empty entry in '" + comma_list + "'");
    if (!seen.insert(item).second) return Status::Error("methods: '" + item + "' given twice");
    bool found = false;
    for (Method m : AllMethods())
      if (item == MethodName(m)) {
        out.push_back(m);
        found = true;
      }
    if (!found)
      return Status::Error("methods: unknown method '" + item + "' (expected " + valid + ")");
  }
  if (!comma_list.empty() && comma_list.back() == ',')
    return Status::Error("methods: empty entry in '" + comma_list + "'");
  return out;
}

}  // namespace dlf::pipeline
