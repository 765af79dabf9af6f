#pragma once
// Internal to the joint-error fit: the linear system it solves. Each pose's residual (3 rows) is
// modelled as the first stage's correction X_i c plus each modelled joint's Jacobian column times
// its series, plus each compliance column (a joint's Jacobian column times a gravity-torque feature);
// the design computes, per pose, what those columns need (Jacobians, bases, features) and the Gram
// matrices of any set of rows. Not installed.
#include <elmcal/calibration/joint_errors.hpp>

#include <vector>

namespace elmcal::detail {

//! One compliance column: the deflection of `joint` (0-based, or dof / dof + 1: the base tilt's
//! axes) from a point mass on `body` (at its origin), or, with `tool`, at the measured point.
struct ComplianceColumn {
  int joint = 0, body = 0;
  bool tool = false;
};

//! Columns, in this order: the first stage (p) | the harmonics, order-major (basis element a of
//! modelled joint jj at p + a m + jj; a = 0: 1, 2k - 1: sin kx, 2k: cos kx), so that the harmonics of
//! K are the leading p + m (1 + 2K) columns | the compliance (nc).
struct Design {
  int dof = 0, m = 0, Kmax = 0, nb = 1;
  std::vector<int> joints;                                     //!< modelled joints (series), 0-based
  std::vector<ComplianceColumn> ccols;                         //!< compliance columns
  std::vector<Eigen::Matrix<double, 3, Eigen::Dynamic>> Jt;    //!< per pose: 3 x (dof + 2), the tilt axes last
  //! per modelled joint: N x nb basis, row-major (a pose's basis is read as one contiguous row)
  std::vector<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> Phi;
  MatrixX Fc;                                                  //!< N x nc compliance features [m]
  const MatrixX* X = nullptr;                                  //!< 3N x p first-stage columns
  Eigen::Index p = 0;
  VectorX clever;     //!< per compliance column: the largest |feature| anywhere in the joint space (a bound) [m]
  VectorX jlever;     //!< per joint (and tilt axis): the largest distance from it to the measured point [m]
  Vector3 p_last = Vector3::Zero();  //!< the measured point in the last body's frame [m]

  Eigen::Index nh() const { return static_cast<Eigen::Index>(m) * nb; }
  Eigen::Index nc() const { return static_cast<Eigen::Index>(ccols.size()); }
  Eigen::Index cols() const { return p + nh() + nc(); }
  Eigen::Index hcol(int jj, int a) const { return p + static_cast<Eigen::Index>(a) * m + jj; }
  Eigen::Index ccol(Eigen::Index k) const { return p + nh() + k; }
  //! The free columns of a cell with K harmonics (-1: none): the first stage and those harmonics.
  Eigen::Index free_cols(int K) const { return p + (K < 0 ? 0 : static_cast<Eigen::Index>(m) * (1 + 2 * K)); }
};

//! Jacobians of every pose, the joints with a lever worth a series, the compliance columns (for each
//! joint and base axis whose gravity torque is large: a point mass on each body beyond it and one at
//! the measured point) and their features from `gravity_chain`, the lever bounds; basis up to Kmax.
void build_design(Design& d, const RobotModel& robot, const RobotModel& gravity_chain, const Eigen::Ref<const MatrixX>& Q,
                  const JointErrorOptions& o, bool compliance, int Kmax);

//! G = sum over `rows` of D_i^T D_i (cols x cols), exploiting that a series or compliance column
//! is a joint's Jacobian column times a scalar.
MatrixX gram(const Design& d, const std::vector<Eigen::Index>& rows);
//! b = sum over `rows` of D_i^T r_i.
VectorX rhs(const Design& d, const std::vector<Eigen::Index>& rows, const Eigen::Ref<const MatrixX>& R);

//! The gravity torque levers of the poses (N x joints with a lever): unit masses on every body
//! beyond each joint whose torque varies, through the nominal chain; for blocked folds by load.
PoseLoads gravity_loads(const RobotModel& gravity_chain, const Eigen::Ref<const MatrixX>& Q, const Vector3& gravity,
                        double min_lever_ratio);

}  // namespace elmcal::detail
