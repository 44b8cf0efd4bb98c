# dlf_add_module(<name> DEPS <targets...>)
#   Builds the library dlf_<name> (alias dlf::<name>) from <name>/src/*.cc.
#   Public headers live in <name>/include/dlf/<name>/, internal headers in <name>/src/.
function(dlf_add_module name)
  cmake_parse_arguments(ARG "" "" "DEPS;PRIVATE_DEPS" ${ARGN})
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
  add_library(dlf_${name} ${srcs})  # shared or static: BUILD_SHARED_LIBS
  add_library(dlf::${name} ALIAS dlf_${name})
  # Shared libraries carry the project version (libdlf_core.so.0.1.0) and the SOVERSION
  # major.minor (libdlf_core.so.0.1): a 0.x library makes no ABI promise between minor releases.
  set_target_properties(dlf_${name} PROPERTIES EXPORT_NAME ${name} VERSION ${PROJECT_VERSION}
                                               SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})
  target_include_directories(dlf_${name}
    PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>
    PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
  target_link_libraries(dlf_${name} PUBLIC ${ARG_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  target_compile_options(dlf_${name} PRIVATE ${DLF_WARNINGS})
endfunction()

# dlf_add_tests(<dir>): one GoogleTest executable per <dir>/*_test.cc, registered with CTest.
function(dlf_add_tests dir)
  file(GLOB tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/*_test.cc)
  foreach(t ${tests})
    get_filename_component(n ${t} NAME_WE)
    add_executable(${n} ${t})
    # A test links only its own module (and what that module depends on), so that work in
    # progress in one module does not break the tests of another; tests/apps link everything.
    if(TARGET dlf_${dir})
      target_link_libraries(${n} PRIVATE dlf::${dir})
    else()
      target_link_libraries(${n} PRIVATE dlf::dlf)
    endif()
    target_link_libraries(${n} PRIVATE dlf_test_common GTest::gtest_main GTest::gmock)
    target_compile_options(${n} PRIVATE ${DLF_WARNINGS})
    gtest_discover_tests(${n} DISCOVERY_TIMEOUT 60
      PROPERTIES ENVIRONMENT "DLF_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
  endforeach()
endfunction()

# dlf_add_apps(): one executable per apps/*.cc named after the file (dlf-<verb>).
function(dlf_add_apps)
  file(GLOB apps CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/dlf-*.cc)
  foreach(a ${apps})
    get_filename_component(n ${a} NAME_WE)
    add_executable(${n} ${a})
    target_link_libraries(${n} PRIVATE dlf::dlf dlf_app_common gflags glog::glog ${DLF_TOOL_ALLOCATOR})
    target_compile_options(${n} PRIVATE ${DLF_WARNINGS})
    install(TARGETS ${n} RUNTIME DESTINATION bin)
  endforeach()
endfunction()
