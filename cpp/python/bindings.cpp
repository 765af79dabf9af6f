// Python bindings of the elmcal C++ core (module elmcal._core).
// Names mirror the C++ API one-to-one; arrays are NumPy float64.
#include "bind_common.hpp"

#include <elmcal/error.hpp>
#include <elmcal/version.hpp>

using namespace elmcal;
using namespace elmcal::py_bind;

PYBIND11_MODULE(_core, m) {
  m.attr("__version__") = elmcal::version();
  m.doc() = "elmcal C++ core: robot model (URDF/KDL), Comau conventions, IK, ELM, calibration, compensation";

  // Base registered first: pybind11 tries translators newest first, so the
  // derived types below win for their own exceptions.
  const auto& error = py::register_exception<Error>(m, "Error", PyExc_RuntimeError);
  py::register_exception<UrdfError>(m, "UrdfError", error.ptr());
  py::register_exception<InputError>(m, "InputError", error.ptr());
  py::register_exception<KinematicsError>(m, "KinematicsError", error.ptr());

  bind_kinematics(m);   // bind_kinematics.cpp: robot model, Comau conventions, IK
  bind_elm(m);          // bind_elm.cpp: the ELM and its model file
  bind_calibration(m);  // bind_calibration.cpp: identification, joint errors, calibration, compensation
}
