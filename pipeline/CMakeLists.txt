dlf_add_module(pipeline DEPS dlf::core dlf::calib dlf::network dlf::densify dlf::refinement
               PRIVATE_DEPS nlohmann_json::nlohmann_json)
# Where the default model is looked for (pipeline.h, DefaultModelCandidates): relative to the
# binary that holds the library (installed, or this build tree, which gets a copy of the
# models in the installed layout), and the install prefix chosen at configure time.
target_compile_definitions(dlf_pipeline PRIVATE DLF_INSTALL_PREFIX="${CMAKE_INSTALL_PREFIX}")
target_link_libraries(dlf_pipeline PRIVATE ${CMAKE_DL_LIBS})
file(GLOB dlf_model_files CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/models/*.safetensors)
if(dlf_model_files)
  install(FILES ${dlf_model_files} DESTINATION share/deeplidarflow/models)
  # configure_file (not file(COPY)): each model becomes a dependency of the configure step, so
  # a changed model file (a new default model pulled) re-runs CMake and refreshes the copy.
  foreach(f IN LISTS dlf_model_files)
    get_filename_component(name ${f} NAME)
    configure_file(${f} ${CMAKE_BINARY_DIR}/share/deeplidarflow/models/${name} COPYONLY)
  endforeach()
endif()
