#pragma once
//! \file planning.hpp
//! Measurement planning: which poses of a candidate pool to measure. The chosen set makes the
//! kinematic parameters observable (greedy I- or D-optimal on the column-scaled identification
//! Jacobian with exchange refinement) and covers each joint's range as densely as a joint-error
//! series of order K needs (the coverage rule of the joint-error model: no gap wider than
//! 2 x coverage_periods x 360/K deg), ordered for short robot travel. The prediction (each
//! parameter's standard error, the calibrated model's expected position error) comes from the
//! identification covariance under white measurement noise.

#include <elmcal/calibration/identification.hpp>

#include <functional>
#include <string>
#include <vector>

namespace elmcal {

//! What the greedy selection and the exchange maximise.
enum class PlanCriterion {
  IOptimal,  //!< the pool's mean prediction variance tr(Cov W) falls most: the expected position error itself
  DOptimal,  //!< log det of the information grows most: the parameters' joint confidence volume shrinks most
};

struct PlanOptions {
  int poses = 0;              //!< N to choose; 0: the smallest N whose prediction reaches target_m
  double target_m = 0;        //!< with poses = 0: the expected position error to reach [m]
  int max_poses = 0;          //!< with poses = 0: the largest N tried (0: min(pool, 2000))
  //! Per-coordinate standard deviation of what the kinematic fit cannot explain [m]: the tracker's
  //! noise and what the kinematic model leaves (joint errors, compliance), both noise to the fit and
  //! both on every new pose. 0.2 mm (an assumption, stated where it is used): a conservative level
  //! for real arms -- the commercial reference leaves 0.3-0.5 mm on large robots after calibration,
  //! a laser tracker alone 0.02 mm; a previous calibration of the robot's type gives its own.
  double noise_m = 200e-6;
  //! The joint-error series order the coverage is for: a joint's range is covered in cells of
  //! coverage_periods x 2 pi / K rad (JointErrorOptions' rule), each cell the pool can reach gets a pose.
  //! 32 (cells of 2.8 deg): on the IPA UR10 data, whose error after the kinematic stage is mostly the
  //! joints' own, 200 poses planned with it calibrate about as well as 400 random ones; with K = 8 and
  //! half the poses for coverage, worse than 200 random ones (docs/benchmarks.md).
  int harmonics = 32;
  //! At most this share of N is chosen for coverage first (the most new cells, ties by the criterion);
  //! 1: coverage until every cell holds a pose, then the criterion alone.
  double coverage_share = 1.0;
  int exchange_passes = 1;      //!< exchange refinement passes over the chosen set (0: greedy only)
  //! With N >= 3: the promise also for another set-up whose registration is fitted anew on N poses
  //! (evaluate --reregister N): PlanResult::predicted_reregistered_rms_m. 0: none.
  int reregister_poses = 0;
  //! Called as the plan goes (stage, fraction 0..1), from the calling thread, at least every few
  //! hundred candidate evaluations: a display, or a way out (an exception it throws ends plan_poses).
  std::function<void(const std::string&, double)> progress;
  PlanCriterion criterion = PlanCriterion::IOptimal;
  IdentificationOptions identification;  //!< which parameters, and identify()'s rank test
};

//! A joint's coverage by the chosen poses.
struct PlanCoverage {
  std::string joint;
  int cells = 0;          //!< cells the pool reaches
  int covered = 0;        //!< of them, cells holding a chosen pose
  double max_gap_rad = 0;  //!< widest gap between neighbouring chosen angles (or the range ends), less the pool's own widest hole in it
};

struct PlanResult {
  std::vector<Eigen::Index> selected;  //!< pool rows, in visiting order
  std::vector<ParamEstimate> params;   //!< all parameters; std = predicted standard error of the identified ones
  int rank = 0;                        //!< parameters the pool identifies (the chosen set is planned for them)
  double observability_index = 0;      //!< O1 of the chosen set (as IdentificationResult's)
  double condition_number = 0;         //!< of the chosen set's scaled Jacobian
  //! Expected RMS over the pool of the calibrated model's position error (parameter noise alone) [m].
  double predicted_rms_m = 0;
  //! Expected RMS of a held-out measured error: sqrt(predicted_rms^2 + 3 noise^2) [m].
  double predicted_measured_rms_m = 0;
  //! With PlanOptions::reregister_poses = R: predicted_measured_rms_m with the registration's own error
  //! added, its 6 parameters fitted on R poses: sqrt(predicted_measured^2 + 6 noise^2 / R) [m] (the
  //! least-squares prediction variance, p / n per equation, of 6 parameters from 3R equations). What the
  //! set-up change itself does (temperature, other loads) is not in it. 0 without.
  double predicted_reregistered_rms_m = 0;
  //! predicted_rms_m of the greedy sequence's first n poses, index n - 1 (inf while not all identified).
  std::vector<double> predicted_rms_by_n_m;
  std::vector<PlanCoverage> coverage;  //!< joints that move in the pool
  //! Sum over the order of the largest move between neighbours of the revolute joints [rad] and of
  //! the prismatic ones [m] (the order counts a metre as a radian: 1 m/s against 1 rad/s).
  double travel_rad = 0, travel_m = 0;
  double time_s = 0;
};

//! Choose poses from a pool of joint configurations Q (M x dof) [rad], measured at p_tip (tip frame) [m]
//! in a frame with T_meas_base. \throws InputError for an empty pool, non-finite joints, N larger than
//! the pool or below the number of parameters the pool identifies, a target no N up to max_poses reaches,
//! or options out of range.
PlanResult plan_poses(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q, const Transform& T_meas_base,
                      const Vector3& p_tip, const PlanOptions& options = {});

}  // namespace elmcal
