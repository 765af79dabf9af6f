#include <elmcal/error.hpp>
#include <elmcal/robot_model.hpp>

#include <console_bridge/console.h>
#include <kdl/frames.hpp>
#include <tinyxml.h>

#include <algorithm>
#include <urdf_parser/urdf_parser.h>

#include <cmath>
#include <cstdint>
#include <fstream>
#include <iomanip>
#include <limits>
#include <sstream>

namespace elmcal {

// Defined in the generated presets.cpp (URDF text compiled into the library).
const std::map<std::string, std::string>& builtin_urdfs();

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Collects urdfdom's console_bridge messages instead of printing them, so the
// library prints nothing and the messages end up in the exception text.
class CapturingHandler : public console_bridge::OutputHandler {
 public:
  void log(const std::string& text, console_bridge::LogLevel level, const char*, int) override {
    if (level >= console_bridge::CONSOLE_BRIDGE_LOG_WARN) {
      if (!messages.empty()) messages += "; ";
      messages += text;
    }
  }
  std::string messages;
};

class ScopedCapture {
 public:
  ScopedCapture() { console_bridge::useOutputHandler(&handler); }
  ~ScopedCapture() { console_bridge::restorePreviousOutputHandler(); }
  CapturingHandler handler;
};

Transform to_transform(const urdf::Pose& p) {
  Transform T = Transform::Identity();
  double qx, qy, qz, qw;
  p.rotation.getQuaternion(qx, qy, qz, qw);
  T.linear() = Eigen::Quaterniond(qw, qx, qy, qz).normalized().toRotationMatrix();
  T.translation() = Vector3(p.position.x, p.position.y, p.position.z);
  return T;
}

KDL::Frame to_kdl(const Transform& T) {
  const Matrix3& R = T.linear();
  return KDL::Frame(KDL::Rotation(R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2), R(2, 0),
                                  R(2, 1), R(2, 2)),
                    KDL::Vector(T.translation().x(), T.translation().y(), T.translation().z()));
}

// Checks what urdfdom silently accepts or reports without a location: XML
// well-formedness (with line/column) and an <axis> on every moving joint.
// The XML parser recurses once per nesting level: a hostile file ten thousand levels deep would
// overflow the stack. A URDF needs about five; refuse more than kMaxDepth before parsing.
constexpr int kMaxDepth = 256;

void check_depth(const std::string& xml, const std::string& source) {
  int depth = 0, line = 1;
  for (std::size_t i = 0; i < xml.size(); ++i) {
    const char ch = xml[i];
    if (ch == '\n') ++line;
    if (ch != '<') continue;
    auto skip_to = [&](const char* end) {  // comments, CDATA, declarations: no elements inside
      const std::size_t k = xml.find(end, i);
      for (std::size_t t = i; t < std::min(k, xml.size()); ++t) line += xml[t] == '\n';
      i = k == std::string::npos ? xml.size() : k;
    };
    if (xml.compare(i, 4, "<!--") == 0) skip_to("-->");
    else if (xml.compare(i, 9, "<![CDATA[") == 0) skip_to("]]>");
    else if (xml.compare(i, 2, "<?") == 0 || xml.compare(i, 2, "<!") == 0) skip_to(">");
    else if (xml.compare(i, 2, "</") == 0) --depth;
    else {
      const std::size_t k = xml.find('>', i);
      if (k == std::string::npos) return;  // the parser names the truncation
      if (xml[k - 1] != '/' && ++depth > kMaxDepth)
        throw UrdfError(source + ": line " + std::to_string(line) + ": elements nested deeper than " +
                        std::to_string(kMaxDepth) + " levels (a URDF needs a handful): refused");
    }
  }
}

void prevalidate(const std::string& xml, const std::string& source) {
  check_depth(xml, source);
  TiXmlDocument doc;
  doc.Parse(xml.c_str());
  if (doc.Error()) {
    std::ostringstream os;
    os << source << ": malformed XML at line " << doc.ErrorRow() << ", column " << doc.ErrorCol()
       << ": " << doc.ErrorDesc();
    throw UrdfError(os.str());
  }
  const TiXmlElement* robot = doc.FirstChildElement("robot");
  if (robot == nullptr) throw UrdfError(source + ": no <robot> element (is this a URDF?)");
  for (const TiXmlElement* j = robot->FirstChildElement("joint"); j != nullptr;
       j = j->NextSiblingElement("joint")) {
    const char* type = j->Attribute("type");
    const char* name = j->Attribute("name");
    const std::string t = type ? type : "";
    if ((t == "revolute" || t == "continuous" || t == "prismatic") &&
        j->FirstChildElement("axis") == nullptr) {
      std::ostringstream os;
      os << source << ": line " << j->Row() << ": joint '" << (name ? name : "?") << "' of type "
         << t << " has no <axis> (URDF would silently default it to x; give it explicitly)";
      throw UrdfError(os.str());
    }
  }
}

std::string type_name(int t) {
  switch (t) {
    case urdf::Joint::REVOLUTE: return "revolute";
    case urdf::Joint::CONTINUOUS: return "continuous";
    case urdf::Joint::PRISMATIC: return "prismatic";
    case urdf::Joint::FIXED: return "fixed";
    case urdf::Joint::FLOATING: return "floating";
    case urdf::Joint::PLANAR: return "planar";
    default: return "unknown";
  }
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

RobotModel RobotModel::from_urdf_file(const std::string& path, const std::string& base_link,
                                      const std::string& tip_link) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw UrdfError("cannot open URDF file '" + path + "'");
  std::ostringstream ss;
  ss << in.rdbuf();
  return from_urdf_string(ss.str(), base_link, tip_link, path);
}

RobotModel RobotModel::preset(const std::string& name) {
  const auto& m = builtin_urdfs();
  auto it = m.find(name);
  if (it == m.end()) {
    std::string known;
    for (const auto& kv : m) known += (known.empty() ? "" : ", ") + kv.first;
    throw InputError("unknown robot preset '" + name + "' (known: " + known + ")");
  }
  return from_urdf_string(it->second, "", "", "preset '" + name + "'");
}

std::vector<std::string> RobotModel::preset_names() {
  std::vector<std::string> names;
  for (const auto& kv : builtin_urdfs()) names.push_back(kv.first);
  return names;
}

RobotModel RobotModel::from_urdf_string(const std::string& xml, const std::string& base_link,
                                        const std::string& tip_link, const std::string& source) {
  prevalidate(xml, source);
  urdf::ModelInterfaceSharedPtr urdf_model;
  std::string messages;
  {
    ScopedCapture capture;
    urdf_model = urdf::parseURDF(xml);
    messages = capture.handler.messages;
  }
  if (!urdf_model) throw UrdfError(source + ": invalid URDF: " + (messages.empty() ? "urdfdom rejected it" : messages));

  RobotModel m;
  m.name_ = urdf_model->getName();
  m.urdf_ = xml;
  const auto root = urdf_model->getRoot();
  m.base_link_ = base_link.empty() ? root->name : base_link;
  if (!urdf_model->getLink(m.base_link_))
    throw UrdfError(source + ": base link '" + m.base_link_ + "' does not exist");

  std::string tip = tip_link;
  if (tip.empty()) {
    // The single leaf below the base link.
    auto link = urdf_model->getLink(m.base_link_);
    while (!link->child_links.empty()) {
      if (link->child_links.size() > 1)
        throw UrdfError(source + ": the tree branches at link '" + link->name +
                        "'; name the tip link explicitly");
      link = link->child_links.front();
    }
    tip = link->name;
  }
  m.tip_link_ = tip;
  auto link = urdf_model->getLink(tip);
  if (!link) throw UrdfError(source + ": tip link '" + tip + "' does not exist");

  // Walk up from the tip to the base.
  std::vector<Segment> reversed;
  while (link->name != m.base_link_) {
    auto j = link->parent_joint;
    if (!j)
      throw UrdfError(source + ": no chain from base link '" + m.base_link_ + "' to tip link '" +
                      tip + "' (reached the root '" + link->name + "')");
    Segment s;
    s.joint_name = j->name;
    s.parent_link = j->parent_link_name;
    s.child_link = j->child_link_name;
    s.T_parent_joint = to_transform(j->parent_to_joint_origin_transform);
    s.axis = Vector3(j->axis.x, j->axis.y, j->axis.z);
    switch (j->type) {
      case urdf::Joint::REVOLUTE:
        s.type = JointType::Revolute;
        break;
      case urdf::Joint::CONTINUOUS:
        s.type = JointType::Continuous;
        break;
      case urdf::Joint::PRISMATIC:
        s.type = JointType::Prismatic;
        break;
      case urdf::Joint::FIXED:
        s.type = JointType::Fixed;
        break;
      default:
        throw UrdfError(source + ": joint '" + j->name + "' is of unsupported type '" +
                        type_name(j->type) + "' (supported: revolute, continuous, prismatic, fixed)");
    }
    if (s.type != JointType::Fixed) {
      // scaled by its largest component first: an axis like 0 1e200 1e200 has a norm beyond double
      const double big = s.axis.cwiseAbs().maxCoeff();
      if (!std::isfinite(big)) throw UrdfError(source + ": joint '" + j->name + "' has a non-finite axis");
      if (!(big > 1e-12)) throw UrdfError(source + ": joint '" + j->name + "' has a zero axis");
      s.axis /= big;
      s.axis.normalize();
      s.lower = -kInf;
      s.upper = kInf;
      if (s.type != JointType::Continuous && j->limits) {
        s.lower = j->limits->lower;
        s.upper = j->limits->upper;
        if (s.lower == 0.0 && s.upper == 0.0) {
          s.lower = -kInf;  // URDF convention: no range given
          s.upper = kInf;
        }
        if (s.lower > s.upper)
          throw UrdfError(source + ": joint '" + j->name + "' has lower limit " +
                          std::to_string(s.lower) + " above upper limit " + std::to_string(s.upper));
      }
    }
    reversed.push_back(s);
    link = urdf_model->getLink(j->parent_link_name);
  }
  m.segments_.assign(reversed.rbegin(), reversed.rend());
  for (std::size_t i = 0; i < m.segments_.size(); ++i) {
    if (m.segments_[i].type != JointType::Fixed) {
      m.segments_[i].q_index = static_cast<int>(m.active_.size());
      m.active_.push_back(static_cast<int>(i));
    }
  }
  if (m.active_.empty())
    throw UrdfError(source + ": the chain '" + m.base_link_ + "' -> '" + tip + "' has no moving joint");
  return m;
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
  const double v = q + s.zero_offset;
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

void RobotModel::jacobian(const Eigen::Ref<const VectorX>& q, Eigen::Ref<Matrix6X> J) const noexcept {
  Transform T = T_world_base_;
  for (const Segment& s : segments_) {
    T = T * s.T_parent_joint;
    if (s.q_index >= 0) {
      const Vector3 a = T.linear() * s.axis;  // world axis (the motion does not change it)
      if (s.type == JointType::Prismatic) {
        J.block<3, 1>(0, s.q_index) = a;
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
          KDL::Segment(s.child_link, KDL::Joint(s.joint_name, F.p, axis, t), F * to_kdl(off)));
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
