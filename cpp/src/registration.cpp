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

// Measurement frame -> base and the measured point, by least squares from one start of the point.
IdentificationResult register_from(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                                   const Eigen::Ref<const MatrixX>& P, const Vector3& p0, double huber_m) {
  const Transform T0 = kabsch(points_base(nominal, Q, p0), P);
  IdentificationOptions io;
  io.joint_origins = io.zero_offsets = false;
  io.base = io.tool_point = true;
  io.huber_m = huber_m;
  return identify(nominal, Q, P, T0, p0, io);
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

IdentificationResult register_frame(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                                    const Eigen::Ref<const MatrixX>& P, const Vector3& tool_hint_m, double huber_m) {
  if (Q.rows() < 12) throw InputError("registration: " + std::to_string(Q.rows()) + " poses are too few (need at least 12)");
  if (!tool_hint_m.allFinite()) throw InputError("registration: the measured point's start is not finite");
  if (Q.cols() != nominal.dof() || P.cols() != 3 || P.rows() != Q.rows())
    throw InputError("registration: expected joints N x " + std::to_string(nominal.dof()) + " and points N x 3");
  // Starts of the measured point: the hint, the linear estimate, the flange, and 100 mm out along each
  // of its axes; each fitted (on at most 600 evenly spaced poses), the best refined on all of them.
  std::vector<Vector3> starts{tool_hint_m, Vector3::Zero()};
  const Vector3 lin = tool_point_linear(nominal, Q, P);
  if (lin.allFinite() && lin.norm() < 2.0) starts.push_back(lin);
  for (int a = 0; a < 3; ++a)
    for (const double s : {-0.1, 0.1}) starts.push_back(Vector3::Unit(a) * s);
  std::vector<Eigen::Index> all(static_cast<std::size_t>(Q.rows()));
  std::iota(all.begin(), all.end(), 0);
  const auto sub = evenly(all, 600);
  const MatrixX Qs = rows_of(Q, sub), Ps = rows_of(P, sub);
  std::vector<std::optional<IdentificationResult>> fits(starts.size());
  parallel_for(starts.size(), 0, [&](std::size_t k) { fits[k] = detail::register_from(nominal, Qs, Ps, starts[k], huber_m); });
  std::size_t best = 0;
  for (std::size_t k = 1; k < fits.size(); ++k)
    if (fits[k]->rms_final_m < fits[best]->rms_final_m * (1 - 1e-9)) best = k;
  if (sub.size() == all.size()) return std::move(*fits[best]);
  return detail::register_from(nominal, Q, P, fits[best]->p_tip, huber_m);
}

}  // namespace elmcal
