#pragma once
//! \file robot_model.hpp
//! Immutable serial-chain robot model built from a URDF (parsed with urdfdom;
//! the KDL chain is built here, without kdl_parser). SI units: m, rad.

#include <elmcal/core/types.hpp>

#include <kdl/chain.hpp>

#include <map>
#include <string>
#include <vector>

namespace elmcal {

//! Kind of a chain segment's joint.
enum class JointType {
  Revolute,    //!< rotation with finite limits
  Continuous,  //!< rotation without limits (limits are -inf/+inf)
  Prismatic,   //!< translation along the axis
  Fixed,       //!< no motion
};

//! One segment of the chain: the joint that moves `child_link` relative to its parent.
struct Segment {
  std::string joint_name;     //!< URDF joint name
  std::string parent_link;    //!< URDF parent link
  std::string child_link;     //!< URDF child link
  JointType type = JointType::Fixed;
  Transform T_parent_joint = Transform::Identity();  //!< joint origin in the parent link frame
  Vector3 axis = Vector3::UnitZ();  //!< unit axis in the joint frame (unused when Fixed)
  double lower = 0.0;        //!< lower limit [rad or m], -inf where none
  double upper = 0.0;        //!< upper limit [rad or m], +inf where none
  double zero_offset = 0.0;  //!< added to q before the motion [rad or m]; 0 unless perturbed
  double scale = 0.0;        //!< a prismatic joint's scale error: it moves (1 + scale) q + zero_offset; 0 unless perturbed
  int q_index = -1;          //!< index in the joint vector, -1 for fixed joints
};

//! Per-joint geometric deviation of a "real" robot from its nominal model.
struct JointPerturbation {
  Vector3 origin_xyz_m = Vector3::Zero();     //!< added to the joint origin translation [m]
  Vector3 origin_rpy_rad = Vector3::Zero();   //!< origin rotated further by RPY [rad]
  double zero_offset = 0.0;                   //!< joint zero offset [rad or m]
  double scale = 0.0;  //!< a prismatic joint's scale error (its encoder's or rack's), dimensionless
  double length_m = 0.0;  //!< origin translation lengthened along its own direction [m]
};

//! A set of joint perturbations by joint name.
struct GeometricPerturbation {
  std::map<std::string, JointPerturbation> joints;

  //! The thesis's "real" NS 12-1.85: upper arm (joint3 origin) +2 mm, forearm
  //! (joint5 origin, axis 3 -> wrist centre) +3 mm.
  static GeometricPerturbation thesis();
};

//! A leaf of a URDF's tree: a link a chain can end at, and the moving joints on the way to it.
struct UrdfLeaf {
  std::string link;
  int dof = 0;  //!< moving joints from the base link to it
};

//! Serial chain from `base_link` to `tip_link` of a URDF, plus optional
//! world->base and flange->TCP transforms. Immutable: modifiers return copies.
class RobotModel {
 public:
  //! The leaves below `base_link` (empty: the root) of URDF text, in the file's order: the tips a
  //! chain can end at (a tree with a gripper, a head or wheels has several; name one as tip_link).
  //! \throws UrdfError on invalid URDF or an unknown base link.
  static std::vector<UrdfLeaf> urdf_leaves(const std::string& xml, const std::string& base_link = "",
                                           const std::string& source = "<string>");
  //! Load from a URDF file. Empty link names mean: root link / the single leaf.
  //! \throws UrdfError naming the file and the problem.
  static RobotModel from_urdf_file(const std::string& path, const std::string& base_link = "",
                                   const std::string& tip_link = "");
  //! Load from URDF text. `source` names it in error messages.
  static RobotModel from_urdf_string(const std::string& xml, const std::string& base_link = "",
                                     const std::string& tip_link = "",
                                     const std::string& source = "<string>");
  //! A robot compiled into the library by name ("ns12-185").
  static RobotModel preset(const std::string& name);
  //! Names accepted by preset().
  static std::vector<std::string> preset_names();

  const std::string& name() const noexcept { return name_; }
  const std::string& base_link() const noexcept { return base_link_; }
  const std::string& tip_link() const noexcept { return tip_link_; }
  //! Number of actuated joints.
  int dof() const noexcept { return static_cast<int>(active_.size()); }
  //! All segments base -> tip, fixed ones included.
  const std::vector<Segment>& segments() const noexcept { return segments_; }
  //! The segment of actuated joint i (0-based).
  const Segment& joint(int i) const;
  std::vector<std::string> joint_names() const;
  //! The column names of the joints in elmcal's files, units in the names: "j1_deg" for a rotation,
  //! "j1_mm" for a translation (a prismatic joint).
  std::vector<std::string> joint_columns() const;
  //! Per joint, the factor from its file unit (deg or mm) to SI (rad or m).
  VectorX joint_file_units() const;
  VectorX lower_limits() const;  //!< [rad or m], -inf where none
  VectorX upper_limits() const;  //!< [rad or m], +inf where none
  //! True when every q_i lies within its limits (with `tol`).
  bool within_limits(const Eigen::Ref<const VectorX>& q, double tol = 1e-12) const noexcept;

  const Transform& T_world_base() const noexcept { return T_world_base_; }
  const Transform& T_flange_tcp() const noexcept { return T_flange_tcp_; }
  RobotModel with_base(const Transform& T_world_base) const;
  RobotModel with_tool(const Transform& T_flange_tcp) const;
  //! The "real" twin: this model with the perturbation applied.
  //! \throws InputError for an unknown joint name or a length change of a zero-length origin.
  RobotModel perturbed(const GeometricPerturbation& p) const;

  //! World -> TCP at q. \throws InputError on wrong size or non-finite q.
  Transform fk(const Eigen::Ref<const VectorX>& q) const;
  //! As fk() without checks: q.size() must equal dof(). Allocation-free.
  Transform fk_unchecked(const Eigen::Ref<const VectorX>& q) const noexcept;
  //! Chain root (base link) -> tip link, no base or tool transform. Allocation-free.
  Transform fk_chain(const Eigen::Ref<const VectorX>& q) const noexcept;
  //! World -> link frame of `link` (base transform applied, tool not).
  Transform fk_link(const Eigen::Ref<const VectorX>& q, const std::string& link) const;
  //! Chain root -> child link of each actuated joint i at q (frames[i], no base transform), and
  //! joint i's axis in the root frame (axes[i]); both arrays hold dof() entries. Allocation-free.
  void body_frames(const double* q, Transform* frames, Vector3* axes) const noexcept;
  //! Geometric Jacobian of the TCP, rows [v; w], expressed in the world frame,
  //! reference point at the TCP. J must be 6 x dof. Allocation-free.
  void jacobian(const Eigen::Ref<const VectorX>& q, Eigen::Ref<Matrix6X> J) const noexcept;
  Matrix6X jacobian(const Eigen::Ref<const VectorX>& q) const;

  //! KDL chain base link -> tip link (+ a final fixed "tcp" segment for the tool).
  KDL::Chain kdl_chain(bool with_tool = true) const;
  //! The URDF text the model was built from.
  const std::string& urdf() const noexcept { return urdf_; }
  //! 64-bit FNV-1a digest of the URDF text, as 16 hex digits.
  std::string urdf_digest() const;
  //! Link names along the chain, base first.
  std::vector<std::string> link_names() const;
  //! Multi-line human-readable summary.
  std::string summary() const;

 private:
  RobotModel() = default;
  void check_q(const Eigen::Ref<const VectorX>& q) const;

  std::string name_, base_link_, tip_link_, urdf_;
  std::vector<Segment> segments_;
  std::vector<int> active_;  // segment index of each actuated joint
  Transform T_world_base_ = Transform::Identity();
  Transform T_flange_tcp_ = Transform::Identity();
};

//! RPY (URDF convention: R = Rz(yaw) Ry(pitch) Rx(roll)) to rotation.
Matrix3 rpy_to_matrix(double roll, double pitch, double yaw) noexcept;

}  // namespace elmcal
