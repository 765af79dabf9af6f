// Fuzz target: the URDF reader (XML pre-validation, urdfdom, the chain walk) and FK of what it
// accepts. Any input must either load or throw elmcal::Error.
#include <elmcal/core/error.hpp>
#include <elmcal/kinematics/robot_model.hpp>

#include <cstddef>
#include <cstdint>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const elmcal::RobotModel m = elmcal::RobotModel::from_urdf_string(text, "", "", "fuzz");
    const elmcal::VectorX q = elmcal::VectorX::Constant(m.dof(), 0.25);
    m.fk_unchecked(q);
  } catch (const elmcal::Error&) {
  }
  return 0;
}
