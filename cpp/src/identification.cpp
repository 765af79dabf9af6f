// identify(): one concept, kinematic identification -- Levenberg-Marquardt on the analytic
// parameter Jacobian (parameter_jacobian.cpp), the rank and the rule that keeps a parameter where it
// lowers the predicted error (t-ratio, then a GCV ridge toward the nominal), robust weights and
// outliers, standard errors and correlations.
#include <elmcal/core/error.hpp>
#include <elmcal/calibration/identification.hpp>

#include "parameter_jacobian.hpp"

#include <Eigen/QR>
#include <Eigen/SVD>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <sstream>

namespace elmcal {

namespace {

using detail::ParamKind;

struct Param {
  std::string name;
  ParamKind kind;
  std::string joint;
  const char* unit = "m";  // of value and std: "m" or "rad"
  int segment = -1;        // the joint's chain segment (joint kinds)
  int point = 0;           // the measured point a tool kind moves (0: point 1, "tool."; k: "tool<k+1>.")
};

struct Model {
  const RobotModel& nominal;
  const std::vector<Param>& params;
  Transform T_mb0;
  std::vector<Vector3> tips0;  // the measured points on the tip link at the start (K >= 1)
  VectorX stds;                // per measured point (row i K + k): its pose's stated standard deviation [m]; empty: none

  Eigen::Index points_per_pose() const { return static_cast<Eigen::Index>(tips0.size()); }

  // Everything the parameter vector describes.
  void build(const Eigen::VectorXd& th, RobotModel& robot, Transform& T_mb, std::vector<Vector3>& tips) const {
    GeometricPerturbation g;
    Vector3 bt = Vector3::Zero(), br = Vector3::Zero();
    tips = tips0;
    for (std::size_t k = 0; k < params.size(); ++k) {
      const Param& pr = params[k];
      const double v = th[static_cast<Eigen::Index>(k)];
      const int kd = static_cast<int>(pr.kind);
      if (detail::is_joint_kind(pr.kind)) {
        detail::add_joint_param(g.joints[pr.joint], pr.kind, v);
      } else if (pr.kind <= ParamKind::BZ) {
        bt[kd - static_cast<int>(ParamKind::BX)] = v;
      } else if (pr.kind <= ParamKind::BRZ) {
        br[kd - static_cast<int>(ParamKind::BRX)] = v;
      } else {
        tips[static_cast<std::size_t>(pr.point)][kd - static_cast<int>(ParamKind::TX)] += v;
      }
    }
    robot = nominal.perturbed(g);
    T_mb = T_mb0 * registration_change(br, bt);
  }

  // The measured points, one row per point: row i K + k is point k of pose i.
  void points(const Eigen::VectorXd& th, const Eigen::Ref<const MatrixX>& Q, MatrixX& out) const {
    RobotModel robot = nominal;
    Transform T_mb;
    std::vector<Vector3> tips;
    build(th, robot, T_mb, tips);
    const Eigen::Index K = points_per_pose();
    out.resize(Q.rows() * K, 3);
    for (Eigen::Index i = 0; i < Q.rows(); ++i) {
      const Transform F = T_mb * robot.fk_chain(Q.row(i).transpose());
      for (Eigen::Index k = 0; k < K; ++k) out.row(i * K + k) = (F * tips[static_cast<std::size_t>(k)]).transpose();
    }
  }

  // Per measured point: the weight of its residual norm rn. With stated standard deviations s_i, a
  // residual is the measurement's error and what the model leaves (tau, per coordinate, the same for
  // every point, estimated from the residuals: their mean square less the median s^2), so the weight
  // is (tau^2 + median s^2) / (tau^2 + s_i^2): 1 for a pose of the median uncertainty, (median / s_i)^2
  // where the model fits to the noise, and no more than the residuals can tell where the model's own
  // error dominates (a tracker's 10 um repeatability against 0.4 mm left by the kinematics). Times
  // Huber's on the residual in units of it.
  Eigen::VectorXd weights(const Eigen::VectorXd& rn, double huber_m) const {
    Eigen::VectorXd w = Eigen::VectorXd::Ones(rn.size());
    if (stds.size()) {
      std::vector<double> s2(static_cast<std::size_t>(stds.size()));
      for (Eigen::Index i = 0; i < stds.size(); ++i) s2[static_cast<std::size_t>(i)] = stds[i] * stds[i];
      std::nth_element(s2.begin(), s2.begin() + static_cast<std::ptrdiff_t>(s2.size() / 2), s2.end());
      const double med = s2[s2.size() / 2];
      const double tau2 = std::max(0.0, rn.squaredNorm() / (3.0 * static_cast<double>(rn.size())) - med);
      for (Eigen::Index i = 0; i < rn.size(); ++i) w[i] = (tau2 + med) / (tau2 + stds[i] * stds[i]);
    }
    if (huber_m > 0)
      for (Eigen::Index i = 0; i < rn.size(); ++i) {
        const double u = rn[i] * std::sqrt(w[i]);
        if (u > huber_m) w[i] *= huber_m / u;
      }
    return w;
  }
};

ParamKind kind_at(ParamKind first, int a) { return static_cast<ParamKind>(static_cast<int>(first) + a); }

std::vector<Param> make_params(const RobotModel& m, const IdentificationOptions& o, int points = 1) {
  std::vector<Param> ps;
  const char* ax[3] = {"x", "y", "z"};
  for (int i = 0; i < m.dof(); ++i) {
    const std::string j = m.joint(i).joint_name;
    int seg = 0;
    while (m.segments()[static_cast<std::size_t>(seg)].q_index != i) ++seg;
    if (o.joint_origins) {
      for (int a = 0; a < 3; ++a) ps.push_back({j + ".origin_" + ax[a], kind_at(ParamKind::OX, a), j, "m", seg});
      for (int a = 0; a < 3; ++a) ps.push_back({j + ".origin_r" + ax[a], kind_at(ParamKind::ORX, a), j, "rad", seg});
    }
    const bool prismatic = m.joint(i).type == JointType::Prismatic;
    if (o.zero_offsets) ps.push_back({j + ".zero", ParamKind::Zero, j, prismatic ? "m" : "rad", seg});
    if (o.zero_offsets && prismatic) ps.push_back({j + ".scale", ParamKind::Scale, j, "ratio", seg});
  }
  if (o.base) {
    for (int a = 0; a < 3; ++a) ps.push_back({std::string("base.") + ax[a], kind_at(ParamKind::BX, a), "", "m"});
    for (int a = 0; a < 3; ++a) ps.push_back({std::string("base.r") + ax[a], kind_at(ParamKind::BRX, a), "", "rad"});
  }
  if (o.tool_point)
    for (int k = 0; k < points; ++k)
      for (int a = 0; a < 3; ++a) ps.push_back({detail::point_param_name(k, ax[a]), kind_at(ParamKind::TX, a), "", "m", -1, k});
  return ps;
}

// Analytic Jacobian of the stacked points (3 N K x cols, rows 3 (i K + k) for point k of pose i) at th
// (parameter_jacobian.hpp); a point's own tool columns move only that point.
void jacobian(const Model& m, const Eigen::VectorXd& th, const Eigen::Ref<const MatrixX>& Q,
              const std::vector<int>& cols, MatrixX& J) {
  const Eigen::Index N = Q.rows(), K = m.points_per_pose();
  J.resize(3 * N * K, static_cast<Eigen::Index>(cols.size()));
  RobotModel robot = m.nominal;
  Transform T_mb;
  std::vector<Vector3> tips;
  m.build(th, robot, T_mb, tips);
  Vector3 br = Vector3::Zero();
  std::map<int, Vector3> rpy;  // per segment: the origin rotation th carries
  for (std::size_t k = 0; k < m.params.size(); ++k) {
    const Param& pr = m.params[k];
    const int a = static_cast<int>(pr.kind);
    if (pr.kind >= ParamKind::ORX && pr.kind <= ParamKind::ORZ)
      rpy.emplace(pr.segment, Vector3::Zero()).first->second[a - static_cast<int>(ParamKind::ORX)] = th[static_cast<Eigen::Index>(k)];
    else if (pr.kind >= ParamKind::BRX && pr.kind <= ParamKind::BRZ)
      br[a - static_cast<int>(ParamKind::BRX)] = th[static_cast<Eigen::Index>(k)];
  }
  detail::ParamJacobian pj(robot, T_mb, m.T_mb0.linear(), br);
  for (int c : cols) {
    const Param& pr = m.params[static_cast<std::size_t>(c)];
    detail::ParamColumn col{pr.kind, pr.segment, Vector3::Zero()};
    if (pr.kind >= ParamKind::ORX && pr.kind <= ParamKind::ORZ) {
      const auto it = rpy.find(pr.segment);
      if (it != rpy.end()) col.rpy = it->second;
    }
    pj.columns.push_back(col);
  }
  Eigen::Matrix<double, 3, Eigen::Dynamic> Ji(3, static_cast<Eigen::Index>(cols.size()));
  Vector3 p;
  for (Eigen::Index i = 0; i < N; ++i) {
    const VectorX q = Q.row(i).transpose();
    for (Eigen::Index k = 0; k < K; ++k) {
      pj.pose(q.data(), tips[static_cast<std::size_t>(k)], p, Ji);
      for (std::size_t c = 0; c < cols.size(); ++c) {
        const Param& pr = m.params[static_cast<std::size_t>(cols[c])];
        if (detail::is_tool_kind(pr.kind) && pr.point != k) Ji.col(static_cast<Eigen::Index>(c)).setZero();
      }
      J.middleRows<3>(3 * (i * K + k)) = Ji;
    }
  }
}

Eigen::VectorXd stack(const MatrixX& R) {
  Eigen::VectorXd r(R.size());
  for (Eigen::Index i = 0; i < R.rows(); ++i) r.segment<3>(3 * i) = R.row(i).transpose();
  return r;
}

}  // namespace

MatrixX IdentificationResult::predict(const Eigen::Ref<const MatrixX>& Q) const {
  if (Q.cols() != calibrated.dof())
    throw InputError("predict: expected " + std::to_string(calibrated.dof()) + " joint columns, got " + std::to_string(Q.cols()));
  MatrixX out(Q.rows(), 3);
  for (Eigen::Index i = 0; i < Q.rows(); ++i)
    out.row(i) = (T_meas_base * (calibrated.fk_chain(Q.row(i).transpose()) * p_tip)).transpose();
  return out;
}

namespace {

// Identifiability at the start: column-scaled Jacobian, QR with column pivoting. Returns the
// identified parameters' indices; fills each parameter's name, flag and reason, the rank, the
// observability index and the condition number.
MatrixX start_jacobian(const Model& model, const Eigen::Ref<const MatrixX>& Q) {
  const Eigen::Index n_par = static_cast<Eigen::Index>(model.params.size());
  std::vector<int> all(static_cast<std::size_t>(n_par));
  for (Eigen::Index k = 0; k < n_par; ++k) all[static_cast<std::size_t>(k)] = static_cast<int>(k);
  MatrixX J;
  jacobian(model, Eigen::VectorXd::Zero(n_par), Q, all, J);
  return J;
}

// Among parameters that move the point the same way (a vertical joint 1's zero and the mount's
// rotation about z; a wrist's zero and the next origin's rotation about the same axis), the QR's
// pivot takes the larger column: a preference of a few 1e-6 (far below rank_tol) makes it the
// measured point first, then zero offsets (a joint's mastering) and scales, origin translations,
// origin rotations, and the registration last: what the robot does belongs to the robot's parameters,
// which the joint-error fit may correct, not to the set-up, which it may not (calibration_stages.cpp).
// Within a class, the parameter nearer the base first (1e-9 per place: columns that are the same up
// to rounding, such as parallel axes' origin translations, then pivot the same way on any machine and
// for any rounding of the joint values, not by their last bits).
double pivot_preference(const std::vector<Param>& params, int k) {
  const ParamKind kd = params[static_cast<std::size_t>(k)].kind;
  const double n_par = static_cast<double>(params.size());
  return 1.0 + 1e-6 * (detail::is_tool_kind(kd) ? 4 : kd == ParamKind::Zero || kd == ParamKind::Scale ? 3 : kd <= ParamKind::OZ ? 2
                       : detail::is_joint_kind(kd) ? 1 : 0) +
         1e-9 * (n_par - static_cast<double>(k)) / n_par;
}

// J: the start Jacobian (start_jacobian) of the N poses.
// `registration_like` (optional, one flag per parameter): set for the identified joint parameters that
// stand for a registration direction the poses cannot tell from them (a vertical joint 1's zero for the
// mount's rotation about z): their values are relative to the registration's arbitrary start.
template <typename Result>
std::vector<int> identifiable(const MatrixX& J, const std::vector<Param>& params, const IdentificationOptions& o,
                              Result& res, std::vector<bool>* registration_like = nullptr) {
  const Eigen::Index N = J.rows() / 3, n_par = static_cast<Eigen::Index>(params.size());
  Eigen::VectorXd scale = J.colwise().norm().transpose();
  res.params.resize(static_cast<std::size_t>(n_par));
  for (Eigen::Index k = 0; k < n_par; ++k) {
    res.params[static_cast<std::size_t>(k)].name = params[static_cast<std::size_t>(k)].name;
    res.params[static_cast<std::size_t>(k)].unit = params[static_cast<std::size_t>(k)].unit;
  }
  const double jmax = scale.maxCoeff();
  std::vector<int> live;
  for (Eigen::Index k = 0; k < n_par; ++k) {
    // 1e-8: the central differences (h = 1e-6) carry ~1e-10 of rounding; a column below this is that
    // rounding (e.g. the last joint's zero with the point on its axis), not an effect to identify
    if (scale[k] <= 1e-8 * jmax) {
      res.params[static_cast<std::size_t>(k)].reason = "no effect on the measured point";
      scale[k] = 1;
    } else {
      live.push_back(static_cast<int>(k));
    }
  }
  MatrixX Js(J.rows(), static_cast<Eigen::Index>(live.size()));
  for (std::size_t c = 0; c < live.size(); ++c)
    Js.col(static_cast<Eigen::Index>(c)) = J.col(live[c]) * (pivot_preference(params, live[c]) / scale[live[c]]);
  Eigen::ColPivHouseholderQR<MatrixX> qr(Js);
  const MatrixX R = qr.matrixR().template triangularView<Eigen::Upper>();
  const double r00 = std::abs(R(0, 0));
  Eigen::Index rank = 0;
  while (rank < R.cols() && rank < R.rows() && std::abs(R(rank, rank)) > o.rank_tol * r00) ++rank;
  const auto perm = qr.colsPermutation().indices();
  std::vector<int> ident;
  for (Eigen::Index c = 0; c < rank; ++c) ident.push_back(live[static_cast<std::size_t>(perm[c])]);
  std::sort(ident.begin(), ident.end());
  // Reasons for the dropped ones: which identified columns explain them.
  MatrixX Ji(Js.rows(), static_cast<Eigen::Index>(ident.size()));
  for (std::size_t c = 0; c < ident.size(); ++c) Ji.col(static_cast<Eigen::Index>(c)) = J.col(ident[c]) / scale[ident[c]];
  Eigen::ColPivHouseholderQR<MatrixX> qri(Ji);
  for (Eigen::Index c = rank; c < static_cast<Eigen::Index>(live.size()); ++c) {
    const int k = live[static_cast<std::size_t>(perm[c])];
    const Eigen::VectorXd col = J.col(k) / scale[k];
    const Eigen::VectorXd coef = qri.solve(col);
    std::vector<std::pair<double, int>> big;
    for (Eigen::Index j = 0; j < coef.size(); ++j) big.push_back({std::abs(coef[j]), static_cast<int>(j)});
    std::sort(big.rbegin(), big.rend());
    std::ostringstream os;
    os.precision(2);
    os << "not identifiable from these poses: moves the point like";
    for (std::size_t t = 0; t < std::min<std::size_t>(3, big.size()); ++t)
      if (big[t].first > 0.05)
        os << (t ? "," : "") << " " << std::showpos << coef[big[t].second] << std::noshowpos << " x "
           << params[static_cast<std::size_t>(ident[static_cast<std::size_t>(big[t].second)])].name;
    os << " (residual " << (Ji * coef - col).norm() << " of 1)";
    res.params[static_cast<std::size_t>(k)].reason = os.str();
    if (registration_like && detail::is_base_kind(params[static_cast<std::size_t>(k)].kind) && (Ji * coef - col).norm() < 0.05)
      for (Eigen::Index j = 0; j < coef.size(); ++j)
        if (std::abs(coef[j]) > 0.05) (*registration_like)[static_cast<std::size_t>(ident[static_cast<std::size_t>(j)])] = true;
  }
  for (int k : ident) res.params[static_cast<std::size_t>(k)].identified = true;
  res.rank = static_cast<int>(ident.size());
  {
    Eigen::JacobiSVD<MatrixX> svd(Ji);
    const Eigen::VectorXd s = svd.singularValues();
    res.observability_index = std::exp(s.array().log().mean()) / std::sqrt(static_cast<double>(N));
    res.condition_number = s[0] / s[s.size() - 1];
  }

  return ident;
}

// Levenberg-Marquardt on the identified parameters, weighted per measured point (Model::weights; P: one
// row per measured point, Model::points' order). Updates th and returns the final residual norms per
// measured point; fills the RMS before/after and the iterations.
// `penalty` (optional, one per identified parameter): a ridge toward the start, cost + sum_k penalty_k th_k^2.
Eigen::VectorXd levenberg_marquardt(const Model& model, const Eigen::Ref<const MatrixX>& Q,
                                    const Eigen::Ref<const MatrixX>& P, const std::vector<int>& ident,
                                    const IdentificationOptions& o, Eigen::VectorXd& th, IdentificationResult& res,
                                    const Eigen::VectorXd* penalty = nullptr) {
  const Eigen::Index N = P.rows();
  MatrixX pred;
  model.points(th, Q, pred);
  auto residual_norms = [&](const MatrixX& pr) { return (P - pr).rowwise().norm(); };
  auto weights = [&](const Eigen::VectorXd& rn) { return model.weights(rn, o.huber_m); };
  auto ridge = [&](const Eigen::VectorXd& t) {
    double c = 0;
    for (std::size_t k = 0; penalty && k < ident.size(); ++k) c += (*penalty)[static_cast<Eigen::Index>(k)] * t[ident[k]] * t[ident[k]];
    return c;
  };
  auto cost_at = [&](const Eigen::VectorXd& rn, const Eigen::VectorXd& w, const Eigen::VectorXd& t) {
    double c = ridge(t);
    for (Eigen::Index i = 0; i < N; ++i) c += w[i] * rn[i] * rn[i];
    return c;
  };
  Eigen::VectorXd rn = residual_norms(pred);
  res.rms_start_m = std::sqrt(rn.squaredNorm() / static_cast<double>(N));
  double mu = 1e-3;
  MatrixX Jk;
  for (int it = 0; it < o.max_iterations; ++it) {
    res.iterations = it + 1;
    const Eigen::VectorXd w = weights(rn);
    jacobian(model, th, Q, ident, Jk);
    Eigen::VectorXd r = stack(P - pred);
    for (Eigen::Index i = 0; i < N; ++i) {
      const double sw = std::sqrt(w[i]);
      r.segment<3>(3 * i) *= sw;
      Jk.middleRows<3>(3 * i) *= sw;
    }
    MatrixX A = Jk.transpose() * Jk;
    Eigen::VectorXd g = Jk.transpose() * r;
    if (penalty)
      for (std::size_t k = 0; k < ident.size(); ++k) {
        const Eigen::Index c = static_cast<Eigen::Index>(k);
        A(c, c) += (*penalty)[c];
        g[c] -= (*penalty)[c] * th[ident[k]];
      }
    const double c0 = cost_at(rn, w, th);
    bool improved = false;
    for (int tries = 0; tries < 10 && !improved; ++tries) {
      MatrixX Ad = A;
      Ad.diagonal() += mu * A.diagonal();
      const Eigen::VectorXd d = Ad.ldlt().solve(g);
      Eigen::VectorXd tn = th;
      for (std::size_t c = 0; c < ident.size(); ++c) tn[ident[c]] += d[static_cast<Eigen::Index>(c)];
      MatrixX pn;
      model.points(tn, Q, pn);
      const Eigen::VectorXd rnn = residual_norms(pn);
      const double c1 = cost_at(rnn, w, tn);
      if (c1 < c0) {
        improved = true;
        const double rel = (c0 - c1) / std::max(c0, 1e-300);
        th = tn;
        pred = pn;
        rn = rnn;
        mu = std::max(mu / 3, 1e-9);
        // converged: the cost moves by less than 1e-4 of itself (the RMS by ~0.02 um at 0.4 mm)
        if (rel < 1e-4 || d.norm() < 1e-12) it = o.max_iterations;
      } else {
        mu *= 10;
      }
    }
    if (!improved) break;
  }
  res.rms_final_m = std::sqrt(rn.squaredNorm() / static_cast<double>(N));
  return rn;
}

// Standard deviations of the identified parameters and the outlier poses.
void uncertainty_and_outliers(const Model& model, const Eigen::Ref<const MatrixX>& Q, const std::vector<int>& ident,
                              const IdentificationOptions& o, const Eigen::VectorXd& th, const Eigen::VectorXd& rn,
                              IdentificationResult& res, const Eigen::VectorXd* penalty = nullptr) {
  const Eigen::Index N = rn.size(), n_par = th.size();
  MatrixX Jk;
  jacobian(model, th, Q, ident, Jk);
  // With the Huber loss, the variance and the normal matrix are the weighted ones: an outlier the
  // fit down-weights must not inflate every standard error.
  const Eigen::VectorXd w = model.weights(rn, o.huber_m);
  for (Eigen::Index i = 0; i < N; ++i) Jk.middleRows<3>(3 * i) *= std::sqrt(w[i]);
  const double dof = std::max<double>(1.0, 3.0 * w.sum() - static_cast<double>(ident.size()));
  const double s2 = w.dot(rn.cwiseAbs2()) / dof;
  const Eigen::Index ni = static_cast<Eigen::Index>(ident.size());
  const MatrixX JtJ = Jk.transpose() * Jk;
  MatrixX cov;
  if (penalty) {  // a ridge estimate's covariance: (A + L)^-1 A (A + L)^-1 s2
    MatrixX AL = JtJ;
    AL.diagonal() += *penalty;
    const MatrixX Ai = AL.ldlt().solve(MatrixX::Identity(ni, ni));
    cov = Ai * JtJ * Ai * s2;
  } else {
    cov = JtJ.ldlt().solve(MatrixX::Identity(ni, ni)) * s2;
  }
  for (std::size_t c = 0; c < ident.size(); ++c)
    res.params[static_cast<std::size_t>(ident[c])].std = std::sqrt(std::max(0.0, cov(static_cast<Eigen::Index>(c), static_cast<Eigen::Index>(c))));
  res.identified = ident;
  const Eigen::VectorXd sd = cov.diagonal().cwiseMax(1e-300).cwiseSqrt();
  res.correlation = sd.cwiseInverse().asDiagonal() * cov * sd.cwiseInverse().asDiagonal();
  for (Eigen::Index k = 0; k < n_par; ++k) res.params[static_cast<std::size_t>(k)].value = th[k];
  // Outliers: beyond outlier_sigmas robust sigmas (1.4826 * median of the norms about their median).
  std::vector<double> v(rn.data(), rn.data() + N);
  std::nth_element(v.begin(), v.begin() + N / 2, v.end());
  const double med = v[static_cast<std::size_t>(N / 2)];
  for (auto& x : v) x = std::abs(x - med);
  std::nth_element(v.begin(), v.begin() + N / 2, v.end());
  const double sig = 1.4826 * v[static_cast<std::size_t>(N / 2)];
  const Eigen::Index K = model.points_per_pose();
  for (Eigen::Index i = 0; i < N; ++i)
    if (rn[i] > med + o.outlier_sigmas * std::max(sig, 1e-9) && (res.outliers.empty() || res.outliers.back() != i / K))
      res.outliers.push_back(static_cast<int>(i / K));  // the pose of the measured point
}

// The identified parameter to drop next, -1 when none; `why` says why. In this order:
// * a correlation with another identified one of |r| > max_abs_correlation: the fit cannot tell the
//   two apart (the one with the smaller t-ratio goes);
// * a joint parameter beyond its physical range (max_abs_length_m, max_abs_angle_rad): no
//   calibration corrects a URDF by that much, the estimate is the fit's, not the robot's;
// * a joint parameter whose t-ratio |value| / std is below min_t_ratio: it does not lower the
//   predicted error. Leaving out a parameter of true value b and standard error s changes the
//   expected squared error of a prediction by b^2 - s^2 along its direction; E[t^2] = (b/s)^2 + 1,
//   so t^2 < 2 says b^2 < s^2 (Mallows' Cp). The smallest t goes first.
// The registration (base.*), the measured point (tool.*) and the joint parameters that stand for a
// registration direction are always kept: their values are relative to an arbitrary start.
// The identification's rules for dropping a parameter, in their order; each returns the parameter
// it drops (-1: none) and says why.
struct DropRules {
  const IdentificationResult& res;
  const std::vector<Param>& params;
  const std::vector<int>& ident;
  const std::vector<bool>& registration_like;
  const IdentificationOptions& o;

  double t_ratio(int k) const {
    const ParamEstimate& pe = res.params[static_cast<std::size_t>(k)];
    return std::abs(pe.value) / std::max(pe.std, 1e-300);
  }
  bool joint_param(int k) const { return detail::is_joint_kind(params[static_cast<std::size_t>(k)].kind); }
  double physical_range(const std::string& unit) const {
    return unit == "rad" ? o.max_abs_angle_rad : unit == "ratio" ? o.max_abs_scale : o.max_abs_length_m;
  }
  const ParamEstimate& est(int k) const { return res.params[static_cast<std::size_t>(k)]; }

  // Correlated beyond max_abs_correlation with another: a joint parameter goes before the
  // registration; of two joint parameters, the smaller t.
  int correlated(std::ostringstream& os) const {
    int worst = -1;
    double top = o.max_abs_correlation;
    for (Eigen::Index a = 0; a < res.correlation.rows(); ++a)
      for (Eigen::Index b = a + 1; b < res.correlation.cols(); ++b) {
        const int ka = ident[static_cast<std::size_t>(a)], kb = ident[static_cast<std::size_t>(b)];
        if (std::abs(res.correlation(a, b)) <= top || (!joint_param(ka) && !joint_param(kb))) continue;
        top = std::abs(res.correlation(a, b));
        const bool drop_a = !joint_param(kb) || (joint_param(ka) && t_ratio(ka) <= t_ratio(kb));
        worst = drop_a ? ka : kb;
        os.str("");
        os.precision(6);
        os << "not identifiable from these poses: correlated " << res.correlation(a, b) << " with "
           << est(drop_a ? kb : ka).name << " (the fit cannot tell them apart)";
      }
    return worst;
  }
  // A change beyond any calibration's (max_abs_length_m, max_abs_angle_rad).
  int beyond_range(std::ostringstream& os) const {
    int worst = -1;
    double beyond = 1.0;
    for (int k : ident) {
      if (!joint_param(k)) continue;
      const ParamEstimate& pe = est(k);
      const double r = std::abs(pe.value) / physical_range(pe.unit);
      if (r <= beyond) continue;
      beyond = r;
      worst = k;
      os.str("");
      os.precision(4);
      os << "beyond its physical range: " << detail::shown_value(pe.value, pe.unit) << detail::shown_unit(pe.unit)
         << " where a calibration corrects at most " << detail::shown_value(physical_range(pe.unit), pe.unit) << detail::shown_unit(pe.unit)
         << " (the fit took another error for it)";
    }
    return worst;
  }
  // A standard error beyond the absolute bounds, where given (max_std_m, max_std_rad).
  int beyond_std_bound(std::ostringstream& os) const {
    int worst = -1;
    double over = 1.0;
    for (int k : ident) {
      if (!joint_param(k) || registration_like[static_cast<std::size_t>(k)]) continue;
      const ParamEstimate& pe = est(k);
      if (pe.unit == "ratio") continue;  // no absolute bound on a scale's standard error
      const bool rad = pe.unit == "rad";
      const double bound = rad ? o.max_std_rad : o.max_std_m;
      if (pe.std <= over * bound) continue;
      over = pe.std / bound;
      worst = k;
      os.str("");
      os.precision(3);
      os << "standard error " << (rad ? pe.std * 180.0 / M_PI : pe.std * 1e3) << (rad ? " deg" : " mm")
         << " beyond the bound of " << (rad ? bound * 180.0 / M_PI : bound * 1e3) << (rad ? " deg" : " mm");
    }
    return worst;
  }
  // The smallest t-ratio under min_t_ratio: the parameter does not lower the predicted error.
  int below_t_ratio(std::ostringstream& os) const {
    int worst = -1;
    double smallest = o.min_t_ratio;
    for (int k : ident) {
      if (!joint_param(k) || registration_like[static_cast<std::size_t>(k)] || t_ratio(k) >= smallest) continue;
      smallest = t_ratio(k);
      worst = k;
      const ParamEstimate& pe = est(k);
      os.str("");
      os.precision(3);
      os << "does not lower the predicted error: " << detail::shown_value(pe.value, pe.unit) << " +- " << detail::shown_value(pe.std, pe.unit)
         << detail::shown_unit(pe.unit) << " (t = " << smallest
         << " < " << o.min_t_ratio << ")";
    }
    return worst;
  }
};

int parameter_to_drop(const IdentificationResult& res, const std::vector<Param>& params, const std::vector<int>& ident,
                      const std::vector<bool>& registration_like, const IdentificationOptions& o, std::string& why) {
  const DropRules rules{res, params, ident, registration_like, o};
  std::ostringstream os;
  for (int (DropRules::*rule)(std::ostringstream&) const :
       {&DropRules::correlated, &DropRules::beyond_range, &DropRules::beyond_std_bound, &DropRules::below_t_ratio}) {
    const int worst = (rules.*rule)(os);
    if (worst >= 0) {
      why = os.str();
      return worst;
    }
  }
  return -1;
}

// A ridge toward the nominal chain on the joint parameters (not the registration, the measured point or the
// joint parameters standing for the registration), its strength chosen by generalized cross-validation on
// the fit linearized at the unpenalized solution: with lambda_k = lambda |J_k|^2 (relative to the column),
// the penalized step is d = -(A + L)^-1 L th, its residual |r|^2 + |J d|^2 (r is orthogonal to J there), its
// degrees of freedom tr((A + L)^-1 A); GCV = n rss / (n - df)^2. On a large set it chooses ~0 (every
// determined parameter at its least-squares value); on a small noisy one it shrinks what the poses hardly see.
void ridge_toward_nominal(const Model& model, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P,
                          const std::vector<int>& ident, const std::vector<bool>& registration_like,
                          const IdentificationOptions& o, Eigen::VectorXd& th, IdentificationResult& res) {
  const Eigen::Index N = P.rows(), ni = static_cast<Eigen::Index>(ident.size());
  MatrixX pred;
  model.points(th, Q, pred);
  const Eigen::VectorXd rn = (P - pred).rowwise().norm();
  const Eigen::VectorXd w = model.weights(rn, o.huber_m);
  MatrixX J;
  jacobian(model, th, Q, ident, J);
  for (Eigen::Index i = 0; i < N; ++i) J.middleRows<3>(3 * i) *= std::sqrt(w[i]);
  const MatrixX A = J.transpose() * J;
  Eigen::VectorXd scale = Eigen::VectorXd::Zero(ni), t(ni);
  for (Eigen::Index c = 0; c < ni; ++c) {
    const int k = ident[static_cast<std::size_t>(c)];
    t[c] = th[k];
    if (detail::is_joint_kind(model.params[static_cast<std::size_t>(k)].kind) && !registration_like[static_cast<std::size_t>(k)])
      scale[c] = A(c, c);
  }
  if (!(scale.array() > 0).any()) return;
  const double rss0 = w.dot(rn.cwiseAbs2()), n = 3.0 * w.sum();
  double best_gcv = std::numeric_limits<double>::infinity(), best = 0;
  for (const double lambda : {0.0, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 3e-2, 1e-1, 3e-1, 1.0}) {
    MatrixX M = A;
    M.diagonal() += lambda * scale;
    const Eigen::LDLT<MatrixX> ldlt(M);
    const Eigen::VectorXd d = -ldlt.solve(Eigen::VectorXd(lambda * scale.cwiseProduct(t)));
    const double rss = rss0 + (J * d).squaredNorm(), df = ldlt.solve(A).trace();
    const double gcv = n * rss / std::max((n - df) * (n - df), 1e-300);
    if (gcv < best_gcv * (1 - 1e-9)) best_gcv = gcv, best = lambda;
  }
  res.ridge = best;
  if (best == 0) return;
  const Eigen::VectorXd penalty = best * scale;
  res.outliers.clear();
  const Eigen::VectorXd rf = levenberg_marquardt(model, Q, P, ident, o, th, res, &penalty);
  uncertainty_and_outliers(model, Q, ident, o, th, rf, res, &penalty);
}

}  // namespace

IdentificationJacobian identification_jacobian(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                                              const Transform& T_meas_base, const Vector3& p_tip,
                                              const IdentificationOptions& o) {
  if (Q.cols() != nominal.dof())
    throw InputError("identification_jacobian: expected " + std::to_string(nominal.dof()) + " joint columns, got " +
                     std::to_string(Q.cols()));
  if (Q.rows() == 0) throw InputError("identification_jacobian: no poses");
  if (!Q.allFinite()) throw InputError("identification_jacobian: joints have non-finite values");
  const std::vector<Param> params = make_params(nominal, o);
  if (params.empty()) throw InputError("identification_jacobian: the options select no parameter");
  const Model model{nominal, params, T_meas_base, {p_tip}, VectorX()};
  IdentificationJacobian res;
  res.J = start_jacobian(model, Q);
  res.identified = identifiable(res.J, params, o, res);
  return res;
}

Transform registration_change(const Vector3& rotation_rad, const Vector3& translation_m) {
  Transform D = Transform::Identity();
  if (rotation_rad.norm() > 0) D.linear() = Eigen::AngleAxisd(rotation_rad.norm(), rotation_rad.normalized()).toRotationMatrix();
  D.translation() = translation_m;
  return D;
}

IdentificationResult identify(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                              const Eigen::Ref<const MatrixX>& P, const Transform& T_meas_base0,
                              const Vector3& p_tip0, const IdentificationOptions& o) {
  return identify(nominal, Q, P, T_meas_base0, std::vector<Vector3>{p_tip0}, VectorX(), o);
}

namespace {

// identify()'s inputs: the joints' columns, P's points (one start each), the standard deviations (one per
// pose, in (0, 1 m]), everything finite.
void check_inputs(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P,
                  const std::vector<Vector3>& tips0, const Eigen::Ref<const VectorX>& pose_std_m) {
  if (Q.cols() != nominal.dof())
    throw InputError("identify: expected " + std::to_string(nominal.dof()) + " joint columns, got " + std::to_string(Q.cols()));
  const Eigen::Index K = static_cast<Eigen::Index>(tips0.size());
  if (K < 1 || P.cols() != 3 * K || P.rows() != Q.rows())
    throw InputError("identify: measured points must be N x 3K with N = " + std::to_string(Q.rows()) + " and K = " +
                     std::to_string(K) + " (one start per point), got " + std::to_string(P.rows()) + " x " +
                     std::to_string(P.cols()));
  if (!Q.allFinite() || !P.allFinite()) throw InputError("identify: joints or points have non-finite values");
  for (const Vector3& t : tips0)
    if (!t.allFinite()) throw InputError("identify: a measured point's start is not finite");
  if (pose_std_m.size() != 0 && pose_std_m.size() != Q.rows())
    throw InputError("identify: " + std::to_string(pose_std_m.size()) + " standard deviations for " + std::to_string(Q.rows()) + " poses");
  if (pose_std_m.size() && (!pose_std_m.allFinite() || (pose_std_m.array() <= 0).any() || (pose_std_m.array() > 1.0).any()))
    throw InputError("identify: a pose's standard deviation must be finite, > 0 and at most 1000 mm");
}

}  // namespace

IdentificationResult identify(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                              const Eigen::Ref<const MatrixX>& P, const Transform& T_meas_base0,
                              const std::vector<Vector3>& tips0, const Eigen::Ref<const VectorX>& pose_std_m,
                              const IdentificationOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  check_inputs(nominal, Q, P, tips0, pose_std_m);
  const Eigen::Index K = static_cast<Eigen::Index>(tips0.size());
  const std::vector<Param> params = make_params(nominal, o, static_cast<int>(K));
  const Eigen::Index N = Q.rows(), n_par = static_cast<Eigen::Index>(params.size());
  if (3 * N * K < n_par + 3)
    throw InputError("identify: " + std::to_string(N) + " poses give " + std::to_string(3 * N * K) + " equations for " +
                     std::to_string(n_par) + " parameters; measure more poses");
  VectorX stds(pose_std_m.size() ? N * K : 0);
  MatrixX Pr(N * K, 3);  // one row per measured point (Model::points' order)
  for (Eigen::Index i = 0; i < N; ++i)
    for (Eigen::Index k = 0; k < K; ++k) {
      if (stds.size()) stds[i * K + k] = pose_std_m[i];
      Pr.row(i * K + k) = P.block<1, 3>(i, 3 * k);
    }
  const Model model{nominal, params, T_meas_base0, tips0, stds};
  IdentificationResult res{nominal, T_meas_base0, tips0[0], {}, {}, {}, 0, 0, 0, 0, 0, 0, 0, {}, 0, {}};
  Eigen::VectorXd th = Eigen::VectorXd::Zero(n_par);

  std::vector<bool> registration_like(params.size(), false);
  std::vector<int> ident = identifiable(start_jacobian(model, Q), params, o, res, &registration_like);
  // Fit; then drop the identified joint parameter that does not pay, fit again (from where the last
  // fit ended) without it, until every one pays (select_parameters).
  double rms_start = -1;
  for (std::size_t round = 0; round <= params.size(); ++round) {
    res.outliers.clear();
    const Eigen::VectorXd rn = levenberg_marquardt(model, Q, Pr, ident, o, th, res);
    if (rms_start < 0) rms_start = res.rms_start_m;
    uncertainty_and_outliers(model, Q, ident, o, th, rn, res);
    std::string why;
    const int worst = parameter_to_drop(res, params, ident, registration_like, o, why);
    if (worst < 0) break;
    res.params[static_cast<std::size_t>(worst)].identified = false;
    res.params[static_cast<std::size_t>(worst)].reason = why;
    res.params[static_cast<std::size_t>(worst)].std = 0;
    ident.erase(std::find(ident.begin(), ident.end(), worst));
    th[worst] = 0;
  }
  if (o.ridge && !ident.empty()) ridge_toward_nominal(model, Q, Pr, ident, registration_like, o, th, res);
  res.rms_start_m = rms_start;
  res.rank = static_cast<int>(ident.size());
  // angles wrapped to (-pi, pi]: a zero offset of -8293.7 rad is the same joint as one of 0.24 rad
  for (std::size_t k = 0; k < params.size(); ++k)
    if (std::string(params[k].unit) == "rad") {
      double& v = th[static_cast<Eigen::Index>(k)];
      v = std::remainder(v, 2.0 * M_PI);
      res.params[k].value = v;
    }
  std::vector<Vector3> tips;
  model.build(th, res.calibrated, res.T_meas_base, tips);
  res.p_tip = tips[0];
  res.other_points.assign(tips.begin() + 1, tips.end());
  res.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

}  // namespace elmcal
