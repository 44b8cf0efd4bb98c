cmake_minimum_required(VERSION 3.22)
project(deeplidarflow VERSION 0.1.0 LANGUAGES CXX)

option(BUILD_SHARED_LIBS "Build the module libraries as shared libraries" ON)
option(DLF_BUILD_TESTS "Build the GoogleTest suites" ON)
option(DLF_BUILD_APPS "Build the dlf-* command-line tools" ON)
option(DLF_BUILD_EXAMPLES "Build the examples ladder" ON)
option(DLF_BUILD_BENCHMARKS "Build the benchmark programs" ON)
option(DLF_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(DLF_NATIVE_ARCH "Compile for the host CPU (-march=native)" ON)
option(DLF_BUILD_PYTHON "Build the Python module deeplidarflow (needs pybind11-dev, python3-dev)" ON)
option(DLF_BUILD_FUZZERS "Build the libFuzzer targets in fuzz/ (needs clang; instruments every library)" OFF)
option(DLF_TCMALLOC "Link the dlf-* tools and the benchmarks with tcmalloc (libgoogle-perftools-dev) when it is found" ON)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
# Installed tools and the Python module find the installed libraries relative to themselves,
# so an installed tree works wherever it is moved (bin/ -> ../lib, lib/python3/dist-packages/ -> ../..).
set(CMAKE_INSTALL_RPATH "$ORIGIN/../lib;$ORIGIN/../..")
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(DlfHelpers)

find_package(Threads REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgcodecs imgproc calib3d ximgproc optflow video)
find_package(Ceres 2 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenSSL REQUIRED COMPONENTS Crypto)
find_package(gflags REQUIRED)
find_package(glog REQUIRED)
find_package(dnnl CONFIG QUIET)

set(DLF_WARNINGS -Wall -Wextra)
if(DLF_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  # Under ASan, Eigen stops trusting malloc's 16-byte alignment and frees with its own
  # "handmade" scheme, which breaks on Eigen objects allocated inside the prebuilt libceres
  # (e.g. ceres::GradientChecker results). ASan's malloc is 16-byte aligned on x86-64, so keep
  # Eigen's normal (glibc) behaviour and stay ABI-compatible with Ceres.
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
  # The sanitizer pass also keeps the checks that the release builds turn off (DLF_CHECKED_BUILD).
  add_compile_definitions(DLF_CHECKED_BUILD=1)
  add_link_options(-fsanitize=address,undefined)
endif()
if(DLF_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "DLF_BUILD_FUZZERS needs clang (configure with CXX=clang++; scripts/fuzz.sh does)")
  endif()
  # Coverage instrumentation and the sanitizers for every library; the targets link libFuzzer.
  # -fno-sanitize-recover=all: every sanitizer report ends the run, so libFuzzer records it.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer -g
                      -fno-sanitize-recover=all)
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
  add_link_options(-fsanitize=address,undefined)
endif()
# The tools' allocator. A refinement level builds and frees about 0.6 M small Ceres objects; with
# glibc's malloc that is a quarter of a refinement's time, with tcmalloc a few percent
# (docs/defaults.md, "Refinement time"). Only executables link it (an allocator is the
# program's choice: the libraries and the Python module use whatever their host process has);
# not with the sanitizers, which bring their own.
set(DLF_TOOL_ALLOCATOR "")
if(DLF_TCMALLOC AND NOT DLF_SANITIZE AND NOT DLF_BUILD_FUZZERS)
  find_library(DLF_TCMALLOC_LIBRARY NAMES tcmalloc_minimal)
  if(DLF_TCMALLOC_LIBRARY)
    set(DLF_TOOL_ALLOCATOR "-Wl,--push-state,--no-as-needed" ${DLF_TCMALLOC_LIBRARY} "-Wl,--pop-state")
    message(STATUS "tools and benchmarks link tcmalloc: ${DLF_TCMALLOC_LIBRARY}")
  else()
    message(STATUS "tcmalloc not found (libgoogle-perftools-dev): the tools use the C library's malloc")
  endif()
endif()
# -march=native is applied to the network module only (network/CMakeLists.txt). Elsewhere the
# default ISA is kept on purpose: Debian's Ceres is built for generic x86-64, and Eigen types in
# its headers change layout (alignment) under AVX-512, which corrupts memory across the boundary.
if(DLF_NATIVE_ARCH)
  include(CheckCXXCompilerFlag)
  check_cxx_compiler_flag(-march=native DLF_HAS_MARCH_NATIVE)
endif()

# Modules, lowest layer first (ARCHITECTURE.md section 3).
add_subdirectory(core)
add_subdirectory(calib)
add_subdirectory(network)
add_subdirectory(densify)
add_subdirectory(refinement)
add_subdirectory(synth)
add_subdirectory(pipeline)

add_library(dlf INTERFACE)
add_library(dlf::dlf ALIAS dlf)
target_link_libraries(dlf INTERFACE dlf_core dlf_calib dlf_network dlf_densify dlf_refinement dlf_synth dlf_pipeline)
target_include_directories(dlf INTERFACE $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                         $<INSTALL_INTERFACE:include>)
set_target_properties(dlf PROPERTIES EXPORT_NAME dlf)

# Not under the sanitizers: the module would need the ASan runtime preloaded into python.
if(DLF_BUILD_PYTHON AND NOT DLF_BUILD_FUZZERS AND NOT DLF_SANITIZE)
  # Debian's interpreter (the one with python3-dev and numpy), unless the caller names another.
  if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(Python_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python interpreter of the module")
  endif()
  find_package(Python 3 COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG QUIET)
  if(Python_FOUND AND pybind11_FOUND)
    add_subdirectory(python)
  else()
    message(STATUS "Python module not built: needs python3-dev and pybind11-dev")
  endif()
endif()

if(DLF_BUILD_APPS)
  add_subdirectory(apps)
endif()
if(DLF_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(DLF_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()
if(DLF_BUILD_EXAMPLES AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/examples/CMakeLists.txt)
  add_subdirectory(examples)
endif()
if(DLF_BUILD_BENCHMARKS AND DLF_BUILD_APPS AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/benchmarks/CMakeLists.txt)
  add_subdirectory(benchmarks)
endif()

# Installation with a package config: find_package(deeplidarflow) -> dlf::dlf.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
install(TARGETS dlf dlf_core dlf_calib dlf_network dlf_densify dlf_refinement dlf_synth dlf_pipeline
        EXPORT deeplidarflowTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
foreach(m core calib network densify refinement synth pipeline)
  install(DIRECTORY ${m}/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
endforeach()
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/include)
  install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
endif()
install(EXPORT deeplidarflowTargets NAMESPACE dlf:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/deeplidarflow)
configure_package_config_file(cmake/deeplidarflowConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/deeplidarflowConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/deeplidarflow)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/deeplidarflowConfigVersion.cmake
  COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/deeplidarflowConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/deeplidarflowConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/deeplidarflow)
