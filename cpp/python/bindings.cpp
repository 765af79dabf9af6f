// Python bindings of the elmcal C++ core (module elmcal._core).
// Names mirror the C++ API one-to-one; arrays are NumPy float64.
#include "bind_common.hpp"

#include <elmcal/comau.hpp>
#include <elmcal/compensator.hpp>
#include <elmcal/identification.hpp>
#include <elmcal/elm.hpp>
#include <elmcal/model_file.hpp>
#include <elmcal/error.hpp>
#include <elmcal/ik.hpp>
#include <elmcal/robot_model.hpp>
#include <elmcal/version.hpp>

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <optional>
#include <sstream>

namespace py = pybind11;
using namespace elmcal;

using namespace elmcal::py_bind;

PYBIND11_MODULE(_core, m) {
  m.attr("__version__") = elmcal::version();
  m.doc() = "elmcal C++ core: robot model (URDF/KDL), Comau conventions, IK";

  // Base registered first: pybind11 tries translators newest first, so the
  // derived types below win for their own exceptions.
  const auto& error = py::register_exception<Error>(m, "Error", PyExc_RuntimeError);
  py::register_exception<UrdfError>(m, "UrdfError", error.ptr());
  py::register_exception<InputError>(m, "InputError", error.ptr());
  py::register_exception<KinematicsError>(m, "KinematicsError", error.ptr());

  py::enum_<JointType>(m, "JointType")
      .value("revolute", JointType::Revolute)
      .value("continuous", JointType::Continuous)
      .value("prismatic", JointType::Prismatic)
      .value("fixed", JointType::Fixed);

  py::class_<Segment>(m, "Segment")
      .def_readonly("joint_name", &Segment::joint_name)
      .def_readonly("parent_link", &Segment::parent_link)
      .def_readonly("child_link", &Segment::child_link)
      .def_readonly("type", &Segment::type)
      .def_property_readonly("T_parent_joint", [](const Segment& s) -> Eigen::Matrix4d { return s.T_parent_joint.matrix(); })
      .def_readonly("axis", &Segment::axis)
      .def_readonly("lower", &Segment::lower)
      .def_readonly("upper", &Segment::upper)
      .def_readonly("zero_offset", &Segment::zero_offset)
      .def_readonly("q_index", &Segment::q_index)
      .def("__repr__", [](const Segment& s) { return "<Segment " + s.joint_name + " -> " + s.child_link + ">"; });

  py::class_<JointPerturbation>(m, "JointPerturbation")
      .def(py::init([](Vector3 xyz, Vector3 rpy, double zero, double len) {
             JointPerturbation p;
             p.origin_xyz_m = xyz;
             p.origin_rpy_rad = rpy;
             p.zero_offset = zero;
             p.length_m = len;
             return p;
           }),
           py::arg("origin_xyz_m") = Vector3::Zero(), py::arg("origin_rpy_rad") = Vector3::Zero(),
           py::arg("zero_offset") = 0.0, py::arg("length_m") = 0.0)
      .def_readwrite("origin_xyz_m", &JointPerturbation::origin_xyz_m)
      .def_readwrite("origin_rpy_rad", &JointPerturbation::origin_rpy_rad)
      .def_readwrite("zero_offset", &JointPerturbation::zero_offset)
      .def_readwrite("length_m", &JointPerturbation::length_m);

  py::class_<GeometricPerturbation>(m, "GeometricPerturbation")
      .def(py::init<>())
      .def(py::init([](std::map<std::string, JointPerturbation> j) {
             GeometricPerturbation p;
             p.joints = std::move(j);
             return p;
           }),
           py::arg("joints"))
      .def_readwrite("joints", &GeometricPerturbation::joints)
      .def_static("thesis", &GeometricPerturbation::thesis);

  py::class_<RobotModel>(m, "RobotModel")
      .def_static("from_urdf_file", &RobotModel::from_urdf_file, py::arg("path"),
                  py::arg("base_link") = "", py::arg("tip_link") = "")
      .def_static("from_urdf_string", &RobotModel::from_urdf_string, py::arg("xml"),
                  py::arg("base_link") = "", py::arg("tip_link") = "", py::arg("source") = "<string>")
      .def_static("preset", &RobotModel::preset, py::arg("name"))
      .def_static("preset_names", &RobotModel::preset_names)
      .def_property_readonly("name", &RobotModel::name)
      .def_property_readonly("base_link", &RobotModel::base_link)
      .def_property_readonly("tip_link", &RobotModel::tip_link)
      .def_property_readonly("dof", &RobotModel::dof)
      .def_property_readonly("segments", &RobotModel::segments)
      .def_property_readonly("joint_names", &RobotModel::joint_names)
      .def_property_readonly("lower_limits", &RobotModel::lower_limits)
      .def_property_readonly("upper_limits", &RobotModel::upper_limits)
      .def_property_readonly("link_names", &RobotModel::link_names)
      .def_property_readonly("T_world_base", [](const RobotModel& r) -> Eigen::Matrix4d { return r.T_world_base().matrix(); })
      .def_property_readonly("T_flange_tcp", [](const RobotModel& r) -> Eigen::Matrix4d { return r.T_flange_tcp().matrix(); })
      .def_property_readonly("urdf", &RobotModel::urdf)
      .def("urdf_digest", &RobotModel::urdf_digest)
      .def("summary", &RobotModel::summary)
      .def("joint", &RobotModel::joint, py::arg("i"), py::return_value_policy::copy)
      .def("with_base", [](const RobotModel& r, const Eigen::Matrix4d& T) { return r.with_base(to_transform(T)); }, py::arg("T_world_base"))
      .def("with_tool", [](const RobotModel& r, const Eigen::Matrix4d& T) { return r.with_tool(to_transform(T)); }, py::arg("T_flange_tcp"))
      .def("perturbed", &RobotModel::perturbed, py::arg("perturbation"))
      .def("within_limits", [](const RobotModel& r, const Array& q) {
             check_joint_array(q, r.dof(), "q");
             return r.within_limits(Eigen::Map<const VectorX>(q.data(), r.dof()));
           }, py::arg("q"))
      .def("fk", [](const RobotModel& r, const Array& q) {
             const py::ssize_t N = check_joint_array(q, r.dof(), "q");
             py::array out = make_transforms(N);
             {
               py::gil_scoped_release release;
               for (py::ssize_t i = 0; i < std::max<py::ssize_t>(N, 1); ++i)
                 put_transform(out, i, r.fk_unchecked(Eigen::Map<const VectorX>(q.data() + i * r.dof(), r.dof())));
             }
             return out;
           }, py::arg("q"), "World -> TCP for q (dof,) -> (4, 4) or q (N, dof) -> (N, 4, 4).")
      .def("fk_chain", [](const RobotModel& r, const Array& q) {
             const py::ssize_t N = check_joint_array(q, r.dof(), "q");
             py::array out = make_transforms(N);
             for (py::ssize_t i = 0; i < std::max<py::ssize_t>(N, 1); ++i)
               put_transform(out, i, r.fk_chain(Eigen::Map<const VectorX>(q.data() + i * r.dof(), r.dof())));
             return out;
           }, py::arg("q"))
      .def("fk_link", [](const RobotModel& r, const Array& q, const std::string& link) -> Eigen::Matrix4d {
             check_joint_array(q, r.dof(), "q");
             if (q.ndim() != 1) throw InputError("fk_link: expected q of shape (dof,)");
             return r.fk_link(Eigen::Map<const VectorX>(q.data(), r.dof()), link).matrix();
           }, py::arg("q"), py::arg("link"))
      .def("jacobian", [](const RobotModel& r, const Array& q) -> py::array {
             const py::ssize_t N = check_joint_array(q, r.dof(), "q");
             const py::ssize_t n = r.dof();
             Array out = N == 0 ? Array({py::ssize_t(6), n}) : Array({N, py::ssize_t(6), n});
             Matrix6X J(6, n);
             for (py::ssize_t i = 0; i < std::max<py::ssize_t>(N, 1); ++i) {
               r.jacobian(Eigen::Map<const VectorX>(q.data() + i * n, n), J);
               Eigen::Map<Eigen::Matrix<double, 6, Eigen::Dynamic, Eigen::RowMajor>>(out.mutable_data() + 6 * n * i, 6, n) = J;
             }
             return out;
           }, py::arg("q"), "Geometric Jacobian [v; w] at the TCP in the world frame: (6, dof) or (N, 6, dof).")
      .def("__repr__", [](const RobotModel& r) {
             return "<RobotModel '" + r.name() + "' dof=" + std::to_string(r.dof()) + " " + r.base_link() + " -> " + r.tip_link() + ">";
           });

  m.def("rpy_to_matrix", &rpy_to_matrix, py::arg("roll"), py::arg("pitch"), py::arg("yaw"));

  // --- Comau conventions -----------------------------------------------------
  py::module_ c = m.def_submodule("comau", "COMAU PDL2 conventions");
  py::class_<comau::Config>(c, "Config")
      .def(py::init<>())
      .def_readwrite("shoulder_back", &comau::Config::shoulder_back)
      .def_readwrite("elbow_down", &comau::Config::elbow_down)
      .def_readwrite("wrist_flip", &comau::Config::wrist_flip)
      .def_readwrite("has_turn4", &comau::Config::has_turn4)
      .def_readwrite("has_turn6", &comau::Config::has_turn6)
      .def_readwrite("turn4", &comau::Config::turn4)
      .def_readwrite("turn6", &comau::Config::turn6)
      .def("branch", &comau::Config::branch)
      .def_static("from_branch", &comau::Config::from_branch)
      .def("__str__", [](const comau::Config& x) { return comau::format_cnfg(x); })
      .def("__repr__", [](const comau::Config& x) { return "<Config '" + comau::format_cnfg(x) + "'>"; });
  c.def("parse_cnfg", &comau::parse_cnfg, py::arg("cnfg"));
  c.def("format_cnfg", &comau::format_cnfg, py::arg("config"));
  c.def("turn_of", &comau::turn_of, py::arg("q_rad"));
  c.def("pos_to_transform", [](double x, double y, double z, double e1, double e2, double e3) -> Eigen::Matrix4d {
          return comau::pos_to_transform({x, y, z, e1, e2, e3, ""}).matrix();
        }, py::arg("x_mm"), py::arg("y_mm"), py::arg("z_mm"), py::arg("e1_deg"), py::arg("e2_deg"), py::arg("e3_deg"),
        "POS (mm, ZYZ deg) -> 4x4 transform [m].");
  c.def("transform_to_pos", [](const Eigen::Matrix4d& T) {
          const comau::Pos p = comau::transform_to_pos(to_transform(T));
          return std::array<double, 6>{p.x_mm, p.y_mm, p.z_mm, p.e1_deg, p.e2_deg, p.e3_deg};
        }, py::arg("T"), "4x4 transform [m] -> (x, y, z [mm], e1, e2, e3 [deg]).");
  c.def("zyz_to_matrix", &comau::zyz_to_matrix);
  c.def("matrix_to_zyz", &comau::matrix_to_zyz);
  py::class_<comau::Frames>(c, "Frames")
      .def(py::init([](const Eigen::Matrix4d& b, const Eigen::Matrix4d& u, const Eigen::Matrix4d& t) {
             return comau::Frames{to_transform(b), to_transform(u), to_transform(t)};
           }),
           py::arg("base") = Eigen::Matrix4d::Identity(), py::arg("uframe") = Eigen::Matrix4d::Identity(),
           py::arg("tool") = Eigen::Matrix4d::Identity())
      .def_property_readonly("base", [](const comau::Frames& f) -> Eigen::Matrix4d { return f.base.matrix(); })
      .def_property_readonly("uframe", [](const comau::Frames& f) -> Eigen::Matrix4d { return f.uframe.matrix(); })
      .def_property_readonly("tool", [](const comau::Frames& f) -> Eigen::Matrix4d { return f.tool.matrix(); })
      .def("base_flange", [](const comau::Frames& f, const Eigen::Matrix4d& T) -> Eigen::Matrix4d {
             return f.base_flange(to_transform(T)).matrix();
           }, py::arg("T_uframe_tcp"))
      .def("uframe_tcp", [](const comau::Frames& f, const Eigen::Matrix4d& T) -> Eigen::Matrix4d {
             return f.uframe_tcp(to_transform(T)).matrix();
           }, py::arg("T_base_flange"));

  // --- IK -------------------------------------------------------------------------
  py::enum_<IkStatus>(m, "IkStatus")
      .value("ok", IkStatus::Ok)
      .value("out_of_reach", IkStatus::OutOfReach)
      .value("joint_limit", IkStatus::JointLimit)
      .value("singular", IkStatus::Singular)
      .value("not_converged", IkStatus::NotConverged)
      .value("invalid_input", IkStatus::InvalidInput);

  py::class_<IkSolution>(m, "IkSolution")
      .def_readonly("q", &IkSolution::q)
      .def_readonly("status", &IkSolution::status)
      .def_readonly("singular", &IkSolution::singular)
      .def_property_readonly("is_valid", &IkSolution::is_valid)
      .def("__repr__", [](const IkSolution& s) { return std::string("<IkSolution ") + to_string(s.status) + ">"; });

  py::class_<OrthoParallelParams>(m, "OrthoParallelParams")
      .def_readonly("R_base_O", &OrthoParallelParams::R_base_O)
      .def_readonly("s1", &OrthoParallelParams::s1)
      .def_readonly("s3", &OrthoParallelParams::s3)
      .def_readonly("s6", &OrthoParallelParams::s6)
      .def_readonly("a1", &OrthoParallelParams::a1)
      .def_readonly("c1", &OrthoParallelParams::c1)
      .def_readonly("b", &OrthoParallelParams::b)
      .def_readonly("u", &OrthoParallelParams::u)
      .def_readonly("w", &OrthoParallelParams::w)
      .def_readonly("d_tip", &OrthoParallelParams::d_tip);

  py::class_<AnalyticIK>(m, "AnalyticIK")
      .def(py::init<const RobotModel&, double>(), py::arg("model"), py::arg("geometry_tol") = 1e-9)
      .def_property_readonly("params", &AnalyticIK::params)
      .def_readwrite("singularity_tol", &AnalyticIK::singularity_tol)
      .def("solve_all", [](const AnalyticIK& ik, const Eigen::Matrix4d& T) {
             const IkSolutions s = ik.solve_all(to_transform(T));
             return std::vector<IkSolution>(s.begin(), s.end());
           }, py::arg("T_world_tcp"), "All 8 branches, indexed by Config.branch() = 4 S + 2 E + W.")
      .def("solve", [](const AnalyticIK& ik, const Array& T, const py::object& cnfg) -> py::tuple {
             const py::ssize_t N = check_transform_array(T, "T_world_tcp");
             const comau::Config cfg = to_config(cnfg);
             const py::ssize_t n = std::max<py::ssize_t>(N, 1);
             Array Q = N == 0 ? Array({py::ssize_t(6)}) : Array({N, py::ssize_t(6)});
             py::array_t<int> st(n);
             for (py::ssize_t i = 0; i < n; ++i) {
               Vector6 q = Vector6::Constant(std::numeric_limits<double>::quiet_NaN());
               const Transform Ti = transform_at(T, i);
               st.mutable_data()[i] = static_cast<int>(ik.solve(Ti, cfg, q));
               Eigen::Map<Vector6>(Q.mutable_data() + 6 * i) = q;
             }
             if (N == 0) return py::make_tuple(Q, IkStatus(st.data()[0]));
             return py::make_tuple(Q, st);
           }, py::arg("T_world_tcp"), py::arg("cnfg") = "",
           "Branch chosen by the cnfg (str or Config). T (4,4) -> (q, IkStatus); T (N,4,4) -> (Q (N,6), status codes (N,)).")
      .def("solve_nearest", [](const AnalyticIK& ik, const Eigen::Matrix4d& T, const Array& seed) {
             Vector6 q = Vector6::Constant(std::numeric_limits<double>::quiet_NaN());
             const IkStatus s = ik.solve_nearest(to_transform(T), vec6(seed, "seed"), q);
             return py::make_tuple(q, s);
           }, py::arg("T_world_tcp"), py::arg("seed"))
      .def("config_of", [](const AnalyticIK& ik, const Array& q) { return ik.config_of(vec6(q, "q")); }, py::arg("q"));

  py::class_<NumericIkResult>(m, "NumericIkResult")
      .def_readonly("q", &NumericIkResult::q)
      .def_readonly("status", &NumericIkResult::status)
      .def_readonly("position_error_m", &NumericIkResult::position_error_m)
      .def_readonly("orientation_error_rad", &NumericIkResult::orientation_error_rad)
      .def_readonly("starts", &NumericIkResult::starts);

  py::class_<NumericIK>(m, "NumericIK")
      .def(py::init([](const RobotModel& model, double tp, double tr, int iters, int restarts, std::uint64_t seed) {
             NumericIkOptions o;
             o.tol_position_m = tp;
             o.tol_orientation_rad = tr;
             o.max_iterations = iters;
             o.restarts = restarts;
             o.random_seed = seed;
             return std::make_unique<NumericIK>(model, o);
           }),
           py::arg("model"), py::arg("tol_position_m") = 1e-7, py::arg("tol_orientation_rad") = 1e-7,
           py::arg("max_iterations") = 500, py::arg("restarts") = 16, py::arg("random_seed") = 1)
      .def("solve", [](const NumericIK& ik, const Eigen::Matrix4d& T, const Array& seed) {
             if (seed.ndim() != 1) throw InputError("seed: expected a 1-D array");
             return ik.solve(to_transform(T), Eigen::Map<const VectorX>(seed.data(), seed.shape(0)));
           }, py::arg("T_world_tcp"), py::arg("seed"));

  py::class_<Reachability>(m, "Reachability")
      .def_readonly("status", &Reachability::status)
      .def_readonly("reason", &Reachability::reason)
      .def_readonly("q", &Reachability::q)
      .def("__repr__", [](const Reachability& r) { return std::string("<Reachability ") + to_string(r.status) + ": " + r.reason + ">"; });
  m.def("check_reachability", [](const AnalyticIK& ik, const Eigen::Matrix4d& T, const py::object& cnfg) {
          return check_reachability(ik, to_transform(T), to_config(cnfg));
        }, py::arg("ik"), py::arg("T_world_tcp"), py::arg("cnfg") = "");

  // --- ELM --------------------------------------------------------------------------
  py::enum_<Activation>(m, "Activation")
      .value("sigmoid", Activation::Sigmoid).value("sine", Activation::Sine)
      .value("hardlim", Activation::HardLimit).value("tanh", Activation::Tanh)
      .value("gaussian", Activation::Gaussian);
  py::enum_<Init>(m, "Init").value("huang", Init::Huang).value("standardized", Init::Standardized);
  py::enum_<Solver>(m, "Solver").value("cod", Solver::Cod).value("ridge", Solver::Ridge);
  py::enum_<Task>(m, "Task").value("regression", Task::Regression).value("classification", Task::Classification);
  m.def("parse_activation", &parse_activation);

  py::class_<ElmOptions>(m, "ElmOptions")
      .def(py::init([](int hidden, const std::string& activation, const std::string& init, const std::string& solver,
                       double lambda_, std::uint64_t seed, std::size_t chunk_rows) {
             ElmOptions o;
             o.hidden = hidden;
             o.activation = parse_activation(activation);
             o.init = parse_init(init);
             o.solver = parse_solver(solver);
             o.lambda = lambda_;
             o.seed = seed;
             o.chunk_rows = chunk_rows;
             return o;
           }),
           py::arg("hidden") = 20, py::arg("activation") = "sig", py::arg("init") = "huang",
           py::arg("solver") = "cod", py::arg("lambda_") = 1e-8, py::arg("seed") = 1, py::arg("chunk_rows") = 4096)
      .def_readwrite("hidden", &ElmOptions::hidden)
      .def_readwrite("activation", &ElmOptions::activation)
      .def_readwrite("init", &ElmOptions::init)
      .def_readwrite("solver", &ElmOptions::solver)
      .def_readwrite("lambda_", &ElmOptions::lambda)
      .def_readwrite("seed", &ElmOptions::seed)
      .def_readwrite("task", &ElmOptions::task)
      .def_readwrite("chunk_rows", &ElmOptions::chunk_rows);

  py::class_<FitReport>(m, "FitReport")
      .def_readonly("train_time_s", &FitReport::train_time_s)
      .def_readonly("train_rmse", &FitReport::train_rmse)
      .def_readonly("train_rmse_per_output", &FitReport::train_rmse_per_output)
      .def_readonly("train_accuracy", &FitReport::train_accuracy)
      .def_readonly("rank", &FitReport::rank)
      .def_readonly("underdetermined", &FitReport::underdetermined)
      .def_readonly("warning", &FitReport::warning);

  py::class_<Elm>(m, "Elm")
      .def(py::init<const ElmOptions&>(), py::arg("options"))
      .def("fit", [](Elm& e, const Eigen::Ref<const MatrixX>& X, const Eigen::Ref<const MatrixX>& Y) {
             py::gil_scoped_release r;
             return e.fit(X, Y);
           }, py::arg("X"), py::arg("Y"))
      .def("fit_labels", &Elm::fit_labels, py::arg("X"), py::arg("labels"))
      .def("predict", [](const Elm& e, const Eigen::Ref<const MatrixX>& X) -> RowMat {
             py::gil_scoped_release r;
             return e.predict(X);
           }, py::arg("X"))
      .def("predict_labels", &Elm::predict_labels, py::arg("X"))
      .def("predict_one", [](const Elm& e, const Array& x) {
             if (!e.is_fitted()) throw InputError("ELM: predict before fit (no model)");
             if (x.ndim() != 1 || x.shape(0) != e.n_inputs())
               throw InputError("predict_one: expected shape (" + std::to_string(e.n_inputs()) + ",), got " + shape_of(x));
             Array y(e.n_outputs());
             e.predict_one(x.data(), y.mutable_data());
             return y;
           }, py::arg("x"))
      .def("initialize", &Elm::initialize, py::arg("X"))
      .def("hidden_output", &Elm::hidden_output, py::arg("X"))
      .def_property_readonly("is_fitted", &Elm::is_fitted)
      .def_property_readonly("options", &Elm::options)
      .def_property_readonly("n_inputs", &Elm::n_inputs)
      .def_property_readonly("n_outputs", &Elm::n_outputs)
      .def_property_readonly("input_weights", &Elm::input_weights)
      .def_property_readonly("biases", &Elm::biases)
      .def_property_readonly("output_weights", &Elm::output_weights)
      .def_property_readonly("input_mean", &Elm::input_mean)
      .def_property_readonly("input_scale", &Elm::input_scale)
      .def_property_readonly("labels", &Elm::labels);

  py::class_<ModelMeta>(m, "ModelMeta")
      .def(py::init<>())
      .def_readwrite("inputs", &ModelMeta::inputs)
      .def_readwrite("outputs", &ModelMeta::outputs)
      .def_readwrite("n_train", &ModelMeta::n_train)
      .def_readwrite("train_rmse", &ModelMeta::train_rmse)
      .def_readwrite("train_time_s", &ModelMeta::train_time_s)
      .def_readwrite("created", &ModelMeta::created)
      .def_readwrite("robot_name", &ModelMeta::robot_name)
      .def_readwrite("robot_urdf_digest", &ModelMeta::robot_urdf_digest)
      .def_readwrite("extra_json", &ModelMeta::extra_json);
  m.attr("MODEL_FORMAT_VERSION") = kModelFormatVersion;
  m.def("simd_level", &simd_level,
        "SIMD level of the ELM kernels: 'x86-64-v4', 'x86-64-v3' or 'baseline' (lower it with ELMCAL_SIMD)");
  m.def("save_model", &save_model, py::arg("path"), py::arg("elm"), py::arg("meta"));
  m.def("load_model", [](const std::string& path) {
          ModelMeta meta;
          Elm e = load_model(path, &meta);
          return py::make_tuple(e, meta);
        }, py::arg("path"));
  m.def("model_to_json", &model_to_json, py::arg("elm"), py::arg("meta"));

  py::class_<SelectionRow>(m, "SelectionRow")
      .def_readonly("hidden", &SelectionRow::hidden)
      .def_readonly("lambda_", &SelectionRow::lambda)
      .def_readonly("loo_rmse", &SelectionRow::loo_rmse);
  py::class_<Selection>(m, "Selection")
      .def_readonly("hidden", &Selection::hidden)
      .def_readonly("lambda_", &Selection::lambda)
      .def_readonly("loo_rmse", &Selection::loo_rmse)
      .def_readonly("table", &Selection::table);
  m.def("select_by_loo", &select_by_loo, py::arg("X"), py::arg("Y"), py::arg("hidden_grid"),
        py::arg("lambda_grid"), py::arg("options"), py::call_guard<py::gil_scoped_release>());
  m.def("loo_residuals", &loo_residuals, py::arg("X"), py::arg("Y"), py::arg("options"));
  m.def("kfold_rmse", &kfold_rmse, py::arg("X"), py::arg("Y"), py::arg("k"), py::arg("options"),
        py::arg("shuffle_seed") = 1);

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
           py::arg("joint_origins") = true, py::arg("zero_offsets") = true, py::arg("base") = true,
           py::arg("tool_point") = true, py::arg("rank_tol") = 1e-7, py::arg("max_iterations") = 30,
           py::arg("huber_m") = 0.0, py::arg("outlier_sigmas") = 6.0);
  py::class_<IdentificationResult>(m, "IdentificationResult")
      .def_readonly("calibrated", &IdentificationResult::calibrated)
      .def_property_readonly("T_meas_base", [](const IdentificationResult& r) -> Eigen::Matrix4d { return r.T_meas_base.matrix(); })
      .def_readonly("p_tip", &IdentificationResult::p_tip)
      .def_readonly("params", &IdentificationResult::params)
      .def_readonly("rank", &IdentificationResult::rank)
      .def_readonly("observability_index", &IdentificationResult::observability_index)
      .def_readonly("condition_number", &IdentificationResult::condition_number)
      .def_readonly("rms_start_m", &IdentificationResult::rms_start_m)
      .def_readonly("rms_final_m", &IdentificationResult::rms_final_m)
      .def_readonly("iterations", &IdentificationResult::iterations)
      .def_readonly("outliers", &IdentificationResult::outliers)
      .def_readonly("time_s", &IdentificationResult::time_s)
      .def("predict", [](const IdentificationResult& r, const Eigen::Ref<const MatrixX>& Q) -> RowMat { return r.predict(Q); }, py::arg("Q"));
  m.def("identify", [](const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P,
                       const Eigen::Matrix4d& T0, const Vector3& p0, const IdentificationOptions& o) {
          py::gil_scoped_release r;
          return identify(nominal, Q, P, to_transform(T0), p0, o);
        }, py::arg("nominal"), py::arg("Q"), py::arg("P"), py::arg("T_meas_base0"), py::arg("p_tip0"),
        py::arg_v("options", IdentificationOptions(), "IdentificationOptions()"));

  bind_calibration(m);  // bind_calibration.cpp: calibration, joint errors, compensation
}
