find_package(GTest REQUIRED)
include(GoogleTest)
file(GLOB common_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/common/*.cc)
list(FILTER common_srcs EXCLUDE REGEX "_test\\.cc$")
add_library(dlf_test_common STATIC ${common_srcs})
target_include_directories(dlf_test_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dlf_test_common PUBLIC dlf::core GTest::gtest)
target_compile_definitions(dlf_test_common PRIVATE DLF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
foreach(d common core calib network densify refinement synth pipeline apps)
  dlf_add_tests(${d})
endforeach()

# The static-scene ground truth is checked against generated frames.
target_link_libraries(static_scene_test PRIVATE dlf::synth)
target_link_libraries(alignment_test PRIVATE dlf::synth)
target_link_libraries(ego_motion_test PRIVATE dlf::synth)

# Network parity (owned by the network module): the PyTorch reference writes the fixtures
# (network/FORMAT.md) into <build>/fixtures/parity, then the ParityTest.* cases compare against
# them. Without python3-torch the setup step prints SKIPPED and the parity tests skip visibly.
if(TARGET parity_test)
  set(DLF_PARITY_DIR ${CMAKE_BINARY_DIR}/fixtures/parity)
  target_compile_definitions(parity_test PRIVATE DLF_BUILD_DIR="${CMAKE_BINARY_DIR}")
  add_test(NAME network_parity_fixtures
    COMMAND sh -c "if ! /usr/bin/python3 -c 'import torch' 2>/dev/null; then echo 'SKIPPED: /usr/bin/python3 has no torch; parity fixtures not generated'; exit 0; fi; exec /usr/bin/python3 '${PROJECT_SOURCE_DIR}/network/training/make_parity_fixtures.py' --out '${DLF_PARITY_DIR}' --quiet")
  set_tests_properties(network_parity_fixtures PROPERTIES FIXTURES_SETUP dlf_parity_fixtures TIMEOUT 900)
  set(_parity_props ${CMAKE_CURRENT_BINARY_DIR}/parity_test_properties.cmake)
  file(WRITE ${_parity_props} "")
  foreach(t Graph128x256Optimised Graph192x320Optimised Graph128x256Reference RawPreprocessingResize64)
    file(APPEND ${_parity_props}
      "set_tests_properties(ParityTest.${t} PROPERTIES FIXTURES_REQUIRED dlf_parity_fixtures TIMEOUT 900 ENVIRONMENT \"DLF_SOURCE_DIR=${PROJECT_SOURCE_DIR};DLF_PARITY_FIXTURES=${DLF_PARITY_DIR}\")\n")
  endforeach()
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${_parity_props})
  # The same comparison with the shipped default model (issue #8: the native engine's output
  # with the shipped weights matches PyTorch's).
  set(DLF_SHIPPED_MODEL ${PROJECT_SOURCE_DIR}/models/deeplidarflow-default.safetensors)
  if(EXISTS ${DLF_SHIPPED_MODEL})
    set(DLF_PARITY_SHIPPED_DIR ${CMAKE_BINARY_DIR}/fixtures/parity_shipped)
    add_test(NAME network_parity_fixtures_shipped_model
      COMMAND sh -c "if ! /usr/bin/python3 -c 'import torch' 2>/dev/null; then echo 'SKIPPED: /usr/bin/python3 has no torch; parity fixtures not generated'; exit 0; fi; exec /usr/bin/python3 '${PROJECT_SOURCE_DIR}/network/training/make_parity_fixtures.py' --out '${DLF_PARITY_SHIPPED_DIR}' --weights '${DLF_SHIPPED_MODEL}' --quiet")
    set_tests_properties(network_parity_fixtures_shipped_model PROPERTIES FIXTURES_SETUP dlf_parity_shipped TIMEOUT 900)
    add_test(NAME parity_shipped_model
      COMMAND parity_test --gtest_filter=ParityTest.Graph128x256Optimised:ParityTest.Graph192x320Optimised:ParityTest.RawPreprocessingResize64)
    set_tests_properties(parity_shipped_model PROPERTIES FIXTURES_REQUIRED dlf_parity_shipped TIMEOUT 900
      ENVIRONMENT "DLF_SOURCE_DIR=${PROJECT_SOURCE_DIR};DLF_PARITY_FIXTURES=${DLF_PARITY_SHIPPED_DIR}")
  endif()
endif()

# The PyTorch reference and trainer (network/training) have their own unittest suite.
add_test(NAME python_training_unittests
  COMMAND sh -c "if ! /usr/bin/python3 -c 'import torch, cv2' 2>/dev/null; then echo 'SKIPPED: /usr/bin/python3 lacks torch or cv2'; exit 0; fi; exec /usr/bin/python3 -m unittest discover -s tests"
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/network/training)
set_tests_properties(python_training_unittests PROPERTIES TIMEOUT 900)

# The Python module (python/): its unittest suite against the module in the build tree.
if(TARGET deeplidarflow_py)
  add_test(NAME python_bindings
    COMMAND ${Python_EXECUTABLE} -m unittest -v test_bindings
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/python)
  set_tests_properties(python_bindings PROPERTIES TIMEOUT 600
    ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;DLF_BIN_DIR=${CMAKE_BINARY_DIR}/bin;DLF_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endif()

# Every command of the README's "Your own data" section runs as written on generated data
# (tests/apps/scripts/readme_own_data.py), the Python example with the module of this build.
if(DLF_BUILD_APPS AND TARGET deeplidarflow_py)
  add_test(NAME readme_own_data
    COMMAND ${Python_EXECUTABLE} tests/apps/scripts/readme_own_data.py ${CMAKE_BINARY_DIR}/bin
            ${CMAKE_BINARY_DIR}/python README.md
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(readme_own_data PROPERTIES TIMEOUT 600)
endif()

# dlf-adapt (network/training/adapt.py through build/bin/dlf-adapt) on generated frames, and
# the C++ pipeline on the weights it writes (tests/apps/scripts/dlf_adapt_end_to_end.py).
if(DLF_BUILD_APPS AND TARGET deeplidarflow_py)
  add_test(NAME dlf_adapt_end_to_end
    COMMAND /usr/bin/python3 tests/apps/scripts/dlf_adapt_end_to_end.py ${CMAKE_BINARY_DIR}/bin
            ${PROJECT_SOURCE_DIR}/models/deeplidarflow-default.safetensors
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(dlf_adapt_end_to_end PROPERTIES TIMEOUT 600)
endif()

# The documentation's tool commands name built tools and existing flags only
# (tests/apps/scripts/readme_commands.py; its self test makes sure a made-up flag is reported).
if(DLF_BUILD_APPS)
  set(_doc_files README.md densify/README.md network/training/README.md models/MODEL_CARD.md
      docs/architecture.md docs/benchmarking-onnxruntime.md docs/defaults.md docs/results.md
      docs/robustness.md docs/tf-checkpoints.md)
  add_test(NAME docs_tool_commands
    COMMAND sh -c "/usr/bin/python3 tests/apps/scripts/readme_commands.py --self_test '${CMAKE_BINARY_DIR}/bin' && exec /usr/bin/python3 tests/apps/scripts/readme_commands.py '${CMAKE_BINARY_DIR}/bin' ${_doc_files}"
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(docs_tool_commands PROPERTIES TIMEOUT 300)
endif()
