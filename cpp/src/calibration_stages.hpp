#pragma once
// Internal to calibrate.cpp: the first stage of a calibration (registration or kinematic
// identification) as the pipeline passes it around, and its first-order correction by the
// joint-error fit. Not installed.
#include <elmcal/calibration/calibration.hpp>
#include <elmcal/calibration/identification.hpp>

#include <vector>

namespace elmcal::detail {

//! The measured point [m] in the base frame for joints Q through `chain` (no base or tool).
MatrixX points_base(const RobotModel& chain, const Eigen::Ref<const MatrixX>& Q, const Vector3& p_tip);
//! The rows `idx` of X.
MatrixX rows_of(const Eigen::Ref<const MatrixX>& X, const std::vector<Eigen::Index>& idx);
//! The entries `idx` of per-pose stated standard deviations (rows_of), or empty when none are stated.
VectorX stated_rows(const VectorX& pose_std_m, const std::vector<Eigen::Index>& idx);
//! At most `at_most` of `idx`, evenly spaced.
std::vector<Eigen::Index> evenly(const std::vector<Eigen::Index>& idx, int at_most);
//! Measurement frame -> base and the measured points (P: N x 3K, K points per pose), by least squares
//! from one start of each point (tips0, K of them; registration.cpp; register_frame tries several of
//! point 1), after a Kabsch fit of point 1; pose_std_m: per pose (or empty), identify()'s weights.
IdentificationResult register_from(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                                   const Eigen::Ref<const MatrixX>& P, const std::vector<Vector3>& tips0,
                                   const Eigen::Ref<const VectorX>& pose_std_m, double huber_m);
//! identify()'s options for a registration: the frame and the measured points, no chain parameter.
IdentificationOptions registration_options(double huber_m);
//! Measured points in the base frame of a registration.
MatrixX to_base(const Transform& T_meas_base, const Eigen::Ref<const MatrixX>& P);

//! One fitted first stage: chain parameters, registration, measured point (and the rigid body's
//! other points, when the poses have several).
struct Stage {
  std::vector<ParamEstimate> params;  //!< the chain's, the registration's and point 1's (tool.*)
  Transform T_meas_base = Transform::Identity();
  Vector3 p_tip = Vector3::Zero();
  double rms_m = 0;
  std::vector<Vector3> other_points;
  //! Every measured point on the tip link, point 1 first: identify()'s starts.
  std::vector<Vector3> tips() const;
};
//! The stage an identification gives: its parameters without the other points' (they are
//! other_points), so that every name in a stage moves point 1; a registration's (`registration`)
//! carries none (its frame and points are the stage's own fields).
Stage stage_of(const IdentificationResult& r, bool registration = false);

//! Derivatives of the base-frame residual model by the first stage's identified parameters, per
//! pose (rows 3i..3i+2), one column per parameter the data see.
struct FirstStage {
  MatrixX X;
  std::vector<std::size_t> params;  //!< indices into Stage::params, one per column
};
FirstStage first_stage_columns(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                               const Eigen::Ref<const MatrixX>& P_base, const Stage& s);
//! The first stage corrected by coefficients c of first_stage_columns().
Stage corrected(const Stage& s, const FirstStage& fs, const VectorX& c);

}  // namespace elmcal::detail
