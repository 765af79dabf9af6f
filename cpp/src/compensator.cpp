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

CompStatus Compensator::update(const CompensatorInput& in, CompensatorOutput& out) const noexcept {
  const auto t0 = std::chrono::steady_clock::now();
  auto finish = [&](CompStatus s) {
    out.calculation_duration_us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
    return s;
  };
  out.iterations = 0;
  out.in_domain = true;
  out.predicted_error_m.setZero();
  if (!in.T_frame_target.matrix().allFinite() || !in.q_seed.allFinite()) return finish(CompStatus::InvalidInput);
  // Work in the base frame: the target, and the command c (TCP position for the nominal controller).
  const Transform T_target = T_world_frame_ * in.T_frame_target;
  const Vector3 p_t = T_target.translation();
  Transform T = T_target;
  Vector3 c = p_t;
  Vector6 q = in.q_seed;
  bool clamped = false, converged = false;
  PredictionFlags known;
  if (cal_->point_only() || ik_) {
    // Fixed point on the command, c <- p_t - e(c), e(c) = f(c) - c, with f the predicted real point
    // of command c: from the nominal point alone (an error model of `fit`: no IK inside the loop),
    // or through the closed-form IK of c.
    const bool point = cal_->point_only();
    for (int k = 0; k < opt_.max_iterations; ++k) {
      out.iterations = k + 1;
      Vector3 f;
      if (point) {
        f = k == 0 ? cal_->predict_from_point(c, opt_.policy, &known)
                   : cal_->predict_from_point(c, opt_.policy, nullptr, &known);
      } else {
        T.translation() = c;
        Vector6 qn;
        if (!solve_ik(T, q, qn)) return finish(CompStatus::Unreachable);
        q = qn;
        f = k == 0 ? cal_->predict_base(q.data(), opt_.policy, &known)
                   : cal_->predict_base_known(q.data(), opt_.policy, known);
      }
      const Vector3 e = f - c;
      out.predicted_error_m = e;
      Vector3 c_new = p_t - e;
      const double corr = (c_new - p_t).norm();
      clamped = corr > opt_.max_correction_m;
      if (clamped) c_new = p_t + (c_new - p_t) * (opt_.max_correction_m / corr);
      const double step = (c_new - c).norm();
      c = c_new;
      if (step < opt_.tolerance_m) {
        converged = true;
        break;
      }
    }
  } else {
    // No closed form: Newton in joint space on [f(q) - p_t; log(R_t R(q)^T)] = 0, f the calibration's
    // predicted point, R the nominal TCP orientation, with the nominal Jacobian (refreshed while the
    // error is large): the same fixed point as above, c = p_nominal(q), without an IK per iteration.
    Eigen::Matrix<double, 6, 6> J;
    Eigen::PartialPivLU<Eigen::Matrix<double, 6, 6>> lu;
    // From a far seed (the first target, a jump), plain Newton may wander: then seed again from
    // the nominal IK of the target itself (Newton, or KDL's LMA: allocates, not real-time) and retry.
    for (int attempt = 0; attempt < 2 && !converged; ++attempt) {
      if (attempt == 1) {
        Vector6 q0;
        if (!solve_ik(T_target, in.q_seed, q0)) return finish(CompStatus::Unreachable);
        q = q0;
      }
      bool fresh = false;
      double last = std::numeric_limits<double>::infinity();
      for (int k = 0; k < opt_.max_iterations && !converged; ++k) {
        out.iterations += 1;
        const Transform F = robot_->fk_unchecked(q);
        const Vector3 f = k == 0 ? cal_->predict_base(q.data(), opt_.policy, &known)
                                 : cal_->predict_base_known(q.data(), opt_.policy, known);
        Vector6 err;
        err.head<3>() = p_t - f;
        const Eigen::AngleAxisd aa(T_target.linear() * F.linear().transpose());
        err.tail<3>() = aa.angle() * aa.axis();
        c = F.translation();
        out.predicted_error_m = f - c;
        if (err.head<3>().norm() < opt_.tolerance_m && err.tail<3>().norm() < 1e-8) {
          converged = robot_->within_limits(q, 1e-9);
          break;
        }
        // Jacobian: position rows of the calibrated chain, orientation rows of the nominal one;
        // refreshed while the error is large or falls slowly (near singularities), else reused.
        const double now = err.norm();
        if (!fresh || now > 1e-4 || now > 0.1 * last) {
          robot_->jacobian(q, J);
          chain_tool_->jacobian(q, Jc_);
          // the joint errors move joint j by dq_j(q_j): d p / d q_j = J_j (1 + dq_j'(q_j))
          double dd[6] = {0, 0, 0, 0, 0, 0};
          if (!cal_->joint_errors().empty()) cal_->joint_errors().derivative(q.data(), dd);
          for (int j = 0; j < 6; ++j) J.block<3, 1>(0, j) = Jc_.block<3, 1>(0, j) * (1.0 + dd[j]);
          lu.compute(J);
          if (!(std::abs(lu.determinant()) > 1e-12)) break;
          fresh = true;
        }
        const double prev = last;
        last = now;
        q += lu.solve(err);
        if (!q.allFinite()) break;
        // Linear convergence at the observed rate (now / previous): when the step just taken is
        // predicted to leave well under half the tolerance, stop without evaluating the model
        // once more (a third of the step's time).
        if (k > 0 && now * (now / prev) < 0.5 * opt_.tolerance_m && err.tail<3>().norm() < 1e-8) {
          c = robot_->fk_unchecked(q).translation();
          converged = robot_->within_limits(q, 1e-9);
          break;
        }
      }
    }
    if (!converged && (c - p_t).norm() > opt_.max_correction_m) c = p_t;  // no usable iterate: fall back below
    const double corr = (c - p_t).norm();
    if (corr > opt_.max_correction_m) {
      c = p_t + (c - p_t) * (opt_.max_correction_m / corr);
      clamped = true;
    } else if (converged && robot_->within_limits(q, 1e-9)) {
      out.in_domain = known.ok();
      T.translation() = c;
      out.T_frame_command = T_world_frame_.inverse() * T;
      out.q_command = q;
      if (!out.in_domain) return finish(CompStatus::OutsideDomain);
      return finish(CompStatus::Ok);
    }
  }
  out.in_domain = known.ok();
  T.translation() = c;
  out.T_frame_command = T_world_frame_.inverse() * T;
  if (!solve_ik(T, q, out.q_command)) return finish(CompStatus::Unreachable);
  if (!out.in_domain) return finish(CompStatus::OutsideDomain);
  if (!converged) return finish(CompStatus::NotConverged);
  return finish(clamped ? CompStatus::Clamped : CompStatus::Ok);
}

}  // namespace elmcal
