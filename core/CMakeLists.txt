dlf_add_module(core DEPS ${OpenCV_LIBS} Eigen3::Eigen Threads::Threads PRIVATE_DEPS nlohmann_json::nlohmann_json OpenSSL::Crypto)
target_include_directories(dlf_core SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
