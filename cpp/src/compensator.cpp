#include "atomic_file.hpp"

#include <elmcal/compensator.hpp>
#include <elmcal/error.hpp>
#include <elmcal/model_file.hpp>

#include <Eigen/LU>

#include <algorithm>
#include <vector>
#include <chrono>
#include <cmath>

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

Domain Domain::from_samples(const Eigen::Ref<const MatrixX>& X, double margin, double distance_factor) {
  if (X.rows() < 2 || X.cols() < 1) throw InputError("domain: need at least 2 training samples");
  if (!X.allFinite()) throw InputError("domain: training inputs have non-finite values");
  Domain d;
  const Eigen::VectorXd lo = X.colwise().minCoeff().transpose(), hi = X.colwise().maxCoeff().transpose();
  const Eigen::VectorXd r = hi - lo;
  d.lower = lo - margin * r;
  d.upper = hi + margin * r;
  // At most 2000 samples kept (evenly spaced rows): bounds the per-step search.
  const Eigen::Index n = std::min<Eigen::Index>(X.rows(), 2000);
  d.samples.resize(n, X.cols());
  for (Eigen::Index i = 0; i < n; ++i) d.samples.row(i) = X.row(i * X.rows() / n);
  // Typical spacing: the 95th percentile of the nearest-neighbour distances (the
  // maximum would let one isolated pose open the domain to everything around it).
  std::vector<double> nn(static_cast<std::size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) {
    double best = std::numeric_limits<double>::infinity();
    for (Eigen::Index j = 0; j < n; ++j)
      if (j != i) best = std::min(best, (d.samples.row(i) - d.samples.row(j)).squaredNorm());
    nn[static_cast<std::size_t>(i)] = std::sqrt(best);
  }
  const auto k95 = static_cast<std::size_t>(0.95 * static_cast<double>(n - 1));
  std::nth_element(nn.begin(), nn.begin() + static_cast<std::ptrdiff_t>(k95), nn.end());
  d.max_distance = distance_factor * nn[k95];
  return d;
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
  for (int k = 0; k < opt_.max_iterations; ++k) {
    out.iterations = k + 1;
    T.translation() = c;
    Vector6 qn;
    if (!solve_ik(T, q, qn)) return finish(CompStatus::Unreachable);
    q = qn;
    PredictionFlags flags;
    const Vector3 e = cal_->predict_base(q.data(), opt_.policy, &flags) - c;
    if (!flags.ok()) out.in_domain = false;
    out.predicted_error_m = e;
    Vector3 c_new = p_t - e;
    const double corr = (c_new - p_t).norm();
    if (corr > opt_.max_correction_m) {
      c_new = p_t + (c_new - p_t) * (opt_.max_correction_m / corr);
      clamped = true;
    }
    const double step = (c_new - c).norm();
    c = c_new;
    if (step < opt_.tolerance_m) {
      converged = true;
      break;
    }
  }
  T.translation() = c;
  out.T_frame_command = T_world_frame_.inverse() * T;
  if (!solve_ik(T, q, out.q_command)) return finish(CompStatus::Unreachable);
  if (!out.in_domain) return finish(CompStatus::OutsideDomain);
  if (!converged) return finish(CompStatus::NotConverged);
  return finish(clamped ? CompStatus::Clamped : CompStatus::Ok);
}

}  // namespace elmcal
