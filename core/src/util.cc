#include <dlf/core/util.h>

#include <dlfcn.h>

namespace dlf {

bool TcmallocIsTheAllocator() {
  // gperftools defines malloc as an alias of tc_malloc: both names resolve to one address when
  // it is the allocator that everything in the process uses.
  void* const tc = dlsym(RTLD_DEFAULT, "tc_malloc");
  return tc != nullptr && tc == dlsym(RTLD_DEFAULT, "malloc");
}

}  // namespace dlf
