#include "atomic_file.hpp"

#include <elmcal/compensator.hpp>
#include <elmcal/error.hpp>
#include <elmcal/model_file.hpp>

#include <Eigen/LU>

#include <algorithm>
#include <vector>
#include <chrono>
#include <cmath>
#include <limits>

namespace elmcal {

const char* to_string(CompStatus s) noexcept {
  switch (s) {
    case CompStatus::Ok: return "ok";
    case CompStatus::Clamped: return "clamped";
    case CompStatus::OutsideDomain: return "outside_domain";
    case CompStatus::NotConverged: return "not_converged";
    case CompStatus::Unreachable: return "unreachable";
    case CompStatus::InvalidInput: return "invalid_input";
  }
  return "unknown";
}


Compensator::Compensator(std::shared_ptr<const Calibration> calibration, CompensatorOptions options)
    : cal_(std::move(calibration)), opt_(options) {
  if (!cal_) throw InputError("compensator: no calibration");
  if (!(opt_.tolerance_m > 0) || opt_.max_iterations < 1 || !(opt_.max_correction_m > 0) ||
      !std::isfinite(opt_.tolerance_m) || !std::isfinite(opt_.max_correction_m) || opt_.max_iterations > 10000)
    throw InputError("compensator: tolerance_m and max_correction_m must be finite and > 0, max_iterations in 1..10000");
  if (cal_->robot_free())
    throw InputError("compensator: this is an error model fitted without a robot (elmcal fit without --robot): "
                     "compensation needs the robot's kinematics. Re-run 'elmcal fit DATA --robot ROBOT -o MODEL.json'");
  if (cal_->dof() != 6)
    throw InputError("compensator: the robot must have 6 joints, '" + cal_->nominal().name() + "' has " +
                     std::to_string(cal_->dof()));
  robot_ = std::make_shared<const RobotModel>(cal_->nominal().with_tool(cal_->T_tip_tool()));
  chain_tool_ = std::make_shared<const RobotModel>(cal_->chain().with_tool(cal_->T_tip_tool()));
  T_world_frame_ = cal_->T_base_targets();
  try {
    ik_ = std::make_unique<AnalyticIK>(*robot_);
  } catch (const KinematicsError&) {
    nik_ = std::make_unique<NumericIK>(*robot_);  // not ortho-parallel: Newton from the seed, KDL as fallback
  }
}

Compensator Compensator::from_model_file(const std::string& path, CompensatorOptions options,
                                         std::shared_ptr<const RobotModel> robot, const Transform& T_world_frame,
                                         const std::string& cnfg) {
  std::string head = detail::read_file(path, "calibration file");
  std::shared_ptr<const Calibration> cal;
  if (head.find("\"elmcal-model\"") != std::string::npos && head.find("\"elmcal-calibration\"") == std::string::npos) {
    if (!robot)
      throw InputError("'" + path + "' is an error model of 'elmcal fit' (format elmcal-model): give the robot it "
                       "belongs to, or re-run 'elmcal fit' to write a calibration file");
    CalibrationCell cell;
    cell.targets_in_measurement_frame = false;
    cell.T_base_uframe = robot->T_world_base().inverse() * T_world_frame;
    cell.cnfg = cnfg;
    const RobotModel bare = robot->with_base(Transform::Identity()).with_tool(Transform::Identity());
    cal = Calibration::from_model_file(path, bare, cell, robot->T_flange_tcp());
  } else {
    cal = Calibration::from_json(head, "'" + path + "'");
    if (cal->robot_free())
      throw InputError("'" + path + "' is an error model fitted without a robot (elmcal fit without --robot): "
                       "compensation needs the robot's kinematics. Re-run 'elmcal fit DATA --robot ROBOT -o MODEL.json'");
    if (robot && robot->urdf_digest() != cal->nominal_urdf_digest())
      throw InputError("calibration file '" + path + "' belongs to robot '" + cal->nominal().name() + "' (URDF digest " +
                       cal->nominal_urdf_digest() + "), not to '" + robot->name() + "' (digest " + robot->urdf_digest() + ")");
  }
  return Compensator(std::move(cal), options);
}

bool Compensator::newton_ik(const Transform& T, const Vector6& seed, Vector6& q) const noexcept {
  // Gauss-Newton on the 6-D pose error with the geometric Jacobian: fixed-size, no allocation.
  Eigen::Matrix<double, 6, 6> J;
  Vector6 x = seed;
  for (int it = 0; it < 12; ++it) {
    const Transform F = robot_->fk_unchecked(x);
    Vector6 err;
    err.head<3>() = T.translation() - F.translation();
    const Eigen::AngleAxisd aa(T.linear() * F.linear().transpose());
    err.tail<3>() = aa.angle() * aa.axis();
    if (err.head<3>().norm() < 1e-10 && err.tail<3>().norm() < 1e-10) {
      q = x;
      return robot_->within_limits(q, 1e-9);
    }
    robot_->jacobian(x, J);
    const Eigen::PartialPivLU<Eigen::Matrix<double, 6, 6>> lu(J);
    if (!(std::abs(J.determinant()) > 1e-12)) return false;
    x += lu.solve(err);
    if (!x.allFinite()) return false;
  }
  return false;
}

bool Compensator::solve_ik(const Transform& T, const Vector6& seed, Vector6& q) const noexcept {
  if (ik_) return ik_->solve_nearest(T, seed, q) == IkStatus::Ok;
  if (newton_ik(T, seed, q)) return true;
  try {
    const NumericIkResult r = nik_->solve(T, seed);
    if (r.status != IkStatus::Ok) return false;
    q = r.q;
    return true;
  } catch (...) {  // allocation failure: report as unreachable rather than throw
    return false;
  }
}

// What one update carries between its stages.
struct Compensator::Iterate {
  Transform T_target;  // the target in the base frame
  Vector3 p_t;         // its position
  Vector3 c;           // the command: the nominal TCP position the controller is sent
  Vector6 q;           // the joints of the command (the IK seed while iterating)
  bool clamped = false, converged = false;
  PredictionFlags known;  // domain / joint-range flags of the calibration's prediction
};

CompStatus Compensator::update(const CompensatorInput& in, CompensatorOutput& out) const noexcept {
  const auto t0 = std::chrono::steady_clock::now();
  out.iterations = 0;
  out.in_domain = true;
  out.predicted_error_m.setZero();
  CompStatus status = CompStatus::InvalidInput;
  if (in.T_frame_target.matrix().allFinite() && in.q_seed.allFinite()) {
    Iterate s;
    s.T_target = T_world_frame_ * in.T_frame_target;  // work in the base frame
    s.p_t = s.T_target.translation();
    s.c = s.p_t;
    s.q = in.q_seed;
    status = cal_->point_only() || ik_ ? fixed_point(s, out) : joint_newton(s, in.q_seed, out);
  }
  out.calculation_duration_us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
  return status;
}

// Fixed point on the command, c <- p_t - e(c), e(c) = f(c) - c, with f the predicted real point of
// command c: from the nominal point alone (an error model of `fit`: no IK inside the loop), or
// through the closed-form IK of c.
CompStatus Compensator::fixed_point(Iterate& s, CompensatorOutput& out) const noexcept {
  const bool point = cal_->point_only();
  Transform T = s.T_target;
  for (int k = 0; k < opt_.max_iterations; ++k) {
    out.iterations = k + 1;
    Vector3 f;
    if (point) {
      f = k == 0 ? cal_->predict_from_point(s.c, opt_.policy, &s.known)
                 : cal_->predict_from_point(s.c, opt_.policy, nullptr, &s.known);
    } else {
      T.translation() = s.c;
      Vector6 qn;
      if (!solve_ik(T, s.q, qn)) return CompStatus::Unreachable;
      s.q = qn;
      f = k == 0 ? cal_->predict_base(s.q.data(), opt_.policy, &s.known)
                 : cal_->predict_base_known(s.q.data(), opt_.policy, s.known);
    }
    const Vector3 e = f - s.c;
    out.predicted_error_m = e;
    Vector3 c_new = s.p_t - e;
    const double corr = (c_new - s.p_t).norm();
    s.clamped = corr > opt_.max_correction_m;
    if (s.clamped) c_new = s.p_t + (c_new - s.p_t) * (opt_.max_correction_m / corr);
    const double step = (c_new - s.c).norm();
    s.c = c_new;
    if (step < opt_.tolerance_m) {
      s.converged = true;
      break;
    }
  }
  return command_of(s, out);
}

// The joints of command s.c (nominal IK from s.q) and the status.
CompStatus Compensator::command_of(Iterate& s, CompensatorOutput& out) const noexcept {
  out.in_domain = s.known.ok();
  Transform T = s.T_target;
  T.translation() = s.c;
  out.T_frame_command = T_world_frame_.inverse() * T;
  if (!solve_ik(T, s.q, out.q_command)) return CompStatus::Unreachable;
  if (!out.in_domain) return CompStatus::OutsideDomain;
  if (!s.converged) return CompStatus::NotConverged;
  return s.clamped ? CompStatus::Clamped : CompStatus::Ok;
}

// No closed form: Newton in joint space on [f(q) - p_t; log(R_t R(q)^T)] = 0, f the calibration's
// predicted point, R the nominal TCP orientation, with the calibrated Jacobian (refreshed while the
// error is large): the same fixed point as above, c = p_nominal(q), without an IK per iteration.
CompStatus Compensator::joint_newton(Iterate& s, const Vector6& q_seed, CompensatorOutput& out) const noexcept {
  // From a far seed (the first target, a jump), plain Newton may wander: then seed again from the
  // nominal IK of the target itself (Newton, or KDL's LMA: allocates, not real-time) and retry.
  for (int attempt = 0; attempt < 2 && !s.converged; ++attempt) {
    if (attempt == 1) {
      Vector6 q0;
      if (!solve_ik(s.T_target, q_seed, q0)) return CompStatus::Unreachable;
      s.q = q0;
    }
    newton_attempt(s, out);
  }
  if (!s.converged && (s.c - s.p_t).norm() > opt_.max_correction_m) s.c = s.p_t;  // no usable iterate
  const double corr = (s.c - s.p_t).norm();
  if (corr > opt_.max_correction_m) {
    s.c = s.p_t + (s.c - s.p_t) * (opt_.max_correction_m / corr);
    s.clamped = true;
  } else if (s.converged && robot_->within_limits(s.q, 1e-9)) {
    out.in_domain = s.known.ok();
    Transform T = s.T_target;
    T.translation() = s.c;
    out.T_frame_command = T_world_frame_.inverse() * T;
    out.q_command = s.q;
    return out.in_domain ? CompStatus::Ok : CompStatus::OutsideDomain;
  }
  return command_of(s, out);
}

void Compensator::newton_attempt(Iterate& s, CompensatorOutput& out) const noexcept {
  Eigen::Matrix<double, 6, 6> J;
  Eigen::PartialPivLU<Eigen::Matrix<double, 6, 6>> lu;
  bool fresh = false;
  double last = std::numeric_limits<double>::infinity();
  for (int k = 0; k < opt_.max_iterations; ++k) {
    out.iterations += 1;
    const Transform F = robot_->fk_unchecked(s.q);
    const Vector3 f = k == 0 ? cal_->predict_base(s.q.data(), opt_.policy, &s.known)
                             : cal_->predict_base_known(s.q.data(), opt_.policy, s.known);
    Vector6 err;
    err.head<3>() = s.p_t - f;
    const Eigen::AngleAxisd aa(s.T_target.linear() * F.linear().transpose());
    err.tail<3>() = aa.angle() * aa.axis();
    s.c = F.translation();
    out.predicted_error_m = f - s.c;
    if (err.head<3>().norm() < opt_.tolerance_m && err.tail<3>().norm() < 1e-8) {
      s.converged = robot_->within_limits(s.q, 1e-9);
      return;
    }
    // Jacobian: position rows of the calibrated chain, orientation rows of the nominal one;
    // refreshed while the error is large or falls slowly (near singularities), else reused.
    const double now = err.norm();
    if (!fresh || now > 1e-4 || now > 0.1 * last) {
      robot_->jacobian(s.q, J);
      chain_tool_->jacobian(s.q, Jc_);
      // the joint errors move joint j by dq_j(q_j): d p / d q_j = J_j (1 + dq_j'(q_j))
      double dd[6] = {0, 0, 0, 0, 0, 0};
      if (!cal_->joint_errors().empty()) cal_->joint_errors().derivative(s.q.data(), dd);
      for (int j = 0; j < 6; ++j) J.block<3, 1>(0, j) = Jc_.block<3, 1>(0, j) * (1.0 + dd[j]);
      lu.compute(J);
      if (!(std::abs(lu.determinant()) > 1e-12)) return;
      fresh = true;
    }
    const double prev = last;
    last = now;
    s.q += lu.solve(err);
    if (!s.q.allFinite()) return;
    // Linear convergence at the observed rate (now / previous): when the step just taken is
    // predicted to leave well under half the tolerance, stop without evaluating the model once
    // more (a third of the step's time).
    if (k > 0 && now * (now / prev) < 0.5 * opt_.tolerance_m && err.tail<3>().norm() < 1e-8) {
      s.c = robot_->fk_unchecked(s.q).translation();
      s.converged = robot_->within_limits(s.q, 1e-9);
      return;
    }
  }
}

}  // namespace elmcal
