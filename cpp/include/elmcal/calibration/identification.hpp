#pragma once
//! \file identification.hpp
//! Kinematic identification from measured TCP points: per-joint origin deltas
//! (xyz, rpy) and zero offsets, the measurement-frame -> base transform and the
//! measured point on the flange, by Levenberg-Marquardt. Identifiability by the
//! column-pivoted QR of the column-scaled identification Jacobian: parameters
//! the pose set cannot tell apart are dropped and reported by name with the
//! reason. A per-pose Huber weight gives a robust loss; outliers are reported.

#include <elmcal/kinematics/robot_model.hpp>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace elmcal {

struct IdentificationOptions {
  bool joint_origins = true;   //!< 6 origin deltas (xyz, rpy) per actuated joint
  bool zero_offsets = true;    //!< a zero offset per actuated joint, and a prismatic joint's scale
  bool base = true;            //!< measurement frame -> base (6)
  bool tool_point = true;      //!< measured point in the tip frame (3)
  //! Relative threshold on the diagonal of the column-pivoted QR of the column-scaled Jacobian:
  //! a parameter whose direction lies within this sine of the others is not identified (its
  //! estimate would amplify the noise 1/rank_tol times). 1e-3: on the IPA UR10 data it drops the
  //! wrist-3 / tool combinations with standard errors of metres (condition 1e7-2e7 -> 30-130) and leaves
  //! every held-out and cross-set error unchanged to 0.1 um.
  double rank_tol = 1e-3;
  //! After the fit, a joint parameter is kept only when it pays: it is dropped (named with the
  //! reason) and the fit repeated without it when its correlation with another identified one is
  //! this close to +-1, when it lies beyond its physical range, or when its t-ratio |value| / std
  //! is below min_t_ratio (it does not lower the predicted error: Mallows' Cp). The registration
  //! and the measured point are always kept.
  double max_abs_correlation = 0.999;  //!< bound on |correlation| between two identified parameters
  //! Kept when |value| / std > this: sqrt(2) (Mallows' Cp; 0: off). Then the ridge below on what is
  //! kept. On a camera-measured 7-joint twin (90 poses, 0.7 mm noise, errors of 1.5 mm / 0.15 deg) the
  //! kinematic stage's held-out error against the truth: 0.40 mm (both), 0.41 (the t-ratio), 0.46 (the
  //! ridge), 0.51 (every determined parameter), 0.82 (elmcal 0.4's absolute bounds).
  double min_t_ratio = 1.4142135623730951;
  //! A ridge toward the nominal chain on the joint parameters, its strength chosen by generalized
  //! cross-validation: a parameter the poses hardly see is shrunk rather than dropped or kept whole.
  bool ridge = true;
  double max_abs_length_m = 0.05;      //!< physical range of a joint origin's change [m]
  double max_abs_angle_rad = 10.0 * M_PI / 180.0;  //!< ... of an origin rotation or a zero offset [rad]
  double max_abs_scale = 0.01;  //!< ... of a prismatic joint's scale (1 %: no rack or encoder is further off)
  //! Absolute bounds on a joint parameter's standard error (elmcal 0.4's rule, off by default: on
  //! small or noisy sets they drop parameters that lower the predicted error).
  double max_std_m = std::numeric_limits<double>::infinity();
  double max_std_rad = std::numeric_limits<double>::infinity();
  //! What the planner assumes of a parameter it cannot measure yet: a typical deviation of this size
  //! (a length, an angle); with the predicted standard error, the same t-ratio rule (planning.hpp).
  double prior_length_m = 0.5e-3;
  double prior_angle_rad = 0.05 * M_PI / 180.0;
  double prior_scale = 2e-4;  //!< ... a prismatic joint's scale (200 ppm: 0.2 mm per metre of stroke)
  int max_iterations = 30;
  double huber_m = 0.0;        //!< Huber threshold [m] on a pose's residual; 0: plain least squares
  double outlier_sigmas = 6.0; //!< poses beyond this many robust sigmas are reported as outliers
};

//! One parameter of the identification.
struct ParamEstimate {
  std::string name;      //!< e.g. "joint3.origin_z", "joint2.zero", "base.rx", "tool.y"
  std::string unit = "m";  //!< the SI unit of value and std: "m", "rad", or "ratio" (a prismatic joint's scale)
  double value = 0;      //!< estimated delta from the start [unit]
  double std = 0;        //!< standard deviation from the fit [unit] (identified ones)
  bool identified = false;
  std::string reason;    //!< why not identified
};

struct IdentificationResult {
  RobotModel calibrated;          //!< the nominal model with the identified joint deltas
  Transform T_meas_base = Transform::Identity();  //!< measurement frame -> base link
  Vector3 p_tip = Vector3::Zero();  //!< measured point in the tip-link frame [m]
  std::vector<ParamEstimate> params;
  std::vector<int> identified;    //!< indices into params of the identified ones
  MatrixX correlation;            //!< their correlation matrix (identified x identified, same order)
  int rank = 0;                   //!< identified parameters
  double observability_index = 0; //!< O1 = (s1...sr)^(1/r) / sqrt(N) of the scaled Jacobian
  double condition_number = 0;    //!< s1 / sr of the scaled Jacobian
  double rms_start_m = 0, rms_final_m = 0;  //!< RMS of the point residual norms
  int iterations = 0;
  double ridge = 0;               //!< the ridge GCV chose (relative to each joint parameter's column); 0: none
  std::vector<int> outliers;      //!< pose indices beyond outlier_sigmas robust sigmas
  double time_s = 0;
  //! The other measured points of the rigid body on the tip link (points 2..K) [m]; their parameters
  //! are tool2.x .. toolK.z. Empty for one point per pose.
  std::vector<Vector3> other_points;
  //! Predicted measured points (N x 3) [m] in the measurement frame for joints Q (N x dof) (point 1).
  MatrixX predict(const Eigen::Ref<const MatrixX>& Q) const;
};

//! The identification Jacobian at the start point: d(measured point)/d(parameter) [m per unit],
//! 3N x P with rows 3i..3i+2 for pose i, and what these poses identify (identify()'s rank test:
//! column-scaled, column-pivoted QR with `rank_tol`). Used to plan poses before measuring them.
struct IdentificationJacobian {
  MatrixX J;
  std::vector<ParamEstimate> params;  //!< name, unit, identified, reason (value and std 0)
  std::vector<int> identified;        //!< indices into params of the identified ones
  int rank = 0;
  double observability_index = 0;     //!< as IdentificationResult's
  double condition_number = 0;
};

//! identification_jacobian of joints Q (N x dof) [rad] for the start T_meas_base and p_tip.
//! \throws InputError for a wrong column count, no poses or non-finite joints.
IdentificationJacobian identification_jacobian(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                                              const Transform& T_meas_base, const Vector3& p_tip,
                                              const IdentificationOptions& options = {});

//! The change of the registration by parameters base.x|y|z (`translation_m`) and base.rx|ry|rz
//! (`rotation_rad`, a rotation vector): the registration becomes T_meas_base * registration_change(..).
//! One construction for identification, the joint-error fit's correction and a series left out.
Transform registration_change(const Vector3& rotation_rad, const Vector3& translation_m);

//! Identify from joints Q (N x dof) [rad] and measured points P (N x 3) [m] in
//! the measurement frame, starting from T_meas_base0 and p_tip0.
//! \throws InputError for mismatched shapes, non-finite values or too few poses.
IdentificationResult identify(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                              const Eigen::Ref<const MatrixX>& P, const Transform& T_meas_base0,
                              const Vector3& p_tip0, const IdentificationOptions& options = {});

//! The same with K points of one rigid body per pose: P is N x 3K (point k in columns 3k..3k+2), each
//! point with its own offset on the tip link from its start `tips0[k]` (tool.* for point 1, tool2.* ..
//! for the others), every point a residual of its own. `pose_std_m` (N, or empty: all alike) is each
//! pose's stated measurement standard deviation s_i [m]: its points weigh (tau^2 + median s^2) /
//! (tau^2 + s_i^2), tau the residuals' own level beyond the median noise (re-estimated each iteration),
//! so that the stated noise weighs a pose where it, and not the model's error, decides its residual;
//! the Huber threshold applies to the residual in units of it.
IdentificationResult identify(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                              const Eigen::Ref<const MatrixX>& P, const Transform& T_meas_base0,
                              const std::vector<Vector3>& tips0, const Eigen::Ref<const VectorX>& pose_std_m,
                              const IdentificationOptions& options = {});

}  // namespace elmcal
