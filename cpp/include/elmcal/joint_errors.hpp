#pragma once
//! \file joint_errors.hpp
//! Joint transmission errors: a Fourier series in each joint's own angle,
//!   dq_j(q_j) = c_j0 + sum_k a_jk sin(k q_j) + b_jk cos(k q_j),
//! the error shape of gears (strain-wave and cycloidal reducers repeat their
//! errors once per output turn and at its harmonics). The measured point moves
//! by dp = sum_j J_j(q) dq_j(q_j) (J_j: translational Jacobian column of joint j),
//! so the series are fitted by ridge regression through the arm's Jacobian, with
//! the number of harmonics K and the ridge alpha chosen by k-fold CV.
//! Each series is valid on the joint range it was fitted on (plus a margin):
//! outside it the model is skipped or clamped, never extrapolated silently.

#include <elmcal/domain.hpp>
#include <elmcal/robot_model.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace elmcal {

//! One joint's series. Coefficients in rad (prismatic joints carry no series).
struct JointHarmonics {
  int harmonics = -1;         //!< K; -1: no model for this joint (dq = 0); 0: offset only
  double offset_rad = 0;      //!< c_j0
  VectorX sin_rad, cos_rad;   //!< a_jk, b_jk for k = 1..K
  double lower_rad = 0, upper_rad = 0;  //!< joint range of the fit (margin not included)
};

//! Per-joint harmonic errors of an arm; empty when no joint has a series.
class JointErrorModel {
 public:
  JointErrorModel() = default;
  //! \throws InputError for inconsistent sizes, non-finite values or a negative margin.
  JointErrorModel(std::vector<JointHarmonics> joints, double margin_rad);

  bool empty() const noexcept;
  int dof() const noexcept { return static_cast<int>(joints_.size()); }
  const std::vector<JointHarmonics>& joints() const noexcept { return joints_; }
  double margin_rad() const noexcept { return margin_rad_; }
  //! dq (size dof) at q. Returns false when a joint with a series lies outside its
  //! range + margin: with Skip that joint's dq is 0, with Clamp the series is
  //! evaluated at the range's end. noexcept, allocation-free.
  bool delta(const double* q, double* dq, DomainPolicy policy) const noexcept;
  //! d(dq_j)/dq_j at q (0 outside a joint's range + margin or without a series). noexcept.
  void derivative(const double* q, double* d) const noexcept;

 private:
  std::vector<JointHarmonics> joints_;
  double margin_rad_ = 0;
};

struct JointErrorOptions {
  std::vector<int> harmonics_grid = {0, 4, 8, 16, 32, 64, 128};  //!< K tried by CV (one K for all modelled joints)
  std::vector<double> alpha_grid = {1e-6, 1e-4, 1e-2};  //!< ridge alpha relative to the mean Gram diagonal
  double min_lever_ratio = 0.05;  //!< joints whose RMS lever arm is below this x the largest get no series
  double max_features_per_equation = 0.25;  //!< K is capped so that features <= this x 3N
  double margin_deg = 2.0;        //!< validity beyond the fitted joint range [deg]
};

//! One cell of the CV grid.
struct JointErrorCvRow {
  int harmonics = 0;
  double alpha = 0;     //!< relative alpha
  double cv_rms_m = 0;   //!< RMS of the out-of-fold point residual norms [m]
};

struct JointErrorFit {
  JointErrorModel model;
  int harmonics = -1;           //!< chosen K (-1: no joint modelled)
  double alpha = 0;            //!< chosen relative alpha
  double cv_rms_m = 0;          //!< its CV RMS [m]
  double cv_rms_none_m = 0;     //!< RMS of the residuals without the model [m]
  std::vector<int> joints;      //!< joints given a series (0-based)
  std::vector<JointErrorCvRow> table;
  MatrixX out_of_fold_m;        //!< N x 3 out-of-fold predictions of the residual at the chosen K, alpha [m]
  std::vector<JointErrorModel> fold_models;  //!< the chosen (K, alpha) fitted without fold f, per fold
  VectorX first_stage_correction;            //!< with first-stage columns: their coefficients (all rows)
  std::vector<VectorX> fold_first_stage_corrections;  //!< ... per fold
  double time_s = 0;
};

//! Fit joint harmonics to point residuals R (N x 3, measured - predicted, in the
//! robot's base frame) [m] at joints Q (N x dof) [rad]. `robot` is the (calibrated)
//! chain with the measured point as its tool. `fold` gives each row's CV fold
//! (0..k-1). With `R_per_fold` (one N x 3 matrix per fold: the residuals of that
//! fold's own first-stage model), out_of_fold_m refits the chosen (K, alpha) per
//! fold on those residuals, so that a two-stage CV refits both stages.
//! With `first_stage` (3N x p, rows 3i..3i+2 for pose i: the derivatives of the predicted
//! point [m] by the first stage's parameters), those columns are fitted together with the
//! harmonics, unpenalised: the first stage is corrected for what it absorbed of the joint
//! errors (first_stage_correction), as one Gauss-Newton step of the joint problem would.
//! \throws InputError on mismatched shapes, non-finite values or bad folds.
JointErrorFit fit_joint_errors(const RobotModel& robot, const Eigen::Ref<const MatrixX>& Q,
                               const Eigen::Ref<const MatrixX>& R, const std::vector<int>& fold,
                               const JointErrorOptions& options = {},
                               const std::vector<MatrixX>* R_per_fold = nullptr,
                               const MatrixX* first_stage = nullptr);

}  // namespace elmcal
