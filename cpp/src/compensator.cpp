// Compensator: one concept, the compensation engine -- the command that lands the calibrated robot on a
// target (command = target - e(command), by fixed point through the closed-form IK, or by Newton in joint
// space where there is none), its seeds, its per-target bounds and status; and CompensationStream, the
// same engine over a stream of targets with the calibration's frames.
#include "atomic_file.hpp"

#include <elmcal/compensation/compensator.hpp>
#include <elmcal/core/error.hpp>
#include <elmcal/calibration/calibrate.hpp>
#include <elmcal/elm/model_file.hpp>

#include <Eigen/Cholesky>

#include <algorithm>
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

namespace {

using Jacobian = Eigen::Matrix<double, 6, Eigen::Dynamic, 0, 6, kMaxJoints>;

Vector6 to6(const JointVector& q) noexcept {
  Vector6 v = Vector6::Zero();
  for (int i = 0; i < 6 && i < q.size(); ++i) v[i] = q[i];
  return v;
}

// [position error; rotation vector of R_target R^T] of a pose F against a target.
Vector6 pose_error(const Transform& T, const Transform& F) noexcept {
  Vector6 e;
  e.head<3>() = T.translation() - F.translation();
  const Eigen::AngleAxisd aa(T.linear() * F.linear().transpose());
  e.tail<3>() = aa.angle() * aa.axis();
  return e;
}

// A minimum-norm, lightly damped Newton step dq = J^T (J J^T + l I)^-1 e (6 x n, n >= 6): for a
// square J the plain step, for a redundant arm the smallest change of the joints (the seed's
// redundancy kept). Allocation-free. False when J J^T is not positive definite.
bool min_norm_step(const Jacobian& J, const Vector6& e, JointVector& dq) noexcept {
  Eigen::Matrix<double, 6, 6> A = J * J.transpose();
  A.diagonal().array() += 1e-12 * std::max(A.trace(), 1e-300);
  const Eigen::LLT<Eigen::Matrix<double, 6, 6>> llt(A);
  if (llt.info() != Eigen::Success) return false;
  dq.noalias() = J.transpose() * llt.solve(e);
  // steps of at most 0.5 rad per joint: from a far seed a full step overshoots into another branch
  const double big = dq.cwiseAbs().maxCoeff();
  if (big > 0.5) dq *= 0.5 / big;
  return dq.allFinite();
}

// Revolute joints by whole turns into their limits, nearest the seed; false if one cannot be.
bool into_limits(const RobotModel& robot, JointVector& q, const JointVector& seed) noexcept {
  for (int i = 0; i < q.size(); ++i) {
    const Segment& s = robot.joint(i);
    double v = q[i];
    if (s.type != JointType::Prismatic) {
      v += 2.0 * M_PI * std::round((seed[i] - v) / (2.0 * M_PI));
      while (v > s.upper + 1e-9 && v - 2.0 * M_PI >= s.lower - 1e-9) v -= 2.0 * M_PI;
      while (v < s.lower - 1e-9 && v + 2.0 * M_PI <= s.upper + 1e-9) v += 2.0 * M_PI;
    }
    if (!(v >= s.lower - 1e-9 && v <= s.upper + 1e-9)) return false;
    q[i] = v;
  }
  return true;
}

}  // namespace

Compensator::Compensator(std::shared_ptr<const Calibration> calibration, CompensatorOptions options)
    : cal_(std::move(calibration)), opt_(options) {
  if (!cal_) throw InputError("compensator: no calibration");
  if (!(opt_.tolerance_m > 0) || opt_.max_iterations < 1 || !(opt_.max_correction_m > 0) ||
      !std::isfinite(opt_.tolerance_m) || !std::isfinite(opt_.max_correction_m) || opt_.max_iterations > 10000 ||
      opt_.max_ik_iterations < 1 || opt_.max_ik_iterations > 10000 || !(opt_.orientation_tolerance_rad > 0) ||
      !std::isfinite(opt_.orientation_tolerance_rad))
    throw InputError("compensator: tolerance_m, orientation_tolerance_rad and max_correction_m must be finite and > 0, "
                     "max_iterations and max_ik_iterations in 1..10000");
  if (cal_->robot_free())
    throw InputError("compensator: this is an error model fitted without a robot (elmcal fit without --robot): "
                     "compensation needs the robot's kinematics. Re-run 'elmcal fit DATA --robot ROBOT -o MODEL.json'");
  const int n = cal_->dof();
  if (n < 1 || n > kMaxJoints)
    throw InputError("compensator: the robot must have 1.." + std::to_string(kMaxJoints) + " joints, '" +
                     cal_->nominal().name() + "' has " + std::to_string(n));
  robot_ = std::make_shared<const RobotModel>(cal_->nominal().with_tool(cal_->T_tip_tool()));
  chain_tool_ = std::make_shared<const RobotModel>(cal_->chain().with_tool(cal_->T_tip_tool()));
  T_base_targets_ = cal_->T_base_targets();
  if (n == 6) {
    try {
      ik_ = std::make_unique<AnalyticIK>(*robot_);
    } catch (const KinematicsError&) {  // not ortho-parallel: Newton in joint space
    }
  }
  if (!cal_->cell().cnfg.empty()) {
    cnfg_ = comau::parse_cnfg(cal_->cell().cnfg);  // a named error for a bad one
    has_cnfg_ = true;
  }
  // The reach check: the TCP is never farther from the first joint's origin than the sum of the
  // chain's link lengths beyond it (plus the prismatic strokes and the tool).
  bool after_first = false;
  for (const Segment& s : robot_->segments()) {
    if (after_first) reach_m_ += s.T_parent_joint.translation().norm();
    if (s.q_index == 0) after_first = true;
    if (after_first && s.type == JointType::Prismatic)
      reach_m_ += std::max(std::abs(std::isfinite(s.lower) ? s.lower : 1e3), std::abs(std::isfinite(s.upper) ? s.upper : 1e3));
  }
  reach_m_ += cal_->T_tip_tool().translation().norm();
  std::vector<Transform> F(static_cast<std::size_t>(n));
  std::vector<Vector3> ax(static_cast<std::size_t>(n));
  const VectorX zero = VectorX::Zero(n);
  robot_->body_frames(zero.data(), F.data(), ax.data());
  o_first_ = F[0].translation();
  middle_.resize(n);
  for (int i = 0; i < n; ++i) {
    const Segment& s = robot_->joint(i);
    middle_[i] = std::isfinite(s.lower) && std::isfinite(s.upper) ? 0.5 * (s.lower + s.upper) : 0.0;
  }
}

Compensator Compensator::from_model_file(const std::string& path, CompensatorOptions options,
                                         std::shared_ptr<const RobotModel> robot, const Transform& T_world_uframe,
                                         const std::string& cnfg) {
  std::string head = detail::read_file(path, "calibration file");
  std::shared_ptr<const Calibration> cal;
  if (detect_format(head) == "elmcal-model") {
    if (!robot)
      throw InputError("'" + path + "' is an error model of 'elmcal fit' (format elmcal-model): give the robot it "
                       "belongs to, or re-run 'elmcal fit' to write a calibration file");
    CalibrationCell cell;
    cell.targets_in_measurement_frame = false;
    cell.T_base_uframe = robot->T_world_base().inverse() * T_world_uframe;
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
    if (robot && (robot->base_link() != cal->nominal().base_link() || robot->tip_link() != cal->nominal().tip_link()))
      throw InputError("calibration file '" + path + "' is of the chain '" + cal->nominal().base_link() + "' -> '" +
                       cal->nominal().tip_link() + "' of its URDF, not '" + robot->base_link() + "' -> '" + robot->tip_link() +
                       "' (name the file's links: --base-link, --tip-link)");
  }
  return Compensator(std::move(cal), options);
}

bool Compensator::reachable(const Vector3& p) const noexcept {
  return (p - o_first_).norm() <= reach_m_ + opt_.max_correction_m;
}

// Newton on the 6-D pose error with the nominal chain's geometric Jacobian (minimum-norm steps):
// fixed capacity, no allocation, at most max_ik_iterations steps.
bool Compensator::newton_ik(const Transform& T, const JointVector& seed, JointVector& q) const noexcept {
  const int n = dof();
  Jacobian J(6, n);
  JointVector x = seed, dq(n);
  double last = std::numeric_limits<double>::infinity();
  for (int it = 0; it < opt_.max_ik_iterations; ++it) {
    const Vector6 e = pose_error(T, robot_->fk_unchecked(x));
    const double en = e.norm();
    if (e.head<3>().norm() < 1e-10 && e.tail<3>().norm() < 1e-10) {
      q = x;
      return into_limits(*robot_, q, seed);
    }
    if (it > 8 && en > 0.95 * last) return false;  // not converging (singular, out of reach): give up early
    last = en;
    robot_->jacobian(x, J);
    if (!min_norm_step(J, e, dq)) return false;
    x += dq;
  }
  return false;
}

bool Compensator::solve_ik(const Transform& T, const JointVector& seed, JointVector& q) const noexcept {
  if (ik_) {
    Vector6 q6;
    if (ik_->solve_nearest(T, to6(seed), q6) != IkStatus::Ok) return false;
    q = q6;
    return true;
  }
  return newton_ik(T, seed, q);
}

void Compensator::seed_for(const Transform& T_frame_target, JointVector& q) const noexcept {
  const Transform T = T_base_targets_ * T_frame_target;
  if (ik_ && has_cnfg_) {
    Vector6 q6;
    if (ik_->solve(T, cnfg_, q6) == IkStatus::Ok) {
      q = q6;
      return;
    }
  }
  if (cal_->nearest_reference(T, q)) {
    if (ik_) {  // the closed-form branch nearest the measured configuration
      Vector6 q6;
      if (ik_->solve_nearest(T, to6(q), q6) == IkStatus::Ok) q = q6;
    }
    return;
  }
  q = middle_;
}

// What one update carries between its stages.
struct Compensator::Iterate {
  Transform T_target;  // the target in the base frame
  Vector3 p_t;         // its position
  Vector3 c;           // the command: the nominal TCP position the controller is sent
  JointVector q;       // the joints of the command (the IK seed while iterating)
  JointVector seed;
  bool clamped = false, converged = false;
  PredictionFlags known;  // domain flags of the calibration's prediction
  PredictionFlags at_q;   // ... at q, when the last evaluation was there (at_q_valid)
  bool at_q_valid = false;
};

CompStatus Compensator::update(const CompensatorInput& in, CompensatorOutput& out) const noexcept {
  const auto t0 = std::chrono::steady_clock::now();
  out.iterations = 0;
  out.domain = PredictionFlags{};
  out.domain.joints_in_range = out.domain.residual_in_domain = out.domain.compliance_in_domain = false;
  out.predicted_error_m.setZero();
  out.q_command.resize(0);
  out.T_frame_command = in.T_frame_target;
  CompStatus status = CompStatus::InvalidInput;
  const bool seeded = in.q_seed.size() > 0;
  if (in.T_frame_target.matrix().allFinite() && (!seeded || (in.q_seed.size() == dof() && in.q_seed.allFinite()))) {
    Iterate s;
    s.T_target = T_base_targets_ * in.T_frame_target;  // work in the base frame
    s.p_t = s.T_target.translation();
    s.c = s.p_t;
    if (!reachable(s.p_t)) {
      status = CompStatus::Unreachable;  // the cheap check first: no iteration for a target beyond the reach
    } else {
      if (seeded) s.seed = in.q_seed;
      else seed_for(in.T_frame_target, s.seed);
      s.q = s.seed;
      status = cal_->point_only() || ik_ ? fixed_point(s, out) : joint_newton(s, out);
    }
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
      JointVector qn(dof());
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
  return finish(s, out);
}

// The joints of command s.c (nominal IK from s.q), the domain at them, and the status. Only an
// executable status carries joints.
CompStatus Compensator::finish(Iterate& s, CompensatorOutput& out) const noexcept {
  Transform T = s.T_target;
  T.translation() = s.c;
  out.T_frame_command = T_base_targets_.inverse() * T;
  JointVector q(dof());
  if (!solve_ik(T, s.q, q)) return CompStatus::Unreachable;
  if (!s.converged) return CompStatus::NotConverged;
  PredictionFlags f;  // the domain where the command lands (not where the iteration started)
  if (cal_->point_only()) cal_->predict_from_point(s.c, opt_.policy, &f);
  else cal_->predict_base(q.data(), opt_.policy, &f);
  out.domain = f;
  out.q_command = q;
  if (!f.ok()) return CompStatus::OutsideDomain;
  return s.clamped ? CompStatus::Clamped : CompStatus::Ok;
}

// No closed form: Newton in joint space on [f(q) - p_t; log(R_t R(q)^T)] = 0, f the calibration's
// predicted point, R the nominal TCP orientation, with the calibrated Jacobian (refreshed while the
// error is large): the same fixed point as above, c = p_nominal(q), without an IK per iteration.
CompStatus Compensator::joint_newton(Iterate& s, CompensatorOutput& out) const noexcept {
  // From a far seed, plain Newton may wander: then seed again from the nominal IK of the target
  // itself and retry, within the same budgets.
  for (int attempt = 0; attempt < 2 && !s.converged; ++attempt) {
    if (attempt == 1) {
      JointVector q0(dof());
      if (!newton_ik(s.T_target, s.seed, q0)) return CompStatus::Unreachable;
      s.q = q0;
    }
    newton_attempt(s, out);
  }
  if (!s.converged) {
    s.c = s.p_t;
    return CompStatus::NotConverged;
  }
  const double corr = (s.c - s.p_t).norm();
  if (corr > opt_.max_correction_m) {
    s.c = s.p_t + (s.c - s.p_t) * (opt_.max_correction_m / corr);
    s.clamped = true;
    return finish(s, out);
  }
  JointVector q = s.q;
  if (!into_limits(*robot_, q, s.seed)) return CompStatus::Unreachable;
  // The domain where the command lands: the last evaluation's when it was at these joints (a learned
  // residual's search aside: that one is made again), else evaluated.
  PredictionFlags f = s.at_q;
  if (!s.at_q_valid || q != s.q || cal_->residual()) cal_->predict_base(q.data(), opt_.policy, &f);
  out.domain = f;
  Transform T = s.T_target;
  T.translation() = s.c;
  out.T_frame_command = T_base_targets_.inverse() * T;
  out.q_command = q;
  return f.ok() ? CompStatus::Ok : CompStatus::OutsideDomain;
}

bool Compensator::newton_attempt(Iterate& s, CompensatorOutput& out) const noexcept {
  const int n = dof();
  Jacobian J(6, n), Jc(6, n);
  JointVector dq(n);
  double dd[kMaxJoints];
  bool fresh = false;
  double last = std::numeric_limits<double>::infinity();
  for (int k = 0; k < opt_.max_iterations; ++k) {
    out.iterations += 1;
    const Transform F = robot_->fk_unchecked(s.q);
    const Vector3 f = k == 0 ? cal_->predict_base(s.q.data(), opt_.policy, &s.known)
                             : cal_->predict_base_known(s.q.data(), opt_.policy, s.known, &s.at_q);
    if (k == 0) s.at_q = s.known;
    s.at_q_valid = true;
    Vector6 err;
    err.head<3>() = s.p_t - f;
    const Eigen::AngleAxisd aa(s.T_target.linear() * F.linear().transpose());
    err.tail<3>() = aa.angle() * aa.axis();
    s.c = F.translation();
    out.predicted_error_m = f - s.c;
    const double e_p = err.head<3>().norm(), e_o = err.tail<3>().norm();
    if (e_p < opt_.tolerance_m && e_o < opt_.orientation_tolerance_rad) {
      s.converged = true;
      return true;
    }
    const double now = err.norm();
    if (k > 4 && now > 0.9 * last) return false;  // not converging (singular, out of reach)
    // Jacobian: position rows of the calibrated chain, orientation rows of the nominal one;
    // refreshed while the error is large or falls slowly (near singularities), else reused.
    if (!fresh || now > 1e-4 || now > 0.1 * last) {
      robot_->jacobian(s.q, J);
      chain_tool_->jacobian(s.q, Jc);
      // the joint series move joint j by dq_j(q_j): d p / d q_j = J_j (1 + dq_j'(q_j))
      for (int j = 0; j < n; ++j) dd[j] = 0.0;
      if (cal_->joint_errors().has_series()) cal_->joint_errors().derivative(s.q.data(), dd);
      for (int j = 0; j < n; ++j) J.block<3, 1>(0, j) = Jc.block<3, 1>(0, j) * (1.0 + dd[j]);
      fresh = true;
    }
    const double prev = last;
    last = now;
    if (!min_norm_step(J, err, dq)) return false;
    s.q += dq;
    s.at_q_valid = false;
    // Linear convergence at the observed rate: when the step just taken is predicted to leave well
    // under half of each tolerance, stop without evaluating the model once more.
    const double rate = k > 0 ? now / prev : 1.0;
    if (k > 0 && e_p * rate < 0.5 * opt_.tolerance_m && e_o * rate < 0.5 * opt_.orientation_tolerance_rad) {
      s.c = robot_->fk_unchecked(s.q).translation();
      s.converged = true;
      return true;
    }
  }
  return false;
}

CompStatus CompensationStream::next(const StreamTarget& t, CompensatorOutput& out) noexcept {
  CompensatorInput in;
  in.T_frame_target = t.T_frame_target;
  const bool seeded = t.q_seed.size() > 0;
  if (!t.has_orientation) {  // the orientation rule
    if (seeded && t.q_seed.size() == comp_.dof() && t.q_seed.allFinite())
      in.T_frame_target.linear() = (comp_.T_base_targets().inverse() * comp_.robot().fk_unchecked(t.q_seed)).linear();
    else
      in.T_frame_target.linear() = comau::zyz_to_matrix(comp_.calibration().cell().orientation_zyz_deg[0] * M_PI / 180.0,
                                                        comp_.calibration().cell().orientation_zyz_deg[1] * M_PI / 180.0,
                                                        comp_.calibration().cell().orientation_zyz_deg[2] * M_PI / 180.0);
  }
  CompStatus st;
  if (seeded) {
    in.q_seed = t.q_seed;
    st = comp_.update(in, out);
  } else if (last_.size() > 0) {
    in.q_seed = last_;
    st = comp_.update(in, out);
    if (st != CompStatus::Ok && st != CompStatus::InvalidInput) {  // from the calibration's own seed once more
      CompensatorOutput o2;
      in.q_seed.resize(0);
      const CompStatus st2 = comp_.update(in, o2);
      if (static_cast<int>(st2) < static_cast<int>(st)) {
        o2.calculation_duration_us += out.calculation_duration_us;
        out = o2;
        st = st2;
      } else {
        out.calculation_duration_us += o2.calculation_duration_us;
      }
    }
  } else {
    st = comp_.update(in, out);
  }
  if (executable(st)) last_ = out.q_command;
  ++counts_[static_cast<std::size_t>(st)];
  return st;
}

void CompensationStream::reset() noexcept {
  last_.resize(0);
  counts_.fill(0);
}

}  // namespace elmcal
