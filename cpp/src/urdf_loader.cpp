// Reading a URDF into a RobotModel: XML pre-validation (bounded depth, located errors), urdfdom,
// and the walk from the tip link to the base link.
#include <elmcal/core/error.hpp>
#include <elmcal/kinematics/robot_model.hpp>

#include <console_bridge/console.h>
#include <tinyxml.h>
#include <urdf_parser/urdf_parser.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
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

// The links must form a tree: urdfdom links a joint's parent and child before it looks for the
// root, so a joint from a link to itself, a link with two parents, or a loop of joints makes a
// cycle of shared pointers that is never freed (and a vague "no root link" error). Refused here,
// with the joint named.
void check_tree_edge(const TiXmlElement& j, const std::string& name, const std::string& source,
                     std::map<std::string, std::string>& parent_of) {
  const TiXmlElement* pe = j.FirstChildElement("parent");
  const TiXmlElement* ce = j.FirstChildElement("child");
  const char* parent = pe ? pe->Attribute("link") : nullptr;
  const char* child = ce ? ce->Attribute("link") : nullptr;
  if (!parent || !child) return;  // urdfdom names the missing element
  auto fail = [&](const std::string& why) {
    throw UrdfError(source + ": line " + std::to_string(j.Row()) + ": joint '" + name + "': " + why);
  };
  if (std::string(parent) == child) fail("its parent and child are the same link '" + std::string(child) + "'");
  const auto [it, fresh] = parent_of.emplace(child, parent);
  if (!fresh)
    fail("link '" + std::string(child) + "' already has parent '" + it->second + "' (a URDF is a tree: one parent per link)");
  std::string up = parent;  // walking up from the new parent must not reach the child: no loop
  for (std::size_t steps = 0; steps <= parent_of.size(); ++steps) {
    const auto p = parent_of.find(up);
    if (p == parent_of.end()) return;
    if (p->second == child) fail("it closes a loop of joints through link '" + std::string(child) + "'");
    up = p->second;
  }
}

// The offset of the first byte that is not part of a well-formed UTF-8 sequence, or npos.
std::size_t first_bad_utf8(const std::string& s) {
  const auto* b = reinterpret_cast<const unsigned char*>(s.data());
  const std::size_t n = s.size();
  for (std::size_t i = 0; i < n;) {
    const unsigned char c = b[i];
    int len = c < 0x80 ? 1 : (c >> 5) == 0x6 ? 2 : (c >> 4) == 0xE ? 3 : (c >> 3) == 0x1E ? 4 : 0;
    if (len == 0 || c == 0xC0 || c == 0xC1 || c > 0xF4 || i + len > n) return i;
    for (int k = 1; k < len; ++k)
      if ((b[i + k] & 0xC0) != 0x80) return i;
    if (len == 3 && ((c == 0xE0 && b[i + 1] < 0xA0) || (c == 0xED && b[i + 1] >= 0xA0))) return i;  // overlong, surrogate
    if (len == 4 && ((c == 0xF0 && b[i + 1] < 0x90) || (c == 0xF4 && b[i + 1] >= 0x90))) return i;
    i += static_cast<std::size_t>(len);
  }
  return std::string::npos;
}

void prevalidate(const std::string& xml, const std::string& source) {
  // XML without an encoding declaration is UTF-8; names carried on (robot, joints, links) reach
  // Python and JSON, which hold text only.
  if (const std::size_t at = first_bad_utf8(xml); at != std::string::npos) {
    std::ostringstream os;
    os << source << ": byte 0x" << std::hex << std::uppercase << static_cast<int>(static_cast<unsigned char>(xml[at]))
       << std::dec << " at line " << 1 + std::count(xml.begin(), xml.begin() + static_cast<std::ptrdiff_t>(at), '\n')
       << " is not UTF-8 (a URDF is UTF-8 text: re-save it as UTF-8)";
    throw UrdfError(os.str());
  }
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
  std::map<std::string, std::string> parent_of;  // child link -> parent link, from the joints
  for (const TiXmlElement* j = robot->FirstChildElement("joint"); j != nullptr;
       j = j->NextSiblingElement("joint")) {
    const char* type = j->Attribute("type");
    const char* name = j->Attribute("name");
    check_tree_edge(*j, name ? name : "?", source, parent_of);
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

// One URDF joint as a chain segment: type, unit axis, limits (0/0 = none, the URDF convention).
Segment segment_of(const urdf::Joint& j, const std::string& source) {
  Segment s;
  s.joint_name = j.name;
  s.parent_link = j.parent_link_name;
  s.child_link = j.child_link_name;
  s.T_parent_joint = to_transform(j.parent_to_joint_origin_transform);
  s.axis = Vector3(j.axis.x, j.axis.y, j.axis.z);
  switch (j.type) {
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
      throw UrdfError(source + ": joint '" + j.name + "' is of unsupported type '" +
                      type_name(j.type) + "' (supported: revolute, continuous, prismatic, fixed)");
  }
  if (s.type != JointType::Fixed) {
    // scaled by its largest component first: an axis like 0 1e200 1e200 has a norm beyond double
    const double big = s.axis.cwiseAbs().maxCoeff();
    if (!std::isfinite(big)) throw UrdfError(source + ": joint '" + j.name + "' has a non-finite axis");
    if (!(big > 1e-12)) throw UrdfError(source + ": joint '" + j.name + "' has a zero axis");
    s.axis /= big;
    s.axis.normalize();
    s.lower = -kInf;
    s.upper = kInf;
    if (s.type != JointType::Continuous && j.limits) {
      s.lower = j.limits->lower;
      s.upper = j.limits->upper;
      if (s.lower == 0.0 && s.upper == 0.0) {
        s.lower = -kInf;  // URDF convention: no range given
        s.upper = kInf;
      }
      if (s.lower > s.upper)
        throw UrdfError(source + ": joint '" + j.name + "' has lower limit " +
                        std::to_string(s.lower) + " above upper limit " + std::to_string(s.upper));
    }
  }
  return s;
}

// The leaves below `base` in the file's order, each with the moving joints on the way.
void collect_leaves(const urdf::Link& link, int dof, std::vector<UrdfLeaf>& out) {
  if (link.child_links.empty()) {
    out.push_back({link.name, dof});
    return;
  }
  for (const auto& c : link.child_links) {
    const bool moving = c->parent_joint && c->parent_joint->type != urdf::Joint::FIXED;
    collect_leaves(*c, dof + (moving ? 1 : 0), out);
  }
}

// "its leaves below 'base': 'a' (6 joints), ..." for the errors that ask for a tip link.
std::string leaves_text(const urdf::ModelInterface& model, const std::string& base) {
  std::vector<UrdfLeaf> leaves;
  collect_leaves(*model.getLink(base), 0, leaves);
  std::ostringstream os;
  os << "the leaves below '" << base << "':";
  for (std::size_t i = 0; i < leaves.size() && i < 20; ++i)
    os << (i ? ", " : " ") << "'" << leaves[i].link << "' (" << leaves[i].dof << (leaves[i].dof == 1 ? " joint)" : " joints)");
  if (leaves.size() > 20) os << ", ... (" << leaves.size() << " in all)";
  return os.str();
}

// The single leaf below `base` (the default tip link); a branching tree needs the tip named: the
// message lists the leaves it could be.
std::string single_leaf(const urdf::ModelInterface& model, const std::string& base, const std::string& source) {
  auto link = model.getLink(base);
  while (!link->child_links.empty()) {
    if (link->child_links.size() > 1)
      throw UrdfError(source + ": the tree branches at link '" + link->name +
                      "': name the tip link (elmcal: --tip-link LINK); " + leaves_text(model, base));
    link = link->child_links.front();
  }
  return link->name;
}

// The URDF text parsed (urdfdom's messages in the error).
urdf::ModelInterfaceSharedPtr parse(const std::string& xml, const std::string& source) {
  prevalidate(xml, source);
  urdf::ModelInterfaceSharedPtr model;
  std::string messages;
  {
    ScopedCapture capture;
    model = urdf::parseURDF(xml);
    messages = capture.handler.messages;
  }
  if (!model) throw UrdfError(source + ": invalid URDF: " + (messages.empty() ? "urdfdom rejected it" : messages));
  return model;
}

}  // namespace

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

std::vector<UrdfLeaf> RobotModel::urdf_leaves(const std::string& xml, const std::string& base_link, const std::string& source) {
  const urdf::ModelInterfaceSharedPtr model = parse(xml, source);
  const std::string base = base_link.empty() ? model->getRoot()->name : base_link;
  const auto link = model->getLink(base);
  if (!link) throw UrdfError(source + ": base link '" + base + "' does not exist");
  std::vector<UrdfLeaf> out;
  collect_leaves(*link, 0, out);
  return out;
}

RobotModel RobotModel::from_urdf_string(const std::string& xml, const std::string& base_link,
                                        const std::string& tip_link, const std::string& source) {
  const urdf::ModelInterfaceSharedPtr urdf_model = parse(xml, source);
  RobotModel m;
  m.name_ = urdf_model->getName();
  m.urdf_ = xml;
  const auto root = urdf_model->getRoot();
  m.base_link_ = base_link.empty() ? root->name : base_link;
  if (!urdf_model->getLink(m.base_link_))
    throw UrdfError(source + ": base link '" + m.base_link_ + "' does not exist");

  const std::string tip = tip_link.empty() ? single_leaf(*urdf_model, m.base_link_, source) : tip_link;
  m.tip_link_ = tip;
  auto link = urdf_model->getLink(tip);
  if (!link) throw UrdfError(source + ": tip link '" + tip + "' does not exist; " + leaves_text(*urdf_model, m.base_link_));

  // Walk up from the tip to the base.
  std::vector<Segment> reversed;
  while (link->name != m.base_link_) {
    auto j = link->parent_joint;
    if (!j)
      throw UrdfError(source + ": no chain from base link '" + m.base_link_ + "' to tip link '" + tip +
                      "': the base is not an ancestor of the tip (reached the root '" + link->name + "')");
    reversed.push_back(segment_of(*j, source));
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

}  // namespace elmcal
