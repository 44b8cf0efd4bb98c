file(GLOB app_common_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/common/*.cc)
add_library(dlf_app_common STATIC ${app_common_srcs})
target_include_directories(dlf_app_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dlf_app_common PUBLIC dlf::dlf gflags glog::glog nlohmann_json::nlohmann_json)
target_compile_definitions(dlf_app_common PRIVATE DLF_VERSION="${PROJECT_VERSION}")
dlf_add_apps()
# dlf-adapt is the Python tool network/training/adapt.py (PyTorch); the build tree gets a
# launcher that puts this build's Python module on PYTHONPATH. Not installed: it runs from a
# source checkout with python3-torch.
configure_file(${CMAKE_CURRENT_SOURCE_DIR}/dlf-adapt.in ${CMAKE_BINARY_DIR}/bin/dlf-adapt @ONLY
  FILE_PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE GROUP_READ GROUP_EXECUTE WORLD_READ
  WORLD_EXECUTE)
