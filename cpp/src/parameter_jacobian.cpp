#include "parameter_jacobian.hpp"

#include <cmath>
#include <map>

namespace elmcal::detail {

namespace {

Matrix3 hat(const Vector3& v) {
  Matrix3 S;
  S << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return S;
}

}  // namespace

bool parse_param(const RobotModel& chain, const std::string& name, ParamKind& kind, int& segment) {
  static const std::map<std::string, ParamKind> joint_kinds = {
      {"origin_x", ParamKind::OX},   {"origin_y", ParamKind::OY},   {"origin_z", ParamKind::OZ},
      {"origin_rx", ParamKind::ORX}, {"origin_ry", ParamKind::ORY}, {"origin_rz", ParamKind::ORZ},
      {"zero", ParamKind::Zero},         {"scale", ParamKind::Scale}};
  static const std::map<std::string, ParamKind> other = {
      {"base.x", ParamKind::BX},   {"base.y", ParamKind::BY},   {"base.z", ParamKind::BZ},
      {"base.rx", ParamKind::BRX}, {"base.ry", ParamKind::BRY}, {"base.rz", ParamKind::BRZ},
      {"tool.x", ParamKind::TX},   {"tool.y", ParamKind::TY},   {"tool.z", ParamKind::TZ}};
  segment = -1;
  if (const auto it = other.find(name); it != other.end()) {
    kind = it->second;
    return true;
  }
  const auto dot = name.rfind('.');
  if (dot == std::string::npos) return false;
  const auto k = joint_kinds.find(name.substr(dot + 1));
  if (k == joint_kinds.end()) return false;
  const std::string joint = name.substr(0, dot);
  const auto& segs = chain.segments();
  for (std::size_t s = 0; s < segs.size(); ++s)
    if (segs[s].joint_name == joint && segs[s].q_index >= 0) {
      kind = k->second;
      segment = static_cast<int>(s);
      return true;
    }
  return false;
}

std::string point_param_name(int k, const char* axis) {
  return (k == 0 ? std::string("tool.") : "tool" + std::to_string(k + 1) + ".") + axis;
}

int measured_point_of(const std::string& name) noexcept {
  const auto dot = name.find('.');
  if (dot == std::string::npos || name.compare(0, 4, "tool") != 0 || dot + 2 != name.size()) return -1;
  if (dot == 4) return 0;
  int k = 0;
  for (std::size_t i = 4; i < dot; ++i) {
    if (name[i] < '0' || name[i] > '9' || k > 1000) return -1;
    k = 10 * k + (name[i] - '0');
  }
  return k >= 2 ? k - 1 : -1;
}

void add_joint_param(JointPerturbation& jp, ParamKind kind, double v) noexcept {
  const int kd = static_cast<int>(kind);
  if (kind <= ParamKind::OZ) jp.origin_xyz_m[kd - static_cast<int>(ParamKind::OX)] += v;
  else if (kind <= ParamKind::ORZ) jp.origin_rpy_rad[kd - static_cast<int>(ParamKind::ORX)] += v;
  else if (kind == ParamKind::Zero) jp.zero_offset += v;
  else if (kind == ParamKind::Scale) jp.scale += v;
}

double shown_value(double v, const std::string& unit) noexcept {
  return unit == "rad" ? v * 180.0 / M_PI : unit == "ratio" ? v * 1e6 : v * 1e3;
}

const char* shown_unit(const std::string& unit) noexcept { return unit == "rad" ? " deg" : unit == "ratio" ? " ppm" : " mm"; }

Matrix3 so3_right_jacobian(const Vector3& phi) noexcept {
  const double t = phi.norm();
  const Matrix3 P = hat(phi);
  if (t < 1e-8) return Matrix3::Identity() - 0.5 * P;
  return Matrix3::Identity() - (1.0 - std::cos(t)) / (t * t) * P + (t - std::sin(t)) / (t * t * t) * P * P;
}

void ParamJacobian::pose(const double* q, const Vector3& p_tip, Vector3& p,
                         Eigen::Ref<Eigen::Matrix<double, 3, Eigen::Dynamic>> J) {
  const auto& segs = chain.segments();
  const std::size_t ns = segs.size();
  if (R_before_.size() != ns) {
    R_before_.resize(ns);
    R_joint_.resize(ns);
    o_joint_.resize(ns);
  }
  // One walk of the chain: each segment's parent-frame rotation, its joint frame (before the motion).
  Transform T = Transform::Identity();
  for (std::size_t s = 0; s < ns; ++s) {
    const Segment& sg = segs[s];
    R_before_[s] = T.linear();
    T = T * sg.T_parent_joint;
    R_joint_[s] = T.linear();
    o_joint_[s] = T.translation();
    if (sg.q_index >= 0) {
      const double v = (1.0 + sg.scale) * q[sg.q_index] + sg.zero_offset;
      if (sg.type == JointType::Prismatic) T.translation() += T.linear() * (sg.axis * v);
      else T.linear() = T.linear() * Eigen::AngleAxisd(v, sg.axis).toRotationMatrix();
    }
  }
  const Vector3 pc = T * p_tip;  // the point in the chain's root frame
  const Matrix3 R_mb = T_meas_base.linear();
  p = T_meas_base * pc;
  for (std::size_t c = 0; c < columns.size(); ++c) {
    const ParamColumn& col = columns[c];
    Vector3 d;  // in the chain's root frame, unless a base kind
    const auto s = static_cast<std::size_t>(std::max(col.segment, 0));
    switch (col.kind) {
      case ParamKind::OX:
      case ParamKind::OY:
      case ParamKind::OZ:  // the origin's translation, in the parent frame: everything beyond moves with it
        d = R_before_[s].col(static_cast<int>(col.kind) - static_cast<int>(ParamKind::OX));
        break;
      case ParamKind::ORX:
      case ParamKind::ORY:
      case ParamKind::ORZ: {
        // origin rotation L_nom RPY(r, p, y): d(RPY v)/d(angle) = RPY (u x v) with u = e_x, Rx^T e_y,
        // RPY^T e_z, v the point in the joint frame
        const Vector3 v = R_joint_[s].transpose() * (pc - o_joint_[s]);
        const Matrix3 Rx = Eigen::AngleAxisd(col.rpy.x(), Vector3::UnitX()).toRotationMatrix();
        Vector3 u;
        if (col.kind == ParamKind::ORX) u = Vector3::UnitX();
        else if (col.kind == ParamKind::ORY) u = Rx.transpose() * Vector3::UnitY();
        else u = rpy_to_matrix(col.rpy.x(), col.rpy.y(), col.rpy.z()).transpose() * Vector3::UnitZ();
        d = R_joint_[s] * u.cross(v);
        break;
      }
      case ParamKind::Zero: {
        const Vector3 a = R_joint_[s] * segs[s].axis;
        d = segs[s].type == JointType::Prismatic ? a : Vector3(a.cross(pc - o_joint_[s]));
        break;
      }
      case ParamKind::Scale:  // a prismatic joint's (1 + scale) q: along the axis, q times
        d = (R_joint_[s] * segs[s].axis) * q[segs[s].q_index];
        break;
      case ParamKind::TX:
      case ParamKind::TY:
      case ParamKind::TZ:
        d = T.linear().col(static_cast<int>(col.kind) - static_cast<int>(ParamKind::TX));
        break;
      case ParamKind::BX:
      case ParamKind::BY:
      case ParamKind::BZ:
        J.col(static_cast<Eigen::Index>(c)) = R_meas0.col(static_cast<int>(col.kind) - static_cast<int>(ParamKind::BX));
        continue;
      default: {  // BRX..BRZ: d(exp(phi) pc)/d(phi) = -exp(phi) [pc]x Jr(phi)
        const int a = static_cast<int>(col.kind) - static_cast<int>(ParamKind::BRX);
        J.col(static_cast<Eigen::Index>(c)) = -(R_mb * (hat(pc) * so3_right_jacobian(base_rotation_rad).col(a)));
        continue;
      }
    }
    J.col(static_cast<Eigen::Index>(c)) = R_mb * d;
  }
}

}  // namespace elmcal::detail
