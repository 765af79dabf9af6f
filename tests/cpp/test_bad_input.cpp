// Inputs that once crashed the C++ side (fuzzing and review): each is a named error now, never an
// abort or a stack overflow.
#include <elmcal/calibration/calibration.hpp>
#include <elmcal/kinematics/comau.hpp>
#include <elmcal/core/error.hpp>
#include <elmcal/elm/model_file.hpp>
#include <elmcal/kinematics/robot_model.hpp>

#include <gtest/gtest.h>

#include <chrono>
#include <string>

using namespace elmcal;

namespace {
template <class E, class F>
std::string message_of(F&& f) {
  try {
    f();
  } catch (const E& e) {
    return e.what();
  }
  return "(nothing thrown)";
}
}  // namespace

TEST(BadInput, NumberBeyondDoubleInAModelFileIsNamed) {
  // was: terminate called after throwing nlohmann::json out_of_range (exit 134) in elmcal-controller
  const std::string text = R"({"format": "elmcal-model", "version": 1, "alpha": 1e999})";
  const std::string m = message_of<Error>([&] { model_from_json(text, nullptr, "'m.json'"); });
  EXPECT_NE(m.find("'m.json'"), std::string::npos) << m;
  EXPECT_NE(m.find("not valid JSON"), std::string::npos) << m;
  const std::string c = message_of<InputError>([&] {
    Calibration::from_json(R"({"format": "elmcal-calibration", "version": 2, "x": -1e999})", "'c.json'");
  });
  EXPECT_NE(c.find("calibration file 'c.json'"), std::string::npos) << c;
  // a field of the wrong type deep inside: named, not a json::type_error
  const std::string t = message_of<Error>([&] {
    model_from_json(R"({"format": "elmcal-model", "version": 1, "model": "elm", "task": 3})", nullptr, "'t.json'");
  });
  EXPECT_NE(t.find("'t.json'"), std::string::npos) << t;
}

TEST(BadInput, HugeTurnNumberInACnfgIsNamed) {
  // was: std::out_of_range from std::stoi (abort in the controller, IndexError in pos-to-jnt)
  const std::string m = message_of<InputError>([] { comau::parse_cnfg("T4:99999999999"); });
  EXPECT_NE(m.find("out of range"), std::string::npos) << m;
  EXPECT_EQ(comau::parse_cnfg("T4:-3 T6:12").turn6, 12);
}

TEST(BadInput, DeeplyNestedUrdfIsRefusedQuickly) {
  // was: a stack overflow (segfault) in the XML pre-validation; 20,000 levels took 3.5 s
  std::string xml = "<robot name=\"x\">";
  for (int i = 0; i < 100000; ++i) xml += "<a>";
  for (int i = 0; i < 100000; ++i) xml += "</a>";
  xml += "</robot>";
  const auto t0 = std::chrono::steady_clock::now();
  const std::string m = message_of<UrdfError>([&] { RobotModel::from_urdf_string(xml, "", "", "deep.urdf"); });
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_NE(m.find("deep.urdf: line 1: elements nested deeper than 256 levels"), std::string::npos) << m;
  EXPECT_LT(s, 0.5);
  // a normal URDF with comments and a declaration still loads
  const RobotModel r = RobotModel::preset("ns12-185");
  const std::string with_comment = "<?xml version=\"1.0\"?>\n<!-- <a><b><c> -->\n" + r.urdf();
  EXPECT_EQ(RobotModel::from_urdf_string(with_comment).dof(), 6);
}

TEST(BadInput, UrdfLinksMustFormATree) {
  // found by `make fuzz` (LeakSanitizer): urdfdom links a joint's parent and child before it looks
  // for the root, so these made a cycle of shared pointers that was never freed, and a vague error
  auto urdf = [](const std::string& joints) {
    return "<robot name=\"t\"><link name=\"a\"/><link name=\"b\"/><link name=\"c\"/>" + joints + "</robot>";
  };
  auto joint = [](const char* name, const char* parent, const char* child) {
    return std::string("<joint name=\"") + name + "\" type=\"revolute\"><parent link=\"" + parent +
           "\"/><child link=\"" + child + "\"/><axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" "
           "velocity=\"1\"/></joint>";
  };
  auto msg = [&](const std::string& xml) {
    return message_of<UrdfError>([&] { RobotModel::from_urdf_string(xml, "", "", "t.urdf"); });
  };
  EXPECT_NE(msg(urdf(joint("j1", "a", "a"))).find("joint 'j1': its parent and child are the same link 'a'"),
            std::string::npos);
  EXPECT_NE(msg(urdf(joint("j1", "a", "b") + joint("j2", "c", "b")))
                .find("joint 'j2': link 'b' already has parent 'a' (a URDF is a tree"),
            std::string::npos);
  EXPECT_NE(msg(urdf(joint("j1", "a", "b") + joint("j2", "b", "c") + joint("j3", "c", "a")))
                .find("joint 'j3': it closes a loop of joints through link 'a'"),
            std::string::npos);
  EXPECT_EQ(RobotModel::from_urdf_string(urdf(joint("j1", "a", "b") + joint("j2", "b", "c"))).dof(), 2);
}
