dlf_add_module(synth DEPS dlf::core dlf::calib PRIVATE_DEPS nlohmann_json::nlohmann_json)
# Determinism across machines (generator.h): no fused multiply-add contraction in the generator.
target_compile_options(dlf_synth PRIVATE -ffp-contract=off)
