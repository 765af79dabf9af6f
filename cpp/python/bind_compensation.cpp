// Bindings of compensator.hpp: the compensation engine.
#include "bind_common.hpp"

#include <elmcal/compensation/compensator.hpp>

namespace elmcal::py_bind {

// Its status, options and output.
void bind_compensator_types(py::module_& m) {
  py::enum_<CompStatus>(m, "CompStatus")
      .value("ok", CompStatus::Ok).value("clamped", CompStatus::Clamped)
      .value("outside_domain", CompStatus::OutsideDomain).value("not_converged", CompStatus::NotConverged)
      .value("unreachable", CompStatus::Unreachable).value("invalid_input", CompStatus::InvalidInput);
  const CompensatorOptions dflt;
  py::class_<CompensatorOptions>(m, "CompensatorOptions")
      .def(py::init([](double tol, int iters, double maxc, DomainPolicy pol) {
             CompensatorOptions o;
             o.tolerance_m = tol;
             o.max_iterations = iters;
             o.max_correction_m = maxc;
             o.policy = pol;
             return o;
           }),
           py::arg("tolerance_m") = dflt.tolerance_m, py::arg("max_iterations") = dflt.max_iterations,
           py::arg("max_correction_m") = dflt.max_correction_m, py::arg_v("policy", dflt.policy, "DomainPolicy.skip"))
      .def_readwrite("tolerance_m", &CompensatorOptions::tolerance_m)
      .def_readwrite("max_iterations", &CompensatorOptions::max_iterations)
      .def_readwrite("max_correction_m", &CompensatorOptions::max_correction_m)
      .def_readwrite("policy", &CompensatorOptions::policy)
      .def_readwrite("max_ik_iterations", &CompensatorOptions::max_ik_iterations)
      .def_readwrite("orientation_tolerance_rad", &CompensatorOptions::orientation_tolerance_rad);
  py::class_<CompensatorOutput>(m, "CompensatorOutput")
      .def_property_readonly("T_frame_command", [](const CompensatorOutput& o) -> Eigen::Matrix4d { return o.T_frame_command.matrix(); })
      .def_property_readonly("q_command", [](const CompensatorOutput& o) -> Eigen::VectorXd { return o.q_command; })
      .def_readonly("predicted_error_m", &CompensatorOutput::predicted_error_m)
      .def_readonly("iterations", &CompensatorOutput::iterations)
      .def_property_readonly("in_domain", &CompensatorOutput::in_domain)
      .def_property_readonly("outside_parts", [](const CompensatorOutput& o) { return outside_parts(o.domain); },
                             "the calibration's parts that did not apply at the command ('' when all did; see outside_parts)")
      .def_readonly("calculation_duration_us", &CompensatorOutput::calculation_duration_us);
}

// The Compensator.
void bind_compensator(py::module_& m) {
  py::class_<Compensator>(m, "Compensator")
      .def(py::init([](CalPtr cal, const CompensatorOptions& o) { return std::make_unique<Compensator>(std::move(cal), o); }),
           py::arg("calibration"), py::arg_v("options", CompensatorOptions(), "CompensatorOptions()"))
      .def_static("from_model_file", [](const std::string& path, const CompensatorOptions& o, std::optional<RobotModel> robot,
                                        const Eigen::Matrix4d& Twf, const std::string& cnfg) {
             auto r = robot ? std::make_shared<const RobotModel>(*robot) : nullptr;
             return Compensator::from_model_file(path, o, r, to_transform(Twf), cnfg);
           },
           py::arg("path"), py::arg_v("options", CompensatorOptions(), "CompensatorOptions()"), py::arg("robot") = py::none(),
           py::arg("T_world_uframe") = Eigen::Matrix4d::Identity(), py::arg("cnfg") = "")
      .def_property_readonly("calibration", [](const Compensator& c) { return hold(c.calibration_ptr()); })
      .def_property_readonly("analytic_ik", &Compensator::analytic_ik)
      .def_property_readonly("options", &Compensator::options)
      .def_property_readonly("dof", &Compensator::dof)
      .def_property_readonly("robot", &Compensator::robot)
      .def_property_readonly("reach_m", &Compensator::reach_m)
      .def_property_readonly("T_base_targets", [](const Compensator& c) -> Eigen::Matrix4d { return c.T_base_targets().matrix(); })
      .def("update", [](const Compensator& c, const Eigen::Matrix4d& T, std::optional<Eigen::VectorXd> seed) {
             CompensatorInput in;
             in.T_frame_target = to_transform(T);
             if (seed) {
               if (seed->size() != c.dof()) throw InputError("q_seed: expected " + std::to_string(c.dof()) + " joints, got " + std::to_string(seed->size()));
               in.q_seed = *seed;
             }
             CompensatorOutput out;
             const CompStatus s = c.update(in, out);
             return py::make_tuple(s, out);
           }, py::arg("T_frame_target"), py::arg("q_seed") = py::none(),
           "(status, CompensatorOutput); without a seed the calibration's nearest measured configuration")
      .def("compensate", [](const Compensator& c, const Array& T, const py::object& has_orientation, const py::object& seeds) {
             const py::ssize_t N = check_transform_array(T, "T_frame_target");
             if (N == 0) throw InputError("compensate: expected (N, 4, 4) targets");
             const int n = c.dof();
             std::vector<bool> ori(static_cast<std::size_t>(N), true);
             if (!has_orientation.is_none()) {
               const auto v = has_orientation.cast<std::vector<bool>>();
               if (static_cast<py::ssize_t>(v.size()) != N) throw InputError("compensate: has_orientation needs one flag per target");
               ori = v;
             }
             MatrixX S;
             if (!seeds.is_none()) {
               S = seeds.cast<MatrixX>();
               if (S.rows() != N || S.cols() != n)
                 throw InputError("compensate: seeds must be (N, " + std::to_string(n) + ") with N = " + std::to_string(N) + " (NaN rows: none)");
             }
             Array cmd({N, py::ssize_t(4), py::ssize_t(4)}), Q({N, py::ssize_t(n)}), E({N, py::ssize_t(3)});
             py::array_t<int> st(N), it(N);
             std::vector<std::string> outside(static_cast<std::size_t>(N));
             {
               py::gil_scoped_release rel;
               CompensationStream stream(c);
               for (py::ssize_t i = 0; i < N; ++i) {
                 StreamTarget t;
                 t.T_frame_target = transform_at(T, i);
                 t.has_orientation = ori[static_cast<std::size_t>(i)];
                 if (S.size() && S.row(i).allFinite()) t.q_seed = S.row(i).transpose();
                 CompensatorOutput out;
                 const CompStatus s = stream.next(t, out);
                 st.mutable_data()[i] = static_cast<int>(s);
                 it.mutable_data()[i] = out.iterations;
                 Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(cmd.mutable_data() + 16 * i) = out.T_frame_command.matrix();
                 for (int j = 0; j < n; ++j)
                   Q.mutable_data()[i * n + j] = executable(s) ? out.q_command[j] : std::numeric_limits<double>::quiet_NaN();
                 Eigen::Map<Vector3>(E.mutable_data() + 3 * i) = out.predicted_error_m;
                 if (executable(s)) outside[static_cast<std::size_t>(i)] = outside_parts(out.domain);
               }
             }
             return py::make_tuple(cmd, Q, st, it, E, outside);
           }, py::arg("T_frame_target"), py::arg("has_orientation") = py::none(), py::arg("seeds") = py::none(),
           "Compensate N targets in order as a controller does (elmcal::CompensationStream: the orientation rule, the "
           "first-seed rule, the seed carry): (commands (N,4,4), joints (N,dof) [rad] -- NaN rows where the status is not "
           "executable, status codes (N,), iterations (N,), predicted errors [m] (N,3), the parts outside their domain per "
           "target (list of N strings, see outside_parts; '' where all applied or no joints)). Seeds: (N,dof) [rad], NaN rows: none.");
  m.def("comp_status_name", [](CompStatus s) { return std::string(to_string(s)); });
  m.def("executable", &executable, py::arg("status"), "Does a compensation with this status carry joints to execute?");
}

}  // namespace elmcal::py_bind
