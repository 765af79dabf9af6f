#include "calibration_stages.hpp"

#include <elmcal/calibration/identification.hpp>

#include <Eigen/Geometry>

namespace elmcal::detail {

MatrixX points_base(const RobotModel& chain, const Eigen::Ref<const MatrixX>& Q, const Vector3& p_tip) {
  MatrixX out(Q.rows(), 3);
  for (Eigen::Index i = 0; i < Q.rows(); ++i) out.row(i) = (chain.fk_chain(Q.row(i).transpose()) * p_tip).transpose();
  return out;
}

MatrixX rows_of(const Eigen::Ref<const MatrixX>& X, const std::vector<Eigen::Index>& idx) {
  MatrixX out(static_cast<Eigen::Index>(idx.size()), X.cols());
  for (std::size_t r = 0; r < idx.size(); ++r) out.row(static_cast<Eigen::Index>(r)) = X.row(idx[r]);
  return out;
}

std::vector<Eigen::Index> evenly(const std::vector<Eigen::Index>& idx, int at_most) {
  if (static_cast<int>(idx.size()) <= at_most) return idx;
  std::vector<Eigen::Index> out;
  for (int k = 0; k < at_most; ++k)
    out.push_back(idx[static_cast<std::size_t>(static_cast<double>(k) * static_cast<double>(idx.size() - 1) / (at_most - 1))]);
  return out;
}

// Measured points in the base frame of a registration.
MatrixX to_base(const Transform& T_meas_base, const Eigen::Ref<const MatrixX>& P) {
  const Transform T = T_meas_base.inverse();
  MatrixX out(P.rows(), 3);
  for (Eigen::Index i = 0; i < P.rows(); ++i) out.row(i) = (T * Vector3(P.row(i).transpose())).transpose();
  return out;
}


// Derivatives of the base-frame residual model by the first stage's parameters, per pose
// (rows 3i..3i+2): identified joint parameters (central differences through the chain), the
// measured point on the tip (3) and the registration (3 translations, 3 rotations).

// Column of identified parameter `name` for pose i, by kind: a joint parameter (central
// differences through the chain, filled by the caller), the measured point on the tip
// ("tool.x": R_base_tip e_x), the registration ("base.x": e_x; "base.rx": -[p]x e_x).
FirstStage first_stage_columns(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                               const Eigen::Ref<const MatrixX>& P_base, const Stage& s) {
  FirstStage fs;
  for (std::size_t k = 0; k < s.params.size(); ++k)
    if (s.params[k].identified) fs.params.push_back(k);
  const Eigen::Index N = Q.rows(), np = static_cast<Eigen::Index>(fs.params.size());
  fs.X.resize(3 * N, np);
  const RobotModel chain = calibrated_chain(nominal, s.params);
  const double h = 1e-7;
  for (Eigen::Index c = 0; c < np; ++c) {
    const std::string& n = s.params[fs.params[static_cast<std::size_t>(c)]].name;
    const int axis = n.back() - 'x';
    if (n.rfind("tool.", 0) == 0) {
      for (Eigen::Index i = 0; i < N; ++i) fs.X.block<3, 1>(3 * i, c) = chain.fk_chain(Q.row(i).transpose()).linear().col(axis);
    } else if (n.rfind("base.r", 0) == 0) {
      for (Eigen::Index i = 0; i < N; ++i) fs.X.block<3, 1>(3 * i, c) = -Vector3(P_base.row(i).transpose()).cross(Vector3::Unit(axis));
    } else if (n.rfind("base.", 0) == 0) {
      for (Eigen::Index i = 0; i < N; ++i) fs.X.block<3, 1>(3 * i, c) = Vector3::Unit(axis);
    } else {
      std::vector<ParamEstimate> a = s.params, b = s.params;
      a[fs.params[static_cast<std::size_t>(c)]].value += h;
      b[fs.params[static_cast<std::size_t>(c)]].value -= h;
      const MatrixX d = (points_base(calibrated_chain(nominal, a), Q, s.p_tip) - points_base(calibrated_chain(nominal, b), Q, s.p_tip)) / (2 * h);
      for (Eigen::Index i = 0; i < N; ++i) fs.X.block<3, 1>(3 * i, c) = d.row(i).transpose();
    }
  }
  // Keep the columns the data see: a parameter whose effect is below 1e-4 of the strongest
  // (e.g. the last joint's zero with the point on its axis) gets no linear correction.
  const VectorX norm = fs.X.colwise().norm();
  const double top = norm.size() ? norm.maxCoeff() : 0.0;
  std::vector<std::size_t> keep;
  for (Eigen::Index c = 0; c < np; ++c)
    if (norm[c] >= 1e-4 * top) keep.push_back(static_cast<std::size_t>(c));
  if (static_cast<Eigen::Index>(keep.size()) < np) {
    MatrixX X(3 * N, static_cast<Eigen::Index>(keep.size()));
    std::vector<std::size_t> params;
    for (std::size_t k = 0; k < keep.size(); ++k) {
      X.col(static_cast<Eigen::Index>(k)) = fs.X.col(static_cast<Eigen::Index>(keep[k]));
      params.push_back(fs.params[keep[k]]);
    }
    fs.X = std::move(X);
    fs.params = std::move(params);
  }
  return fs;
}

// The first stage corrected by coefficients c of first_stage_columns().
Stage corrected(const Stage& s, const FirstStage& fs, const VectorX& c) {
  if (c.size() == 0) return s;
  Stage out = s;
  Vector3 dt = Vector3::Zero(), dr = Vector3::Zero();
  for (std::size_t k = 0; k < fs.params.size(); ++k) {
    ParamEstimate& p = out.params[fs.params[k]];
    const double v = c[static_cast<Eigen::Index>(k)];
    const int axis = p.name.back() - 'x';
    if (p.name.rfind("tool.", 0) == 0) out.p_tip[axis] += v;
    else if (p.name.rfind("base.r", 0) == 0) dr[axis] = v;
    else if (p.name.rfind("base.", 0) == 0) dt[axis] = v;
    else {
      p.value += v;
      p.identified = true;  // a fold may not have identified it: the correction belongs to the chain all the same
      if (!p.reason.empty()) p.reason = "corrected by the joint-error fit: " + p.reason;
    }
  }
  out.T_meas_base = s.T_meas_base * registration_change(dr, dt);  // E^-1 p = p - dt - dr x p to first order
  return out;
}


}  // namespace elmcal::detail
