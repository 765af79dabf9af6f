// Bindings of calibration.hpp (the calibration model and its file) and calibrate.hpp; the others
// of the calibration are bind_identification.cpp, bind_joint_errors.cpp and bind_compensation.cpp.
#include "bind_common.hpp"

#include <elmcal/core/atomic_file.hpp>

#include <elmcal/calibration/calibrate.hpp>

#include <pybind11/functional.h>

namespace elmcal::py_bind {

namespace {

// The Calibration: its cell, how it is made and read.
py::class_<Calibration, CalPtr> bind_calibration_model(py::module_& m) {
  py::enum_<ResidualInputs>(m, "ResidualInputs")
      .value("joints", ResidualInputs::Joints).value("point", ResidualInputs::Point);
  py::class_<CalibrationCell>(m, "CalibrationCell")
      .def(py::init<>())
      .def_readwrite("targets_in_measurement_frame", &CalibrationCell::targets_in_measurement_frame)
      .def_property("T_base_uframe", [](const CalibrationCell& c) -> Eigen::Matrix4d { return c.T_base_uframe.matrix(); },
                    [](CalibrationCell& c, const Eigen::Matrix4d& T) { c.T_base_uframe = to_transform(T); })
      .def_readwrite("cnfg", &CalibrationCell::cnfg)
      .def_readwrite("orientation_zyz_deg", &CalibrationCell::orientation_zyz_deg);
  py::class_<Calibration, CalPtr> c(m, "Calibration");
  c      .def_static("load", [](const py::object& p) { return hold(Calibration::load(path_of(p))); }, py::arg("path"),
                  "Read a calibration file (elmcal-calibration v1 or v2) -> Calibration. Raises InputError naming the field.")
      .def_static("from_json", [](const std::string& t, const std::string& s) { return hold(Calibration::from_json(t, s)); },
                  py::arg("text"), py::arg("source") = "<string>")
      .def_static("from_model_file", [](const std::string& p, const RobotModel& r, const CalibrationCell& c,
                                        const Eigen::Matrix4d& T) { return hold(Calibration::from_model_file(p, r, c, to_transform(T))); },
                  py::arg("path"), py::arg("nominal"), py::arg("cell"), py::arg("T_flange_tcp") = Eigen::Matrix4d::Identity())
      .def_static("from_error_model", [](const Elm& elm, ResidualInputs in, const Domain& dom, const RobotModel& r,
                                         const CalibrationCell& c, const Eigen::Matrix4d& T) {
             return hold(Calibration::from_error_model(elm, in, dom, r, c, to_transform(T)));
           }, py::arg("elm"), py::arg("inputs"), py::arg("domain"), py::arg("nominal"), py::arg("cell"),
           py::arg("T_flange_tcp") = Eigen::Matrix4d::Identity())
      .def_static("robot_free_error_model", [](const Elm& elm, ResidualInputs in, const Domain& dom) {
             return hold(Calibration::robot_free_error_model(elm, in, dom));
           }, py::arg("elm"), py::arg("inputs"), py::arg("domain"),
           "An error model e(x) [mm] with no robot, relative to a file's nominal points (elmcal fit without --robot).")
      .def_property_readonly("robot_free", &Calibration::robot_free)
      .def("predict_error", [](const Calibration& c, const Eigen::Ref<const MatrixX>& X, DomainPolicy pol) {
             std::vector<bool> inside;
             RowMat E = c.predict_error(X, &inside, pol);
             return py::make_tuple(E, inside);
           }, py::arg("X"), py::arg_v("policy", DomainPolicy::Skip, "DomainPolicy.skip"),
           "A robot-free error model's (error (N, 3) [m], inside its domain per row) at inputs X in its units (mm or deg).")
      .def_property_readonly("residual_inputs", [](const Calibration& c) -> py::object {
             if (!c.residual()) return py::none();
             return py::cast(c.residual()->inputs);
           })
      .def("to_json", &Calibration::to_json)
      .def("save", [](const Calibration& c, const py::object& p) { c.save(path_of(p)); }, py::arg("path"))
      .def("reregistered", [](const Calibration& c, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P) {
             return hold(c.reregistered(Q, P));
           }, py::arg("Q"), py::arg("P"),
           "Registered anew on points P [m] (another set-up) at joints Q [rad]: the poses where the joint-error term "
           "applies register it, the others the calibration without it.")
      .def("with_registration", [](const Calibration& c, const Eigen::Matrix4d& T) { return hold(c.with_registration(to_transform(T))); },
           py::arg("T_meas_base"))
      .def("with_cell", [](const Calibration& c, const CalibrationCell& cell) { return hold(c.with_cell(cell)); }, py::arg("cell"));
  return c;
}

// ... and what it predicts and says.
void bind_calibration_queries(py::class_<Calibration, CalPtr>& c) {
  c .def("predict", [](const Calibration& c, const Array& Q, DomainPolicy pol) -> RowMat {
             return c.predict(joints_matrix(Q, c.dof(), "Q"), pol);
           }, py::arg("Q"), py::arg_v("policy", DomainPolicy::Skip, "DomainPolicy.skip"),
           "Predicted measured points (N, 3) [m] in the measurement frame for joints (N, dof) [rad].")
      .def("predict_base", [](const Calibration& c, const Array& Q, DomainPolicy pol) -> RowMat {
             return c.predict_base(joints_matrix(Q, c.dof(), "Q"), pol);
           }, py::arg("Q"), py::arg_v("policy", DomainPolicy::Skip, "DomainPolicy.skip"))
      .def("in_domain", [](const Calibration& c, const Array& Q) { return c.in_domain(joints_matrix(Q, c.dof(), "Q")); },
           py::arg("Q"))
      .def("joint_errors_at", [](const Calibration& c, const Array& Q, DomainPolicy pol) -> RowMat {
             const MatrixX M = joints_matrix(Q, c.dof(), "Q");
             c.nominal();  // named error for a robot-free error model
             RowMat D(M.rows(), M.cols());
             Eigen::VectorXd q(c.dof()), d(c.dof());
             for (Eigen::Index i = 0; i < M.rows(); ++i) {
               q = M.row(i).transpose();
               c.joint_errors_at(q.data(), d.data(), pol);
               D.row(i) = d.transpose();
             }
             return D;
           }, py::arg("Q"), py::arg_v("policy", DomainPolicy::Skip, "DomainPolicy.skip"),
           "The joint errors dq (N, dof) [rad] at joints Q (N, dof) [rad]: harmonic series where covered + gravity compliance.")
      .def("coverage", [](const Calibration& c, const Array& Q) {
             const MatrixX M = joints_matrix(Q, c.dof(), "Q");
             c.nominal();  // a robot-free error model has no joint coverage: named error
             py::array_t<bool> series(M.rows()), residual(M.rows());
             py::array_t<std::uint32_t> uncovered(M.rows());
             auto s = series.mutable_unchecked<1>();
             auto r = residual.mutable_unchecked<1>();
             auto u = uncovered.mutable_unchecked<1>();
             Eigen::VectorXd q(c.dof());
             for (Eigen::Index i = 0; i < M.rows(); ++i) {
               q = M.row(i).transpose();
               PredictionFlags f;
               c.predict_base(q.data(), DomainPolicy::Skip, &f);
               s(i) = f.joints_in_range;
               r(i) = f.residual_in_domain;
               u(i) = f.uncovered;
             }
             return py::make_tuple(series, uncovered, residual);
           }, py::arg("Q"),
           "Per pose (N, dof) [rad]: (every joint series covered, bit mask of the joints whose series is left out, "
           "learned residual inside its domain)")
      .def_property_readonly("kind", &Calibration::kind)
      .def_property_readonly("dof", &Calibration::dof)
      .def_property_readonly("nominal", &Calibration::nominal)
      .def_property_readonly("chain", &Calibration::chain)
      .def_property_readonly("nominal_urdf_digest", &Calibration::nominal_urdf_digest)
      .def_property_readonly("parameters", &Calibration::parameters)
      .def_property_readonly("T_meas_base", [](const Calibration& c) -> Eigen::Matrix4d { return c.T_meas_base().matrix(); })
      .def_property_readonly("T_tip_tool", [](const Calibration& c) -> Eigen::Matrix4d { return c.T_tip_tool().matrix(); })
      .def_property_readonly("other_points", [](const Calibration& c) { return c.other_points(); },
                             "The rigid body's other measured points on the tip link [m] (points 2..K; empty for one)")
      .def_property_readonly("T_base_targets", [](const Calibration& c) -> Eigen::Matrix4d { return c.T_base_targets().matrix(); })
      .def_property_readonly("joint_errors", &Calibration::joint_errors)
      .def_property_readonly("has_residual", [](const Calibration& c) { return c.residual().has_value(); })
      .def_property_readonly("cell", &Calibration::cell)
      .def_property_readonly("report_json", &Calibration::report_json)
      .def_property_readonly("reference_joints", [](const Calibration& c) -> RowMat { return c.reference_joints(); },
                             "The measured configurations (M, dof) [rad] a compensator without a seed starts from")
      .def("__repr__", [](const Calibration& c) {
        return "<Calibration '" + c.kind() + "' of " + (c.robot_free() ? std::string("no robot") : c.nominal().name()) + ">";
      });

}

// calibrate(): its options and report.
void bind_calibrate_types(py::module_& m) {
  py::class_<CalibrateOptions>(m, "CalibrateOptions")
      .def(py::init<>())
      .def_readwrite("candidates", &CalibrateOptions::candidates)
      .def_readwrite("folds", &CalibrateOptions::folds)
      .def_readwrite("blocked_cv", &CalibrateOptions::blocked_cv)
      .def_readwrite("blocked_min_range_deg", &CalibrateOptions::blocked_min_range_deg)
      .def_readwrite("workspace_clusters", &CalibrateOptions::workspace_clusters)
      .def_readwrite("max_blocked_rows", &CalibrateOptions::max_blocked_rows)
      .def_readwrite("max_blocked_identification_poses", &CalibrateOptions::max_blocked_identification_poses)
      .def_readwrite("holdout_every", &CalibrateOptions::holdout_every)
      .def_readwrite("data_name", &CalibrateOptions::data_name)
      .def_readwrite("measurements_note", &CalibrateOptions::measurements_note)
      .def_readwrite("max_identification_poses", &CalibrateOptions::max_identification_poses)
      .def_readwrite("max_residual_poses", &CalibrateOptions::max_residual_poses)
      .def_readwrite("huber_m", &CalibrateOptions::huber_m)
      .def_readwrite("seed", &CalibrateOptions::seed)
      .def_readwrite("tool_start_m", &CalibrateOptions::tool_start_m)
      .def_readwrite("pose_std_m", &CalibrateOptions::pose_std_m)
      .def_readwrite("joint_errors", &CalibrateOptions::joint_errors)
      .def_readwrite("identification", &CalibrateOptions::identification)
      .def_readwrite("hidden_grid", &CalibrateOptions::hidden_grid)
      .def_readwrite("alpha_grid", &CalibrateOptions::alpha_grid)
      .def_readwrite("domain_margin", &CalibrateOptions::domain_margin)
      .def_readwrite("domain_distance_factor", &CalibrateOptions::domain_distance_factor)
      .def_readwrite("residual_max_extrapolation", &CalibrateOptions::residual_max_extrapolation)
      .def_readwrite("progress", &CalibrateOptions::progress);
  py::class_<CandidateScore>(m, "CandidateScore")
      .def_readonly("kind", &CandidateScore::kind)
      .def_readonly("mean_m", &CandidateScore::mean_m)
      .def_readonly("rms_m", &CandidateScore::rms_m)
      .def_readonly("p95_m", &CandidateScore::p95_m)
      .def_readonly("max_m", &CandidateScore::max_m)
      .def_readonly("blocked_mean_m", &CandidateScore::blocked_mean_m)
      .def_readonly("fold_mean_m", &CandidateScore::fold_mean_m)
      .def_readonly("base", &CandidateScore::base)
      .def_readonly("eligible", &CandidateScore::eligible)
      .def_readonly("note", &CandidateScore::note)
      .def_readonly("time_s", &CandidateScore::time_s)
      .def_readonly("residual_peak_m", &CandidateScore::residual_peak_m)
      .def_readonly("residual_fitted_m", &CandidateScore::residual_fitted_m);
  py::class_<CalibrateReport>(m, "CalibrateReport")
      .def_readonly("cv", &CalibrateReport::cv)
      .def_readonly("chosen", &CalibrateReport::chosen)
      .def_readonly("reason", &CalibrateReport::reason)
      .def_readonly("n", &CalibrateReport::n)
      .def_readonly("folds", &CalibrateReport::folds)
      .def_readonly("fold_names", &CalibrateReport::fold_names)
      .def_readonly("fold_blocked", &CalibrateReport::fold_blocked)
      .def_readonly("joint_error_fits", &CalibrateReport::joint_error_fits)
      .def_readonly("n_holdout", &CalibrateReport::n_holdout)
      .def("to_json", &CalibrateReport::to_json, "The report as the calibration file stores it (JSON, mm, units in the keys)")
      .def_readonly("registration_rms_m", &CalibrateReport::registration_rms_m)
      .def_readonly("identification", &CalibrateReport::identification)
      .def_readonly("joint_errors", &CalibrateReport::joint_errors)
      .def_readonly("time_s", &CalibrateReport::time_s);
  py::class_<CalibrateResult>(m, "CalibrateResult")
      .def_property_readonly("calibration", [](const CalibrateResult& r) { return hold(r.calibration); })
      .def_property_readonly("kinematic", [](const CalibrateResult& r) -> py::object {
        return r.kinematic ? py::cast(hold(r.kinematic)) : py::none();
      }, "The kinematic candidate identified alone on the same poses (None without it among the candidates)")
      .def_readonly("report", &CalibrateResult::report);
}

// calibrate(), fit_candidate(), the registration and the file helpers.
void bind_calibrate(py::module_& m) {
  m.def("calibration_candidates", &calibration_candidates);
  m.def("calibrated_urdf", &calibrated_urdf, py::arg("calibration"), py::arg("note") = "",
        "The nominal URDF with the calibration's identified joint origins and zero offsets, as text; `note` as a comment");
  m.def("write_file_atomic", [](const py::object& path, const py::bytes& data, const std::string& what) {
          const std::string bytes = data;
          const std::string p = path_of(path);
          py::gil_scoped_release rel;
          write_file_atomic(p, bytes, what);
        }, py::arg("path"), py::arg("data"), py::arg("what") = "file",
        "The core's one file writer (elmcal::AtomicFile): a regular file through a temporary one and a rename, a "
        "symlink's target likewise, a device or FIFO written through; errors named (ENOSPC, EFBIG, ...).");
  m.def("detect_format", [](const py::bytes& b) { return detect_format(std::string(b)); }, py::arg("text"),
        "'elmcal-calibration', 'elmcal-model' or '' for a file's bytes");
  m.def("calibrate", [](const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P,
                        const CalibrateOptions& o) {
          CalibrateOptions oo = o;
          if (oo.progress) {  // the callback is Python: take the GIL for it only
            auto cb = o.progress;
            oo.progress = [cb](const std::string& s, double f) {
              py::gil_scoped_acquire g;
              cb(s, f);
            };
          }
          py::gil_scoped_release rel;
          return calibrate(nominal, Q, P, oo);
        }, py::arg("nominal"), py::arg("Q"), py::arg("P"), py::arg_v("options", CalibrateOptions(), "CalibrateOptions()"));
  m.def("fit_candidate", [](const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P,
                            const std::string& kind, const CalibrateOptions& o) {
          CalibrateOptions oo = o;
          oo.progress = nullptr;
          py::gil_scoped_release rel;
          return hold(fit_candidate(nominal, Q, P, kind, oo));
        }, py::arg("nominal"), py::arg("Q"), py::arg("P"), py::arg("kind"),
        py::arg_v("options", CalibrateOptions(), "CalibrateOptions()"));
  m.def("kabsch", [](const Eigen::Ref<const MatrixX>& A, const Eigen::Ref<const MatrixX>& B) -> Eigen::Matrix4d {
          return kabsch(A, B).matrix();
        }, py::arg("A"), py::arg("B"));
  m.def("register_frame", [](const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P,
                             const Vector3& tool_start_m, double huber_m, const VectorX& pose_std_m) {
          py::gil_scoped_release rel;
          return register_frame(nominal, Q, P, tool_start_m, huber_m, pose_std_m);
        }, py::arg("nominal"), py::arg("Q"), py::arg("P"), py::arg("tool_start_m") = Vector3::Zero(), py::arg("huber_m") = 0.0,
        py::arg("pose_std_m") = VectorX());

  // --- compensation ---------------------------------------------------------------------
}

}  // namespace

void bind_calibration(py::module_& m) {
  bind_identification(m);
  bind_planning(m);
  bind_joint_error_model(m);
  bind_joint_error_fit(m);
  auto c = bind_calibration_model(m);
  bind_calibration_queries(c);
  bind_calibrate_types(m);
  bind_calibrate(m);
  bind_compensator_types(m);
  bind_compensator(m);
}

}  // namespace elmcal::py_bind
