dlf_add_module(densify DEPS dlf::core dlf::calib)
