dlf_add_module(synth DEPS dlf::core dlf::calib)
