dlf_add_module(refinement DEPS dlf::core dlf::calib Ceres::ceres)
