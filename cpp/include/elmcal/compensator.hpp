#pragma once
//! \file compensator.hpp
//! Controller-side error compensation: for a target TCP pose, predict the
//! position error with a learned model and solve command = target - e(command)
//! by fixed-point iteration, then IK of the command. Errors are e = measured -
//! commanded, so commanding `command` lands the robot on `target`.
//!
//! Real-time shape (after ruckig): set up once (may throw), then
//! `update(input, output) -> CompStatus` with preallocated state: noexcept,
//! no heap allocation, the output carrying its own calculation time.

#include <elmcal/calibration.hpp>
#include <elmcal/ik.hpp>

#include <cstdint>
#include <memory>
#include <string>

namespace elmcal {

//! Result of one compensation step. One enum for the real-time loop.
enum class CompStatus : std::uint8_t {
  Ok,             //!< corrected command, converged, inside the model's domain
  Clamped,        //!< corrected, but the correction was limited to max_correction_m
  OutsideDomain,  //!< outside a learned part's domain: Skip left that part out, Clamp held it at the domain's edge
  NotConverged,   //!< fixed point not reached within max_iterations (command is the last iterate)
  Unreachable,    //!< IK of the command failed (no joints in the output)
  InvalidInput,   //!< non-finite target or seed
};
const char* to_string(CompStatus s) noexcept;

struct CompensatorOptions {
  double tolerance_m = 1e-7;       //!< fixed-point stop: change of the command [m]
  int max_iterations = 20;         //!< fixed-point cap
  double max_correction_m = 0.01;  //!< bound on |target - command| [m]; the step is clamped beyond it
  DomainPolicy policy = DomainPolicy::Skip;
};

//! One step's input: a target TCP pose in the model's frame and an IK seed.
struct CompensatorInput {
  Transform T_frame_target = Transform::Identity();  //!< target TCP pose [m] in the compensation frame
  Vector6 q_seed = Vector6::Zero();                  //!< IK seed (e.g. the last command) [rad]
};

//! One step's output.
struct CompensatorOutput {
  Transform T_frame_command = Transform::Identity();  //!< corrected TCP pose to command [m]
  Vector6 q_command = Vector6::Zero();  //!< joints of the command [rad] (when a robot is set)
  Vector3 predicted_error_m = Vector3::Zero();  //!< e-hat at the command [m] (predicted real - commanded, base frame)
  int iterations = 0;                   //!< fixed-point iterations used
  bool in_domain = true;
  double calculation_duration_us = 0;   //!< time spent in update() [us]
};

class Compensator {
 public:
  //! Compensation through a calibration, for a controller that runs the nominal
  //! kinematics: the command is the TCP pose whose nominal IK gives joints whose
  //! *predicted real* point (Calibration::predict_base) is the target. Targets are
  //! in the calibration cell's target frame (measurement frame or user frame).
  //! Joints come from the closed-form IK where the nominal chain is ortho-parallel
  //! with a spherical wrist, else from a fixed-size Newton IK seeded by the last
  //! command (allocation-free; KDL's numerical IK only when Newton fails).
  //! \throws InputError / KinematicsError on an inconsistent set-up.
  explicit Compensator(std::shared_ptr<const Calibration> calibration, CompensatorOptions options = {});

  //! From a calibration file (version 2 or 1), or an error model of `elmcal fit`
  //! (format elmcal-model) with the robot it belongs to: then `robot` (with its
  //! $BASE and $TOOL), T_world_frame (the user frame) and `cfg` give the cell.
  //! With a calibration file and a robot, the robot's URDF digest must match the file's.
  static Compensator from_model_file(const std::string& path, CompensatorOptions options,
                                     std::shared_ptr<const RobotModel> robot = nullptr,
                                     const Transform& T_world_frame = Transform::Identity(),
                                     const std::string& cnfg = "");

  //! One compensation step. noexcept; allocation-free unless the Newton IK fails (then KDL).
  CompStatus update(const CompensatorInput& in, CompensatorOutput& out) const noexcept;

  const Calibration& calibration() const noexcept { return *cal_; }
  std::shared_ptr<const Calibration> calibration_ptr() const noexcept { return cal_; }
  const CompensatorOptions& options() const noexcept { return opt_; }
  //! The nominal controller's robot (nominal chain, TCP = the calibration's tool).
  const RobotModel& robot() const noexcept { return *robot_; }
  bool has_robot() const noexcept { return true; }
  //! True when the joints come from the closed-form IK (real-time); false when the
  //! Newton IK is used (real-time from a close seed, KDL's numerical IK as fallback).
  bool analytic_ik() const noexcept { return static_cast<bool>(ik_); }
  //! Target frame in the robot's world (base) frame.
  const Transform& T_world_frame() const noexcept { return T_world_frame_; }

 private:
  bool solve_ik(const Transform& T_world_tcp, const Vector6& seed, Vector6& q) const noexcept;
  bool newton_ik(const Transform& T_world_tcp, const Vector6& seed, Vector6& q) const noexcept;
  struct Iterate;
  CompStatus fixed_point(Iterate& s, CompensatorOutput& out) const noexcept;
  CompStatus joint_newton(Iterate& s, const Vector6& q_seed, CompensatorOutput& out) const noexcept;
  void newton_attempt(Iterate& s, CompensatorOutput& out) const noexcept;
  CompStatus command_of(Iterate& s, CompensatorOutput& out) const noexcept;

  std::shared_ptr<const Calibration> cal_;
  CompensatorOptions opt_;
  std::shared_ptr<const RobotModel> robot_;
  std::shared_ptr<const RobotModel> chain_tool_;  // the calibrated chain with the tool (Newton's position rows)
  mutable Eigen::Matrix<double, 6, 6> Jc_;         // its Jacobian (scratch: one Compensator per thread)
  std::unique_ptr<AnalyticIK> ik_;
  std::unique_ptr<NumericIK> nik_;
  Transform T_world_frame_;
};

}  // namespace elmcal
