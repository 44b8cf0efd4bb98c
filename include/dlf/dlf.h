// DeepLiDARFlow-native: one header for the whole public API (every module's public headers).
//
//   #include <dlf/dlf.h>      and link the CMake target dlf::dlf (find_package(deeplidarflow)).
//
// Start with dlf/pipeline/mapping.h (SceneFlowEstimator: images + LiDAR scans + calibration in,
// scene flow and 3D motion out) or dlf/pipeline/pipeline.h (Pipeline on prepared FrameInputs).
#pragma once

// core
#include <dlf/core/camera.h>
#include <dlf/core/dataset.h>
#include <dlf/core/file_util.h>
#include <dlf/core/flo.h>
#include <dlf/core/frame_source.h>
#include <dlf/core/hash.h>
#include <dlf/core/kitti_png.h>
#include <dlf/core/kitti_scene_flow.h>
#include <dlf/core/lidar_scan.h>
#include <dlf/core/metrics.h>
#include <dlf/core/metrics_report.h>
#include <dlf/core/pfm.h>
#include <dlf/core/ply.h>
#include <dlf/core/statistics.h>
#include <dlf/core/status.h>
#include <dlf/core/types.h>
#include <dlf/core/util.h>
#include <dlf/core/velodyne.h>
#include <dlf/core/visualization.h>
// calib
#include <dlf/calib/camera.h>
#include <dlf/calib/kitti_calib.h>
#include <dlf/calib/projection.h>
#include <dlf/calib/rig.h>
#include <dlf/calib/scene_flow_3d.h>
#include <dlf/synth/dataset_writer.h>
#include <dlf/synth/generator.h>
#include <dlf/synth/lidar_sampling.h>
#include <dlf/synth/lidar_sim.h>
#include <dlf/synth/random.h>
// network
#include <dlf/network/deeplidarflow.h>
#include <dlf/network/ops.h>
#include <dlf/network/safetensors.h>
#include <dlf/network/tensor.h>
#include <dlf/network/tf_bundle.h>
#include <dlf/network/tf_convert.h>
#include <dlf/network/weights.h>
// densify
#include <dlf/densify/densify.h>
#include <dlf/densify/mono_lidar_flow.h>
#include <dlf/densify/optical_flow.h>
// refinement
#include <dlf/refinement/ego_motion.h>
#include <dlf/refinement/refinement.h>
// synth
// pipeline
#include <dlf/pipeline/demo_weights.h>
#include <dlf/pipeline/mapping.h>
#include <dlf/pipeline/method_evaluator.h>
#include <dlf/pipeline/output.h>
#include <dlf/pipeline/pipeline.h>
