dlf_add_module(pipeline DEPS dlf::core dlf::calib dlf::network dlf::densify dlf::refinement
               PRIVATE_DEPS nlohmann_json::nlohmann_json)
# Where the default model is looked for (pipeline.h, DefaultModelCandidates): the install
# prefix chosen at configure time and this source tree's models/ folder.
target_compile_definitions(dlf_pipeline PRIVATE
  DLF_INSTALL_PREFIX="${CMAKE_INSTALL_PREFIX}"
  DLF_SOURCE_MODELS_DIR="${PROJECT_SOURCE_DIR}/models")
file(GLOB dlf_model_files ${PROJECT_SOURCE_DIR}/models/*.safetensors)
if(dlf_model_files)
  install(FILES ${dlf_model_files} DESTINATION share/deeplidarflow/models)
endif()
