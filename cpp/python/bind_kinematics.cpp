// Bindings of robot_model.hpp, comau.hpp and ik.hpp.
#include "bind_common.hpp"

#include <elmcal/kinematics/comau.hpp>
#include <elmcal/core/error.hpp>
#include <elmcal/kinematics/ik.hpp>
#include <elmcal/kinematics/robot_model.hpp>

#include <optional>

namespace elmcal::py_bind {

namespace {

// the URDF chain and its perturbed twin
void bind_robot_model(py::module_& m) {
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
      .def_readonly("scale", &Segment::scale)
      .def_readonly("q_index", &Segment::q_index)
      .def("__repr__", [](const Segment& s) { return "<Segment " + s.joint_name + " -> " + s.child_link + ">"; });

  py::class_<JointPerturbation>(m, "JointPerturbation")
      .def(py::init([](Vector3 xyz, Vector3 rpy, double zero, double len, double scale) {
             JointPerturbation p;
             p.origin_xyz_m = xyz;
             p.origin_rpy_rad = rpy;
             p.zero_offset = zero;
             p.length_m = len;
             p.scale = scale;
             return p;
           }),
           py::arg("origin_xyz_m") = Vector3::Zero(), py::arg("origin_rpy_rad") = Vector3::Zero(),
           py::arg("zero_offset") = 0.0, py::arg("length_m") = 0.0, py::arg("scale") = 0.0)
      .def_readwrite("origin_xyz_m", &JointPerturbation::origin_xyz_m)
      .def_readwrite("origin_rpy_rad", &JointPerturbation::origin_rpy_rad)
      .def_readwrite("zero_offset", &JointPerturbation::zero_offset)
      .def_readwrite("length_m", &JointPerturbation::length_m)
      .def_readwrite("scale", &JointPerturbation::scale);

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

}

// RobotModel's loaders: a URDF (a chain of it, from base_link to tip_link), its leaves, the presets.
void bind_robot_model_loaders(py::class_<RobotModel>& c) {
  c.def_static("from_urdf_file", &RobotModel::from_urdf_file, py::arg("path"), py::arg("base_link") = "",
               py::arg("tip_link") = "")
      .def_static("from_urdf_string", &RobotModel::from_urdf_string, py::arg("xml"),
                  py::arg("base_link") = "", py::arg("tip_link") = "", py::arg("source") = "<string>")
      .def_static("urdf_leaves", [](const std::string& xml, const std::string& base, const std::string& source) {
             py::list out;
             for (const UrdfLeaf& l : RobotModel::urdf_leaves(xml, base, source)) out.append(py::make_tuple(l.link, l.dof));
             return out;
           }, py::arg("xml"), py::arg("base_link") = "", py::arg("source") = "<string>",
           "The leaves below base_link (root when empty) of URDF text: [(link, moving joints to it)], in the file's order")
      .def_static("preset", &RobotModel::preset, py::arg("name"))
      .def_static("preset_names", &RobotModel::preset_names);
}

// RobotModel itself
py::class_<RobotModel> bind_robot_model_class(py::module_& m) {
  py::class_<RobotModel> c(m, "RobotModel");
  bind_robot_model_loaders(c);
  c.def_property_readonly("name", &RobotModel::name)
      .def_property_readonly("base_link", &RobotModel::base_link)
      .def_property_readonly("tip_link", &RobotModel::tip_link)
      .def_property_readonly("dof", &RobotModel::dof)
      .def_property_readonly("segments", &RobotModel::segments)
      .def_property_readonly("joint_names", &RobotModel::joint_names)
      .def_property_readonly("joint_columns", &RobotModel::joint_columns,
                             "The joints' columns in elmcal's files: j<i>_deg (rotation) or j<i>_mm (prismatic)")
      .def_property_readonly("joint_file_units", &RobotModel::joint_file_units,
                             "Per joint, file unit (deg or mm) -> SI (rad or m)")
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
  return c;
}

// ... and the chain's geometry over many configurations (what a plan's safety checks use)
void bind_robot_model_geometry(py::class_<RobotModel>& c) {
  c.def("link_points", [](const RobotModel& r, const Array& q) -> py::array {
             const py::ssize_t N = check_joint_array(q, r.dof(), "q");
             const py::ssize_t n = r.dof(), rows = std::max<py::ssize_t>(N, 1);
             Array out({rows, n + 2, py::ssize_t(3)});
             std::vector<Transform> F(static_cast<std::size_t>(n));
             std::vector<Vector3> ax(static_cast<std::size_t>(n));
             double* o = out.mutable_data();
             for (py::ssize_t i = 0; i < rows; ++i, o += 3 * (n + 2)) {
               const double* qi = q.data() + i * n;
               r.body_frames(qi, F.data(), ax.data());
               for (int c = 0; c < 3; ++c) o[c] = 0.0;
               for (py::ssize_t k = 0; k < n; ++k)
                 for (int c = 0; c < 3; ++c) o[3 * (k + 1) + c] = F[static_cast<std::size_t>(k)].translation()[c];
               const Vector3 tcp = r.fk_chain(Eigen::Map<const VectorX>(qi, n)) * r.T_flange_tcp().translation();
               for (int c = 0; c < 3; ++c) o[3 * (n + 1) + c] = tcp[c];
             }
             return out;
           }, py::arg("Q"),
           "The chain's points for joints Q (N, dof): (N, dof + 2, 3) [m] in the chain's root frame (no base "
           "transform): the root, each joint's frame origin, the TCP. Consecutive points bound the links.");
}

// Comau conventions (POS, configuration strings, frames)
void bind_comau(py::module_& m) {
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
}

// closed-form and numeric IK
void bind_ik(py::module_& m) {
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

}

// NumericIK and the reachability check
void bind_numeric_ik(py::module_& m) {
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

}

}  // namespace

void bind_kinematics(py::module_& m) {
  bind_robot_model(m);
  auto robot_model = bind_robot_model_class(m);
  bind_robot_model_geometry(robot_model);
  bind_comau(m);
  bind_ik(m);
  bind_numeric_ik(m);
}

}  // namespace elmcal::py_bind
