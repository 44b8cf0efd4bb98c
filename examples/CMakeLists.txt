# The examples ladder: one program per examples/NN_name.cc, each showing one idea of the public
# API (include <dlf/dlf.h>, link dlf::dlf). Every example generates its own small synthetic data,
# so each one is also run as a test (label "examples").
file(GLOB example_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/[0-9][0-9]_*.cc)
foreach(src ${example_srcs})
  get_filename_component(n ${src} NAME_WE)
  add_executable(${n} ${src})
  target_link_libraries(${n} PRIVATE dlf::dlf)
  target_compile_options(${n} PRIVATE ${DLF_WARNINGS})
  set_target_properties(${n} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin/examples)
  if(DLF_BUILD_TESTS)
    set(work ${CMAKE_CURRENT_BINARY_DIR}/run_${n})
    file(MAKE_DIRECTORY ${work})
    add_test(NAME example_${n} COMMAND ${n} ${work})
    set_tests_properties(example_${n} PROPERTIES LABELS examples TIMEOUT 300
      ENVIRONMENT "DLF_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
  endif()
endforeach()
