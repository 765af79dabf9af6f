#include "calibration_stages.hpp"

#include <elmcal/calibration/identification.hpp>

#include "parameter_jacobian.hpp"

#include <elmcal/core/error.hpp>

#include <Eigen/Geometry>

#include <map>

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

VectorX stated_rows(const VectorX& pose_std_m, const std::vector<Eigen::Index>& idx) {
  return pose_std_m.size() ? VectorX(rows_of(pose_std_m, idx)) : VectorX();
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


std::vector<Vector3> Stage::tips() const {
  std::vector<Vector3> t{p_tip};
  t.insert(t.end(), other_points.begin(), other_points.end());
  return t;
}

Stage stage_of(const IdentificationResult& r, bool registration) {
  Stage s{{}, r.T_meas_base, r.p_tip, r.rms_final_m, r.other_points};
  for (const ParamEstimate& p : r.params)
    if (!registration && measured_point_of(p.name) <= 0) s.params.push_back(p);
  return s;
}

// Derivatives of the base-frame residual model by the first stage's identified parameters, per
// pose (rows 3i..3i+2): joint parameters and the measured point on the tip through the chain
// (parameter_jacobian.hpp, at the stage's values), the registration ("base.x": e_x; "base.rx":
// -[p]x e_x with p the measured point in the base frame).
FirstStage first_stage_columns(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                               const Eigen::Ref<const MatrixX>& P_base, const Stage& s) {
  FirstStage fs;
  for (std::size_t k = 0; k < s.params.size(); ++k)
    if (s.params[k].identified) fs.params.push_back(k);
  const Eigen::Index N = Q.rows(), np = static_cast<Eigen::Index>(fs.params.size());
  fs.X.resize(3 * N, np);
  const RobotModel chain = calibrated_chain(nominal, s.params);
  ParamJacobian pj(chain, Transform::Identity(), Matrix3::Identity(), Vector3::Zero());
  std::vector<Eigen::Index> through_chain, base_cols;  // columns of pj, and of the registration
  std::map<int, Vector3> rpy;  // per segment: the origin rotation the stage carries
  for (const ParamEstimate& p : s.params) {
    ParamKind kind;
    int seg;
    if (p.identified && parse_param(chain, p.name, kind, seg) && kind >= ParamKind::ORX && kind <= ParamKind::ORZ)
      rpy.emplace(seg, Vector3::Zero()).first->second[static_cast<int>(kind) - static_cast<int>(ParamKind::ORX)] = p.value;
  }
  for (Eigen::Index c = 0; c < np; ++c) {
    const std::string& n = s.params[fs.params[static_cast<std::size_t>(c)]].name;
    ParamKind kind;
    int seg;
    if (!parse_param(chain, n, kind, seg))
      throw InputError("first stage: parameter '" + n + "' names no joint of '" + nominal.name() + "'");
    if (is_base_kind(kind)) {
      base_cols.push_back(c);
      continue;
    }
    ParamColumn col{kind, seg, Vector3::Zero()};
    if (const auto it = rpy.find(seg); seg >= 0 && it != rpy.end()) col.rpy = it->second;
    pj.columns.push_back(col);
    through_chain.push_back(c);
  }
  Eigen::Matrix<double, 3, Eigen::Dynamic> Ji(3, static_cast<Eigen::Index>(pj.columns.size()));
  Vector3 p;
  for (Eigen::Index i = 0; i < N; ++i) {
    const VectorX q = Q.row(i).transpose();
    pj.pose(q.data(), s.p_tip, p, Ji);
    for (std::size_t k = 0; k < through_chain.size(); ++k) fs.X.block<3, 1>(3 * i, through_chain[k]) = Ji.col(static_cast<Eigen::Index>(k));
    for (Eigen::Index c : base_cols) {
      const std::string& n = s.params[fs.params[static_cast<std::size_t>(c)]].name;
      const int axis = n.back() - 'x';
      fs.X.block<3, 1>(3 * i, c) = n.rfind("base.r", 0) == 0 ? Vector3(-Vector3(P_base.row(i).transpose()).cross(Vector3::Unit(axis)))
                                                             : Vector3::Unit(axis);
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
