// Where the default model is found (pipeline.h: DefaultModelCandidates, ResolveModelPath).
#include <dlf/core/file_util.h>
#include <dlf/pipeline/pipeline.h>

#include <dlfcn.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>

#ifndef DLF_INSTALL_PREFIX
#define DLF_INSTALL_PREFIX "/usr/local"
#endif

namespace dlf::pipeline {
namespace {

namespace fs = std::filesystem;

constexpr const char* kModelDir = "share/deeplidarflow/models";
// File names of the default model, tried in this order in every location.
constexpr const char* kModelNames[] = {"default.safetensors", "deeplidarflow-default.safetensors"};

}  // namespace

namespace {
// Folder of the loaded file (executable or shared object) that holds this function.
std::string FolderOfThisCode() {
  Dl_info info{};
  if (dladdr(reinterpret_cast<const void*>(&FolderOfThisCode), &info) == 0 ||
      info.dli_fname == nullptr)
    return "";
  std::error_code ec;
  const fs::path p = fs::canonical(info.dli_fname, ec);
  return ec ? "" : p.parent_path().string();
}
}  // namespace

std::vector<std::string> DefaultModelCandidates() {
  std::vector<std::string> c;
  if (const char* env = std::getenv("DLF_MODEL"); env != nullptr && *env != '\0') c.push_back(env);
  std::vector<std::string> dirs;
  auto add_ancestors = [&](const fs::path& start) {
    fs::path p = start;
    for (int up = 0; up < 5 && !p.empty(); ++up, p = p.parent_path()) {
      const std::string d = (p / kModelDir).lexically_normal().string();
      if (std::find(dirs.begin(), dirs.end(), d) == dirs.end()) dirs.push_back(d);
      if (p == p.root_path()) break;
    }
  };
  if (const std::string lib = FolderOfThisCode(); !lib.empty()) add_ancestors(lib);
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) add_ancestors(exe.parent_path());
  const std::string configured =
      (fs::path(DLF_INSTALL_PREFIX) / kModelDir).lexically_normal().string();
  if (std::find(dirs.begin(), dirs.end(), configured) == dirs.end()) dirs.push_back(configured);
  for (const std::string& d : dirs)
    for (const char* name : kModelNames) c.push_back(d + "/" + name);
  return c;
}

Result<std::string> ResolveModelPath(const std::string& explicit_path) {
  if (!explicit_path.empty()) {
    if (!IsFile(explicit_path))
      return Status::Error(explicit_path + ": model file does not exist or is not a file");
    return explicit_path;
  }
  if (const char* env = std::getenv("DLF_MODEL"); env != nullptr && *env != '\0') {
    if (!IsFile(env))
      return Status::Error(std::string("DLF_MODEL=") + env + ": model file does not exist");
    return std::string(env);
  }
  std::string tried;
  for (const std::string& p : DefaultModelCandidates()) {
    if (IsFile(p)) return p;
    tried += (tried.empty() ? "" : ", ") + p;
  }
  return Status::Error("no default model found (tried " + tried +
                       "); name one with --model / PipelineOptions::model_path or $DLF_MODEL");
}

}  // namespace dlf::pipeline
