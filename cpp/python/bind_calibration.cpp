// Bindings of calibration.hpp, calibrate.hpp, joint_errors.hpp, domain.hpp, compensator.hpp.
#include "bind_common.hpp"

#include <elmcal/core/atomic_file.hpp>

#include <elmcal/calibration/calibrate.hpp>
#include <elmcal/calibration/identification.hpp>
#include <elmcal/calibration/planning.hpp>
#include <elmcal/compensation/compensator.hpp>

#include <pybind11/functional.h>

namespace elmcal::py_bind {

namespace {

// pybind11 holders cannot be shared_ptr<const T>: Python holds shared_ptr<Calibration> to the
// same immutable object (no method of it mutates; the const is cast away only for the holder).
using CalPtr = std::shared_ptr<Calibration>;
CalPtr hold(std::shared_ptr<const Calibration> c) { return std::const_pointer_cast<Calibration>(std::move(c)); }

MatrixX joints_matrix(const Array& Q, int dof, const char* what) {
  const py::ssize_t N = check_joint_array(Q, dof, what);
  const py::ssize_t rows = N == 0 ? 1 : N;
  return Eigen::Map<const RowMat>(Q.data(), rows, dof);
}

// str or os.PathLike -> path text
std::string path_of(const py::object& p) { return py::module_::import("os").attr("fspath")(p).cast<std::string>(); }

}  // namespace

namespace {

// identify(): the kinematic parameters and their standard errors
void bind_identification(py::module_& m) {
  py::class_<ParamEstimate>(m, "ParamEstimate")
      .def_readonly("name", &ParamEstimate::name)
      .def_readonly("unit", &ParamEstimate::unit)
      .def_readonly("value", &ParamEstimate::value)
      .def_readonly("std", &ParamEstimate::std)
      .def_readonly("identified", &ParamEstimate::identified)
      .def_readonly("reason", &ParamEstimate::reason)
      .def("__repr__", [](const ParamEstimate& p) { return "<ParamEstimate " + p.name + (p.identified ? "" : " (not identified)") + ">"; });
  // --- Kinematic identification ---------------------------------------------------
  py::class_<IdentificationOptions>(m, "IdentificationOptions")
      .def(py::init([](bool jo, bool zo, bool base, bool tool, double rank_tol, int iters, double huber_m, double outl) {
             IdentificationOptions o;
             o.joint_origins = jo;
             o.zero_offsets = zo;
             o.base = base;
             o.tool_point = tool;
             o.rank_tol = rank_tol;
             o.max_iterations = iters;
             o.huber_m = huber_m;
             o.outlier_sigmas = outl;
             return o;
           }),
           // the defaults are the struct's own (one set of defaults, in C++)
           py::arg("joint_origins") = IdentificationOptions{}.joint_origins,
           py::arg("zero_offsets") = IdentificationOptions{}.zero_offsets, py::arg("base") = IdentificationOptions{}.base,
           py::arg("tool_point") = IdentificationOptions{}.tool_point, py::arg("rank_tol") = IdentificationOptions{}.rank_tol,
           py::arg("max_iterations") = IdentificationOptions{}.max_iterations,
           py::arg("huber_m") = IdentificationOptions{}.huber_m,
           py::arg("outlier_sigmas") = IdentificationOptions{}.outlier_sigmas)
      .def_readwrite("joint_origins", &IdentificationOptions::joint_origins)
      .def_readwrite("zero_offsets", &IdentificationOptions::zero_offsets)
      .def_readwrite("base", &IdentificationOptions::base)
      .def_readwrite("tool_point", &IdentificationOptions::tool_point)
      .def_readwrite("rank_tol", &IdentificationOptions::rank_tol)
      .def_readwrite("max_iterations", &IdentificationOptions::max_iterations)
      .def_readwrite("huber_m", &IdentificationOptions::huber_m)
      .def_readwrite("outlier_sigmas", &IdentificationOptions::outlier_sigmas)
      .def_readwrite("max_abs_correlation", &IdentificationOptions::max_abs_correlation)
      .def_readwrite("min_t_ratio", &IdentificationOptions::min_t_ratio)
      .def_readwrite("ridge", &IdentificationOptions::ridge)
      .def_readwrite("max_std_m", &IdentificationOptions::max_std_m)
      .def_readwrite("max_std_rad", &IdentificationOptions::max_std_rad)
      .def_readwrite("max_abs_length_m", &IdentificationOptions::max_abs_length_m)
      .def_readwrite("max_abs_angle_rad", &IdentificationOptions::max_abs_angle_rad)
      .def_readwrite("prior_length_m", &IdentificationOptions::prior_length_m)
      .def_readwrite("prior_angle_rad", &IdentificationOptions::prior_angle_rad);
  py::class_<IdentificationResult>(m, "IdentificationResult")
      .def_readonly("calibrated", &IdentificationResult::calibrated)
      .def_property_readonly("T_meas_base", [](const IdentificationResult& r) -> Eigen::Matrix4d { return r.T_meas_base.matrix(); })
      .def_readonly("p_tip", &IdentificationResult::p_tip)
      .def_readonly("params", &IdentificationResult::params)
      .def_readonly("identified", &IdentificationResult::identified)
      .def_readonly("correlation", &IdentificationResult::correlation)
      .def_readonly("rank", &IdentificationResult::rank)
      .def_readonly("observability_index", &IdentificationResult::observability_index)
      .def_readonly("condition_number", &IdentificationResult::condition_number)
      .def_readonly("rms_start_m", &IdentificationResult::rms_start_m)
      .def_readonly("rms_final_m", &IdentificationResult::rms_final_m)
      .def_readonly("iterations", &IdentificationResult::iterations)
      .def_readonly("ridge", &IdentificationResult::ridge)
      .def_readonly("outliers", &IdentificationResult::outliers)
      .def_readonly("time_s", &IdentificationResult::time_s)
      .def("predict", [](const IdentificationResult& r, const Eigen::Ref<const MatrixX>& Q) -> RowMat { return r.predict(Q); }, py::arg("Q"));
  m.def("identify", [](const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P,
                       const Eigen::Matrix4d& T0, const Vector3& p0, const IdentificationOptions& o) {
          py::gil_scoped_release r;
          return identify(nominal, Q, P, to_transform(T0), p0, o);
        }, py::arg("nominal"), py::arg("Q"), py::arg("P"), py::arg("T_meas_base0"), py::arg("p_tip0"),
        py::arg_v("options", IdentificationOptions(), "IdentificationOptions()"));

  // --- measurement planning ---------------------------------------------------------------
  py::enum_<PlanCriterion>(m, "PlanCriterion")
      .value("i_optimal", PlanCriterion::IOptimal)
      .value("d_optimal", PlanCriterion::DOptimal);
  py::class_<PlanOptions>(m, "PlanOptions")
      .def(py::init([](int poses, double target_m, int max_poses, double noise_m, int harmonics, double coverage_share,
                       int exchange_passes, PlanCriterion criterion, const IdentificationOptions& identification) {
             PlanOptions o;
             o.poses = poses;
             o.target_m = target_m;
             o.max_poses = max_poses;
             o.noise_m = noise_m;
             o.harmonics = harmonics;
             o.coverage_share = coverage_share;
             o.exchange_passes = exchange_passes;
             o.criterion = criterion;
             o.identification = identification;
             return o;
           }),
           py::arg("poses") = PlanOptions{}.poses, py::arg("target_m") = PlanOptions{}.target_m,
           py::arg("max_poses") = PlanOptions{}.max_poses, py::arg("noise_m") = PlanOptions{}.noise_m,
           py::arg("harmonics") = PlanOptions{}.harmonics, py::arg("coverage_share") = PlanOptions{}.coverage_share,
           py::arg("exchange_passes") = PlanOptions{}.exchange_passes,
           py::arg("criterion") = PlanOptions{}.criterion,
           py::arg_v("identification", IdentificationOptions(), "IdentificationOptions()"))
      .def_readwrite("poses", &PlanOptions::poses)
      .def_readwrite("target_m", &PlanOptions::target_m)
      .def_readwrite("max_poses", &PlanOptions::max_poses)
      .def_readwrite("noise_m", &PlanOptions::noise_m)
      .def_readwrite("harmonics", &PlanOptions::harmonics)
      .def_readwrite("coverage_share", &PlanOptions::coverage_share)
      .def_readwrite("exchange_passes", &PlanOptions::exchange_passes)
      .def_readwrite("criterion", &PlanOptions::criterion)
      .def_readwrite("identification", &PlanOptions::identification);
  py::class_<PlanCoverage>(m, "PlanCoverage")
      .def_readonly("joint", &PlanCoverage::joint)
      .def_readonly("cells", &PlanCoverage::cells)
      .def_readonly("covered", &PlanCoverage::covered)
      .def_readonly("max_gap_rad", &PlanCoverage::max_gap_rad);
  py::class_<PlanResult>(m, "PlanResult")
      .def_property_readonly("selected", [](const PlanResult& r) {
        return std::vector<long long>(r.selected.begin(), r.selected.end());
      })
      .def_readonly("params", &PlanResult::params)
      .def_readonly("rank", &PlanResult::rank)
      .def_readonly("observability_index", &PlanResult::observability_index)
      .def_readonly("condition_number", &PlanResult::condition_number)
      .def_readonly("predicted_rms_m", &PlanResult::predicted_rms_m)
      .def_readonly("predicted_measured_rms_m", &PlanResult::predicted_measured_rms_m)
      .def_readonly("predicted_rms_by_n_m", &PlanResult::predicted_rms_by_n_m)
      .def_readonly("coverage", &PlanResult::coverage)
      .def_readonly("travel_rad", &PlanResult::travel_rad)
      .def_readonly("time_s", &PlanResult::time_s);
  m.def("plan_poses", [](const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q, const Eigen::Matrix4d& T,
                         const Vector3& p_tip, const PlanOptions& o) {
          py::gil_scoped_release r;
          return plan_poses(nominal, Q, to_transform(T), p_tip, o);
        }, py::arg("nominal"), py::arg("Q"), py::arg("T_meas_base"), py::arg("p_tip"),
        py::arg_v("options", PlanOptions(), "PlanOptions()"));
}

// the validity domain and the per-joint error series
void bind_joint_errors(py::module_& m) {
  py::enum_<DomainPolicy>(m, "DomainPolicy").value("skip", DomainPolicy::Skip).value("clamp", DomainPolicy::Clamp);
  py::class_<Domain>(m, "Domain")
      .def(py::init<>())
      .def_static("from_samples", &Domain::from_samples, py::arg("X"), py::arg("margin") = 0.05,
                  py::arg("distance_factor") = 2.0, py::arg("min_margin") = 0.0)
      .def_readwrite("lower", &Domain::lower)
      .def_readwrite("upper", &Domain::upper)
      .def_readwrite("samples", &Domain::samples)
      .def_readwrite("max_distance", &Domain::max_distance);

  // --- joint errors -------------------------------------------------------------------
  py::class_<ParamDelta>(m, "ParamDelta")
      .def_readonly("name", &ParamDelta::name)
      .def_readonly("value", &ParamDelta::value)
      .def("__repr__", [](const ParamDelta& d) { return "<ParamDelta " + d.name + " " + std::to_string(d.value) + ">"; });
  py::class_<JointHarmonics>(m, "JointHarmonics")
      .def_readonly("harmonics", &JointHarmonics::harmonics)
      .def_readonly("offset_rad", &JointHarmonics::offset_rad)
      .def_readonly("sin_rad", &JointHarmonics::sin_rad)
      .def_readonly("cos_rad", &JointHarmonics::cos_rad)
      .def_readonly("lower_rad", &JointHarmonics::lower_rad)
      .def_readonly("upper_rad", &JointHarmonics::upper_rad)
      .def_readonly("coverage_rad", &JointHarmonics::coverage_rad)
      .def_readonly("fade_rad", &JointHarmonics::fade_rad)
      .def_readonly("correction", &JointHarmonics::correction);
  py::class_<ComplianceRange>(m, "ComplianceRange")
      .def_readonly("joint", &ComplianceRange::joint)
      .def_readonly("lower_rad", &ComplianceRange::lower_rad)
      .def_readonly("upper_rad", &ComplianceRange::upper_rad)
      .def_readonly("fade_rad", &ComplianceRange::fade_rad);
  py::class_<ComplianceTerm>(m, "ComplianceTerm")
      .def_readonly("joint", &ComplianceTerm::joint)
      .def_readonly("body", &ComplianceTerm::body)
      .def_readonly("mass_rad_per_m", &ComplianceTerm::mass_rad_per_m)
      .def_readonly("moment_rad", &ComplianceTerm::moment_rad);
  py::class_<GravityCompliance>(m, "GravityCompliance")
      .def_readonly("gravity_base", &GravityCompliance::gravity_base)
      .def_readonly("terms", &GravityCompliance::terms)
      .def_readonly("ranges", &GravityCompliance::ranges)
      .def_readonly("bound_m", &GravityCompliance::bound_m)
      .def_property_readonly("empty", &GravityCompliance::empty);
  py::class_<JointErrorModel>(m, "JointErrorModel")
      .def_property_readonly("joints", &JointErrorModel::joints)
      .def_property_readonly("margin_rad", &JointErrorModel::margin_rad)
      .def_property_readonly("compliance", &JointErrorModel::compliance)
      .def_property_readonly("correction", &JointErrorModel::correction)
      .def_property_readonly("empty", &JointErrorModel::empty)
      .def_property_readonly("has_series", &JointErrorModel::has_series)
      .def("covers", [](const JointErrorModel& jm, int j, const Array& x) {
             if (j < 0 || j >= jm.dof()) throw InputError("covers: joint index " + std::to_string(j) + " out of range");
             const auto v = x.cast<py::array_t<double, py::array::c_style | py::array::forcecast>>();
             py::array_t<bool> out(v.size());
             auto o = out.mutable_unchecked<1>();
             const double* d = v.data();
             for (py::ssize_t i = 0; i < v.size(); ++i) o(i) = jm.covers(j, d[i]);
             return out;
           }, py::arg("joint"), py::arg("angles_rad"), "Per angle [rad]: does joint `joint`'s series apply there?")
      .def("delta", [](const JointErrorModel& jm, const Array& q, DomainPolicy pol) {
             const MatrixX Q = joints_matrix(q, jm.dof(), "q");
             RowMat D(Q.rows(), Q.cols());
             py::list inside;
             for (Eigen::Index i = 0; i < Q.rows(); ++i) {
               const Eigen::VectorXd qi = Q.row(i).transpose();
               Eigen::VectorXd d(Q.cols());
               inside.append(jm.delta(qi.data(), d.data(), pol));
               D.row(i) = d.transpose();
             }
             return py::make_tuple(D, inside);
           }, py::arg("q"), py::arg_v("policy", DomainPolicy::Skip, "DomainPolicy.skip"),
           "(harmonic dq (N, dof) [rad], every series covered per row); compliance not included");
  py::class_<JointErrorOptions>(m, "JointErrorOptions")
      .def(py::init<>())
      .def_readwrite("harmonics_grid", &JointErrorOptions::harmonics_grid)
      .def_readwrite("alpha_grid", &JointErrorOptions::alpha_grid)
      .def_readwrite("order_penalty", &JointErrorOptions::order_penalty)
      .def_readwrite("compliance_alpha_grid", &JointErrorOptions::compliance_alpha_grid)
      .def_readwrite("gravity_base", &JointErrorOptions::gravity_base)
      .def_readwrite("compliance_min_lever_ratio", &JointErrorOptions::compliance_min_lever_ratio)
      .def_readwrite("min_lever_ratio", &JointErrorOptions::min_lever_ratio)
      .def_readwrite("max_features_per_equation", &JointErrorOptions::max_features_per_equation)
      .def_readwrite("margin_deg", &JointErrorOptions::margin_deg)
      .def_readwrite("coverage_periods", &JointErrorOptions::coverage_periods)
      .def_readwrite("compliance_fade", &JointErrorOptions::compliance_fade)
      .def_readwrite("compliance_max_deflection_per_reach", &JointErrorOptions::compliance_max_deflection_per_reach)
      .def_readwrite("compliance_max_extrapolation", &JointErrorOptions::compliance_max_extrapolation)
      .def_readwrite("max_series_amplitude_rad", &JointErrorOptions::max_series_amplitude_rad)
      .def_readwrite("fold_noise_sigmas", &JointErrorOptions::fold_noise_sigmas)
      .def_readwrite("fold_noise_share", &JointErrorOptions::fold_noise_share)
      .def_readwrite("threads", &JointErrorOptions::threads);
  py::enum_<JointErrorParts>(m, "JointErrorParts")
      .value("none", JointErrorParts::None).value("harmonics", JointErrorParts::Harmonics)
      .value("compliance", JointErrorParts::Compliance).value("both", JointErrorParts::Both);
  py::class_<CvFold>(m, "CvFold")
      .def(py::init<>())
      .def_readwrite("train", &CvFold::train)
      .def_readwrite("test", &CvFold::test)
      .def_readwrite("partition", &CvFold::partition)
      .def_readwrite("blocked", &CvFold::blocked)
      .def_readwrite("name", &CvFold::name);
  m.def("random_folds", &random_folds, py::arg("N"), py::arg("k"), py::arg("seed") = 0);
  m.def("blocked_folds", [](const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P, double min_range_rad,
                            int clusters, int max_rows, int first_partition) {
          return blocked_folds(Q, P, min_range_rad, clusters, max_rows, first_partition);
        }, py::arg("Q"), py::arg("P"), py::arg("min_range_rad") = 20.0 * M_PI / 180.0,
        py::arg("clusters") = 4, py::arg("max_rows") = 3000, py::arg("first_partition") = 1);
  py::class_<JointErrorCvRow>(m, "JointErrorCvRow")
      .def_property_readonly("parts", [](const JointErrorCvRow& r) { return std::string(to_string(r.parts)); })
      .def_readonly("harmonics", &JointErrorCvRow::harmonics)
      .def_readonly("alpha", &JointErrorCvRow::alpha)
      .def_readonly("compliance_alpha", &JointErrorCvRow::compliance_alpha)
      .def_readonly("cv_rms_m", &JointErrorCvRow::cv_rms_m)
      .def_readonly("blocked_rms_m", &JointErrorCvRow::blocked_rms_m)
      .def_readonly("eligible", &JointErrorCvRow::eligible)
      .def_readonly("note", &JointErrorCvRow::note);
  py::class_<JointErrorFit>(m, "JointErrorFit")
      .def_readonly("model", &JointErrorFit::model)
      .def_property_readonly("parts", [](const JointErrorFit& f) { return std::string(to_string(f.parts)); })
      .def_readonly("harmonics", &JointErrorFit::harmonics)
      .def_readonly("alpha", &JointErrorFit::alpha)
      .def_readonly("compliance_alpha", &JointErrorFit::compliance_alpha)
      .def_readonly("cv_rms_m", &JointErrorFit::cv_rms_m)
      .def_readonly("blocked_rms_m", &JointErrorFit::blocked_rms_m)
      .def_readonly("cv_rms_none_m", &JointErrorFit::cv_rms_none_m)
      .def_readonly("blocked_rms_none_m", &JointErrorFit::blocked_rms_none_m)
      .def_readonly("reason", &JointErrorFit::reason)
      .def_readonly("joints", &JointErrorFit::joints)
      .def_readonly("table", &JointErrorFit::table)
      .def_readonly("compliance_bound_m", &JointErrorFit::compliance_bound_m)
      .def_readonly("series_amplitude_rad", &JointErrorFit::series_amplitude_rad)
      .def_readonly("time_s", &JointErrorFit::time_s);
  m.def("fit_joint_errors", [](const RobotModel& robot, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& R,
                               const std::vector<CvFold>& folds, JointErrorParts parts, const JointErrorOptions& o) {
          py::gil_scoped_release rel;
          return fit_joint_errors(robot, Q, R, folds, parts, o);
        }, py::arg("robot"), py::arg("Q"), py::arg("R"), py::arg("folds"),
        py::arg_v("parts", JointErrorParts::Harmonics, "JointErrorParts.harmonics"),
        py::arg_v("options", JointErrorOptions(), "JointErrorOptions()"));

  // --- calibration ----------------------------------------------------------------------
}

// the Calibration and the pipeline that makes it
void bind_calibration_model(py::module_& m) {
  py::enum_<ResidualInputs>(m, "ResidualInputs")
      .value("joints", ResidualInputs::Joints).value("point", ResidualInputs::Point);
  py::class_<CalibrationCell>(m, "CalibrationCell")
      .def(py::init<>())
      .def_readwrite("targets_in_measurement_frame", &CalibrationCell::targets_in_measurement_frame)
      .def_property("T_base_uframe", [](const CalibrationCell& c) -> Eigen::Matrix4d { return c.T_base_uframe.matrix(); },
                    [](CalibrationCell& c, const Eigen::Matrix4d& T) { c.T_base_uframe = to_transform(T); })
      .def_readwrite("cnfg", &CalibrationCell::cnfg)
      .def_readwrite("orientation_zyz_deg", &CalibrationCell::orientation_zyz_deg);
  py::class_<Calibration, CalPtr>(m, "Calibration")
      .def_static("load", [](const py::object& p) { return hold(Calibration::load(path_of(p))); }, py::arg("path"),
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
      .def("with_cell", [](const Calibration& c, const CalibrationCell& cell) { return hold(c.with_cell(cell)); }, py::arg("cell"))
      .def("predict", [](const Calibration& c, const Array& Q, DomainPolicy pol) -> RowMat {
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

// calibrate(): options, candidates, report
void bind_calibrate(py::module_& m) {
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
      .def_readwrite("max_identification_poses", &CalibrateOptions::max_identification_poses)
      .def_readwrite("max_residual_poses", &CalibrateOptions::max_residual_poses)
      .def_readwrite("huber_m", &CalibrateOptions::huber_m)
      .def_readwrite("seed", &CalibrateOptions::seed)
      .def_readwrite("tool_start_m", &CalibrateOptions::tool_start_m)
      .def_readwrite("joint_errors", &CalibrateOptions::joint_errors)
      .def_readwrite("identification", &CalibrateOptions::identification)
      .def_readwrite("hidden_grid", &CalibrateOptions::hidden_grid)
      .def_readwrite("alpha_grid", &CalibrateOptions::alpha_grid)
      .def_readwrite("domain_margin", &CalibrateOptions::domain_margin)
      .def_readwrite("domain_distance_factor", &CalibrateOptions::domain_distance_factor)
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
      .def_readonly("time_s", &CandidateScore::time_s);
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
                             const Vector3& tool_start_m, double huber_m) {
          py::gil_scoped_release rel;
          return register_frame(nominal, Q, P, tool_start_m, huber_m);
        }, py::arg("nominal"), py::arg("Q"), py::arg("P"), py::arg("tool_start_m") = Vector3::Zero(), py::arg("huber_m") = 0.0);

  // --- compensation ---------------------------------------------------------------------
}

// the compensation engine
void bind_compensator(py::module_& m) {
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
      .def_readwrite("max_ik_iterations", &CompensatorOptions::max_ik_iterations);
  py::class_<CompensatorOutput>(m, "CompensatorOutput")
      .def_property_readonly("T_frame_command", [](const CompensatorOutput& o) -> Eigen::Matrix4d { return o.T_frame_command.matrix(); })
      .def_property_readonly("q_command", [](const CompensatorOutput& o) -> Eigen::VectorXd { return o.q_command; })
      .def_readonly("predicted_error_m", &CompensatorOutput::predicted_error_m)
      .def_readonly("iterations", &CompensatorOutput::iterations)
      .def_readonly("in_domain", &CompensatorOutput::in_domain)
      .def_readonly("calculation_duration_us", &CompensatorOutput::calculation_duration_us);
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
               }
             }
             return py::make_tuple(cmd, Q, st, it, E);
           }, py::arg("T_frame_target"), py::arg("has_orientation") = py::none(), py::arg("seeds") = py::none(),
           "Compensate N targets in order as a controller does (elmcal::CompensationStream: the orientation rule, the "
           "first-seed rule, the seed carry): (commands (N,4,4), joints (N,dof) [rad] -- NaN rows where the status is not "
           "executable, status codes (N,), iterations (N,), predicted errors [m] (N,3)). Seeds: (N,dof) [rad], NaN rows: none.");
  m.def("comp_status_name", [](CompStatus s) { return std::string(to_string(s)); });
  m.def("executable", &executable, py::arg("status"), "Does a compensation with this status carry joints to execute?");
}

}  // namespace

void bind_calibration(py::module_& m) {
  bind_identification(m);
  bind_joint_errors(m);
  bind_calibration_model(m);
  bind_calibrate(m);
  bind_compensator(m);
}

}  // namespace elmcal::py_bind
