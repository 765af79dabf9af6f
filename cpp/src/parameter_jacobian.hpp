#pragma once
// Internal: the analytic derivatives of a measured point by the kinematic parameters of a chain
// (joint origin translations and RPY rotations, zero offsets, the point on the tip link) and by a
// registration (base translation and rotation vector). One construction for the identification's
// Levenberg-Marquardt, its standard errors, the planner's Jacobian and the joint-error fit's
// first-stage columns. Not installed.
#include <elmcal/kinematics/robot_model.hpp>

#include <string>
#include <vector>

namespace elmcal::detail {

//! What a kinematic parameter changes (identification.hpp's names: <joint>.origin_x .. tool.z, base.*).
enum class ParamKind { OX, OY, OZ, ORX, ORY, ORZ, Zero, Scale, BX, BY, BZ, BRX, BRY, BRZ, TX, TY, TZ };

inline bool is_joint_kind(ParamKind k) noexcept { return k <= ParamKind::Scale; }
inline bool is_base_kind(ParamKind k) noexcept { return k >= ParamKind::BX && k <= ParamKind::BRZ; }
inline bool is_tool_kind(ParamKind k) noexcept { return k >= ParamKind::TX; }

//! The name of measured point k's offset along `axis` ("x", "y", "z"): tool.x for point 1 (k = 0),
//! tool2.x, tool3.x .. for the other points of a rigid body.
std::string point_param_name(int k, const char* axis);
//! The measured point a parameter name moves: 0 for tool.*, k - 1 for toolk.*, -1 for any other name.
int measured_point_of(const std::string& name) noexcept;

//! Adds v of a joint kind (origin translation, origin rotation, zero, scale) to the joint's perturbation.
void add_joint_param(JointPerturbation& jp, ParamKind kind, double v) noexcept;

//! A parameter value of SI `unit` ("m", "rad", "ratio": a prismatic joint's scale) in the unit messages
//! show it in (mm, deg, ppm; shown_unit: " mm", " deg", " ppm").
double shown_value(double v, const std::string& unit) noexcept;
const char* shown_unit(const std::string& unit) noexcept;

//! One parameter column: its kind, the chain segment of a joint kind, and for the origin
//! rotations the RPY angles the chain's origin already carries (roll, pitch, yaw) [rad] beyond
//! the nominal one (the derivative is taken at them).
struct ParamColumn {
  ParamKind kind = ParamKind::TX;
  int segment = -1;
  Vector3 rpy = Vector3::Zero();
};

//! The kind of a parameter name ("joint3.origin_rx", "base.y", "tool.z"), the segment of its
//! joint in `chain` (-1 for base and tool). Returns false for a name of no known kind.
bool parse_param(const RobotModel& chain, const std::string& name, ParamKind& kind, int& segment);

//! Derivatives of the point p = T_meas_base (F(q) p_tip) in the measurement frame by the columns,
//! with F the chain (already carrying the current parameter values) and the registration
//! T_meas_base = T0 * registration_change(base_rotation_rad, .): the base rotation's derivative is
//! taken at base_rotation_rad (a rotation vector). J: 3 x columns; p: the point. Allocation-free
//! given `scratch` of the chain's segment count (resized once).
class ParamJacobian {
 public:
  ParamJacobian(const RobotModel& chain, const Transform& T_meas_base, const Matrix3& R_meas0,
                const Vector3& base_rotation_rad)
      : chain(chain), T_meas_base(T_meas_base), R_meas0(R_meas0), base_rotation_rad(base_rotation_rad) {}

  const RobotModel& chain;
  std::vector<ParamColumn> columns;
  Transform T_meas_base;       //!< the registration with its current change
  Matrix3 R_meas0;             //!< rotation of T0 (the registration before the change)
  Vector3 base_rotation_rad;   //!< the change's rotation vector

  void pose(const double* q, const Vector3& p_tip, Vector3& p, Eigen::Ref<Eigen::Matrix<double, 3, Eigen::Dynamic>> J);

 private:
  std::vector<Matrix3> R_before_, R_joint_;
  std::vector<Vector3> o_joint_;
};

//! The right Jacobian of SO(3) at the rotation vector phi: d(exp(phi) v)/d(phi) = -exp(phi) [v]x Jr(phi).
Matrix3 so3_right_jacobian(const Vector3& phi) noexcept;

}  // namespace elmcal::detail
