// NumericIK: KDL's Levenberg-Marquardt from a seed, for chains without a closed form.
#include <elmcal/core/error.hpp>
#include <elmcal/kinematics/ik.hpp>

#include "ik_detail.hpp"

#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainiksolverpos_lma.hpp>

#include <cmath>
#include <random>

namespace elmcal {

using detail::kLimitTol;
using detail::kPi;
using detail::turns_into_limits;

struct NumericIK::Impl {
  KDL::Chain chain;
  std::unique_ptr<KDL::ChainIkSolverPos_LMA> lma;
};

NumericIK::NumericIK(const RobotModel& model, NumericIkOptions options)
    : model_(model), opt_(options), impl_(new Impl) {
  if (!(opt_.tol_position_m > 0) || !(opt_.tol_orientation_rad > 0))
    throw InputError("numeric IK: tolerances must be positive");
  impl_->chain = model_.kdl_chain(true);
  // LMA stops when |L .* twist| < eps. With L = (1,1,1,r,r,r), r = tol_p / tol_r and
  // eps = tol_p, a stop implies |dp| < tol_p and |dr| < tol_r.
  Eigen::Matrix<double, 6, 1> L;
  const double r = opt_.tol_position_m / opt_.tol_orientation_rad;
  L << 1, 1, 1, r, r, r;
  impl_->lma = std::make_unique<KDL::ChainIkSolverPos_LMA>(impl_->chain, L, opt_.tol_position_m,
                                                           opt_.max_iterations, 1e-15);
}

NumericIK::~NumericIK() { delete impl_; }

NumericIkResult NumericIK::solve(const Transform& T_world_tcp, const Eigen::Ref<const VectorX>& seed) const {
  const int n = model_.dof();
  if (seed.size() != n)
    throw InputError("numeric IK seed: expected " + std::to_string(n) + " values, got " +
                     std::to_string(seed.size()));
  NumericIkResult res;
  res.q = seed;
  if (!seed.allFinite() || !T_world_tcp.matrix().allFinite()) {
    res.status = IkStatus::InvalidInput;
    return res;
  }
  const Transform T = model_.T_world_base().inverse() * T_world_tcp;  // chain root -> TCP
  const Matrix3& R = T.linear();
  const KDL::Frame target(KDL::Rotation(R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2),
                                        R(2, 0), R(2, 1), R(2, 2)),
                          KDL::Vector(T.translation().x(), T.translation().y(), T.translation().z()));
  const VectorX lo = model_.lower_limits(), hi = model_.upper_limits();
  std::mt19937_64 rng(opt_.random_seed);
  KDL::JntArray q_init(static_cast<unsigned>(n)), q_out(static_cast<unsigned>(n));
  double best = std::numeric_limits<double>::infinity();
  for (int start = 0; start <= opt_.restarts; ++start) {
    for (int i = 0; i < n; ++i) {
      if (start == 0) {
        q_init(static_cast<unsigned>(i)) = seed[i];
      } else {
        const double a = std::isfinite(lo[i]) ? lo[i] : -kPi;
        const double b = std::isfinite(hi[i]) ? hi[i] : kPi;
        q_init(static_cast<unsigned>(i)) =
            std::uniform_real_distribution<double>(std::max(a, -kPi * 2), std::min(b, kPi * 2))(rng);
      }
    }
    res.starts = start + 1;
    impl_->lma->CartToJnt(q_init, target, q_out);  // return code not trusted: verified below
    // Polish: a few Gauss-Newton steps with elmcal's FK and Jacobian take LMA's
    // answer to tolerances tighter than its own stopping rule reaches.
    VectorX qp(n);
    for (int i = 0; i < n; ++i) qp[i] = q_out(static_cast<unsigned>(i));
    for (int it = 0; it < 10 && qp.allFinite(); ++it) {
      const Transform F = model_.fk_unchecked(qp);
      Vector6 e;
      e.head<3>() = T_world_tcp.translation() - F.translation();
      const Eigen::AngleAxisd aa(T_world_tcp.linear() * F.linear().transpose());
      e.tail<3>() = aa.angle() * aa.axis();
      if (e.head<3>().norm() < 0.1 * opt_.tol_position_m && e.tail<3>().norm() < 0.1 * opt_.tol_orientation_rad) break;
      const Matrix6X J = model_.jacobian(qp);
      qp += J.completeOrthogonalDecomposition().solve(e);
    }
    for (int i = 0; i < n; ++i) q_out(static_cast<unsigned>(i)) = qp[i];
    VectorX q(n);
    bool in_limits = true;
    for (int i = 0; i < n; ++i) {
      double v = q_out(static_cast<unsigned>(i));
      const JointType t = model_.joint(i).type;
      if (t != JointType::Prismatic && std::isfinite(v))
        turns_into_limits(v, lo[i], hi[i], seed[i]);  // a revolute joint, by whole turns nearest the seed
      q[i] = v;
      if (!(v >= lo[i] - kLimitTol && v <= hi[i] + kLimitTol)) in_limits = false;
    }
    if (!q.allFinite()) continue;
    const Transform F = model_.fk_unchecked(q);
    const double ep = (F.translation() - T_world_tcp.translation()).norm();
    const double er = Eigen::AngleAxisd(F.linear().transpose() * T_world_tcp.linear()).angle();
    const bool ok = in_limits && ep <= opt_.tol_position_m && er <= opt_.tol_orientation_rad;
    const double score = ep / opt_.tol_position_m + er / opt_.tol_orientation_rad;
    if (ok || (in_limits && score < best)) {
      best = score;
      res.q = q;
      res.position_error_m = ep;
      res.orientation_error_rad = er;
    }
    if (ok) {
      res.status = IkStatus::Ok;
      return res;
    }
  }
  res.status = IkStatus::NotConverged;
  return res;
}

}  // namespace elmcal
