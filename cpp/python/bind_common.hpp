#pragma once
// Helpers shared by the binding files: array checks and conversions (inline).
#include <elmcal/kinematics/comau.hpp>
#include <elmcal/core/error.hpp>
#include <elmcal/core/types.hpp>
#include <elmcal/calibration/calibration.hpp>

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <sstream>
#include <string>

namespace elmcal::py_bind {

namespace py = pybind11;

using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

inline Transform to_transform(const Eigen::Matrix4d& M) {
  if (!M.allFinite()) throw InputError("transform has non-finite values");
  if ((M.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).norm() > 1e-9)
    throw InputError("transform: last row must be [0, 0, 0, 1]");
  const Matrix3 R = M.topLeftCorner<3, 3>();
  if ((R.transpose() * R - Matrix3::Identity()).norm() > 1e-6 || R.determinant() < 0)
    throw InputError("transform: the 3x3 block is not a rotation matrix");
  Transform T = Transform::Identity();
  T.matrix() = M;
  return T;
}

inline std::string shape_of(const py::array& a) {
  std::ostringstream os;
  os << "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) os << (i ? ", " : "") << a.shape(i);
  os << (a.ndim() == 1 ? ",)" : ")");
  return os.str();
}

// Validates an (n,) or (N, n) joint array; returns N (0 for a single vector).
inline py::ssize_t check_joint_array(const Array& q, int n, const char* what) {
  if (!(q.ndim() == 1 && q.shape(0) == n) && !(q.ndim() == 2 && q.shape(1) == n))
    throw InputError(std::string(what) + ": expected shape (" + std::to_string(n) + ",) or (N, " +
                     std::to_string(n) + "), got " + shape_of(q));
  const double* d = q.data();
  for (py::ssize_t i = 0; i < q.size(); ++i)
    if (!std::isfinite(d[i])) {
      std::ostringstream os;
      os << what << ": non-finite value " << d[i];
      if (q.ndim() == 2) os << " at row " << i / n << ", column " << i % n;
      else os << " at index " << i;
      throw InputError(os.str());
    }
  return q.ndim() == 2 ? q.shape(0) : 0;
}

// Validates a (4, 4) or (N, 4, 4) array of transforms; returns N (0 for one).
inline py::ssize_t check_transform_array(const Array& T, const char* what) {
  if (!(T.ndim() == 2 && T.shape(0) == 4 && T.shape(1) == 4) &&
      !(T.ndim() == 3 && T.shape(1) == 4 && T.shape(2) == 4))
    throw InputError(std::string(what) + ": expected shape (4, 4) or (N, 4, 4), got " + shape_of(T));
  return T.ndim() == 3 ? T.shape(0) : 0;
}

inline Transform transform_at(const Array& T, py::ssize_t i) {
  Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> M(T.data() + 16 * i);
  return to_transform(M);
}

inline py::array make_transforms(py::ssize_t N) {
  if (N == 0) return Array({4, 4});
  return Array({N, py::ssize_t(4), py::ssize_t(4)});
}

inline void put_transform(py::array& out, py::ssize_t i, const Transform& T) {
  auto* d = static_cast<double*>(out.mutable_data()) + 16 * i;
  Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> M(d);
  M = T.matrix();
}

inline comau::Config to_config(const py::object& c) {
  if (py::isinstance<py::str>(c)) return comau::parse_cnfg(c.cast<std::string>());
  return c.cast<comau::Config>();
}

inline Vector6 vec6(const Array& q, const char* what) {
  check_joint_array(q, 6, what);
  if (q.ndim() != 1) throw InputError(std::string(what) + ": expected shape (6,), got " + shape_of(q));
  return Eigen::Map<const Vector6>(q.data());
}


using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

//! pybind11 holders cannot be shared_ptr<const T>: Python holds shared_ptr<Calibration> to the
//! same immutable object (no method of it mutates; the const is cast away only for the holder).
using CalPtr = std::shared_ptr<Calibration>;
inline CalPtr hold(std::shared_ptr<const Calibration> c) { return std::const_pointer_cast<Calibration>(std::move(c)); }

inline MatrixX joints_matrix(const Array& Q, int dof, const char* what) {
  const py::ssize_t N = check_joint_array(Q, dof, what);
  const py::ssize_t rows = N == 0 ? 1 : N;
  return Eigen::Map<const RowMat>(Q.data(), rows, dof);
}

//! str or os.PathLike -> path text
inline std::string path_of(const py::object& p) { return py::module_::import("os").attr("fspath")(p).cast<std::string>(); }

void bind_kinematics(py::module_& m);
void bind_elm(py::module_& m);
void bind_calibration(py::module_& m);  // bind_calibration.cpp: registers the four below, then its own
void bind_identification(py::module_& m);  // bind_identification.cpp
void bind_planning(py::module_& m);
void bind_joint_error_model(py::module_& m);  // bind_joint_errors.cpp
void bind_joint_error_fit(py::module_& m);
void bind_compensator_types(py::module_& m);  // bind_compensation.cpp
void bind_compensator(py::module_& m);

}  // namespace elmcal::py_bind
