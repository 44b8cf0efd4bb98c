// Ceres variational refinement of a dense scene-flow estimate, anchored to the LiDAR.
//
// Unknowns: per pixel of frame t, the 4-vector x = (u, v, d0, d1) (SceneFlow convention:
// flow t -> t+1 in pixels, disparities in pixels, d1 on frame t's grid). Energy:
//
//   E(x) = sum_p  w_occ(p) * rho_photo( [ (I1(p+w) - I0(p)) / sqrt(|grad I0(p)|^2 + zeta^2),
//                                        gamma * (grad I1(p+w) - grad I0(p)) ] )   photometric
//        + sum_i  lambda_d0 * rho_anchor0( d0(p_i) - D0_i )                LiDAR at t (points)
//        + sum_p  lambda_d0_dense * c0(p) * rho_anchor0( d0(p) - D0dense(p) ) LiDAR at t
//        (densified)
//        + sum_p  lambda_d1 * c1(p+w_init) * rho_anchor1( d1(p) - D1dense(p+w) )  LiDAR at t+1
//        + sum_pq lambda_sf * g_pq * rho_smooth_flow( w(p) - w(q) )
//        + sum_pq lambda_s * g_pq * rho_smooth_disp( d0(p)-d0(q), s_d * ((d1-d0)(p)-(d1-d0)(q)) )
//        + sum_p  lambda_prior * c_init(p) * |x(p) - x_init(p)|^2                  weak prior
//        + [ego-motion pull, optional: sum over static pixels of
//           lambda_ego * |(u, v, d1)(p) - (u, v, d1)_rigid(p)|^2 through a robust loss]
//
// where w = (u, v), I0/I1 are grey images in [0, 1] (bicubic interpolation of I1, its
// gradients and of D1dense/c1 with ceres::BiCubicInterpolator), g_pq =
// exp(-alpha*|I0(p)-I0(q)|^beta) is the edge-aware weight of the 4-neighbour pair (p, q) (max over
// R, G, B of the absolute difference, in [0, 1]), D1dense is the t+1 LiDAR densified on I1 (on
// frame t+1's grid) with confidence c1 in [0, 1], and w_occ is 0 for pixels whose target falls
// outside I1 or that are occluded according to a forward z-buffer of the current estimate (a pixel
// whose target is also reached by a pixel with a larger d1, i.e. nearer, by more than
// `occlusion_disparity_margin`). Every robust term is lambda * rho_a(e) with rho_a the Cauchy loss
// of scale a (in the units of the unweighted residual e: pixels of flow or disparity, or normalised
// grey levels), implemented as a ceres::ScaledLoss; the edge-aware and confidence weights multiply
// lambda per block.
//
// Solver: coarse-to-fine over `levels` pyramid levels (factor 2). At each level the unknowns
// start from init_l + upsample(x_{l-1} - init_{l-1}) (the coarse correction added to the
// full-detail initial estimate), the problem is solved with Levenberg-Marquardt and the linear
// solver of `linear_solver`, and the occlusion weights are re-estimated between levels.
// The ego-motion is estimated from the initial flow at the frame-t LiDAR points
// (EstimateEgoMotionFromSceneFlow, PnP RANSAC), then refined against the images
// (RefinePhotometricEgoMotion, RefinementOptions::ego_motion_photometric): polished from it
// where most of the flow agrees with it, searched from it and from no motion where little
// does. After the finest level, flow selection
// (RefinementOptions::flow_selection) lets each pixel keep the refined, the initial or the
// ego-motion flow, whichever has the lowest window-averaged photometric cost.
#pragma once

#include <dlf/calib/camera.h>
#include <dlf/core/status.h>
#include <dlf/core/types.h>
#include <dlf/refinement/ego_motion.h>

#include <opencv2/core.hpp>

#include <string>
#include <variant>
#include <vector>

namespace dlf::refinement {

enum class LinearSolver {
  kCgnrJacobi,           ///< ceres CGNR with Jacobi preconditioner (iterative, low memory)
  kSparseNormalCholesky  ///< ceres SPARSE_NORMAL_CHOLESKY (SuiteSparse), exact steps, more memory
};

struct RefinementOptions {
  // --- Energy weights (dimensionless multipliers of squared residuals) -------------------
  double photometric_weight = 1.0;  ///< brightness term weight; <= 0 disables the photometric term
  double gradient_weight =
      1.0;  ///< gamma: gradient-constancy residual scale (relative to brightness)
  /// zeta in the normalisation sqrt(|grad I0|^2 + zeta^2), grey units [0,1]/px; a smaller zeta
  /// amplifies brightness differences in flat regions. Default 0.1 (docs/defaults.md).
  double photometric_zeta = 0.1;
  double photometric_loss_scale = 1.0;  ///< Cauchy scale of the normalised photometric residual
  double anchor_d0_weight = 16.0;       ///< lambda_d0 at each frame-t LiDAR point; <= 0 disables
  double anchor_d0_loss_scale = 1.0;  ///< Cauchy scale (pixels of disparity), points and dense map
  /// lambda_d0_dense of the densified frame-t LiDAR (times its confidence); <= 0 disables.
  /// Default 4, with anchor_d0_weight 16 (docs/defaults.md, "Anchor weights").
  double anchor_d0_dense_weight = 4.0;
  double anchor_d1_weight = 1.0;  ///< lambda_d1 of the densified t+1 LiDAR anchor; <= 0 disables
  double anchor_d1_loss_scale = 1.0;  ///< Cauchy scale (pixels of disparity)
  /// Whether the d1 anchor may move the flow (its derivative through D1dense(p + w) in u, v).
  /// Default false (docs/defaults.md).
  bool anchor_d1_moves_flow = false;
  double smooth_weight = 2.0;  ///< lambda_s of the 4-neighbour disparity smoothness; <= 0 disables
  double smooth_flow_weight = 2.0;  ///< lambda_s of the 4-neighbour flow smoothness; <= 0 disables
  double smooth_alpha = 5.0;        ///< alpha of g = exp(-alpha * |dI|^beta), |dI| in [0, 1]
  double smooth_beta = 1.0;         ///< beta of the edge weight
  double smooth_flow_loss_scale = 1.0;   ///< Cauchy scale of a flow difference (pixels)
  double smooth_disp_loss_scale = 2.0;   ///< Cauchy scale of a disparity difference (pixels)
  double smooth_scene_flow_scale = 1.0;  ///< s_d: weight of the (d1 - d0) difference relative to d0
  double prior_weight = 0.02;  ///< lambda_prior, pull towards the initial estimate (per channel)
  double occlusion_disparity_margin = 0.5;  ///< pixels of d1 by which a nearer pixel occludes
  // --- Ego-motion term -----------------------------------------------------------------------
  bool use_ego_motion = true;  ///< estimate the camera motion and pull static pixels to it (default
                               ///< true; docs/defaults.md)
  double ego_motion_weight = 0.5;  ///< lambda_ego
  double ego_motion_inlier_px =
      1.5;  ///< a pixel is "static" when its init flow is within this of the rigid flow
  /// Refine the camera motion against the images (RefinePhotometricEgoMotion: searched from the
  /// initial flow's PnP motion and from no motion, or only polished from the PnP motion; the
  /// two options below) instead of trusting the initial flow: a flow that is
  /// wrong at many LiDAR points gives a wrong motion, and every static pixel inherits it. The
  /// scene model's check of the motion (min_ego_inlier_fraction) then counts the LiDAR points
  /// whose image patch agrees under it. Default true (docs/defaults.md).
  bool ego_motion_photometric = true;
  /// ... searched from no motion and from the flow's motion (coarse to fine) when fewer than
  /// this share of the usable frame-t LiDAR points agree with the flow's motion (within 1.5 px,
  /// EgoMotionOptions::inlier_flow_px); where more agree, the flow's motion is kept, or only
  /// polished (ego_motion_photometric_polish). 1 = always search. Default 0.5
  /// (docs/defaults.md).
  double ego_motion_photometric_below = 0.5;
  /// Polish a kept flow's motion against the images: RefinePhotometricEgoMotion from it alone
  /// at full resolution (levels = 1), which stays in its basin where a search from other starts
  /// can reach a large moving object's motion. Needs ego_motion_photometric. Default true
  /// (docs/defaults.md, "Photometric ego-motion: polish the flow's motion").
  bool ego_motion_photometric_polish = true;
  /// Needs the ego-motion: pixels whose rigid target (the estimated camera motion applied at
  /// their initial d0) lies within this many pixels of the image border, or outside it, start
  /// from the rigid flow and d1 instead of the initial ones: the flow of points that leave the
  /// image is unreliable (a classical flow underestimates it), and nothing in the image can
  /// correct it there. 0 = off. Default 30 (docs/defaults.md).
  double border_rigid_px = 30.0;
  /// ... and only where that rigid flow is at least this long (pixels; default 0) ...
  double border_rigid_min_flow_px = 0.0;
  /// ... and a frame-t LiDAR point lies within this many pixels (far from every point, as
  /// above a ring LiDAR's top beam, d0 is extrapolated and the initial flow is what corrects it
  /// through motion stereo). Default 30 (docs/defaults.md).
  double border_rigid_max_lidar_distance_px = 30.0;
  // --- Scene model: static background and rigid objects (docs/defaults.md) ---------------
  /// Segment frame t into static background, rigidly moving objects and free pixels, and solve
  /// static and object pixels in the rigid parameterisation: one unknown d0 per pixel plus
  /// one shared 6-DoF motion per segment (the camera motion for the background), flow and d1
  /// induced. Needs a successful ego-motion estimate; otherwise (too few LiDAR points or
  /// inliers, a mostly dynamic scene, a static camera) the free model runs and
  /// Summary::scene_model_note says why. Default true.
  bool scene_model = true;
  /// Log-odds that a pixel is static before any evidence (driving scenes are mostly static).
  /// Default 1 (docs/defaults.md).
  double static_prior_logodds = 1.0;
  /// Scale (pixels) of the disagreement between the initial flow and the ego-motion's rigid
  /// flow: evidence log-odds 2 - 0.5 (e / scale)^2, clamped to [-3, 2].
  double static_flow_px = 1.5;
  /// Scale (pixels) of the disagreement between the rigid d1 and the densified t+1 LiDAR at the
  /// rigid target (at least 5 % of d1): log-odds 1.5 - 0.5 (e / scale)^2 in [-3, 1.5], times
  /// the LiDAR confidence there.
  double static_disparity_px = 1.0;
  /// Scale of the photometric evidence: log-odds (C_init - C_rigid) / scale in [-3, 3], C the
  /// 5x5-window mean of the energy's per-pixel photometric cost of each flow.
  double static_photometric_scale = 0.05;
  /// Discount of the flow evidence against static (the two terms above, where negative) when
  /// the rigid flow explains the images better: multiplied by clamp(1 - P / scale, 0, 1), P the
  /// photometric log-odds in (0, 3]; dropped where the rigid target leaves the image (the
  /// photometric evidence is then 0). 0 = no discount. Default 1 (docs/defaults.md).
  double static_explained_scale = 1.0;
  /// Motion stereo (the depth the initial flow and the camera motion give, fused with the
  /// LiDAR's d0 by inverse variance, flow noise 0.5 static_flow_px) moves a pixel's d0 only where
  /// the initial flow explains the images better than the rigid flow of the LiDAR's d0 under the
  /// camera motion (5x5-window mean of the energy's photometric cost): a flow that is wrong along
  /// the epipolar line gives a wrong depth that the images contradict. Default true (the pipeline
  /// turns it off for conventional + refined: PipelineOptions::conventional_motion_stereo_gate;
  /// docs/defaults.md).
  bool motion_stereo_photometric_gate = true;
  /// ... only where the LiDAR pins d0 (anchor confidence at least this; elsewhere motion stereo
  /// is not gated). 0 = everywhere. Default 0 (docs/defaults.md).
  double motion_stereo_gate_min_confidence = 0.0;
  /// ... only within this many pixels (input resolution) of a frame-t LiDAR point; farther
  /// (above a ring LiDAR's top beam, in a scan's wide gaps) d0 is an extrapolation and motion
  /// stereo is not gated. 0 = everywhere. Default 30 (docs/defaults.md).
  double motion_stereo_gate_max_lidar_distance_px = 30.0;
  /// Edge-aware smoothing of the log-odds (cv::ximgproc fast global smoother guided by I0):
  /// lambda of the smoother; 0 = none.
  double static_smoothing = 30.0;
  /// Fit a rigid motion to each moving segment (else all moving pixels use the free model).
  /// A segment whose motion is within object_static_speed_m of the camera's becomes static
  /// background; one faster than object_max_speed_m per frame, or whose motion the solve moves
  /// by more than object_max_refit_m at its centroid, goes back to the free model.
  bool rigid_objects = true;
  /// Own displacement (metres per frame, camera motion removed) below which a segment is
  /// static background after all. Default 0.1.
  double object_static_speed_m = 0.1;
  /// Largest own displacement of a rigid object, metres per frame (3 m: about 100 km/h at
  /// 10 Hz). Default 3.
  double object_max_speed_m = 3.0;
  /// Largest change the solve may make to an object's position at t+1 (metres, at its
  /// centroid) against its RANSAC fit. Default 0.5.
  double object_max_refit_m = 0.5;
  /// A fitted object stays only where its motion explains the images better than the camera
  /// motion: over its segment, the photometric cost of the rigid flow it induces must be below
  /// (1 - this) times that of the camera motion's rigid flow (both from the initial d0); else
  /// the segment is static background whose initial flow was wrong. Negative = off. Default
  /// 0.1 (docs/defaults.md).
  double object_min_photometric_gain = 0.1;
  /// Pixels that are neither static nor part of an accepted rigid object (the free pixels)
  /// are given to the static background instead of the free (u, v, d0, d1) model, subject to
  /// free_to_static_min_confidence. Default true (docs/defaults.md; the pipeline turns it off
  /// for network + refined: PipelineOptions::network_free_to_static).
  bool free_to_static = true;
  /// With free_to_static: only the free pixels whose anchor confidence (the densified lidar0's,
  /// exp(-geodesic distance / 8) for geonn) is at least this go static; 0 = all free pixels.
  /// Must lie in [0, 1]. Default 0.2 (docs/defaults.md).
  double free_to_static_min_confidence = 0.2;
  /// With free_to_static: only the free pixels whose static probability is at least this go
  /// static (the clearly moving ones stay free); 0 = no such condition. Must lie in [0, 0.5].
  /// Default 0 (docs/defaults.md).
  double free_to_static_min_probability = 0.0;
  /// Pixels of rigid objects and free pixels whose point lies within this height (metres) of
  /// the ground plane (fitted to the static LiDAR points below the camera) go static: the road
  /// under a car does not move with it, nor its shadow. 0 = off. Must be >= 0. Default 0.1
  /// (docs/defaults.md).
  double ground_is_static_m = 0.1;
  int object_min_pixels =
      300;  ///< smallest moving segment fitted as a rigid body (full-resolution pixels)
  /// Moving segments with at least this many frame-t LiDAR points are fitted to them; smaller
  /// ones to sampled pixels with their initial d0.
  int object_min_lidar_points = 8;
  double object_inlier_px = 1.5;  ///< RANSAC reprojection threshold of an object's motion (pixels)
  /// An object's motion is accepted when this share of its correspondences are inliers and the
  /// median disagreement with the initial flow over its pixels is below 2 object_inlier_px.
  double object_min_inlier_fraction = 0.5;
  /// Scene-model fallback: the ego-motion must agree with this share of the usable LiDAR points
  /// (their initial flow within ego_motion_inlier_px of the rigid flow or, with
  /// ego_motion_photometric, their image patch within its inlier_grey).
  double min_ego_inlier_fraction = 0.3;
  /// Scene-model fallback: when the camera translation moves the frame-t LiDAR points by less
  /// than this in the image (median, pixels), the camera counts as static (motion stereo is
  /// degenerate).
  double min_parallax_px = 1.0;
  /// Let the motions vary in the solve (photometric and LiDAR terms of all their pixels refine
  /// them); false keeps the RANSAC motions fixed.
  bool solve_motions = true;
  // --- Flow selection (after the solve) ----------------------------------------------------
  /// After the solve, each pixel takes the candidate flow that explains the images best: the
  /// photometric cost of the energy (robust brightness and gradient constancy, the same
  /// normalisation), averaged over a (2r+1)^2 window at full resolution, is compared for the
  /// refined flow, the initial flow and (flow_selection_rigid) the ego-motion flow; the lowest
  /// wins (ties: refined). d0 stays refined; d1 stays refined unless the rigid candidate wins.
  /// A guard against the smoothness and LiDAR terms dragging a correct flow off its data.
  bool flow_selection = true;
  int flow_selection_radius =
      2;  ///< r of the comparison window, pixels at full resolution (0 = per pixel)
  /// Also offer the rigid flow of the estimated ego-motion at the refined d0 (with its d1) as a
  /// candidate (needs use_ego_motion and a successful estimate): static background whose
  /// initial flow is a large-displacement failure gets the flow the camera motion implies.
  bool flow_selection_rigid = true;
  /// The rigid candidate is offered only where the densified t+1 LiDAR at the rigid target
  /// agrees with the rigid d1 within max(this, 5 % of d1) pixels (a static point is where the
  /// motion puts it, at the depth it predicts); everywhere when there is no t+1 LiDAR.
  float flow_selection_rigid_disparity_px = 1.0f;
  /// Free model (no scene model): when the returned flow's photometric energy (the per-pixel
  /// photometric cost summed at full resolution) exceeds the initial flow's, return the initial
  /// flow and d1 with the refined d0 (Summary::photometric_guard_used). Default true.
  bool photometric_guard = true;
  // --- Solver ----------------------------------------------------------------------------------
  int levels = 3;  ///< pyramid levels (1 = full resolution only), each halves H and W
  /// Finest level that is solved (0 = full resolution). Levels finer than this are not solved:
  /// they get their initial estimate plus the bilinearly upsampled correction of this level,
  /// so the initial estimate's full-resolution detail is kept while the LiDAR/photometric
  /// correction is computed on fewer pixels (level 1 has a quarter of the residual blocks).
  /// Clamped to the coarsest level actually built (so levels = 1 always solves full resolution).
  int finest_level = 1;
  /// At the levels finer than finest_level, take the fine detail of d0 from the LiDAR anchors
  /// (the densified lidar0, blended with the initial d0 by its confidence) instead of from the
  /// initial d0 alone: d0 = blend + upsampled (solved - blend). Near the LiDAR points the
  /// densifier's d0 is exact while the initial one (EPIC, the network) blurs depth edges that
  /// the half-resolution solve cannot restore. Needs lidar0_dense; no effect when
  /// finest_level = 0 (docs/defaults.md).
  bool unsolved_d0_from_anchors = true;
  /// Where the densified lidar0 has confidence c >= 0.05, the returned d0 stays within
  /// anchor_d0_tolerance_px / min(c, 1) px of it (the LiDAR measures d0; near its points no other
  /// term may override it by more). Rigid pixels' flow is induced again from the clamped d0.
  /// 0 = off. Default 0.5 (docs/defaults.md).
  double anchor_d0_tolerance_px = 0.5;
  /// LM iterations per level, coarse to fine (last value repeats). Default {5, 2, 2}
  /// (docs/defaults.md).
  std::vector<int> iterations = {5, 2, 2};
  LinearSolver linear_solver = LinearSolver::kCgnrJacobi;
  int max_linear_iterations = 10;  ///< CG iterations per LM step (CGNR only; inexact steps suffice)
  double function_tolerance = 1e-7;  ///< stop a level when |cost change| / cost falls below this
  int num_threads = 2;               ///< threads for evaluation and the linear solver
  double time_budget_seconds = 0;    ///< wall-clock budget for all levels together; 0 = none
  bool verbose = false;              ///< print Ceres progress to stderr
  /// Keep Ceres' full report of each level's solve in LevelSummary::solver_report (a few KB
  /// per level). Default false.
  bool keep_solver_reports = false;

  /// Checks every field; the message names the first bad field and its value.
  Status Validate() const;
};

/// One scalar field of RefinementOptions by name (all but `iterations` and `linear_solver`).
struct RefinementField {
  const char* name;
  std::variant<double RefinementOptions::*, float RefinementOptions::*, int RefinementOptions::*,
               bool RefinementOptions::*>
      member;
};
/// Every scalar field, in declaration order.
const std::vector<RefinementField>& RefinementFields();
/// The field's value as text ("true"/"false", integers, numbers with 17 digits).
std::string RefinementFieldValue(const RefinementOptions& options, const RefinementField& field);
/// Sets field `name` from text. Errors: an unknown name, a value that does not parse.
Status SetRefinementOption(const std::string& name, const std::string& value,
                           RefinementOptions* options);
/// Applies "NAME=VALUE,NAME=VALUE" (empty = nothing), then validates. Errors name the item.
Status SetRefinementOptions(const std::string& list, RefinementOptions* options);

/// Inputs. Sizes: I0, I1, init and (when given) init_confidence, D1 dense/confidence share H x W.
struct RefinementInput {
  cv::Mat image0, image1;  ///< CV_8UC3 R, G, B, frame t and t+1
  SparseDepth lidar0;      ///< frame-t LiDAR points on frame t's grid (may be empty)
  cv::Mat lidar0_dense;    ///< CV_32FC1 frame-t LiDAR densified on I0, NaN = none; may be empty
  cv::Mat
      lidar0_confidence;  ///< CV_32FC1 in [0, 1], same size; empty = 1 where lidar0_dense is finite
  cv::Mat lidar1_dense;   ///< CV_32FC1 t+1 LiDAR densified on I1 (frame t+1 grid), NaN = none; may
                          ///< be empty
  cv::Mat
      lidar1_confidence;  ///< CV_32FC1 in [0, 1], same size; empty = 1 where lidar1_dense is finite
  SceneFlow init;  ///< initial estimate; NaN pixels are filled (nearest valid) and get no prior
  cv::Mat init_confidence;         ///< optional CV_32FC1 in [0, 1] scaling the prior per pixel
  calib::CameraIntrinsics camera;  ///< for the ego-motion term
};

struct LevelSummary {
  int level = 0;  ///< 0 = full resolution
  int width = 0, height = 0;
  int parameter_blocks = 0;
  int residual_blocks = 0;
  int iterations = 0;
  double initial_cost = 0, final_cost = 0;
  double seconds = 0;         ///< the level's wall time: problem built, solved and freed
  double build_seconds = 0;   ///< of which building the Ceres problem
  double solve_seconds = 0;   ///< of which ceres::Solve (Solver::Summary::total_time_in_seconds)
  std::string termination;    ///< Ceres termination type and message
  std::string solver_report;  ///< ceres::Solver::Summary::FullReport() when
                              ///< RefinementOptions::keep_solver_reports
};

/// A rigidly moving segment of frame t (RefinementOptions::scene_model, rigid_objects).
struct ObjectMotion {
  int label = 0;            ///< its value in Summary::motion_labels (>= 1)
  int pixels = 0;           ///< frame-t pixels of the segment (full resolution)
  int correspondences = 0;  ///< points its motion was fitted to
  bool from_lidar =
      false;  ///< the correspondences were frame-t LiDAR points (else pixels with their initial d0)
  /// camera_t1_from_object_t: a camera-t point P of the segment is at R P + t in camera t+1
  /// (metres); `inliers` counts correspondences within object_inlier_px of it.
  EgoMotion motion;
  Eigen::Vector3d centroid_m =
      Eigen::Vector3d::Zero();  ///< mean 3D point of the segment at t, camera-t coordinates
  /// The centroid's own motion t -> t+1 with the camera motion removed, in camera-t
  /// coordinates (metres per frame).
  Eigen::Vector3d displacement_m = Eigen::Vector3d::Zero();
};

/// Wall-clock seconds of the refinement's steps outside the level solves (LevelSummary::seconds
/// has those); with total_seconds they show where a frame's time goes.
struct StageSeconds {
  double prepare = 0;      ///< input checks and the filled initial estimate
  double ego_motion = 0;   ///< camera motion (PnP, photometric fit) and the border band
  double pyramid = 0;      ///< the image and estimate pyramid
  double scene_model = 0;  ///< static probability, segments, objects (0 without scene_model)
  double finish = 0;       ///< finest-level clamp, finish and the summary's maps
};

struct Summary {
  std::vector<LevelSummary> levels;  ///< coarse to fine
  double total_seconds = 0;
  StageSeconds stage_seconds;
  int filled_invalid_init_pixels = 0;  ///< NaN pixels of the initial estimate that were filled
  bool ego_motion_used = false;
  int ego_motion_inliers = 0;
  int ego_motion_points = 0;  ///< the LiDAR points ego_motion_inliers is counted among
  /// The motion came from RefinePhotometricEgoMotion (RefinementOptions::ego_motion_photometric);
  /// its mean patch residual (grey levels in [0, 1]).
  bool ego_motion_photometric = false;
  /// ... as the polish of the flow's motion (RefinementOptions::ego_motion_photometric_polish),
  /// not a search.
  bool ego_motion_polished = false;
  double ego_motion_photometric_residual = 0;
  EgoMotion ego_motion;  ///< the estimate (camera_t1_from_camera_t) when ego_motion_used
  /// The estimate before the scene model's solve refined it (equal to ego_motion without one).
  EgoMotion ego_motion_initial;
  /// Pixels whose refined flow was replaced by the initial flow
  /// (RefinementOptions::flow_selection).
  int flow_kept_initial_pixels = 0;
  /// Pixels that took the rigid ego-motion flow and d1 (RefinementOptions::flow_selection_rigid).
  int flow_rigid_pixels = 0;
  /// Pixels whose initial flow and d1 were replaced by the rigid ones near the image border
  /// (RefinementOptions::border_rigid_px).
  int border_rigid_pixels = 0;
  /// Finest-level pixels whose d0 anchor_d0_tolerance_px moved back towards the densified LiDAR.
  int anchor_clamped_pixels = 0;
  // --- Scene model (RefinementOptions::scene_model) ---
  bool scene_model_used = false;
  std::string
      scene_model_note;   ///< why the free model ran instead (empty when the scene model was used)
  int static_pixels = 0;  ///< label 0: moved with the camera
  int object_pixels = 0;  ///< labels >= 1: rigid objects
  int free_pixels = 0;    ///< label -1: the free (u, v, d0, d1) model
  std::vector<ObjectMotion> objects;  ///< objects[k - 1] has label k
  /// CV_32FC1 H x W in [0, 1]: probability that the pixel moves with the camera before the
  /// segments were assigned (slow segments become static, rejected rigid pixels free); empty
  /// when the scene model was not used. Not a mask: threshold nothing, use static_mask.
  cv::Mat static_probability;
  /// CV_8UC1 H x W, 255 where the returned estimate treats the pixel as static background
  /// (motion_labels == 0), else 0; empty when the scene model was not used. The one definition
  /// of "static": the API, Python and the written static_mask PNG all copy it.
  cv::Mat static_mask;
  /// CV_32SC1 H x W: 0 static background, k >= 1 rigid object objects[k - 1], -1 free model;
  /// empty when the scene model was not used.
  cv::Mat motion_labels;
  /// Photometric energy (the per-pixel photometric cost summed at full resolution) of the
  /// initial and the returned flow. Without the scene model, when the refined flow's exceeded
  /// the initial's, the initial flow and d1 were returned (photometric_guard_used) with the
  /// refined d0.
  double photometric_energy_initial = 0, photometric_energy_refined = 0;
  bool photometric_guard_used = false;
  std::string BriefReport() const;
};

/// Refines `input.init`. Returns the refined estimate (same size; NaN nowhere) and fills
/// `summary` when given. Errors: invalid options, empty or differently sized images/maps,
/// an init that is entirely NaN. Several threads may call it at once; each calling thread
/// keeps its own Ceres thread pool (options.num_threads workers) for its later calls.
Result<SceneFlow> Refine(const RefinementInput& input, const RefinementOptions& options,
                         Summary* summary = nullptr);

}  // namespace dlf::refinement
