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

#include <elmcal/elm.hpp>
#include <elmcal/ik.hpp>

#include <cstdint>
#include <memory>
#include <string>

namespace elmcal {

//! Result of one compensation step. One enum for the real-time loop.
enum class CompStatus : std::uint8_t {
  Ok,             //!< corrected command, converged, inside the model's domain
  Clamped,        //!< corrected, but the correction was limited to max_correction_m
  OutsideDomain,  //!< the target lies outside the model's domain: policy Skip sent it uncorrected, Clamp used the nearest domain point
  NotConverged,   //!< fixed point not reached within max_iterations (command is the last iterate)
  Unreachable,    //!< IK of the command failed (no joints in the output)
  InvalidInput,   //!< non-finite target or seed
};
const char* to_string(CompStatus s) noexcept;

//! What the error model takes as input.
enum class ModelInputs { Xyz, Joints };

//! What to do with a target outside the domain of validity.
enum class DomainPolicy {
  Skip,   //!< send the target uncorrected (status OutsideDomain)
  Clamp,  //!< evaluate the model at the nearest point of the input box (status OutsideDomain)
};

//! The volume a model was trained in, in the model's own input units:
//! per-input ranges and the distance to the nearest training sample.
struct Domain {
  Eigen::VectorXd lower, upper;  //!< per-input range (with the margin already applied)
  MatrixX samples;               //!< training inputs, one per row (may be a subsample)
  double max_distance = 0;       //!< max distance to the nearest sample; 0 disables that test
  bool empty() const noexcept { return lower.size() == 0; }
  //! Build from training inputs: ranges widened by `margin` x range, max_distance =
  //! `distance_factor` x the 95th percentile of the samples' nearest-neighbour distances.
  static Domain from_samples(const Eigen::Ref<const MatrixX>& X, double margin = 0.05,
                             double distance_factor = 2.0);
};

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
  Vector3 predicted_error_m = Vector3::Zero();  //!< e-hat at the command [m]
  int iterations = 0;                   //!< fixed-point iterations used
  bool in_domain = true;
  double calculation_duration_us = 0;   //!< time spent in update() [us]
};

class Compensator {
 public:
  //! `model` maps inputs (xyz of the TCP in the frame, or joints) to the error.
  //! input_to_model: factor from SI (m or rad) to the model's input units;
  //! model_to_m: factor from the model's output units to m.
  //! `robot` (optional for Xyz models, 6 joints) gives the joints of the command
  //! through the analytic IK, or KDL's numerical IK for chains of another shape;
  //! T_world_frame places the compensation frame in the robot's world.
  //! \throws InputError / KinematicsError on inconsistent set-up.
  Compensator(Elm model, ModelInputs inputs, double input_to_model, double model_to_m, Domain domain,
              CompensatorOptions options, std::shared_ptr<const RobotModel> robot = nullptr,
              const Transform& T_world_frame = Transform::Identity(), const comau::Config& cfg = {});

  //! From an elmcal model file (inputs x_m/x_mm or j1_rad/j1_deg..., outputs dx_mm/dx_m...;
  //! domain from the file's "extra.domain"). With a robot, the file's URDF digest must match.
  static Compensator from_model_file(const std::string& path, CompensatorOptions options,
                                     std::shared_ptr<const RobotModel> robot = nullptr,
                                     const Transform& T_world_frame = Transform::Identity(),
                                     const comau::Config& cfg = {});

  //! One compensation step. noexcept, allocation-free.
  CompStatus update(const CompensatorInput& in, CompensatorOutput& out) const noexcept;

  ModelInputs inputs() const noexcept { return inputs_; }
  const Domain& domain() const noexcept { return domain_; }
  const CompensatorOptions& options() const noexcept { return opt_; }
  bool has_robot() const noexcept { return static_cast<bool>(robot_); }
  //! True when the joints come from the closed-form IK (real-time); false when the
  //! robot is not ortho-parallel and KDL's numerical IK is used (allocates, ~70 us).
  bool analytic_ik() const noexcept { return static_cast<bool>(ik_); }
  //! The model's error prediction [m] at a TCP position [m] (Xyz) or joints [rad] (Joints); not RT.
  Vector3 predict_error(const Eigen::Ref<const Eigen::VectorXd>& input_si) const;

 private:
  // e-hat [m] at SI input; returns false when outside the domain (value per policy).
  bool evaluate(const double* input_si, int n, Vector3& e_m) const noexcept;
  bool inside(const double* x_model) const noexcept;
  bool solve_ik(const Transform& T_world_tcp, const Vector6& seed, Vector6& q) const noexcept;

  Elm model_;
  ModelInputs inputs_;
  double in_scale_, out_scale_;
  Domain domain_;
  CompensatorOptions opt_;
  std::shared_ptr<const RobotModel> robot_;
  std::unique_ptr<AnalyticIK> ik_;
  std::unique_ptr<NumericIK> nik_;  // fallback for chains of another shape
  Transform T_world_frame_;
  comau::Config cfg_;
  mutable Eigen::VectorXd x_buf_;  // model-unit input
  mutable double y_buf_[3];
};

}  // namespace elmcal
