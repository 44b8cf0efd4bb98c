dlf_add_module(core DEPS ${OpenCV_LIBS} Eigen3::Eigen Threads::Threads nlohmann_json::nlohmann_json PRIVATE_DEPS OpenSSL::Crypto)
target_include_directories(dlf_core SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
