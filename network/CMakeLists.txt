find_package(OpenMP REQUIRED COMPONENTS CXX)
dlf_add_module(network DEPS dlf::core PRIVATE_DEPS nlohmann_json::nlohmann_json OpenMP::OpenMP_CXX)
if(dnnl_FOUND)
  target_link_libraries(dlf_network PRIVATE DNNL::dnnl)
  target_compile_definitions(dlf_network PRIVATE DLF_HAVE_DNNL=1)
endif()
# TensorFlow checkpoint import (tf_bundle*.cc): Snappy-compressed .index blocks. Debian 12's
# libsnappy-dev ships no CMake config, so it is found by library and header.
find_library(SNAPPY_LIBRARY snappy REQUIRED)
find_path(SNAPPY_INCLUDE_DIR snappy.h REQUIRED)
target_include_directories(dlf_network PRIVATE ${SNAPPY_INCLUDE_DIR})
target_link_libraries(dlf_network PRIVATE ${SNAPPY_LIBRARY})
# The engine's kernels are compiled for the host CPU (AVX-512 on the development machines);
# PRIVATE, so that no other module or consumer inherits the flag (see the top-level CMakeLists).
if(DLF_HAS_MARCH_NATIVE)
  target_compile_options(dlf_network PRIVATE -march=native)
endif()
