#pragma once
//! \file joint_errors.hpp
//! Joint errors: what moves each joint away from its commanded angle, as functions a
//! calibration can carry outside its data.
//!
//! * Transmission errors: a Fourier series in each joint's own angle,
//!     dq_j(q_j) = c_j0 + sum_k a_jk sin(k q_j) + b_jk cos(k q_j),
//!   the error shape of gears (strain-wave and cycloidal reducers repeat their errors once
//!   per output turn and at its harmonics). A series applies only where its joint's samples
//!   are dense enough for its K (its coverage: gaps count); outside it the series is left
//!   out together with the part of the kinematic stage it was fitted with (its correction),
//!   so what remains is the calibration without that series, never a mixture.
//! * Gravity compliance: each joint deflects in proportion to the gravity torque of the
//!   bodies beyond it,
//!     dq_j(q) = sum_{i >= j} m_ij z_j . ((o_i - o_j) x g) + z_j . ((R_i s_ij) x g),
//!   with z_j, o_j joint j's axis and origin, R_i, o_i the frame of body i (the child link
//!   of joint i), g the unit gravity direction in the base frame, and lumped coefficients
//!   m_ij = (compliance of j) x (mass of i) [rad/m], s_ij = (compliance of j) x (first moment
//!   of i) [rad]: linear in the coefficients, no masses needed. The fit gives every body a
//!   point mass at its origin and the last body (tool, payload) a centre of mass: free first
//!   moments on every body absorb errors of other kinds and extrapolate them wrongly (IPA
//!   Series B -> A). It does not depend on the arm's rotation about the gravity axis, so it
//!   carries to joint-1 ranges never measured.
//!   The mount deflects too: the whole arm tilts about two horizontal axes through the base
//!   origin in proportion to the gravity moment of all its bodies about them (a pedestal, a
//!   flange, a table are not rigid): two "base tilt" terms of the same form, with o_j the base
//!   origin and z_j the tilt axis.
//!
//! The point moves by dp = sum_j J_j(q) dq_j(q) (J_j: translational Jacobian column of joint
//! j), so both are fitted by ridge regression through the arm's Jacobian, together with a
//! first-order correction of the kinematic stage, with the number of harmonics K and the
//! ridge alphas chosen by cross-validation on random *and* blocked folds (extrapolation).

#include <elmcal/calibration/domain.hpp>
#include <elmcal/kinematics/robot_model.hpp>

#include <array>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace elmcal {

//! A change of one kinematic-stage parameter (see ParamEstimate::name) [m or rad].
struct ParamDelta {
  std::string name;
  double value = 0;
};

//! One joint's series. Coefficients in rad (prismatic joints carry no series).
struct JointHarmonics {
  int harmonics = -1;         //!< K; -1: no model for this joint (dq = 0); 0: offset only
  double offset_rad = 0;      //!< c_j0
  VectorX sin_rad, cos_rad;   //!< a_jk, b_jk for k = 1..K
  double lower_rad = 0, upper_rad = 0;  //!< joint range of the fit
  //! Where the series applies: sorted, disjoint intervals [lo, hi] of the joint angle [rad].
  //! Empty: [lower - margin, upper + margin] (files of elmcal 0.3 and before).
  std::vector<std::array<double, 2>> coverage_rad;
  //! The kinematic-stage parameter changes fitted together with this series: left out with it.
  std::vector<ParamDelta> correction;
};

//! One lumped gravity-compliance term of joint `joint` from body `body` (body >= joint,
//! 0-based actuated-joint indices; body i is the child link of joint i with what is fixed to it).
//! joint = dof and dof + 1: the base tilt about the two horizontal axes (base_tilt_axes), any body.
struct ComplianceTerm {
  int joint = 0, body = 0;
  double mass_rad_per_m = 0;                //!< m_ij
  Vector3 moment_rad = Vector3::Zero();     //!< s_ij, in body i's frame
};

//! Gravity compliance of an arm; empty when it has no term.
struct GravityCompliance {
  Vector3 gravity_base = Vector3(0, 0, -1);  //!< unit gravity direction in the base frame
  std::vector<ComplianceTerm> terms;
  bool empty() const noexcept { return terms.empty(); }
};

//! Per-joint errors of an arm: harmonic series and gravity compliance; empty when it has neither.
class JointErrorModel {
 public:
  JointErrorModel() = default;
  //! \throws InputError for inconsistent sizes, non-finite values, unordered coverage or a negative margin.
  JointErrorModel(std::vector<JointHarmonics> joints, double margin_rad, GravityCompliance compliance = {});

  bool empty() const noexcept;
  bool has_series() const noexcept;
  int dof() const noexcept { return static_cast<int>(joints_.size()); }
  const std::vector<JointHarmonics>& joints() const noexcept { return joints_; }
  double margin_rad() const noexcept { return margin_rad_; }
  const GravityCompliance& compliance() const noexcept { return compliance_; }
  //! True when joint j's series applies at angle x (it has one and x lies in its coverage).
  bool covers(int j, double x) const noexcept;
  //! Harmonic dq (size dof) at q. Returns false when a joint with a series lies outside its
  //! coverage: with Skip that joint's dq is 0 (and its bit is set in `uncovered`), with Clamp
  //! the series is evaluated at the nearest covered angle. noexcept, allocation-free.
  bool delta(const double* q, double* dq, DomainPolicy policy, std::uint32_t* uncovered = nullptr) const noexcept;
  //! Adds the compliance deflection to dq and returns the base tilt (a rotation vector [rad] about
  //! the chain's root), from the body frames and joint axes of the chain at q (RobotModel::body_frames),
  //! extended by two entries (with_base_tilt). noexcept, allocation-free.
  Vector3 add_compliance(const Transform* body_frames, const Vector3* axes, double* dq) const noexcept;
  //! d(dq_j)/dq_j of the series at q (0 outside coverage or without a series). noexcept.
  void derivative(const double* q, double* d) const noexcept;

 private:
  std::vector<JointHarmonics> joints_;
  double margin_rad_ = 0;
  GravityCompliance compliance_;
};

//! Features of the compliance model at one pose: for joint j and body i >= j,
//! (z_j . ((o_i - o_j) x g), z_j . ((R_i e_x) x g), .. e_y, .. e_z). Frames and axes in the base frame.
void compliance_features(const Transform* body_frames, const Vector3* axes, int dof, const Vector3& gravity,
                         int joint, int body, double out[4]) noexcept;
//! Two horizontal unit axes (orthogonal to the gravity direction g and to each other).
void base_tilt_axes(const Vector3& g, Vector3& a1, Vector3& a2) noexcept;
//! Extends body frames and axes (dof entries) by the base tilt's two: identity frames at the root,
//! base_tilt_axes(g). The arrays must hold dof + 2 entries.
void with_base_tilt(Transform* body_frames, Vector3* axes, int dof, const Vector3& g) noexcept;

struct JointErrorOptions {
  std::vector<int> harmonics_grid = {0, 4, 8, 16, 32, 64, 128};  //!< K tried by CV (one K for all modelled joints)
  std::vector<double> alpha_grid = {1e-6, 1e-4, 1e-2};  //!< harmonics' ridge alpha relative to the mean Gram diagonal
  //! The ridge on harmonic k grows as alpha (1 + k^2)^order_penalty: smooth series between samples
  //! (1: the energy of the series' slope).
  double order_penalty = 1.0;
  std::vector<double> compliance_alpha_grid = {1e-4, 1e-2};  //!< compliance's ridge alphas, relative to each column's diagonal
  Vector3 gravity_base = Vector3(0, 0, -1);  //!< unit gravity direction in the base frame
  //! Compliance only for joints (and base axes) whose gravity-torque lever (RMS over the poses) is at
  //! least this x the largest: small torques give lumped terms room to take on other errors.
  double compliance_min_lever_ratio = 0.25;
  double min_lever_ratio = 0.05;  //!< joints whose RMS lever arm is below this x the largest get no series
  double max_features_per_equation = 0.25;  //!< K is capped so that features <= this x 3N
  double margin_deg = 2.0;        //!< coverage: at least this far beyond a sample [deg]
  //! Coverage at K: within max(margin, coverage_periods x 360/K deg) of a sample (gaps count).
  double coverage_periods = 0.25;
  int threads = 0;  //!< worker threads of the CV (0: the hardware's, at most 4); results do not depend on it
};

//! What fit_joint_errors fits.
enum class JointErrorParts : std::uint8_t {
  None = 0,         //!< nothing (the first stage alone, for comparison)
  Harmonics = 1,
  Compliance = 2,
  Both = 3,
};
const char* to_string(JointErrorParts p) noexcept;
inline bool has_compliance(JointErrorParts p) noexcept { return p == JointErrorParts::Compliance || p == JointErrorParts::Both; }
inline bool has_harmonics(JointErrorParts p) noexcept { return p == JointErrorParts::Harmonics || p == JointErrorParts::Both; }

//! One CV fold: rows to fit on and rows to score; blocked folds test extrapolation (a joint's
//! range half, a workspace cluster), random folds interpolation.
struct CvFold {
  std::vector<Eigen::Index> train, test;
  int partition = 0;     //!< folds of one partition have disjoint test sets
  bool blocked = false;
  std::string name;      //!< e.g. "random 2/5", "joint 1 upper half", "workspace cluster 3/4"
};

//! One cell of the CV grid.
struct JointErrorCvRow {
  JointErrorParts parts = JointErrorParts::None;
  int harmonics = -1;
  double alpha = 0;             //!< relative alpha of the harmonics
  double compliance_alpha = 0;  //!< relative alpha of the compliance
  double cv_rms_m = 0;          //!< RMS of the out-of-fold point residual norms, random folds [m]
  double blocked_rms_m = 0;     //!< the same over the blocked folds [m] (0 without blocked folds)
  bool eligible = false;        //!< no worse than the first stage alone on random and blocked folds
};

struct JointErrorFit {
  JointErrorModel model;
  JointErrorParts parts = JointErrorParts::None;  //!< what the chosen cell fits
  int harmonics = -1;           //!< chosen K (-1: no series)
  double alpha = 0, compliance_alpha = 0;
  double cv_rms_m = 0, blocked_rms_m = 0;  //!< of the chosen cell [m]
  double cv_rms_none_m = 0, blocked_rms_none_m = 0;  //!< of the first stage alone [m]
  std::string reason;           //!< why this cell, in words
  std::vector<int> joints;      //!< joints given a series (0-based)
  std::vector<JointErrorCvRow> table;
  std::vector<JointErrorModel> fold_models;  //!< the chosen cell fitted on each fold's training rows
  VectorX first_stage_correction;            //!< c_0: the corrections no series owns (all rows)
  std::vector<VectorX> fold_first_stage_corrections;  //!< ... per fold
  double time_s = 0;
};

//! Fit joint errors to point residuals R (N x 3, measured - predicted, base frame) [m] at joints
//! Q (N x dof) [rad]. `robot`: the (calibrated) chain with the measured point as its tool.
//! `folds`: the CV folds; R_per_fold (one N x 3 matrix per fold, optional): the residuals of
//! that fold's own first stage, so that a two-stage CV refits both stages (without it, R).
//! `first_stage` (3N x p, rows 3i..3i+2 for pose i): the derivatives of the predicted point by
//! the first stage's parameters, named by `first_stage_names`: fitted together, unpenalised
//! but for a scaled 1e-6, as one Gauss-Newton step of the joint problem; the part each series
//! needs is stored as that joint's correction, the rest as first_stage_correction.
//! The compliance's body frames come from `gravity_chain` (the nominal chain, as Calibration
//! evaluates them: its axes are the designed ones, so a vertical joint 1 sees no torque), else `robot`.
//! Cells no better than the first stage alone on the random or the blocked folds are not
//! eligible; among the eligible, the smallest geometric mean of the random and blocked RMS wins (ties
//! go to the simpler). None eligible: nothing is modelled (parts None).
//! \throws InputError on mismatched shapes, non-finite values or bad folds.
JointErrorFit fit_joint_errors(const RobotModel& robot, const Eigen::Ref<const MatrixX>& Q,
                               const Eigen::Ref<const MatrixX>& R, const std::vector<CvFold>& folds,
                               JointErrorParts parts, const JointErrorOptions& options = {},
                               const std::vector<MatrixX>* R_per_fold = nullptr, const MatrixX* first_stage = nullptr,
                               const std::vector<std::string>* first_stage_names = nullptr,
                               const RobotModel* gravity_chain = nullptr);

//! As fit_joint_errors, for several variants at once (the design and its Grams computed once);
//! one result per variant, in their order.
std::vector<JointErrorFit> fit_joint_errors_variants(const RobotModel& robot, const Eigen::Ref<const MatrixX>& Q,
                                                     const Eigen::Ref<const MatrixX>& R, const std::vector<CvFold>& folds,
                                                     const std::vector<JointErrorParts>& variants,
                                                     const JointErrorOptions& options = {},
                                                     const std::vector<MatrixX>* R_per_fold = nullptr,
                                                     const MatrixX* first_stage = nullptr,
                                                     const std::vector<std::string>* first_stage_names = nullptr,
                                                     const RobotModel* gravity_chain = nullptr);

//! Random k-fold partition of N rows (seeded) as CvFolds of partition 0.
std::vector<CvFold> random_folds(Eigen::Index N, int k, std::uint64_t seed);
//! Blocked folds: for each joint with a range of at least `min_range_rad`, its lower and upper
//! half (at the median); the workspace's halves along each principal axis of the points P (N x 3);
//! `clusters` workspace clusters (k-means of the points) and as many
//! joint-space clusters (k-means of the joints: configurations never measured together).
//! Rows limited to `max_rows` evenly spaced ones. Partitions numbered from `first_partition`.
std::vector<CvFold> blocked_folds(const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P,
                                  double min_range_rad, int clusters, int max_rows, int first_partition = 1);

}  // namespace elmcal
