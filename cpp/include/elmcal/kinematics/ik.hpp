#pragma once
//! \file ik.hpp
//! Inverse kinematics: a closed-form solver for ortho-parallel arms with a
//! spherical wrist (all 8 branches), a general numerical solver on KDL, and a
//! reachability verdict. Targets are world -> TCP transforms of the RobotModel.

#include <elmcal/kinematics/comau.hpp>
#include <elmcal/kinematics/robot_model.hpp>

#include <array>
#include <complex>
#include <limits>
#include <memory>
#include <cstdint>
#include <string>

namespace elmcal {

//! Outcome of an IK request. One enum for every solver.
enum class IkStatus : std::uint8_t {
  Ok,           //!< a solution within the joint limits, verified by FK
  OutOfReach,   //!< no geometric solution: the pose is outside the workspace
  JointLimit,   //!< geometric solutions exist, none within the joint limits
  Singular,     //!< solved, but within the singularity tolerance (verdicts only)
  NotConverged, //!< the numerical solver found no verified solution
  InvalidInput, //!< non-finite target or seed of the wrong size
};

//! Text name of a status ("ok", "out_of_reach", ...).
const char* to_string(IkStatus s) noexcept;

//! One of the 8 analytic branches. Angles are NaN where the branch is out of
//! reach; a JointLimit branch keeps its raw angles in (-pi, pi].
struct IkSolution {
  Vector6 q = Vector6::Constant(std::numeric_limits<double>::quiet_NaN());  //!< [rad]
  IkStatus status = IkStatus::OutOfReach;  //!< Ok, OutOfReach or JointLimit
  bool singular = false;  //!< within the singularity tolerance (wrist, shoulder or elbow)
  bool is_valid() const noexcept { return status == IkStatus::Ok; }
};
using IkSolutions = std::array<IkSolution, 8>;  //!< indexed by comau::Config::branch()

//! Geometry of an ortho-parallel arm with spherical wrist, derived from the URDF.
//! Frame O: z along axis 1, y along axis 2 (both through the base origin).
struct OrthoParallelParams {
  Matrix3 R_base_O = Matrix3::Identity();  //!< base link -> frame O rotation
  double s1 = 1, s3 = 1, s6 = 1;  //!< axis signs: axis1 = s1 z_O, axis3 = s3 y_O, axis6 = s6 axis4
  double a1 = 0;  //!< axis 1 -> axis 2 along x_O at zero [m]
  double c1 = 0;  //!< height of axis 2 along z_O [m]
  double b = 0;   //!< lateral offset of the wrist centre along y_O [m]
  Eigen::Vector2d u = Eigen::Vector2d::Zero();  //!< axis 2 -> axis 3 in (z, x)_O at zero [m]
  Eigen::Vector2d w = Eigen::Vector2d::Zero();  //!< axis 3 -> wrist centre in (z, x)_O at zero [m]
  Matrix3 B = Matrix3::Identity();  //!< wrist frame at zero: columns (axis5 x axis4, axis5, axis4)
  Matrix3 R_M = Matrix3::Identity();  //!< tip rotation at zero (chain frame)
  Vector3 d_tip = Vector3::Zero();  //!< wrist centre -> tip, in the tip frame [m]
};

//! Closed-form IK after Brandstötter et al. 2014 ("An analytical solution of the
//! inverse kinematics problem of industrial serial manipulators with an
//! ortho-parallel basis and a spherical wrist"), written for arbitrary axis
//! signs and zero pose: parameters come from the URDF at q = 0.
class AnalyticIK {
 public:
  //! \throws KinematicsError naming the first property the chain lacks.
  explicit AnalyticIK(const RobotModel& model, double geometry_tol = 1e-9);

  const OrthoParallelParams& params() const noexcept { return p_; }
  const RobotModel& model() const noexcept { return model_; }
  //! Singularity tolerance on |sin A5|, shoulder offset [m] and elbow stretch.
  double singularity_tol = 1e-6;

  //! All 8 branches for a world -> TCP target. Multi-turn joints are put at the
  //! turn nearest zero that the limits allow. Allocation-free.
  IkSolutions solve_all(const Transform& T_world_tcp) const noexcept;
  //! The branch the configuration asks for (with its turn numbers, if any).
  IkStatus solve(const Transform& T_world_tcp, const comau::Config& cfg, Vector6& q) const noexcept;
  //! The valid solution nearest `seed` (multi-turn joints put at the turn nearest the seed).
  IkStatus solve_nearest(const Transform& T_world_tcp, const Vector6& seed, Vector6& q) const noexcept;
  //! The configuration of a joint vector: branch flags, and A4/A6 turn tokens where the turn is not 0.
  comau::Config config_of(const Vector6& q) const noexcept;

 private:
  // Raw angles in (-pi, pi] of the branches whose bit is set in `mask`;
  // valid[k] false where branch k has no geometric solution (q[k] untouched).
  void raw_branches(const Transform& T_world_tcp, unsigned mask, std::array<Vector6, 8>& q,
                    std::array<bool, 8>& valid, std::array<bool, 8>& singular) const noexcept;
  // Moves every joint by 2 pi k to lie within limits, nearest ref; false if none.
  bool fit_limits(Vector6& q, const Vector6& ref) const noexcept;

  RobotModel model_;
  OrthoParallelParams p_;
  Vector6 lower_, upper_;
  Matrix3 RB_, BO_T_;           // R_M^T B and (R_O^T B)^T
  std::complex<double> u_, w_;  // arm vectors as z + i x
  double uu_ = 0, ww_ = 0, rho_ = 0, alpha_ = 0;
  Transform T_base_world_, T_tcp_flange_;
};

//! Options of the numerical solver.
struct NumericIkOptions {
  double tol_position_m = 1e-7;      //!< position tolerance met by the returned solution [m]
  double tol_orientation_rad = 1e-7; //!< orientation tolerance (rotation angle) [rad]
  int max_iterations = 500;          //!< per start
  int restarts = 16;                 //!< random starts after the seed
  std::uint64_t random_seed = 1;     //!< for the restart draws
};

//! Result of the numerical solver.
struct NumericIkResult {
  VectorX q;                       //!< [rad or m]
  IkStatus status = IkStatus::NotConverged;
  double position_error_m = 0;     //!< verified by elmcal's own FK
  double orientation_error_rad = 0;
  int starts = 0;                  //!< starts used (1 = the seed)
};

//! KDL Levenberg-Marquardt IK (ChainIkSolverPos_LMA) for any chain, weighted so
//! the stated tolerances hold, with joint limits enforced, random restarts and
//! every result verified by FK.
class NumericIK {
 public:
  explicit NumericIK(const RobotModel& model, NumericIkOptions options = {});
  ~NumericIK();
  NumericIK(const NumericIK&) = delete;
  NumericIK& operator=(const NumericIK&) = delete;

  NumericIkResult solve(const Transform& T_world_tcp, const Eigen::Ref<const VectorX>& seed) const;
  const NumericIkOptions& options() const noexcept { return opt_; }

 private:
  struct Impl;
  RobotModel model_;
  NumericIkOptions opt_;
  Impl* impl_;
};

//! A reachability verdict with its reason.
struct Reachability {
  IkStatus status = IkStatus::OutOfReach;  //!< Ok, Singular, JointLimit or OutOfReach
  std::string reason;                      //!< human-readable, names the joint or distance
  Vector6 q = Vector6::Constant(std::numeric_limits<double>::quiet_NaN());  //!< the solution when reachable
};

//! Verdict for a target and a requested configuration (analytic solver).
Reachability check_reachability(const AnalyticIK& ik, const Transform& T_world_tcp,
                                const comau::Config& cfg);

}  // namespace elmcal
