// The joint-error fit's design: per-pose Jacobians, the harmonic bases, the compliance features and
// their bounds over the whole joint space, and the Gram matrices of row sets.
#include "joint_error_design.hpp"

#include <elmcal/core/error.hpp>

#include <algorithm>
#include <cmath>

namespace elmcal::detail {

namespace {

// Basis of one joint at K harmonics: [1, sin x, cos x, sin 2x, cos 2x, ...] (1 + 2K).
void basis_row(double x, int K, double* out) {
  out[0] = 1.0;
  const double s1 = std::sin(x), c1 = std::cos(x);
  double s = s1, c = c1;
  for (int k = 0; k < K; ++k) {
    out[1 + 2 * k] = s;
    out[2 + 2 * k] = c;
    const double sn = s * c1 + c * s1;
    c = c * c1 - s * s1;
    s = sn;
  }
}

// The length a segment adds to any distance along the chain: its origin's translation and, for a
// prismatic joint, its stroke [m].
double segment_length(const Segment& s) {
  double len = s.T_parent_joint.translation().norm();
  if (s.type == JointType::Prismatic) {
    const double stroke = std::max(std::abs(s.lower), std::abs(s.upper));
    len += std::isfinite(stroke) ? stroke : 0.0;
  }
  return len;
}

// The gravity torque lever of each joint (and base tilt axis) at every pose: unit masses on the bodies beyond it.
MatrixX torque_levers(const RobotModel& chain, const Eigen::Ref<const MatrixX>& Q, const Vector3& g) {
  const int dof = chain.dof();
  const Eigen::Index N = Q.rows();
  std::vector<Transform> F(static_cast<std::size_t>(dof + 2));
  std::vector<Vector3> ax(static_cast<std::size_t>(dof + 2));
  MatrixX T(N, dof + 2);
  for (Eigen::Index i = 0; i < N; ++i) {
    const VectorX q = Q.row(i).transpose();
    chain.body_frames(q.data(), F.data(), ax.data());
    with_base_tilt(F.data(), ax.data(), dof, g);
    for (int j = 0; j < dof + 2; ++j) {
      double sum = 0, f[4];
      for (int b = j < dof ? j : 0; b < dof; ++b) {
        compliance_features(F.data(), ax.data(), dof, g, j, b, f);
        sum += f[0];
      }
      T(i, j) = sum;
    }
  }
  return T;
}

}  // namespace

PoseLoads gravity_loads(const RobotModel& gravity_chain, const Eigen::Ref<const MatrixX>& Q, const Vector3& gravity,
                        double min_lever_ratio) {
  const int dof = gravity_chain.dof();
  const MatrixX T = torque_levers(gravity_chain, Q, gravity.normalized());
  PoseLoads out;
  VectorX rms(dof);
  for (int j = 0; j < dof; ++j) rms[j] = gravity_chain.joint(j).type == JointType::Prismatic ? 0.0 : T.col(j).norm();
  const double top = rms.size() ? rms.maxCoeff() : 0.0;
  std::vector<int> keep;
  for (int j = 0; j < dof; ++j)
    if (top > 0 && rms[j] >= min_lever_ratio * top && T.col(j).maxCoeff() - T.col(j).minCoeff() > 1e-3 * top / std::sqrt(double(T.rows())))
      keep.push_back(j);
  out.values.resize(Q.rows(), static_cast<Eigen::Index>(keep.size()));
  for (std::size_t k = 0; k < keep.size(); ++k) {
    out.values.col(static_cast<Eigen::Index>(k)) = T.col(keep[k]);
    out.names.push_back("joint " + std::to_string(keep[k] + 1));
  }
  return out;
}

namespace {

// Per pose the Jacobian's position rows and the base tilt's columns; the joints with a lever worth a
// series (RMS lever at least min_lever_ratio of the largest); their bases up to Kmax.
void jacobians_and_bases(Design& d, const RobotModel& robot, const Eigen::Ref<const MatrixX>& Q, const JointErrorOptions& o,
                         int Kmax) {
  const Eigen::Index N = Q.rows();
  const int dof = robot.dof();
  d.Jt.resize(static_cast<std::size_t>(N));
  VectorX lever = VectorX::Zero(dof);
  Matrix6X J(6, dof);
  Vector3 a1, a2;  // the base tilt's axes: their "Jacobian columns" a x p (rotation about the root)
  base_tilt_axes(o.gravity_base.normalized(), a1, a2);
  for (Eigen::Index i = 0; i < N; ++i) {
    robot.jacobian(Q.row(i).transpose(), J);
    const Vector3 p = robot.fk_unchecked(Q.row(i).transpose()).translation();
    auto& Jt = d.Jt[static_cast<std::size_t>(i)];
    Jt.resize(3, dof + 2);
    Jt.leftCols(dof) = J.topRows<3>();
    Jt.col(dof) = a1.cross(p);
    Jt.col(dof + 1) = a2.cross(p);
    lever += J.topRows<3>().colwise().squaredNorm().transpose();
  }
  lever = (lever / static_cast<double>(N)).cwiseSqrt();
  d.joints.clear();
  for (int j = 0; j < dof; ++j)
    if (robot.joint(j).type != JointType::Prismatic && robot.joint(j).type != JointType::Fixed &&
        lever[j] >= o.min_lever_ratio * lever.maxCoeff() && lever[j] > 0)
      d.joints.push_back(j);
  d.m = Kmax < 0 ? 0 : static_cast<int>(d.joints.size());
  d.Kmax = std::max(Kmax, 0);
  d.nb = 1 + 2 * d.Kmax;
  d.Phi.assign(static_cast<std::size_t>(d.m), {});
  for (int jj = 0; jj < d.m; ++jj) {
    auto& Phi = d.Phi[static_cast<std::size_t>(jj)];
    Phi.resize(N, d.nb);
    for (Eigen::Index i = 0; i < N; ++i) basis_row(Q(i, d.joints[static_cast<std::size_t>(jj)]), d.Kmax, Phi.row(i).data());
  }
}

// Lever bounds from the chain's lengths: no two frames are farther apart than the segments between them.
struct ChainLengths {
  ChainLengths(const RobotModel& chain, const Vector3& p_tip) : segs(chain.segments()), dof(chain.dof()) {
    cum.assign(segs.size() + 1, 0.0);  // cum[s]: the length of segments 0..s-1
    seg_of.assign(static_cast<std::size_t>(dof), 0);
    for (std::size_t s = 0; s < segs.size(); ++s) {
      cum[s + 1] = cum[s] + segment_length(segs[s]);
      if (segs[s].q_index >= 0) seg_of[static_cast<std::size_t>(segs[s].q_index)] = static_cast<int>(s);
    }
    total = cum.back() + p_tip.norm();
  }
  //! From joint j's origin (or the root, j >= dof) to body i's origin (i < dof) or the measured point (i = dof).
  double distance(int j, int i) const {
    const double from = j < dof ? cum[static_cast<std::size_t>(seg_of[static_cast<std::size_t>(j)])] +
                                      segs[static_cast<std::size_t>(seg_of[static_cast<std::size_t>(j)])].T_parent_joint.translation().norm()
                                : 0.0;
    const double to = i < dof ? cum[static_cast<std::size_t>(seg_of[static_cast<std::size_t>(i)]) + 1] : total;
    return std::max(0.0, to - from);
  }
  const std::vector<Segment>& segs;
  int dof;
  std::vector<double> cum;
  std::vector<int> seg_of;
  double total = 0;
};

// The compliance columns: for each joint (and base axis) whose gravity torque is worth a model (the
// RMS over the poses of the torque lever of equal masses on every body beyond it, at least
// compliance_min_lever_ratio of the largest: a wrist's small torques would give its terms freedom to
// take on errors of other kinds), a point mass on each body beyond it and one at the measured point;
// their lever bounds and features.
void compliance_columns(Design& d, const RobotModel& robot, const RobotModel& gravity_chain, const Eigen::Ref<const MatrixX>& Q,
                        const JointErrorOptions& o, const ChainLengths& len) {
  const Eigen::Index N = Q.rows();
  const int dof = robot.dof();
  const Vector3 g = o.gravity_base.normalized(), p_tip = robot.T_flange_tcp().translation();
  const MatrixX T = torque_levers(gravity_chain, Q, g);
  VectorX tl(dof + 2);
  for (int j = 0; j < dof + 2; ++j) tl[j] = T.col(j).norm() / std::sqrt(static_cast<double>(N));
  for (int j = 0; j < dof + 2; ++j) {
    if ((j < dof && robot.joint(j).type == JointType::Prismatic) || !(tl[j] > 0) ||
        tl[j] < o.compliance_min_lever_ratio * tl.maxCoeff())
      continue;
    for (int i = j < dof ? j : 0; i < dof; ++i) d.ccols.push_back({j, i, false});
    if (p_tip.norm() > 1e-6) d.ccols.push_back({j, dof - 1, true});  // the tool and payload at the measured point
  }
  d.clever.resize(d.nc());
  for (Eigen::Index k = 0; k < d.nc(); ++k) {
    const ComplianceColumn& c = d.ccols[static_cast<std::size_t>(k)];
    d.clever[k] = len.distance(c.joint, c.tool ? dof : c.body);
  }
  d.Fc.resize(N, d.nc());
  std::vector<Transform> F(static_cast<std::size_t>(dof + 2));
  std::vector<Vector3> ax(static_cast<std::size_t>(dof + 2));
  for (Eigen::Index i = 0; i < N; ++i) {
    const VectorX q = Q.row(i).transpose();
    gravity_chain.body_frames(q.data(), F.data(), ax.data());
    const Vector3 o_tool = gravity_chain.fk_chain(q) * p_tip;
    if (i == 0) d.p_last = F[static_cast<std::size_t>(dof - 1)].inverse() * o_tool;
    with_base_tilt(F.data(), ax.data(), dof, g);
    for (Eigen::Index k = 0; k < d.nc(); ++k) {
      const ComplianceColumn& c = d.ccols[static_cast<std::size_t>(k)];
      if (c.tool) {
        d.Fc(i, k) = (o_tool - F[static_cast<std::size_t>(c.joint)].translation()).dot(g.cross(ax[static_cast<std::size_t>(c.joint)]));
      } else {
        double f[4];
        compliance_features(F.data(), ax.data(), dof, g, c.joint, c.body, f);
        d.Fc(i, k) = f[0];
      }
    }
  }
}

}  // namespace

void build_design(Design& d, const RobotModel& robot, const RobotModel& gravity_chain, const Eigen::Ref<const MatrixX>& Q,
                  const JointErrorOptions& o, bool compliance, int Kmax) {
  const int dof = robot.dof();
  d.dof = dof;
  jacobians_and_bases(d, robot, Q, o, Kmax);
  const ChainLengths len(gravity_chain, robot.T_flange_tcp().translation());
  d.jlever.resize(dof + 2);
  for (int j = 0; j < dof + 2; ++j) d.jlever[j] = len.distance(j, dof);
  d.ccols.clear();
  d.Fc.resize(Q.rows(), 0);
  d.clever.resize(0);
  if (compliance) compliance_columns(d, robot, gravity_chain, Q, o, len);
}

MatrixX gram(const Design& d, const std::vector<Eigen::Index>& rows) {
  const Eigen::Index n = d.cols(), nr = static_cast<Eigen::Index>(rows.size()), nf = d.nh() + d.nc();
  MatrixX G = MatrixX::Zero(n, n);
  if (nr == 0) return G;
  // Feature order: joint-major (each modelled joint's nb basis columns, then the compliance columns,
  // grouped by joint), each with its layout column and the joint whose Jacobian column it scales.
  MatrixX F(nr, nf);
  std::vector<Eigen::Index> layout(static_cast<std::size_t>(nf));
  std::vector<int> joint_of(static_cast<std::size_t>(nf));
  Eigen::Index c = 0;
  for (int jj = 0; jj < d.m; ++jj) {
    F.middleCols(c, d.nb) = d.Phi[static_cast<std::size_t>(jj)](rows, Eigen::all);
    for (int a = 0; a < d.nb; ++a, ++c) {
      layout[static_cast<std::size_t>(c)] = d.hcol(jj, a);
      joint_of[static_cast<std::size_t>(c)] = d.joints[static_cast<std::size_t>(jj)];
    }
  }
  for (Eigen::Index k = 0; k < d.nc(); ++k, ++c) {
    for (Eigen::Index r = 0; r < nr; ++r) F(r, c) = d.Fc(rows[static_cast<std::size_t>(r)], k);
    layout[static_cast<std::size_t>(c)] = d.ccol(k);
    joint_of[static_cast<std::size_t>(c)] = d.ccols[static_cast<std::size_t>(k)].joint;
  }
  std::vector<std::pair<Eigen::Index, Eigen::Index>> groups;  // contiguous runs of one joint: (start, length)
  for (Eigen::Index k = 0; k < nf; ++k)
    if (k == 0 || joint_of[static_cast<std::size_t>(k)] != joint_of[static_cast<std::size_t>(k - 1)]) groups.push_back({k, 1});
    else ++groups.back().second;
  // Each block of two groups is F_a^T diag(J_a . J_b) F_b over the rows (one weighted product instead of three).
  MatrixX Gf(nf, nf);
  VectorX w(nr);
  MatrixX WF;
  for (std::size_t a = 0; a < groups.size(); ++a)
    for (std::size_t b = a; b < groups.size(); ++b) {
      const int ja = joint_of[static_cast<std::size_t>(groups[a].first)], jb = joint_of[static_cast<std::size_t>(groups[b].first)];
      for (Eigen::Index r = 0; r < nr; ++r) {
        const auto& J = d.Jt[static_cast<std::size_t>(rows[static_cast<std::size_t>(r)])];
        w[r] = J.col(ja).dot(J.col(jb));
      }
      WF = w.asDiagonal() * F.middleCols(groups[b].first, groups[b].second);
      Gf.block(groups[a].first, groups[b].first, groups[a].second, groups[b].second).noalias() =
          F.middleCols(groups[a].first, groups[a].second).transpose() * WF;
      if (b != a)
        Gf.block(groups[b].first, groups[a].first, groups[b].second, groups[a].second) =
            Gf.block(groups[a].first, groups[b].first, groups[a].second, groups[b].second).transpose();
    }
  for (Eigen::Index q = 0; q < nf; ++q)
    for (Eigen::Index r = 0; r < nf; ++r) G(layout[static_cast<std::size_t>(r)], layout[static_cast<std::size_t>(q)]) = Gf(r, q);
  if (d.p) {  // the first-stage columns: X^T X and X^T D (D_i = J_a f_a)
    for (const auto& grp : groups) {
      const int ja = joint_of[static_cast<std::size_t>(grp.first)];
      MatrixX A(nr, d.p);  // J_a^T X_i per row
      for (Eigen::Index r = 0; r < nr; ++r) {
        const Eigen::Index i = rows[static_cast<std::size_t>(r)];
        A.row(r) = d.Jt[static_cast<std::size_t>(i)].col(ja).transpose() * d.X->middleRows(3 * i, 3);
      }
      const MatrixX B = A.transpose() * F.middleCols(grp.first, grp.second);  // p x group
      for (Eigen::Index k = 0; k < grp.second; ++k) {
        const Eigen::Index lc = layout[static_cast<std::size_t>(grp.first + k)];
        G.block(0, lc, d.p, 1) = B.col(k);
        G.block(lc, 0, 1, d.p) = B.col(k).transpose();
      }
    }
    for (Eigen::Index i : rows) G.topLeftCorner(d.p, d.p).noalias() += d.X->middleRows(3 * i, 3).transpose() * d.X->middleRows(3 * i, 3);
  }
  return G;
}

VectorX rhs(const Design& d, const std::vector<Eigen::Index>& rows, const Eigen::Ref<const MatrixX>& R) {
  VectorX b = VectorX::Zero(d.cols());
  for (Eigen::Index i : rows) {
    const auto& J = d.Jt[static_cast<std::size_t>(i)];
    const Vector3 r = R.row(i).transpose();
    for (int jj = 0; jj < d.m; ++jj) {
      const double s = J.col(d.joints[static_cast<std::size_t>(jj)]).dot(r);
      for (int a = 0; a < d.nb; ++a) b[d.hcol(jj, a)] += s * d.Phi[static_cast<std::size_t>(jj)](i, a);
    }
    for (Eigen::Index k = 0; k < d.nc(); ++k) b[d.ccol(k)] += J.col(d.ccols[static_cast<std::size_t>(k)].joint).dot(r) * d.Fc(i, k);
    if (d.p) b.head(d.p).noalias() += d.X->middleRows(3 * i, 3).transpose() * r;
  }
  return b;
}

}  // namespace elmcal::detail
