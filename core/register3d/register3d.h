// Scant-overlap registration of two point clouds (the three-stage bee-colony
// scheme): pose prediction and principal-axis rectification, overlap sifting,
// uniform quantisation on a grid-closest-point (GCP) grid, a global search
// (artificial bee colony, or the GA baseline) over the cut box and the planar
// pose, then ICP on the sifted sets, then the merge.
//
// Frames: the result `transform` takes SCENE points into MODEL's frame
// (p_model = transform * p_scene). The predicted motion is the robot's: a
// rotation theta about the vertical y axis, then a translation [tx, 0, tz],
// taking SCENE into MODEL's frame. Units are the clouds'.
//
// Rectification (RectifyMode::kShared; off by default) estimates the sensor's
// tilt from the model's principal axes: the principal axis nearest y is taken
// as the vertical when it is within max_tilt_deg of y, and the rotation that
// levels it is applied to both clouds (the same mount took both). A cloud
// with no principal axis that close to y is left as it is.
//
// Method kIcp skips the global search: the same ICP starts from the prediction,
// with a correspondence distance as wide as the prediction's translation range.
#pragma once

#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/enum_names.h"
#include "core/pointcloud/pointcloud.h"
#include "core/register3d/gcp.h"
#include "core/register3d/icp.h"
#include "core/register3d/search.h"
#include "core/result.h"

namespace combwatch::register3d {

struct PlanarMotion {
  double theta_rad = 0;
  double tx = 0, tz = 0;
};

enum class Method { kAbc, kGa, kIcp };
inline constexpr EnumName<Method> kMethodNames[] = {{Method::kAbc, "abc"}, {Method::kGa, "ga"}, {Method::kIcp, "icp"}};
constexpr std::span<const EnumName<Method>> EnumNames(Method) { return kMethodNames; }
// The axis the robot turns about, in the clouds' frame. The motion's two
// translations are along the other two axes in order: (x, z) for y, (x, y)
// for z, (y, z) for x; its rotation is right-handed about the up axis.
enum class UpAxis { kX, kY, kZ };
inline constexpr EnumName<UpAxis> kUpAxisNames[] = {{UpAxis::kX, "x"}, {UpAxis::kY, "y"}, {UpAxis::kZ, "z"}};
constexpr std::span<const EnumName<UpAxis>> EnumNames(UpAxis) { return kUpAxisNames; }
enum class RectifyMode { kNone, kShared };
inline constexpr EnumName<RectifyMode> kRectifyModeNames[] = {{RectifyMode::kShared, "shared"}, {RectifyMode::kNone, "none"}};
constexpr std::span<const EnumName<RectifyMode>> EnumNames(RectifyMode) { return kRectifyModeNames; }

// What a result must show to be called reliable (Reliability). Each limit is
// on a quantity that is dimensionless by construction: none depends on the
// clouds' units or extent.
struct ReliabilityLimits {
  // The share of the scene's finite points that the model supports at the
  // result (FullConsensus at verdict_sigmas below); below this the overlap
  // is too small to carry the pose.
  double min_overlap_share = 0.05;
  // The median along-normal residual of the final pairs over what the noise
  // alone gives (0.6745 x sqrt(2) x roughness, the median of |N(0, 2 sigma^2)|):
  // 1 at a fit at noise level.
  double max_residual_ratio = 2.0;
  // The best alternative (a verified candidate ending more than
  // distinct_cells cells RMS from the result) over the result, in net
  // support (supported - contradicted) at the verification's 1-sigma inlier
  // distance (at verdict_sigmas where that is not positive at the result):
  // near 1, two poses explain the data equally.
  double max_ambiguity = 0.5;
  double distinct_cells = 1;
  // The most net support (as for the ambiguity) the result keeps when it is
  // moved slide_cells cells RMS (no refit) either way along any eigenvector
  // of its planar point-to-plane information, over its own: near 1, the
  // overlap leaves that direction free (a wall, a corridor). Measured on the data, not from
  // the eigenvalues alone: noisy normals lend a free direction information
  // it does not have (a corridor's slide: condition 0.19 at 0.2% noise).
  double max_slide_support = 0.5;
  double slide_cells = 2;
  // sqrt(weakest / strongest eigenvalue) of that information (rotation
  // scaled by the pairs' RMS radius); below this, flagged as well.
  double min_condition = 0.02;
  // The verdict counts support with an inlier distance of verdict_sigmas
  // residual sigmas (sqrt(2) x roughness): at 3, noise alone contradicts 0.3%
  // of the true pairs, where the verification's 1 sigma contradicts 32% (a
  // right result then showed more contradicted than supported points on 5
  // of 72 corpus cases).
  double verdict_sigmas = 3;
  // Fewer supported scene points than this at the result: no overlap found,
  // an error rather than a transform.
  size_t min_supported = 10;
  // The most the prediction (--motion) can be off, where its source states
  // it (the gantry's or the odometry's error bound): a result farther than
  // that from the prediction, in rotation (degrees) or in translation (the
  // clouds' units, as --motion's), contradicts it and is flagged. 0: not
  // stated, not weighed. The support a pose finds on the surfaces cannot
  // tell every wrong pose from the truth (docs/register3d.md, "What the
  // verdict cannot see"); a stated bound on the prediction can.
  double prediction_error_deg = 0;
  double prediction_error_distance = 0;
  // A right result lies as far from the prediction as the truth does, plus
  // its own error: the bound is widened by the accuracy a right result is
  // held to (2 degrees, 2% of the model's extent), so that no result that
  // may be right is flagged by it. Without this, right results on corpus
  // cases whose prediction lay at the edge of the bound (4.97% off) ended
  // 5.0-5.3% from it and were flagged (seed 8, docs/register3d.md).
  double prediction_slack_deg = 2;
  double prediction_slack_fraction = 0.02;

  bool IsValid(std::string* error) const;
};

// Lengths given as fractions are of the model's extent (its bounding-box diagonal).
struct Register3dOptions {
  Method method = Method::kAbc;
  // --motion is about the sensor's own y: no levelling unless asked for. On
  // the real-scan corpus the shared levelling rotated a z-up room and a
  // bun0 cut about a principal axis it took for the vertical, and three
  // results ended 2.7-4.7 deg off about the wrong axis with nothing in the
  // fit to show it (docs/register3d.md, "The corpus").
  RectifyMode rectify = RectifyMode::kNone;
  UpAxis up = UpAxis::kY;  // z for a z-up scanner (a laser room scan), and so on
  double max_tilt_deg = 10;

  // Prediction uncertainty: the search covers theta +- theta_range and t +- translation_range.
  double theta_range_deg = 25;
  double translation_range_fraction = 0.15;

  // Sifting: the box is the overlap of the model's and the predicted scene's
  // bounding boxes, grown by the translation range, with the lowest and highest
  // y_trim_fraction of the model's y values (floor, ceiling) cut off; the search
  // may move each box face by box_range_fraction.
  double y_trim_fraction = 0.02;
  double box_range_fraction = 0.1;
  size_t max_sifted_points = 8000;   // random subsample above this (ICP input)

  // GCP: cell size as a fraction of extent; truncation (the reach of the grid)
  // in cells. The cost is the consensus one (search.h) on point-to-plane
  // residuals; a residual supports the pose below the inlier distance
  // max(inlier_sigmas * roughness, inlier_cells * cell), where roughness is the
  // median RMS of the sifted model's points about their local planes (the
  // sensor's noise as the data show it) and the cell term is the grid's own
  // resolution along the normal.
  double cell_fraction = 1.0 / 64;
  double truncation_cells = 3;
  double inlier_cells = 0.5;
  double inlier_sigmas = 3;
  double contradiction_weight = 1;
  size_t normal_neighbours = 12;
  double min_overlap_fraction = 0.1;   // a_th as a share of the sifted, quantised scene
  double sensor_range = 0;             // d1; 0 = the model's extent

  AbcOptions abc;
  GaOptions ga;
  // ICP: trimmed (the overlap share found per iteration, Chetverikov's psi),
  // point-to-plane, planar (rotation about y, translation in x-z); the
  // correspondence distance shrinks from truncation_cells (after the search) or
  // the translation range (kIcp) to icp_final_cells.
  int icp_max_iterations = 100;
  bool icp_trimmed = true;
  double icp_trim_lambda = 2;  // psi = e(xi) / xi^(1 + lambda); smaller seeks less overlap
  bool icp_point_to_plane = true;
  bool icp_planar = true;
  double icp_final_cells = 1;
  // Verification: the fine ICP runs from each of the search's verify_candidates
  // best distinct final sources (distinct: theta moves the sifted box's
  // half-diagonal, or the translation differs, by more than a cell), and the
  // result with the lowest full-resolution consensus (FullConsensus on all
  // sifted scene points, the cost's inlier distance, reach and cell) wins. 1 =
  // only the best source, as before.
  int verify_candidates = 8;
  // The prediction itself joins the verified candidates (when distinct from them).
  bool verify_prediction = true;
  // The verdict's ambiguity weighs, besides the verified candidates, every
  // end of the weak-axis restarts (the poses reached along the weakest directions).
  bool restart_alternatives = true;
  // The verification's inlier distance: verify_inlier_sigmas residual sigmas,
  // the residual of a true pair being the difference of two noisy samples
  // (sigma = sqrt(2) * roughness); a count of residuals below c changes fastest
  // with a small misfit at c = sigma, and at full resolution there is no cell
  // quantisation to allow for (the search's max(3 roughness, cell/2) is about
  // 5 roughness on both real cuts). Floored at verify_floor_cells * cell for
  // noise-free data.
  double verify_inlier_sigmas = 1;
  // Each candidate's fine ICP runs on an even subsample of this many sifted
  // scene points (its score on all of them); the winner's then on all of them.
  size_t verify_points = 1000;
  double verify_floor_cells = 0.05;
  // Restarts along the eigenvectors of the planar information: from the
  // verification's winner, the fine ICP (on the verify_points subsample)
  // restarts at +-1..weak_restarts steps along each of the weak_axes weakest
  // eigenvectors of the winner's planar point-to-plane information
  // (J = [(c x n)_y / r, n_x, n_z] over its pairs within icp_final_cells, c
  // about their centroid, r their RMS radius in x-z); a step moves the points
  // by weak_step_cells cells RMS (0 = truncation_cells). The lowest
  // FullConsensus score among the results and the winner becomes the winner,
  // and the round repeats from it, up to weak_rounds rounds (no change ends
  // them). weak_restarts 0 = off.
  int weak_restarts = 2;
  double weak_step_cells = 1;
  int weak_rounds = 6;
  // The restarts run from each of the restart_candidates best-scoring verified
  // candidates (not the winner alone); the best-scoring end wins.
  int restart_candidates = 3;
  int weak_axes = 2;  // the weakest weak_axes eigenvectors: 1 = the weakest only, 3 = all
  // Search rounds (abc, ga): a round is the global search from its own seed,
  // the verification of its candidates and the restarts. min_search_rounds
  // always run; more, up to search_rounds, while the verdict on the best
  // result so far is not reliable. A later round's result replaces the
  // earlier one only when it scores better (FullConsensus) at the
  // verification's inlier distance and at the verdict's alike; the verdict
  // weighs every round's candidates and restart ends as alternatives. One
  // search can settle in a wrong basin that it then verifies as the best it
  // saw; another search from another seed meets that pose as an alternative.
  int search_rounds = 3;
  int min_search_rounds = 2;
  // Polish: while the verdict weighs an alternative above the result
  // (ambiguity over 1), the fine ICP refits from it on all sifted scene
  // points, and the refit replaces the result if it scores better; at most
  // max_polish times. 0 = off.
  int max_polish = 3;
  uint64_t seed = 1;  // subsampling; abc/ga keep their own seeds
  ReliabilityLimits reliability;

  bool IsValid(std::string* error) const;
};

// How far a result can be trusted, and the evidence (Register3dReport::reliability).
struct Reliability {
  bool reliable = false;
  std::string reason;  // one line naming every limit missed; empty when reliable
  double overlap_share = 0, residual_ratio = 0, ambiguity = 0, condition = 0, slide_support = 0;
  size_t supported = 0, contradicted = 0;  // FullConsensus of the sifted scene at the result (verdict_sigmas)
  size_t pairs = 0;                        // pairs behind the residual and the condition
  double weakest_direction[3] = {0, 0, 0};  // the eigenvector slide_support was kept along: (rotation x radius, x, z)
  // How far the result lies from the prediction: the rotation between them
  // (degrees) and the distance between their translations (the clouds' units).
  double from_prediction_deg = 0, from_prediction_distance = 0;
};

struct StageSeconds {
  double sift = 0;  // rectification and sifting
  double quantise = 0, global = 0, icp = 0, total = 0;
};

// One verified candidate (Register3dOptions::verify_candidates), input frames.
struct VerifiedCandidate {
  Eigen::Matrix4d start = Eigen::Matrix4d::Identity(), transform = Eigen::Matrix4d::Identity();
  double search_cost = 0;  // the search's cost of the source it started from
  size_t supported = 0, contradicted = 0;
  double score = 0;  // FullConsensus score (all sifted scene points) after the fine ICP on verify_points of them
  int round = 0;     // the search round that found it
};

struct Register3dReport {
  Eigen::Matrix4d transform = Eigen::Matrix4d::Identity();
  double rms = 0;           // RMS closest-point distance of the sifted scene's pairs (final ICP distance)
  size_t overlap = 0;       // those pairs
  Eigen::Matrix4d global_transform = Eigen::Matrix4d::Identity();  // the search's best pose (input frames), ICP's start
  size_t global_overlap = 0;  // a_o of the best source
  double global_cost = 0;
  int global_iterations = 0;  // ABC cycles or GA generations (0 for kIcp)
  size_t evaluations = 0;
  int icp_iterations = 0;
  bool icp_converged = false;
  size_t model_points = 0, scene_points = 0;          // finite input points
  size_t sifted_model = 0, sifted_scene = 0;          // after the box cut (and subsample)
  size_t quantised_model = 0, quantised_scene = 0;    // after the GCP quantisation
  double extent = 0, cell_size = 0;
  double roughness = 0, inlier_distance = 0;  // the cost's, in units
  double verify_inlier_distance = 0;          // the verification's, in units
  double icp_overlap = 1;                     // trimmed ICP's final overlap share
  int verified = 0;            // candidates the fine ICP ran from, over every round
  int verified_rank = 0;       // the winning round's winner's index in `candidates` (its round's first = its search's best)
  int search_rounds = 0;       // rounds run (Register3dOptions::search_rounds)
  int winning_round = 0;       // the round whose result was kept
  int polished = 0;            // refits from a stronger alternative that replaced the result
  double verified_score = 0;   // its FullConsensus score ((contradicted - supported) / sifted scene)
  std::vector<VerifiedCandidate> candidates;  // every round's verified candidates, by round, each in rank order
  // Restarts along the information's eigenvectors (Register3dOptions::weak_restarts):
  // ICPs run (every round), restart rounds that replaced the winner and the
  // final winner's score (<= verified_score), both of the winning round.
  int weak_tried = 0, weak_won = 0;
  double restart_score = 0;
  Eigen::Matrix3d rectification = Eigen::Matrix3d::Identity();
  Reliability reliability;
  StageSeconds seconds;
};

// Stages 1 and 2: the clouds rectified, the predicted pose in the rectified
// frames, the overlap box and the points of each cloud it keeps (randomly
// subsampled to max_sifted_points). Scene points stay in the scene's
// rectified frame; `box_lower/upper` are in the model's.
struct SiftedPair {
  std::vector<Eigen::Vector3f> model, scene;
  Eigen::Matrix3d rectification = Eigen::Matrix3d::Identity();  // R: rectified = R * input
  Eigen::Matrix4d predicted = Eigen::Matrix4d::Identity();      // in the rectified frames
  Eigen::Vector3f box_lower = Eigen::Vector3f::Zero(), box_upper = Eigen::Vector3f::Zero();
  size_t model_points = 0, scene_points = 0;  // finite input points
  size_t scene_in_box = 0;                     // scene points the cut kept, before the subsample
  double extent = 0;                           // the model's bounding-box diagonal
  double translation_range = 0;                // the prediction's, in units
};
Result<SiftedPair> SiftOverlap(const pointcloud::PointCloud& model, const pointcloud::PointCloud& scene,
                               const PlanarMotion& predicted, const Register3dOptions& options);

// The rotation that takes the up axis onto y (identity for kY), keeping
// the turn's sense: a rotation theta about `up` becomes one about y.
Eigen::Matrix3d UpRotation(UpAxis up);

// Rotation that levels the cloud: maps its principal axis nearest y onto y
// (the smallest such rotation); identity when that axis is more than
// max_tilt_deg from y or the cloud has fewer than 3 points.
Eigen::Matrix3d LevellingRotation(const std::vector<Eigen::Vector3f>& points, double max_tilt_deg);

// The fine ICP as Register3d runs it after the search, for a quantisation
// cell of `cell` units: correspondences from truncation_cells down to
// icp_final_cells cells, the icp_* options.
IcpOptions FineIcpOptions(const Register3dOptions& options, double cell);

// Fails on invalid options, clouds with fewer than 10 finite points, an
// empty sifted overlap (the prediction puts the clouds apart), or a result
// that the model supports at fewer than reliability.min_supported scene
// points (no overlap found). Otherwise the report's `reliability` says
// whether the result can be trusted, and why not.
Result<Register3dReport> Register3d(const pointcloud::PointCloud& model, const pointcloud::PointCloud& scene,
                                    const PlanarMotion& predicted, const Register3dOptions& options);

// MODEL's finite points followed by SCENE's finite points moved by transform.
pointcloud::PointCloud Merge(const pointcloud::PointCloud& model, const pointcloud::PointCloud& scene,
                             const Eigen::Matrix4d& transform);

// Rotation angle (degrees) and translation distance between two rigid transforms.
void TransformError(const Eigen::Matrix4d& estimate, const Eigen::Matrix4d& truth, double* rotation_deg,
                    double* translation);

}  // namespace combwatch::register3d
