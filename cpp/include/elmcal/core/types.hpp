#pragma once
//! \file types.hpp
//! Fixed-size Eigen types used across elmcal. All quantities are SI (m, rad).

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace elmcal {

using Vector3 = Eigen::Vector3d;
using Vector6 = Eigen::Matrix<double, 6, 1>;
using VectorX = Eigen::VectorXd;
using MatrixX = Eigen::MatrixXd;  //!< data matrices: one sample per row
using Matrix3 = Eigen::Matrix3d;
using Matrix6X = Eigen::Matrix<double, 6, Eigen::Dynamic>;
using Transform = Eigen::Isometry3d;  //!< rigid transform, translation [m]

//! The largest number of joints elmcal handles allocation-free (predictions, compensation).
constexpr int kMaxJoints = 16;
//! A joint vector of up to kMaxJoints entries: dynamic size, fixed capacity (no heap).
using JointVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxJoints, 1>;

}  // namespace elmcal
