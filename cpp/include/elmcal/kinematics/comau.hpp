#pragma once
//! \file comau.hpp
//! COMAU PDL2 conventions: POSITION values (mm, ZYZ Euler degrees), the
//! configuration string, and the $BASE / $UFRAME / $TOOL frame composition.

#include <elmcal/core/types.hpp>

#include <string>

namespace elmcal::comau {

//! A PDL2 POSITION: POS(x, y, z, e1, e2, e3, cnfg). R = Rz(e1) Ry(e2) Rz(e3).
struct Pos {
  double x_mm = 0, y_mm = 0, z_mm = 0;
  double e1_deg = 0, e2_deg = 0, e3_deg = 0;
  std::string cnfg;  //!< configuration string, e.g. "W" or "S E W T4:1"
};

//! Arm configuration flags and wrist turn numbers of a PDL2 cnfg string.
//! elmcal's reading of the flags (documented in the README):
//!  - 'S': shoulder back, the wrist centre lies behind axis 1 (negative X in the arm plane);
//!  - 'E': elbow down, the other elbow branch than the one used for the thesis's poses;
//!  - 'W': wrist flipped, A5 < 0;
//!  - 'T4:n' / 'T6:n': turn n of A4 / A6, i.e. the angle lies in (-180 + 360 n, 180 + 360 n] deg.
struct Config {
  bool shoulder_back = false;  //!< 'S'
  bool elbow_down = false;     //!< 'E'
  bool wrist_flip = false;     //!< 'W'
  bool has_turn4 = false, has_turn6 = false;
  int turn4 = 0, turn6 = 0;

  //! Branch index 0..7 used by the analytic IK: 4*S + 2*E + W.
  int branch() const noexcept { return 4 * shoulder_back + 2 * elbow_down + wrist_flip; }
  static Config from_branch(int branch) noexcept;
};

//! Parse "S E W T4:-1 T6:2" (flags in any order, blanks optional).
//! \throws InputError naming the offending character or token.
Config parse_cnfg(const std::string& cnfg);
//! Canonical text: flags "S", "E", "W" and turn tokens, separated by blanks.
std::string format_cnfg(const Config& c);

//! Turn number of an angle [rad]: n such that q in (-pi + 2 pi n, pi + 2 pi n].
int turn_of(double q_rad) noexcept;

//! POS (mm, deg) -> rigid transform [m]. \throws InputError on non-finite values.
Transform pos_to_transform(const Pos& p);
//! Rigid transform [m] -> POS (mm, deg) with the given cnfg. e2 in [0, 180];
//! at e2 = 0 or 180 the split between e1 and e3 puts everything into e1.
Pos transform_to_pos(const Transform& T, const std::string& cnfg = "");

//! Rotation from ZYZ Euler angles [rad].
Matrix3 zyz_to_matrix(double e1, double e2, double e3) noexcept;
//! ZYZ Euler angles [rad] (e2 in [0, pi]) of a rotation.
Vector3 matrix_to_zyz(const Matrix3& R) noexcept;

//! The PDL2 reference frames. POS values are of $TOOL in $UFRAME;
//! $BASE and $UFRAME are both given in the world frame, $TOOL in the flange frame.
struct Frames {
  Transform base = Transform::Identity();    //!< $BASE: world -> robot base
  Transform uframe = Transform::Identity();  //!< $UFRAME: world -> user frame
  Transform tool = Transform::Identity();    //!< $TOOL: flange -> TCP

  //! Robot base -> flange for a TCP pose in the user frame:
  //! T_base_flange = $BASE^-1 * $UFRAME * T_uframe_tcp * $TOOL^-1.
  Transform base_flange(const Transform& T_uframe_tcp) const;
  //! Inverse of base_flange(): TCP in the user frame for a flange pose in the base frame.
  Transform uframe_tcp(const Transform& T_base_flange) const;
};

}  // namespace elmcal::comau
