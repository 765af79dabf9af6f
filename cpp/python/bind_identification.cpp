// Bindings of identification.hpp (identify) and planning.hpp (plan_poses).
#include "bind_common.hpp"

#include <elmcal/calibration/identification.hpp>
#include <elmcal/calibration/planning.hpp>

#include <pybind11/functional.h>

namespace elmcal::py_bind {

namespace {

// identify(): one point per pose, or K of a rigid body with per-pose standard deviations
void bind_identify(py::module_& m) {
  m.def("identify", [](const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P,
                       const Eigen::Matrix4d& T0, const Vector3& p0, const IdentificationOptions& o) {
          py::gil_scoped_release r;
          return identify(nominal, Q, P, to_transform(T0), p0, o);
        }, py::arg("nominal"), py::arg("Q"), py::arg("P"), py::arg("T_meas_base0"), py::arg("p_tip0"),
        py::arg_v("options", IdentificationOptions(), "IdentificationOptions()"));
  m.def("identify", [](const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P,
                       const Eigen::Matrix4d& T0, const std::vector<Vector3>& tips0, const VectorX& pose_std_m,
                       const IdentificationOptions& o) {
          py::gil_scoped_release r;
          return identify(nominal, Q, P, to_transform(T0), tips0, pose_std_m, o);
        }, py::arg("nominal"), py::arg("Q"), py::arg("P"), py::arg("T_meas_base0"), py::arg("tips0"), py::arg("pose_std_m"),
        py::arg_v("options", IdentificationOptions(), "IdentificationOptions()"),
        "K points of a rigid body per pose (P: N x 3K), each from its start tips0[k]; pose_std_m: per pose [m] or empty");

}

}  // namespace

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
      .def_readwrite("max_abs_scale", &IdentificationOptions::max_abs_scale)
      .def_readwrite("prior_length_m", &IdentificationOptions::prior_length_m)
      .def_readwrite("prior_angle_rad", &IdentificationOptions::prior_angle_rad)
      .def_readwrite("prior_scale", &IdentificationOptions::prior_scale);
  py::class_<IdentificationResult>(m, "IdentificationResult")
      .def_readonly("calibrated", &IdentificationResult::calibrated)
      .def_property_readonly("T_meas_base", [](const IdentificationResult& r) -> Eigen::Matrix4d { return r.T_meas_base.matrix(); })
      .def_readonly("p_tip", &IdentificationResult::p_tip)
      .def_readonly("other_points", &IdentificationResult::other_points)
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
  bind_identify(m);

  // --- measurement planning ---------------------------------------------------------------
}

// plan_poses(): the poses to measure
void bind_planning(py::module_& m) {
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
      .def_readwrite("reregister_poses", &PlanOptions::reregister_poses)
      .def_readwrite("criterion", &PlanOptions::criterion)
      .def_readwrite("identification", &PlanOptions::identification)
      .def_readwrite("progress", &PlanOptions::progress);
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
      .def_readonly("predicted_reregistered_rms_m", &PlanResult::predicted_reregistered_rms_m)
      .def_readonly("predicted_rms_by_n_m", &PlanResult::predicted_rms_by_n_m)
      .def_readonly("coverage", &PlanResult::coverage)
      .def_readonly("travel_rad", &PlanResult::travel_rad)
      .def_readonly("travel_m", &PlanResult::travel_m)
      .def_readonly("time_s", &PlanResult::time_s);
  m.def("plan_poses", [](const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q, const Eigen::Matrix4d& T,
                         const Vector3& p_tip, const PlanOptions& o) {
          PlanOptions oo = o;
          // The progress (a Python callable, or none) with the GIL, and Ctrl-C checked at each call: the
          // KeyboardInterrupt it raises ends the plan (within a candidate scan, well under a second).
          const auto cb = o.progress;
          oo.progress = [cb](const std::string& s, double f) {
            py::gil_scoped_acquire g;
            if (PyErr_CheckSignals() != 0) throw py::error_already_set();
            if (cb) cb(s, f);
          };
          py::gil_scoped_release r;
          return plan_poses(nominal, Q, to_transform(T), p_tip, oo);
        }, py::arg("nominal"), py::arg("Q"), py::arg("T_meas_base"), py::arg("p_tip"),
        py::arg_v("options", PlanOptions(), "PlanOptions()"));
}

}  // namespace elmcal::py_bind
