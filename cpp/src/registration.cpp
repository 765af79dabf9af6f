// The registration: the measurement frame and the measured point from the nominal robot alone
// (Kabsch for a start, then least squares on the base and the point, from several starts of the
// point: a wrong hint must cost nothing), and a linear estimate of the point.
#include "calibration_stages.hpp"
#include "parallel.hpp"

#include <elmcal/calibration/calibrate.hpp>
#include <elmcal/core/error.hpp>

#include <Eigen/SVD>

#include <numeric>
#include <optional>

namespace elmcal {

Transform kabsch(const Eigen::Ref<const MatrixX>& A, const Eigen::Ref<const MatrixX>& B) {
  if (A.cols() != 3 || B.cols() != 3 || A.rows() != B.rows() || A.rows() < 3)
    throw InputError("kabsch: need two N x 3 point sets with N >= 3");
  const Vector3 a = A.colwise().mean().transpose(), b = B.colwise().mean().transpose();
  const Matrix3 H = (A.rowwise() - a.transpose()).transpose() * (B.rowwise() - b.transpose());
  Eigen::JacobiSVD<Matrix3> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Matrix3 D = Matrix3::Identity();
  D(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1.0 : 1.0;
  Transform T = Transform::Identity();
  T.linear() = svd.matrixV() * D * svd.matrixU().transpose();
  T.translation() = b - T.linear() * a;
  return T;
}

namespace detail {

// Measurement frame -> base and the measured points, by least squares from one start of each point.
IdentificationResult register_from(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                                   const Eigen::Ref<const MatrixX>& P, const std::vector<Vector3>& tips0,
                                   const Eigen::Ref<const VectorX>& pose_std_m, double huber_m) {
  const Transform T0 = kabsch(points_base(nominal, Q, tips0[0]), P.leftCols<3>());
  return identify(nominal, Q, P, T0, tips0, pose_std_m, registration_options(huber_m));
}

IdentificationOptions registration_options(double huber_m) {
  IdentificationOptions io;
  io.joint_origins = io.zero_offsets = false;
  io.base = io.tool_point = true;
  io.huber_m = huber_m;
  return io;
}

}  // namespace detail

using detail::evenly;
using detail::parallel_for;
using detail::rows_of;

Vector3 tool_point_linear(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P) {
  // P_i = R (R_i p + o_i) + t: with w_al = R[:, a] p_l, P_i = sum_a o_ia R[:, a] + t + sum_al (R_i)_al w_al is
  // linear in (R, t, w), one least-squares problem per coordinate on the features [o_i, 1, vec(R_i)].
  const Eigen::Index N = Q.rows();
  MatrixX Phi(N, 13);
  for (Eigen::Index i = 0; i < N; ++i) {
    const Transform F = nominal.fk_chain(Q.row(i).transpose());
    Phi.block<1, 3>(i, 0) = F.translation().transpose();
    Phi(i, 3) = 1.0;
    for (int a = 0; a < 3; ++a)
      for (int l = 0; l < 3; ++l) Phi(i, 4 + 3 * a + l) = F.linear()(a, l);
  }
  const MatrixX B = Phi.completeOrthogonalDecomposition().solve(MatrixX(P));  // 13 x 3
  const Matrix3 R_lin = B.topRows<3>().transpose();
  Eigen::JacobiSVD<Matrix3> svd(R_lin, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Matrix3 D = Matrix3::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
  const Matrix3 R = svd.matrixU() * D * svd.matrixV().transpose();
  Vector3 p = Vector3::Zero();
  for (int l = 0; l < 3; ++l) {
    double sum = 0;
    for (int a = 0; a < 3; ++a) sum += (R.transpose() * B.row(4 + 3 * a + l).transpose())[a];
    p[l] = sum / 3.0;
  }
  return p;
}

namespace {

// The points 2..K of the poses (P: N x 3K) on the tip link, given the registration T: least squares of
// R_i p_k = T^-1 P_ik - o_i through the nominal chain (linear in p_k: no start needed).
std::vector<Vector3> other_points_given(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                                        const Eigen::Ref<const MatrixX>& P, const Transform& T) {
  std::vector<Vector3> out;
  const Eigen::Index K = P.cols() / 3;
  std::vector<Transform> F(static_cast<std::size_t>(Q.rows()));
  for (Eigen::Index i = 0; i < Q.rows(); ++i) F[static_cast<std::size_t>(i)] = nominal.fk_chain(Q.row(i).transpose());
  const Transform Ti = T.inverse();
  for (Eigen::Index k = 1; k < K; ++k) {
    Vector3 sum = Vector3::Zero();
    for (Eigen::Index i = 0; i < Q.rows(); ++i) {
      const Transform& Fi = F[static_cast<std::size_t>(i)];
      sum += Fi.linear().transpose() * (Ti * Vector3(P.block<1, 3>(i, 3 * k).transpose()) - Fi.translation());
    }
    out.push_back(sum / static_cast<double>(Q.rows()));
  }
  return out;
}

}  // namespace

IdentificationResult register_frame(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                                    const Eigen::Ref<const MatrixX>& P, const Vector3& tool_hint_m, double huber_m) {
  return register_frame(nominal, Q, P, tool_hint_m, huber_m, VectorX());
}

IdentificationResult register_frame(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                                    const Eigen::Ref<const MatrixX>& P, const Vector3& tool_hint_m, double huber_m,
                                    const Eigen::Ref<const VectorX>& pose_std_m) {
  if (Q.rows() < 12) throw InputError("registration: " + std::to_string(Q.rows()) + " poses are too few (need at least 12)");
  if (!tool_hint_m.allFinite()) throw InputError("registration: the measured point's start is not finite");
  if (Q.cols() != nominal.dof() || P.cols() < 3 || P.cols() % 3 != 0 || P.rows() != Q.rows())
    throw InputError("registration: expected joints N x " + std::to_string(nominal.dof()) + " and points N x 3K (K points per pose)");
  if (pose_std_m.size() != 0 && pose_std_m.size() != Q.rows())
    throw InputError("registration: " + std::to_string(pose_std_m.size()) + " standard deviations for " +
                     std::to_string(Q.rows()) + " poses");
  // Point 1 from several starts: the hint, the linear estimate, the flange, and 100 mm out along each
  // of its axes; each fitted (on at most 600 evenly spaced poses), the best refined on all of them,
  // then (several points per pose) the others given that registration, and all of them together.
  const MatrixX P1 = P.leftCols<3>();
  std::vector<Vector3> starts{tool_hint_m, Vector3::Zero()};
  const Vector3 lin = tool_point_linear(nominal, Q, P1);
  if (lin.allFinite() && lin.norm() < 2.0) starts.push_back(lin);
  for (int a = 0; a < 3; ++a)
    for (const double s : {-0.1, 0.1}) starts.push_back(Vector3::Unit(a) * s);
  std::vector<Eigen::Index> all(static_cast<std::size_t>(Q.rows()));
  std::iota(all.begin(), all.end(), 0);
  const auto sub = evenly(all, 600);
  const MatrixX Qs = rows_of(Q, sub), Ps = rows_of(P1, sub);
  const VectorX Ss = detail::stated_rows(pose_std_m, sub);
  std::vector<std::optional<IdentificationResult>> fits(starts.size());
  parallel_for(starts.size(), 0, [&](std::size_t k) { fits[k] = detail::register_from(nominal, Qs, Ps, {starts[k]}, Ss, huber_m); });
  std::size_t best = 0;
  for (std::size_t k = 1; k < fits.size(); ++k)
    if (fits[k]->rms_final_m < fits[best]->rms_final_m * (1 - 1e-9)) best = k;
  // point 1 on all the poses (the best start's fit itself when it had them all)
  IdentificationResult one = sub.size() == all.size() ? std::move(*fits[best])
                                                      : detail::register_from(nominal, Q, P1, {fits[best]->p_tip}, pose_std_m, huber_m);
  if (P.cols() == 3) return one;
  std::vector<Vector3> tips{one.p_tip};
  for (const Vector3& p : other_points_given(nominal, Q, P, one.T_meas_base)) tips.push_back(p);
  return identify(nominal, Q, P, one.T_meas_base, tips, pose_std_m, detail::registration_options(huber_m));
}

}  // namespace elmcal
