# libFuzzer targets, one per reader of untrusted bytes (scripts/fuzz.sh builds and runs them).
set(DLF_FUZZ_TARGETS kitti_png pfm flo velodyne ply pcd rig calibration safetensors tf_bundle summary_json)
foreach(t ${DLF_FUZZ_TARGETS})
  add_executable(fuzz_${t} fuzz_${t}.cc)
  target_link_libraries(fuzz_${t} PRIVATE dlf::dlf)
  target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
endforeach()
list(TRANSFORM DLF_FUZZ_TARGETS PREPEND fuzz_ OUTPUT_VARIABLE _fuzz_exes)
add_custom_target(fuzz_all DEPENDS ${_fuzz_exes})
