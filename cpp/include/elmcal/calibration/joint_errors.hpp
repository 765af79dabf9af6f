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
#include <elmcal/calibration/folds.hpp>
#include <elmcal/kinematics/robot_model.hpp>

#include <array>
#include <cmath>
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
  //! Files of elmcal 0.4 and before: the kinematic-stage changes fitted with this series (now the
  //! term's, JointErrorModel::correction).
  std::vector<ParamDelta> correction;
  //! Beyond its coverage the joint-error term fades to nothing over this width [rad] (0: a hard
  //! edge, files of elmcal 0.4 and before).
  double fade_rad = 0;
};

//! One lumped gravity-compliance term of joint `joint` from body `body` (body >= joint,
//! 0-based actuated-joint indices; body i is the child link of joint i with what is fixed to it).
//! joint = dof and dof + 1: the base tilt about the two horizontal axes (base_tilt_axes), any body.
struct ComplianceTerm {
  int joint = 0, body = 0;
  double mass_rad_per_m = 0;                //!< m_ij
  Vector3 moment_rad = Vector3::Zero();     //!< s_ij, in body i's frame
};

//! The deflections a joint's compliance was fitted on: outside them the compliance fades.
struct ComplianceRange {
  int joint = 0;                        //!< 0-based joint, or dof, dof + 1: the base tilt's axes
  double lower_rad = 0, upper_rad = 0;  //!< the joint's compliance deflection over the training poses [rad]
  double fade_rad = 0;                  //!< beyond them it fades linearly to nothing over this width [rad]
};

//! Gravity compliance of an arm; empty when it has no term.
struct GravityCompliance {
  Vector3 gravity_base = Vector3(0, 0, -1);  //!< unit gravity direction in the base frame
  std::vector<ComplianceTerm> terms;
  //! Its domain, in its own input (the deflections, i.e. the gravity loads, it saw): inside every
  //! range it applies, beyond any it fades with the smallest of the joints' weights. Empty: it
  //! applies everywhere (files of elmcal 0.4 and before).
  std::vector<ComplianceRange> ranges;
  //! The largest deflection of the measured point it can cause anywhere in the joint space [m]: a
  //! bound (every lumped mass at its largest lever at once), not a sample. 0: not known.
  double bound_m = 0;
  bool empty() const noexcept { return terms.empty(); }
};

//! The share of a term that applies at `distance` [rad] beyond its domain: 1 at the edge, falling
//! linearly to 0 at `fade` (0 beyond; a fade of 0 is a hard edge).
inline double fade_weight(double distance, double fade) noexcept {
  return distance <= 0 ? 1.0 : fade > 0 && distance < fade ? 1.0 - distance / fade : 0.0;
}

//! Per-joint errors of an arm: harmonic series and gravity compliance; empty when it has neither.
//! One term: it applies where every series lies inside its coverage and the compliance inside
//! the loads it saw; beyond, it fades (over the fade width of whatever lies outside) to the
//! calibration without it, its correction of the kinematic stage taken off with it.
class JointErrorModel {
 public:
  JointErrorModel() = default;
  //! `correction`: the kinematic-stage parameter changes fitted together with the term.
  //! \throws InputError for inconsistent sizes, non-finite values, unordered coverage or a negative margin.
  JointErrorModel(std::vector<JointHarmonics> joints, double margin_rad, GravityCompliance compliance = {},
                  std::vector<ParamDelta> correction = {});

  bool empty() const noexcept;
  bool has_series() const noexcept;
  int dof() const noexcept { return static_cast<int>(joints_.size()); }
  const std::vector<JointHarmonics>& joints() const noexcept { return joints_; }
  double margin_rad() const noexcept { return margin_rad_; }
  const GravityCompliance& compliance() const noexcept { return compliance_; }
  //! The kinematic-stage changes the term owns (with those of files of elmcal 0.4 and before, per series).
  const std::vector<ParamDelta>& correction() const noexcept { return correction_; }
  //! True when joint j's series applies at angle x (it has one and x lies in its coverage).
  bool covers(int j, double x) const noexcept;
  //! Harmonic dq (size dof) at q. Returns false when a joint with a series lies outside its
  //! coverage. With Skip a series outside its coverage fades over its fade width (dq = w x series,
  //! w from 1 at the edge to 0; its bit is set in `uncovered` while w < 1); with Clamp it is
  //! evaluated at the nearest covered angle in full. noexcept, allocation-free.
  bool delta(const double* q, double* dq, DomainPolicy policy, std::uint32_t* uncovered = nullptr) const noexcept;
  //! The series at q itself, in full (dq, dof entries), and the share of the term they allow
  //! (`weight`: the smallest of the series' fade weights; 1 inside every coverage). Bit j of
  //! `uncovered`: joint j outside its coverage. noexcept, allocation-free.
  void series_at(const double* q, double* dq, double& weight, std::uint32_t* uncovered = nullptr) const noexcept;
  //! Adds the compliance deflection to dq and returns the base tilt (a rotation vector [rad] about
  //! the chain's root), from the body frames and joint axes of the chain at q (RobotModel::body_frames),
  //! extended by two entries (with_base_tilt). `weight` (optional): the share of the term its ranges
  //! allow (1 inside them, falling to 0 across their fades); with Clamp each joint's deflection is
  //! held at its range instead (weight 1). noexcept, allocation-free.
  Vector3 add_compliance(const Transform* body_frames, const Vector3* axes, double* dq, double* weight = nullptr,
                         DomainPolicy policy = DomainPolicy::Skip) const noexcept;
  //! d(dq_j)/dq_j of the series at q (0 outside coverage or without a series). noexcept.
  void derivative(const double* q, double* d) const noexcept;

 private:
  std::vector<JointHarmonics> joints_;
  double margin_rad_ = 0;
  GravityCompliance compliance_;
  std::vector<ParamDelta> correction_;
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
  //! Coverage at K: within max(margin, coverage_periods x 360/K deg) of a sample (gaps count);
  //! beyond it the series fades to nothing over the same width.
  double coverage_periods = 0.25;
  //! The compliance's domain: each joint's deflections over the training poses; beyond them it fades
  //! to nothing over this share of their range.
  double compliance_fade = 0.25;
  //! Physics: a compliance whose largest deflection of the measured point anywhere in the joint space
  //! (a bound) exceeds this x the arm's reach (the sum of its link lengths) is not eligible. 2e-3: 3.6 mm
  //! for a UR10 (which sags well under 1 mm), 5 mm for the NS 12-1.85 (its compliant twin in the tests,
  //! joint 2 at 6e5 Nm/rad with a 12 kg payload, sags up to 3.4 mm at the flange).
  double compliance_max_deflection_per_reach = 2e-3;
  //! Physics: ... and whose bound exceeds this x its largest deflection on the training poses: lumped
  //! masses that are large yet do little where they were fitted are dormant there and add up elsewhere
  //! (non-negative masses cannot cancel, but levers that vanish in the data can hide them).
  double compliance_max_extrapolation = 3.0;
  //! Physics: a series whose amplitude over its domain exceeds this is not eligible [rad]: from the
  //! second harmonic on (the offset and the first harmonic trade with the kinematic stage's zero offset
  //! and axis, whose physical range bounds them). 0.5 deg: many times a reducer's transmission error
  //! (the IPA UR10's fitted series: 0.02-0.06 deg RMS, 0.05-0.3 deg at most).
  double max_series_amplitude_rad = 0.5 * M_PI / 180.0;
  //! A cell (and a candidate) is eligible only when, on every blocked fold, its mean error exceeds
  //! the first stage's (its base's) by no more than the fold's noise: at most this many standard
  //! errors of the paired difference, or at most fold_noise_share of the base's mean error there
  //! (2 %: 10 um on a fold at 0.5 mm, below a laser tracker's noise).
  double fold_noise_sigmas = 2.0;
  double fold_noise_share = 0.02;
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

//! One cell of the CV grid.
struct JointErrorCvRow {
  JointErrorParts parts = JointErrorParts::None;
  int harmonics = -1;
  double alpha = 0;             //!< relative alpha of the harmonics
  double compliance_alpha = 0;  //!< relative alpha of the compliance
  double cv_rms_m = 0;          //!< RMS of the out-of-fold point residual norms, random folds [m]
  double blocked_rms_m = 0;     //!< the same over the blocked folds [m] (0 without blocked folds)
  //! No worse than the first stage alone on the random folds, the blocked folds and each blocked
  //! fold (within its noise); for the chosen cell, within the physical bounds too.
  bool eligible = false;
  std::string note;             //!< why not eligible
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
  double compliance_bound_m = 0;     //!< the chosen compliance's largest deflection anywhere (a bound) [m]
  double series_amplitude_rad = 0;   //!< the chosen series' largest amplitude from the second harmonic on [rad]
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

}  // namespace elmcal
