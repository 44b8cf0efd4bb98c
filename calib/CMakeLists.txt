dlf_add_module(calib DEPS dlf::core)
