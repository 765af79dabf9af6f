#pragma once
//! \file compensator.hpp
//! Controller-side error compensation: for a target TCP pose, find the command that lands the
//! real robot on it, command = target - e_hat(command) by fixed point (e = measured - commanded),
//! and its joints for a controller that runs the nominal kinematics.
//!
//! Real-time shape (after ruckig): set up once (may throw), then
//! `update(input, output) -> CompStatus` with preallocated state: noexcept, no heap
//! allocation, bounded time (fixed iteration budgets, a reach check first), the output
//! carrying its own calculation time. Any arm of up to kMaxJoints joints: the closed-form IK
//! for ortho-parallel 6-axis arms with a spherical wrist, else Newton in joint space from the
//! seed (a redundant arm keeps the seed's redundancy: minimum-norm steps).
//!
//! CompensationStream runs a sequence of targets as a controller does: the orientation rule,
//! the first-seed rule and the seed carry, the status counts, in one place for the controller,
//! the bindings and the CLI.

#include <elmcal/calibration/calibration.hpp>
#include <elmcal/kinematics/ik.hpp>

#include <array>
#include <cstdint>
#include <memory>
#include <string>

namespace elmcal {

//! Result of one compensation step. One enum for the real-time loop.
enum class CompStatus : std::uint8_t {
  Ok,             //!< corrected command, converged, every part of the calibration applies
  Clamped,        //!< corrected, but the correction was limited to max_correction_m
  OutsideDomain,  //!< converged, but a part of the calibration does not apply there (Skip left it out, Clamp held it at its edge)
  NotConverged,   //!< no command within the iteration budget: no joints
  Unreachable,    //!< no joints reach the command (beyond reach, joint limits, singular): no joints
  InvalidInput,   //!< non-finite target or seed, or a seed of the wrong size: no joints
};
const char* to_string(CompStatus s) noexcept;
//! The statuses whose output carries joints a robot may execute (ok, clamped, outside_domain).
inline bool executable(CompStatus s) noexcept {
  return s == CompStatus::Ok || s == CompStatus::Clamped || s == CompStatus::OutsideDomain;
}
constexpr int kCompStatusCount = 6;

struct CompensatorOptions {
  double tolerance_m = 1e-7;       //!< fixed-point stop: change of the command [m]
  //! joint-space Newton's stop on the orientation [rad] (arms without a closed form): 1e-6 rad moves
  //! a point 0.1 um at 100 mm, far under any arm's orientation repeatability (~1e-4 rad)
  double orientation_tolerance_rad = 1e-6;
  int max_iterations = 20;         //!< fixed-point (or joint-space Newton) budget per target
  double max_correction_m = 0.01;  //!< bound on |target - command| [m]; the step is clamped beyond it
  DomainPolicy policy = DomainPolicy::Skip;
  int max_ik_iterations = 30;      //!< Newton IK budget per solve (arms without a closed form)
};

//! One step's input: a target TCP pose in the calibration's target frame and an IK seed.
struct CompensatorInput {
  Transform T_frame_target = Transform::Identity();  //!< target TCP pose [m] in the target frame
  JointVector q_seed;  //!< IK seed [rad] (e.g. the last command); empty: the calibration's nearest measured configuration
};

//! One step's output.
struct CompensatorOutput {
  Transform T_frame_command = Transform::Identity();  //!< corrected TCP pose to command [m]
  JointVector q_command;                //!< joints of the command [rad]; empty unless executable(status)
  Vector3 predicted_error_m = Vector3::Zero();  //!< e-hat at the command [m] (predicted real - commanded, base frame)
  int iterations = 0;                   //!< fixed-point / Newton iterations used
  PredictionFlags domain;               //!< which parts of the calibration apply at the command (outside_parts() names the others)
  double calculation_duration_us = 0;   //!< time spent in update() [us]
  bool in_domain() const noexcept { return domain.ok(); }  //!< every part of the calibration applies at the command
};

class Compensator {
 public:
  //! Compensation through a calibration, for a controller that runs the nominal kinematics: the
  //! command is the TCP pose whose nominal IK gives joints whose *predicted real* point
  //! (Calibration::predict_base) is the target. Targets are in the calibration cell's target frame.
  //! \throws InputError / KinematicsError on an inconsistent set-up (a robot-free error model,
  //! more than kMaxJoints joints).
  explicit Compensator(std::shared_ptr<const Calibration> calibration, CompensatorOptions options = {});

  //! From a calibration file (version 2 or 1), or an error model of `elmcal fit` (format
  //! elmcal-model) with the robot it belongs to: then `robot` (with its $BASE and $TOOL),
  //! T_world_uframe (the user frame) and `cnfg` give the cell. With a calibration file and a
  //! robot, the robot's URDF digest must match the file's.
  static Compensator from_model_file(const std::string& path, CompensatorOptions options,
                                     std::shared_ptr<const RobotModel> robot = nullptr,
                                     const Transform& T_world_uframe = Transform::Identity(),
                                     const std::string& cnfg = "");

  //! One compensation step. noexcept, allocation-free, bounded time.
  CompStatus update(const CompensatorInput& in, CompensatorOutput& out) const noexcept;
  //! A seed for a target [frame] without one: the closed-form IK with the cell's configuration
  //! flags (Comau), else the calibration's measured configuration whose nominal point is nearest
  //! the target, else the middle of the joint ranges. noexcept, allocation-free.
  void seed_for(const Transform& T_frame_target, JointVector& q) const noexcept;

  const Calibration& calibration() const noexcept { return *cal_; }
  std::shared_ptr<const Calibration> calibration_ptr() const noexcept { return cal_; }
  const CompensatorOptions& options() const noexcept { return opt_; }
  int dof() const noexcept { return robot_->dof(); }
  //! The nominal controller's robot (nominal chain, TCP = the calibration's tool).
  const RobotModel& robot() const noexcept { return *robot_; }
  //! True when the joints come from the closed-form IK; false: Newton in joint space.
  bool analytic_ik() const noexcept { return static_cast<bool>(ik_); }
  //! The target frame in the robot's base frame.
  const Transform& T_base_targets() const noexcept { return T_base_targets_; }
  //! The farthest the TCP gets from the first joint's origin [m] (the reach check).
  double reach_m() const noexcept { return reach_m_; }

 private:
  struct Iterate;
  bool solve_ik(const Transform& T_base_tcp, const JointVector& seed, JointVector& q) const noexcept;
  bool newton_ik(const Transform& T_base_tcp, const JointVector& seed, JointVector& q) const noexcept;
  CompStatus fixed_point(Iterate& s, CompensatorOutput& out) const noexcept;
  CompStatus joint_newton(Iterate& s, CompensatorOutput& out) const noexcept;
  bool newton_attempt(Iterate& s, CompensatorOutput& out) const noexcept;
  CompStatus finish(Iterate& s, CompensatorOutput& out) const noexcept;
  bool reachable(const Vector3& p_base) const noexcept;

  std::shared_ptr<const Calibration> cal_;
  CompensatorOptions opt_;
  std::shared_ptr<const RobotModel> robot_;       // nominal chain with the tool
  std::shared_ptr<const RobotModel> chain_tool_;  // the calibrated chain with the tool (Newton's position rows)
  std::unique_ptr<AnalyticIK> ik_;
  comau::Config cnfg_;
  bool has_cnfg_ = false;
  Transform T_base_targets_;
  Vector3 o_first_ = Vector3::Zero();  // first joint's origin (base frame)
  double reach_m_ = 0;
  JointVector middle_;                 // middle of the joint ranges (the last-resort seed)
};

//! What a stream does with a target: its pose, whether it gives its orientation, and seed joints.
struct StreamTarget {
  Transform T_frame_target = Transform::Identity();
  bool has_orientation = true;  //!< false: the orientation rule fills it in
  JointVector q_seed;           //!< the target's own joints [rad] (e.g. planned ones); empty: none
};

//! A sequence of targets as a controller runs it, the one place of these rules:
//! - orientation: a target's own; else, with seed joints, the nominal TCP orientation at them;
//!   else the calibration cell's default (one value per cell);
//! - seed: the target's own joints; else the last executable command; else (the first target,
//!   or after one that had none) Compensator::seed_for. A target seeded by the last command that
//!   does not come out ok is tried once more from seed_for, and the better answer kept;
//! - status counts.
//! noexcept and allocation-free per target.
class CompensationStream {
 public:
  explicit CompensationStream(const Compensator& comp) noexcept : comp_(comp) {}
  CompStatus next(const StreamTarget& target, CompensatorOutput& out) noexcept;
  //! Targets answered with each status (indexed by CompStatus).
  const std::array<int, kCompStatusCount>& counts() const noexcept { return counts_; }
  void reset() noexcept;

 private:
  const Compensator& comp_;
  JointVector last_;  // last executable command (empty: none)
  std::array<int, kCompStatusCount> counts_{};
};

}  // namespace elmcal
