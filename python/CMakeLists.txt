# The Python module `deeplidarflow` (pybind11). Built into <build>/python so that
# PYTHONPATH=<build>/python finds it; installed into <prefix>/lib/python3/dist-packages
# (Debian's folder for /usr; for another prefix, put that folder on PYTHONPATH).
# NO_EXTRAS: no link-time optimisation (a serial, slow link for a thin wrapper).
pybind11_add_module(deeplidarflow_py MODULE NO_EXTRAS deeplidarflow_module.cc)
set_target_properties(deeplidarflow_py PROPERTIES OUTPUT_NAME deeplidarflow
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/python)
target_link_libraries(deeplidarflow_py PRIVATE dlf::dlf)
target_compile_definitions(deeplidarflow_py PRIVATE DLF_VERSION="${PROJECT_VERSION}")
target_compile_options(deeplidarflow_py PRIVATE ${DLF_WARNINGS})
install(TARGETS deeplidarflow_py LIBRARY DESTINATION lib/python3/dist-packages)
