dlf_add_module(calib DEPS dlf::core PRIVATE_DEPS nlohmann_json::nlohmann_json)
