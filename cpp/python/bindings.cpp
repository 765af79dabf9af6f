// Python bindings of the elmcal C++ core (module elmcal._core).
// Names mirror the C++ API one-to-one; arrays are NumPy float64.
#include "bind_common.hpp"

#include <elmcal/core/error.hpp>
#include <elmcal/core/version.hpp>

#include <cstring>

using namespace elmcal;
using namespace elmcal::py_bind;

PYBIND11_MODULE(_core, m) {
  m.attr("__version__") = elmcal::version();
  m.doc() = "elmcal C++ core: robot model (URDF/KDL), Comau conventions, IK, ELM, calibration, compensation";

  // Base registered first: pybind11 tries translators newest first, so the
  // derived types below win for their own exceptions.
  static py::exception<Error> error(m, "Error", PyExc_RuntimeError);
  static py::exception<UrdfError> urdf_error(m, "UrdfError", error.ptr());
  static py::exception<InputError> input_error(m, "InputError", error.ptr());
  static py::exception<KinematicsError> kinematics_error(m, "KinematicsError", error.ptr());
  // Messages may quote bytes of a user's file that are not UTF-8: decode them with backslash
  // escapes instead of failing in the conversion (which would surface as a UnicodeDecodeError).
  py::register_exception_translator([](std::exception_ptr p) {
    auto set = [](PyObject* type, const char* what) {
      PyObject* msg = PyUnicode_DecodeUTF8(what, static_cast<Py_ssize_t>(std::strlen(what)), "backslashreplace");
      PyErr_SetObject(type, msg);
      Py_XDECREF(msg);
    };
    try {
      if (p) std::rethrow_exception(p);
    } catch (const UrdfError& e) {
      set(urdf_error.ptr(), e.what());
    } catch (const InputError& e) {
      set(input_error.ptr(), e.what());
    } catch (const KinematicsError& e) {
      set(kinematics_error.ptr(), e.what());
    } catch (const Error& e) {
      set(error.ptr(), e.what());
    }
  });

  bind_kinematics(m);   // bind_kinematics.cpp: robot model, Comau conventions, IK
  bind_elm(m);          // bind_elm.cpp: the ELM and its model file
  bind_calibration(m);  // bind_calibration.cpp: identification, joint errors, calibration, compensation
}
