// Bindings of joint_errors.hpp (the joint-error model and its fit), domain.hpp and folds.hpp.
#include "bind_common.hpp"

#include <elmcal/calibration/calibration.hpp>
#include <elmcal/calibration/joint_errors.hpp>

namespace elmcal::py_bind {

// The joint-error model: domains, series, compliance.
void bind_joint_error_model(py::module_& m) {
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
}

// fit_joint_errors() and its folds.
void bind_joint_error_fit(py::module_& m) {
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

}  // namespace elmcal::py_bind
