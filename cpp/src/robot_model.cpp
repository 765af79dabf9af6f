#include <elmcal/core/error.hpp>
#include <elmcal/kinematics/robot_model.hpp>

#include <kdl/frames.hpp>

#include <cmath>
#include <cstdint>
#include <iomanip>
#include <limits>
#include <sstream>

namespace elmcal {

namespace {

KDL::Frame to_kdl(const Transform& T) {
  const Matrix3& R = T.linear();
  return KDL::Frame(KDL::Rotation(R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2), R(2, 0),
                                  R(2, 1), R(2, 2)),
                    KDL::Vector(T.translation().x(), T.translation().y(), T.translation().z()));
}

}  // namespace

GeometricPerturbation GeometricPerturbation::thesis() {
  GeometricPerturbation p;
  p.joints["joint3"].length_m = 0.002;  // axis 2 -> axis 3 (upper arm) 700 -> 702 mm
  p.joints["joint5"].length_m = 0.003;  // axis 3 -> wrist centre (forearm) 830 -> 833 mm
  return p;
}

Matrix3 rpy_to_matrix(double roll, double pitch, double yaw) noexcept {
  return (Eigen::AngleAxisd(yaw, Vector3::UnitZ()) * Eigen::AngleAxisd(pitch, Vector3::UnitY()) *
          Eigen::AngleAxisd(roll, Vector3::UnitX()))
      .toRotationMatrix();
}

const Segment& RobotModel::joint(int i) const {
  if (i < 0 || i >= dof())
    throw InputError("joint index " + std::to_string(i) + " out of range [0, " +
                     std::to_string(dof()) + ")");
  return segments_[static_cast<std::size_t>(active_[static_cast<std::size_t>(i)])];
}

std::vector<std::string> RobotModel::joint_names() const {
  std::vector<std::string> n;
  for (int i = 0; i < dof(); ++i) n.push_back(joint(i).joint_name);
  return n;
}

std::vector<std::string> RobotModel::joint_columns() const {
  std::vector<std::string> n;
  for (int i = 0; i < dof(); ++i)
    n.push_back("j" + std::to_string(i + 1) + (joint(i).type == JointType::Prismatic ? "_mm" : "_deg"));
  return n;
}

VectorX RobotModel::joint_file_units() const {
  VectorX f(dof());
  for (int i = 0; i < dof(); ++i) f[i] = joint(i).type == JointType::Prismatic ? 1e-3 : M_PI / 180.0;
  return f;
}

VectorX RobotModel::lower_limits() const {
  VectorX v(dof());
  for (int i = 0; i < dof(); ++i) v[i] = joint(i).lower;
  return v;
}

VectorX RobotModel::upper_limits() const {
  VectorX v(dof());
  for (int i = 0; i < dof(); ++i) v[i] = joint(i).upper;
  return v;
}

bool RobotModel::within_limits(const Eigen::Ref<const VectorX>& q, double tol) const noexcept {
  if (q.size() != dof()) return false;
  for (int i = 0; i < dof(); ++i) {
    const Segment& s = segments_[static_cast<std::size_t>(active_[static_cast<std::size_t>(i)])];
    if (!(q[i] >= s.lower - tol && q[i] <= s.upper + tol)) return false;
  }
  return true;
}

RobotModel RobotModel::with_base(const Transform& T) const {
  RobotModel m = *this;
  m.T_world_base_ = T;
  return m;
}

RobotModel RobotModel::with_tool(const Transform& T) const {
  RobotModel m = *this;
  m.T_flange_tcp_ = T;
  return m;
}

RobotModel RobotModel::perturbed(const GeometricPerturbation& p) const {
  RobotModel m = *this;
  for (const auto& [name, d] : p.joints) {
    Segment* seg = nullptr;
    for (auto& s : m.segments_)
      if (s.joint_name == name) seg = &s;
    if (seg == nullptr) throw InputError("perturbation names joint '" + name + "', which is not in the chain");
    Vector3 t = seg->T_parent_joint.translation();
    if (d.length_m != 0.0) {
      const double n = t.norm();
      if (n < 1e-12)
        throw InputError("cannot lengthen joint '" + name + "': its origin translation is zero");
      t += d.length_m * t / n;
    }
    t += d.origin_xyz_m;
    seg->T_parent_joint.translation() = t;
    seg->T_parent_joint.linear() =
        seg->T_parent_joint.linear() * rpy_to_matrix(d.origin_rpy_rad[0], d.origin_rpy_rad[1], d.origin_rpy_rad[2]);
    if (d.zero_offset != 0.0) {
      if (seg->type == JointType::Fixed)
        throw InputError("cannot give a zero offset to fixed joint '" + name + "'");
      seg->zero_offset += d.zero_offset;
    }
    if (d.scale != 0.0) {
      if (seg->type != JointType::Prismatic)
        throw InputError("cannot give a scale to joint '" + name + "': a scale error is a prismatic joint's");
      seg->scale += d.scale;
    }
  }
  return m;
}

void RobotModel::check_q(const Eigen::Ref<const VectorX>& q) const {
  if (q.size() != dof())
    throw InputError("joint vector: expected " + std::to_string(dof()) + " values, got " +
                     std::to_string(q.size()));
  for (int i = 0; i < dof(); ++i)
    if (!std::isfinite(q[i]))
      throw InputError("joint vector: q[" + std::to_string(i) + "] (" + joint(i).joint_name +
                       ") is not finite");
}

namespace {
inline void apply_motion(const Segment& s, double q, Transform& T) noexcept {
  const double v = (1.0 + s.scale) * q + s.zero_offset;
  if (s.type == JointType::Prismatic)
    T.translation() += T.linear() * (s.axis * v);
  else
    T.linear() = T.linear() * Eigen::AngleAxisd(v, s.axis).toRotationMatrix();
}
}  // namespace

Transform RobotModel::fk_chain(const Eigen::Ref<const VectorX>& q) const noexcept {
  Transform T = Transform::Identity();
  for (const Segment& s : segments_) {
    T = T * s.T_parent_joint;
    if (s.q_index >= 0) apply_motion(s, q[s.q_index], T);
  }
  return T;
}

Transform RobotModel::fk_unchecked(const Eigen::Ref<const VectorX>& q) const noexcept {
  return T_world_base_ * fk_chain(q) * T_flange_tcp_;
}

Transform RobotModel::fk(const Eigen::Ref<const VectorX>& q) const {
  check_q(q);
  return fk_unchecked(q);
}

Transform RobotModel::fk_link(const Eigen::Ref<const VectorX>& q, const std::string& link) const {
  check_q(q);
  Transform T = T_world_base_;
  if (link == base_link_) return T;
  for (const Segment& s : segments_) {
    T = T * s.T_parent_joint;
    if (s.q_index >= 0) apply_motion(s, q[s.q_index], T);
    if (s.child_link == link) return T;
  }
  throw InputError("link '" + link + "' is not in the chain '" + base_link_ + "' -> '" + tip_link_ + "'");
}

void RobotModel::body_frames(const double* q, Transform* frames, Vector3* axes) const noexcept {
  Transform T = Transform::Identity();
  for (const Segment& s : segments_) {
    T = T * s.T_parent_joint;
    if (s.q_index >= 0) {
      axes[s.q_index] = T.linear() * s.axis;  // the motion about (along) the axis leaves it unchanged
      apply_motion(s, q[s.q_index], T);
      frames[s.q_index] = T;
    }
  }
}

void RobotModel::jacobian(const Eigen::Ref<const VectorX>& q, Eigen::Ref<Matrix6X> J) const noexcept {
  Transform T = T_world_base_;
  for (const Segment& s : segments_) {
    T = T * s.T_parent_joint;
    if (s.q_index >= 0) {
      const Vector3 a = T.linear() * s.axis;  // world axis (the motion does not change it)
      if (s.type == JointType::Prismatic) {
        J.block<3, 1>(0, s.q_index) = (1.0 + s.scale) * a;
        J.block<3, 1>(3, s.q_index).setZero();
      } else {
        J.block<3, 1>(0, s.q_index) = T.translation();  // joint point, finished below
        J.block<3, 1>(3, s.q_index) = a;
      }
      apply_motion(s, q[s.q_index], T);
    }
  }
  const Vector3 p_tcp = (T * T_flange_tcp_).translation();
  for (const Segment& s : segments_) {
    if (s.q_index >= 0 && s.type != JointType::Prismatic) {
      const Vector3 p = J.block<3, 1>(0, s.q_index);
      J.block<3, 1>(0, s.q_index) = J.block<3, 1>(3, s.q_index).cross(p_tcp - p);
    }
  }
}

Matrix6X RobotModel::jacobian(const Eigen::Ref<const VectorX>& q) const {
  check_q(q);
  Matrix6X J(6, dof());
  jacobian(q, J);
  return J;
}

KDL::Chain RobotModel::kdl_chain(bool with_tool) const {
  KDL::Chain chain;
  for (const Segment& s : segments_) {
    const KDL::Frame F = to_kdl(s.T_parent_joint);
    const Vector3 a = s.T_parent_joint.linear() * s.axis;
    const KDL::Vector axis(a.x(), a.y(), a.z());
    if (s.type == JointType::Fixed) {
      chain.addSegment(KDL::Segment(s.child_link, KDL::Joint(s.joint_name, KDL::Joint::Fixed), F));
    } else {
      // KDL joints have no zero offset: fold it into a rotation/translation of the tip frame.
      const KDL::Joint::JointType t =
          s.type == JointType::Prismatic ? KDL::Joint::TransAxis : KDL::Joint::RotAxis;
      Transform off = Transform::Identity();
      apply_motion(s, 0.0, off);
      chain.addSegment(
          KDL::Segment(s.child_link, KDL::Joint(s.joint_name, F.p, axis, t, 1.0 + s.scale), F * to_kdl(off)));
    }
  }
  if (with_tool)
    chain.addSegment(KDL::Segment("tcp", KDL::Joint("tcp_fixed", KDL::Joint::Fixed), to_kdl(T_flange_tcp_)));
  return chain;
}

std::string RobotModel::urdf_digest() const {
  std::uint64_t h = 1469598103934665603ULL;
  for (unsigned char c : urdf_) {
    h ^= c;
    h *= 1099511628211ULL;
  }
  std::ostringstream os;
  os << std::hex << std::setw(16) << std::setfill('0') << h;
  return os.str();
}

std::vector<std::string> RobotModel::link_names() const {
  std::vector<std::string> n{base_link_};
  for (const Segment& s : segments_) n.push_back(s.child_link);
  return n;
}

std::string RobotModel::summary() const {
  std::ostringstream os;
  os << "robot '" << name_ << "': " << dof() << " joints, chain '" << base_link_ << "' -> '"
     << tip_link_ << "', URDF digest " << urdf_digest() << "\n";
  os << std::fixed << std::setprecision(1);
  for (int i = 0; i < dof(); ++i) {
    const Segment& s = joint(i);
    const Vector3 a = s.T_parent_joint.linear() * s.axis;
    const bool lin = s.type == JointType::Prismatic;
    const double k = lin ? 1000.0 : 180.0 / M_PI;
    os << "  " << s.joint_name << ": "
       << (lin ? "prismatic" : s.type == JointType::Continuous ? "continuous" : "revolute")
       << " axis (" << std::setprecision(3) << a.x() << ", " << a.y() << ", " << a.z() << ")"
       << " origin [mm] (" << std::setprecision(1) << 1000 * s.T_parent_joint.translation().x()
       << ", " << 1000 * s.T_parent_joint.translation().y() << ", "
       << 1000 * s.T_parent_joint.translation().z() << ")  limits [" << (lin ? "mm" : "deg")
       << "] " << k * s.lower << " .. " << k * s.upper << "\n";
  }
  return os.str();
}

}  // namespace elmcal
