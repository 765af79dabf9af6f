#include <elmcal/core/error.hpp>
#include <elmcal/kinematics/ik.hpp>

#include "ik_detail.hpp"

#include <Eigen/QR>

#include <cmath>
#include <complex>
#include <sstream>

namespace elmcal {

namespace {

using cplx = std::complex<double>;
using detail::kLimitTol;
using detail::kPi;
using detail::kTwoPi;
using detail::turns_into_limits;

inline double wrap(double a) noexcept {  // [-3 pi, 3 pi] to (-pi, pi]
  if (a > kPi) a -= kTwoPi;
  else if (a <= -kPi) a += kTwoPi;
  if (a > kPi) a -= kTwoPi;
  else if (a <= -kPi) a += kTwoPi;
  return a;
}

inline cplx zx(const Vector3& v) noexcept { return {v.z(), v.x()}; }  // (z, x) as z + i x

bool finite(const Transform& T) noexcept { return T.matrix().allFinite(); }

std::string deg(double rad) {
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(3);
  os << rad * 180.0 / kPi;
  return os.str();
}

// Joint axes w and points p at q = 0 in the base-link frame (product of exponentials).
void axes_at_zero(const RobotModel& model, std::array<Vector3, 6>& w, std::array<Vector3, 6>& p) {
  Transform T = Transform::Identity();
  for (const Segment& s : model.segments()) {
    T = T * s.T_parent_joint;
    if (s.q_index >= 0) {
      w[static_cast<std::size_t>(s.q_index)] = (T.linear() * s.axis).normalized();
      p[static_cast<std::size_t>(s.q_index)] = T.translation();
      T.linear() = T.linear() * Eigen::AngleAxisd(s.zero_offset, s.axis).toRotationMatrix();
    }
  }
}

}  // namespace

const char* to_string(IkStatus s) noexcept {
  switch (s) {
    case IkStatus::Ok: return "ok";
    case IkStatus::OutOfReach: return "out_of_reach";
    case IkStatus::JointLimit: return "joint_limit";
    case IkStatus::Singular: return "singular";
    case IkStatus::NotConverged: return "not_converged";
    case IkStatus::InvalidInput: return "invalid_input";
  }
  return "unknown";
}

// ---------------------------------------------------------------------------
// AnalyticIK

AnalyticIK::AnalyticIK(const RobotModel& model, double tol) : model_(model) {
  const std::string who = "analytic IK for '" + model.name() + "': ";
  if (model.dof() != 6)
    throw KinematicsError(who + "needs 6 joints, the chain has " + std::to_string(model.dof()));
  for (int i = 0; i < 6; ++i)
    if (model.joint(i).type == JointType::Prismatic)
      throw KinematicsError(who + "joint " + std::to_string(i + 1) + " ('" +
                            model.joint(i).joint_name + "') is prismatic; all six must be revolute");

  std::array<Vector3, 6> w, p;
  axes_at_zero(model, w, p);
  const Transform M = model.fk_chain(Vector6::Zero());
  const Vector3 ez = Vector3::UnitZ();
  const double tl = std::max(tol, 1e-12);
  auto mm = [](double m) { return std::to_string(m * 1000.0) + " mm"; };

  if (w[0].cross(ez).norm() > tol)
    throw KinematicsError(who + "axis 1 is not along the z axis of link '" + model.base_link() + "'");
  if (Eigen::Vector2d(p[0].x(), p[0].y()).norm() > tl)
    throw KinematicsError(who + "axis 1 does not pass through the origin of '" + model.base_link() +
                          "' (off by " + mm(Eigen::Vector2d(p[0].x(), p[0].y()).norm()) + ")");
  if (std::abs(w[1].dot(ez)) > tol)
    throw KinematicsError(who + "axis 2 is not perpendicular to axis 1 (not ortho-parallel)");
  const Vector3 yO = w[1];
  const Vector3 xO = yO.cross(ez);
  p_.R_base_O.col(0) = xO;
  p_.R_base_O.col(1) = yO;
  p_.R_base_O.col(2) = ez;
  p_.s1 = w[0].dot(ez) > 0 ? 1.0 : -1.0;
  if (w[2].cross(yO).norm() > tol)
    throw KinematicsError(who + "axes 2 and 3 are not parallel (not ortho-parallel)");
  p_.s3 = w[2].dot(yO) > 0 ? 1.0 : -1.0;
  if (std::abs(w[3].dot(w[4])) > tol || std::abs(w[4].dot(w[5])) > tol)
    throw KinematicsError(who + "axis 5 is not perpendicular to axes 4 and 6 (no spherical wrist)");
  if (w[3].cross(w[5]).norm() > tol)
    throw KinematicsError(who + "axes 4 and 6 are not parallel at zero (no spherical wrist)");
  p_.s6 = w[3].dot(w[5]) > 0 ? 1.0 : -1.0;
  const Vector3 d = p[4] - p[3];
  const Vector3 c4 = p[3] + d.dot(w[3]) * w[3];
  const Vector3 c5 = p[4] - d.dot(w[4]) * w[4];
  if ((c4 - c5).norm() > tl)
    throw KinematicsError(who + "axes 4 and 5 do not intersect (gap " + mm((c4 - c5).norm()) +
                          "; no spherical wrist)");
  const Vector3 c = 0.5 * (c4 + c5);
  const Vector3 e6 = c - p[5];
  if ((e6 - e6.dot(w[5]) * w[5]).norm() > tl)
    throw KinematicsError(who + "axis 6 misses the wrist centre (no spherical wrist)");

  const Matrix3 RT = p_.R_base_O.transpose();
  const Vector3 P2 = RT * p[1], P3 = RT * p[2], C = RT * c;
  p_.a1 = P2.x();
  p_.c1 = P2.z();
  p_.b = C.y();
  p_.u = Eigen::Vector2d(P3.z() - P2.z(), P3.x() - P2.x());
  p_.w = Eigen::Vector2d(C.z() - P3.z(), C.x() - P3.x());
  if (p_.u.norm() < tl || p_.w.norm() < tl)
    throw KinematicsError(who + "zero-length upper arm or forearm");
  p_.B.col(2) = w[3];
  p_.B.col(1) = w[4];
  p_.B.col(0) = w[4].cross(w[3]);
  p_.R_M = M.linear();
  p_.d_tip = M.linear().transpose() * (M.translation() - c);

  RB_ = p_.R_M.transpose() * p_.B;
  BO_T_ = (p_.R_base_O.transpose() * p_.B).transpose();
  u_ = cplx(p_.u.x(), p_.u.y());
  w_ = cplx(p_.w.x(), p_.w.y());
  uu_ = std::norm(u_);
  ww_ = std::norm(w_);
  rho_ = std::abs(std::conj(u_) * w_);
  alpha_ = std::arg(std::conj(u_) * w_);
  for (int i = 0; i < 6; ++i) {
    lower_[i] = model.joint(i).lower;
    upper_[i] = model.joint(i).upper;
  }
  T_base_world_ = model.T_world_base().inverse();
  T_tcp_flange_ = model.T_flange_tcp().inverse();
}

void AnalyticIK::raw_branches(const Transform& T_world_tcp, unsigned mask, std::array<Vector6, 8>& qs,
                              std::array<bool, 8>& valid, std::array<bool, 8>& singular) const noexcept {
  valid.fill(false);
  singular.fill(false);
  const Transform T = T_base_world_ * T_world_tcp * T_tcp_flange_;  // base link -> tip link
  const Matrix3& Rt = T.linear();
  const Matrix3 RT_O = p_.R_base_O.transpose();
  const Vector3 C = RT_O * (T.translation() - Rt * p_.d_tip);  // wrist centre in frame O
  // With R123 = R_O Rz(phi1) Ry(phi2 + phi3) R_O^T (axes 2 and 3 parallel, axis 1 = z_O):
  // E = B^T R123^T Rt R_M^T B = B_O^T Ry(-phi23) Rz(-phi1) G,  G = R_O^T Rt R_M^T B.
  const Matrix3 G = RT_O * Rt * RB_;

  const double r2 = C.x() * C.x() + C.y() * C.y() - p_.b * p_.b;
  if (!(r2 >= 0.0)) return;  // inside the lateral-offset cylinder (or NaN)
  const double base_angle = std::atan2(C.y(), C.x());
  for (int sh = 0; sh < 2; ++sh) {
    if (((mask >> (4 * sh)) & 0xFu) == 0) continue;
    const double X = sh ? -std::sqrt(r2) : std::sqrt(r2);
    const double phi1 = wrap(base_angle - std::atan2(p_.b, X));
    const cplx D(C.z() - p_.c1, X - p_.a1);
    double ratio = (0.5 * (std::norm(D) - uu_ - ww_)) / rho_;
    if (std::abs(ratio) > 1.0 + 1e-12) continue;
    ratio = std::max(-1.0, std::min(1.0, ratio));
    const bool sing_arm = std::abs(X) < singularity_tol || std::abs(ratio) > 1.0 - singularity_tol;
    const double c1 = std::cos(phi1), s1 = std::sin(phi1);
    Matrix3 H;
    H.row(0) = c1 * G.row(0) + s1 * G.row(1);
    H.row(1) = -s1 * G.row(0) + c1 * G.row(1);
    H.row(2) = G.row(2);
    const double acos_r = std::acos(ratio);
    const double argD = std::arg(D);
    for (int el = 0; el < 2; ++el) {
      if (((mask >> (4 * sh + 2 * el)) & 0x3u) == 0) continue;
      const double phi3 = wrap(-alpha_ + (el ? -acos_r : acos_r));
      const double c3 = std::cos(phi3), s3 = std::sin(phi3);
      const cplx V = u_ + cplx(c3, s3) * w_;
      const double phi2 = wrap(argD - std::arg(V));
      const double c23 = std::cos(phi2 + phi3), s23 = std::sin(phi2 + phi3);
      Matrix3 K;
      K.row(0) = c23 * H.row(0) - s23 * H.row(2);
      K.row(1) = H.row(1);
      K.row(2) = s23 * H.row(0) + c23 * H.row(2);
      const Matrix3 E = BO_T_ * K;  // = Rz(q4) Ry(q5) Rz(s6 q6)
      const double s5 = std::hypot(E(0, 2), E(1, 2));
      for (int fl = 0; fl < 2; ++fl) {
        const int k = 4 * sh + 2 * el + fl;
        if (((mask >> k) & 1u) == 0) continue;
        double q4, q5, psi;
        if (s5 > 1e-12) {
          q5 = std::atan2(s5, E(2, 2));
          if (fl) {
            q5 = -q5;
            q4 = std::atan2(-E(1, 2), -E(0, 2));
            psi = std::atan2(-E(2, 1), E(2, 0));
          } else {
            q4 = std::atan2(E(1, 2), E(0, 2));
            psi = std::atan2(E(2, 1), -E(2, 0));
          }
        } else if (E(2, 2) > 0) {  // A5 = 0: only q4 + q6 is defined; keep q4 = 0
          q5 = 0.0;
          q4 = 0.0;
          psi = std::atan2(E(1, 0), E(0, 0));
        } else {  // A5 = +-180
          q5 = fl ? -kPi : kPi;
          q4 = 0.0;
          psi = -std::atan2(-E(0, 1), E(1, 1));
        }
        Vector6& q = qs[static_cast<std::size_t>(k)];
        q << p_.s1 * phi1, phi2, p_.s3 * phi3, q4, q5, wrap(p_.s6 * psi);
        valid[static_cast<std::size_t>(k)] = true;
        singular[static_cast<std::size_t>(k)] = sing_arm || std::abs(std::sin(q5)) < singularity_tol;
      }
    }
  }
}

bool AnalyticIK::fit_limits(Vector6& q, const Vector6& ref) const noexcept {
  for (int i = 0; i < 6; ++i)
    if (!turns_into_limits(q[i], lower_[i], upper_[i], ref[i])) return false;
  return true;
}

IkSolutions AnalyticIK::solve_all(const Transform& T) const noexcept {
  IkSolutions out;
  std::array<Vector6, 8> qs;
  std::array<bool, 8> valid, singular;
  if (!finite(T)) return out;
  for (auto& q : qs) q.setConstant(std::numeric_limits<double>::quiet_NaN());
  raw_branches(T, 0xFFu, qs, valid, singular);
  for (std::size_t k = 0; k < 8; ++k) {
    out[k].singular = singular[k];
    if (!valid[k]) continue;
    Vector6 q = qs[k];
    const bool ok = fit_limits(q, Vector6::Zero());
    out[k].q = ok ? q : qs[k];
    out[k].status = ok ? IkStatus::Ok : IkStatus::JointLimit;
  }
  return out;
}

IkStatus AnalyticIK::solve(const Transform& T, const comau::Config& cfg, Vector6& q) const noexcept {
  if (!finite(T)) return IkStatus::InvalidInput;
  std::array<Vector6, 8> qs;
  std::array<bool, 8> valid, singular;
  const auto k = static_cast<std::size_t>(cfg.branch());
  raw_branches(T, 1u << k, qs, valid, singular);
  if (!valid[k]) return IkStatus::OutOfReach;
  Vector6 ref = Vector6::Zero();
  if (cfg.has_turn4) ref[3] = kTwoPi * cfg.turn4;
  if (cfg.has_turn6) ref[5] = kTwoPi * cfg.turn6;
  Vector6 s = qs[k];
  if (!fit_limits(s, ref)) return IkStatus::JointLimit;
  if ((cfg.has_turn4 && comau::turn_of(s[3]) != cfg.turn4) ||
      (cfg.has_turn6 && comau::turn_of(s[5]) != cfg.turn6))
    return IkStatus::JointLimit;
  q = s;
  return IkStatus::Ok;
}

IkStatus AnalyticIK::solve_nearest(const Transform& T, const Vector6& seed, Vector6& q) const noexcept {
  if (!finite(T) || !seed.allFinite()) return IkStatus::InvalidInput;
  std::array<Vector6, 8> qs;
  std::array<bool, 8> valid, singular;
  raw_branches(T, 0xFFu, qs, valid, singular);
  bool any = false, found = false;
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t k = 0; k < 8; ++k) {
    if (!valid[k]) continue;
    any = true;
    Vector6 s = qs[k];
    if (!fit_limits(s, seed)) continue;
    const double dist = (s - seed).squaredNorm();
    if (dist < best) {
      best = dist;
      q = s;
      found = true;
    }
  }
  return found ? IkStatus::Ok : any ? IkStatus::JointLimit : IkStatus::OutOfReach;
}

comau::Config AnalyticIK::config_of(const Vector6& q) const noexcept {
  comau::Config c;
  const double phi3 = p_.s3 * q[2];
  const cplx D = std::polar(1.0, q[1]) * (u_ + std::polar(1.0, phi3) * w_);
  c.shoulder_back = p_.a1 + D.imag() < 0.0;
  c.elbow_down = std::remainder(phi3 + alpha_, kTwoPi) < 0.0;
  c.wrist_flip = q[4] < 0.0;
  // Turn tokens only where the turn is not 0 (turn 0 is what solve() picks by default).
  c.turn4 = comau::turn_of(q[3]);
  c.turn6 = comau::turn_of(q[5]);
  c.has_turn4 = c.turn4 != 0;
  c.has_turn6 = c.turn6 != 0;
  return c;
}

Reachability check_reachability(const AnalyticIK& ik, const Transform& T, const comau::Config& cfg) {
  Reachability r;
  if (!T.matrix().allFinite()) {
    r.status = IkStatus::InvalidInput;
    r.reason = "target has non-finite values";
    return r;
  }
  const IkSolutions all = ik.solve_all(T);
  const IkSolution& want = all[static_cast<std::size_t>(cfg.branch())];
  std::string reachable_in;
  bool any_geometric = false;
  for (int k = 0; k < 8; ++k) {
    if (all[static_cast<std::size_t>(k)].status != IkStatus::OutOfReach) any_geometric = true;
    if (all[static_cast<std::size_t>(k)].is_valid()) {
      const std::string f = comau::format_cnfg(comau::Config::from_branch(k));
      reachable_in += (reachable_in.empty() ? "'" : ", '") + f + "'";
    }
  }
  const std::string name = "'" + comau::format_cnfg(cfg) + "'";
  Vector6 q;
  const IkStatus st = ik.solve(T, cfg, q);
  if (st == IkStatus::Ok) {
    r.q = q;
    r.status = want.singular ? IkStatus::Singular : IkStatus::Ok;
    r.reason = want.singular ? "reachable in configuration " + name + " but within the singularity tolerance"
                             : "reachable in configuration " + name;
    return r;
  }
  if (!any_geometric) {
    r.status = IkStatus::OutOfReach;
    r.reason = "out of reach: no configuration reaches the wrist centre";
    return r;
  }
  if (want.status == IkStatus::OutOfReach) {
    r.status = IkStatus::OutOfReach;
    r.reason = "out of reach in configuration " + name +
               (reachable_in.empty() ? std::string(" (geometrically reachable only outside the joint limits)")
                                     : " (reachable in " + reachable_in + ")");
    return r;
  }
  // A geometric solution exists but violates a limit (or the turn asked for): name the joint.
  r.status = IkStatus::JointLimit;
  const RobotModel& m = ik.model();
  for (int i = 0; i < 6; ++i) {
    const Segment& s = m.joint(i);
    const double v = want.q[i];
    double shifted = v;
    if (!turns_into_limits(shifted, s.lower, s.upper, 0.0)) {
      r.reason = "joint limit in configuration " + name + ": joint " + std::to_string(i + 1) +
                 " ('" + s.joint_name + "') needs " + deg(wrap(v)) + " deg, limits [" +
                 deg(s.lower) + ", " + deg(s.upper) + "] deg";
      return r;
    }
  }
  r.reason = "joint limit in configuration " + name + ": the turn asked for lies outside the A4/A6 limits";
  return r;
}

}  // namespace elmcal
