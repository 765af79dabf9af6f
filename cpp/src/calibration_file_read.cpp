// Reading the calibration file (elmcal-calibration, JSON): version 2 a function per section, version
// 1 (elmcal 0.1's Python calibrate), and the conversion of elmcal 0.1's error models (elmcal-model).
// Every error names the field.
#include "atomic_file.hpp"
#include "calibration_file_json.hpp"

#include <elmcal/elm/model_file.hpp>
#include <elmcal/kinematics/comau.hpp>

#include <algorithm>

namespace elmcal {

using detail::json;
using detail::Reader;

std::shared_ptr<const Calibration> Calibration::load(const std::string& path) {
  return from_json(detail::read_file(path, "calibration file"), "'" + path + "'");
}

namespace {

std::shared_ptr<const RobotModel> preset_by_digest(const std::string& digest) {
  for (const auto& name : RobotModel::preset_names()) {
    auto r = std::make_shared<const RobotModel>(RobotModel::preset(name));
    if (r->urdf_digest() == digest) return r;
  }
  return nullptr;
}


LearnedResidual read_residual(const Reader& r, const json& j, int dof, const std::string& path) {
  LearnedResidual res;
  const std::string in = r.str(r.at(j, "inputs", path), path + ".inputs");
  if (in == "joints_deg") res.inputs = ResidualInputs::Joints;
  else if (in == "point_mm") res.inputs = ResidualInputs::Point;
  else r.fail(path + ".inputs", "'" + in + "': expected joints_deg or point_mm");
  res.T_base_frame = r.transform(r.at(j, "T_base_frame_m", path), path + ".T_base_frame_m");
  res.elm = model_from_json(r.at(j, "model", path).dump(), nullptr, r.src + " field '" + path + ".model'");
  const std::string di = r.str(r.at(j, "domain_inputs", path), path + ".domain_inputs");
  if (di != "joints_deg" && di != "point_mm") r.fail(path + ".domain_inputs", "'" + di + "': expected joints_deg or point_mm");
  res.domain_inputs = di == "joints_deg" ? ResidualInputs::Joints : ResidualInputs::Point;
  if (j.contains("input_joints")) {
    const VectorX ij = r.vec(j["input_joints"], path + ".input_joints");
    for (Eigen::Index k = 0; k < ij.size(); ++k) {
      if (ij[k] != std::floor(ij[k]) || ij[k] < 0 || ij[k] >= std::max(dof, 0))
        r.fail(path + ".input_joints", "expected joint indices 0.." + std::to_string(dof - 1));
      res.input_joints.push_back(static_cast<int>(ij[k]));
    }
  }
  const json& d = r.at(j, "domain", path);
  const Eigen::Index n_dom = dof < 0 ? res.elm.n_inputs() : res.domain_inputs == ResidualInputs::Joints ? dof : 3;
  if (!d.is_null()) res.domain = r.domain(d, path + ".domain", n_dom);
  return res;
}

// Version 1 (written by the Python calibrate of elmcal 0.1): calibrated URDF, registration,
// an ELM residual in the base frame (joints or predicted xyz) and a joint-space domain.
std::shared_ptr<const Calibration> from_v1(const Reader& r, const json& j) {
  const json& robot = r.at(j, "robot", "");
  const std::string digest = r.str(r.at(robot, "nominal_urdf_digest", "robot"), "robot.nominal_urdf_digest");
  auto nominal = preset_by_digest(digest);
  if (!nominal)
    r.fail("robot.nominal_urdf_digest", "a version-1 file does not embed its nominal URDF and digest " + digest +
                                            " is no shipped preset: re-run elmcal calibrate to write version 2");
  const json& res = r.at(j, "residual", "");
  if (!res.is_null() && res.value("type", "") == "jacobian")
    r.fail("residual", "version 1's 'hybrid_jacobian' residual has no version-2 equivalent (joint harmonics replace "
                       "it): re-run elmcal calibrate");
  Calibration::Parts p;
  p.kind = r.str(r.at(j, "kind", ""), "kind");
  p.nominal_urdf = nominal->urdf();
  p.base_link = nominal->base_link();
  p.tip_link = nominal->tip_link();
  // The calibrated chain is stored as URDF: recover its joint parameters as origin deltas.
  const RobotModel cal = RobotModel::from_urdf_string(r.str(r.at(robot, "calibrated_urdf", "robot"), "robot.calibrated_urdf"),
                                                      nominal->base_link(), nominal->tip_link(),
                                                      r.src + " robot.calibrated_urdf");
  if (cal.dof() != nominal->dof()) r.fail("robot.calibrated_urdf", "has another number of joints than the nominal");
  for (int i = 0; i < nominal->dof(); ++i) {
    const Segment& a = nominal->joint(i);
    const Segment& b = cal.joint(i);
    const Vector3 dx = b.T_parent_joint.translation() - a.T_parent_joint.translation();
    const Matrix3 dR = a.T_parent_joint.linear().transpose() * b.T_parent_joint.linear();
    const Vector3 rpy(std::atan2(dR(2, 1), dR(2, 2)), -std::asin(std::max(-1.0, std::min(1.0, dR(2, 0)))),
                      std::atan2(dR(1, 0), dR(0, 0)));
    const char* ax[3] = {"x", "y", "z"};
    for (int k = 0; k < 3; ++k) {
      p.parameters.push_back({a.joint_name + ".origin_" + ax[k], "m", dx[k], 0, true, ""});
      p.parameters.push_back({a.joint_name + ".origin_r" + ax[k], "rad", rpy[k], 0, true, ""});
    }
  }
  const json& reg = r.at(j, "registration", "");
  p.T_meas_base = r.transform(r.at(reg, "T_meas_base", "registration"), "registration.T_meas_base");
  p.T_tip_tool.translation() = r.vec(r.at(reg, "p_tip_mm", "registration"), "registration.p_tip_mm", 3) * 1e-3;
  if (!res.is_null()) {
    LearnedResidual lr;
    const std::string in = res.value("inputs", "joints");
    lr.inputs = in == "xyz" ? ResidualInputs::Point : ResidualInputs::Joints;
    lr.elm = model_from_json(r.at(res, "model", "residual").dump(), nullptr, r.src + " field 'residual.model'");
    const json& d = r.at(j, "domain", "");
    if (!d.is_null()) lr.domain = r.domain(d, "domain", nominal->dof());
    p.residual = std::move(lr);
  }
  return Calibration::create(std::move(p));
}

// A correction: an object of kinematic parameter name: change [m or rad].
std::vector<ParamDelta> read_correction(const Reader& r, const json& corr, const std::string& where) {
  if (!corr.is_object()) r.fail(where, "expected an object of parameter name: value");
  std::vector<ParamDelta> out;
  for (auto it = corr.begin(); it != corr.end(); ++it) out.push_back({it.key(), r.num(it.value(), where + "." + it.key())});
  return out;
}

// kinematics.parameters[]: value_m / std_m or value_rad / std_rad; files of elmcal 0.2.0 and
// before: "value" and "std" with a "unit" field (or none: m).
std::vector<ParamEstimate> read_parameters(const Reader& r, const json& params) {
  if (!params.is_array()) r.fail("kinematics.parameters", "expected an array");
  std::vector<ParamEstimate> out;
  for (std::size_t i = 0; i < params.size(); ++i) {
    const std::string w = "kinematics.parameters[" + std::to_string(i) + "]";
    const json& q = params[i];
    ParamEstimate e;
    e.name = r.str(r.at(q, "name", w), w + ".name");
    e.unit = q.contains("value_rad") ? "rad" : q.contains("value_m") ? "m" : q.contains("value_ratio") ? "ratio"
             : q.contains("unit") ? r.str(q["unit"], w + ".unit") : "m";
    if (e.unit != "m" && e.unit != "rad" && e.unit != "ratio") r.fail(w + ".unit", "'" + e.unit + "' is not m, rad or ratio");
    const bool keyed = q.contains("value_" + e.unit);
    const std::string vk = keyed ? "value_" + e.unit : "value", sk = keyed ? "std_" + e.unit : "std";
    e.value = r.num(r.at(q, vk, w), w + "." + vk);
    e.std = r.num(r.at(q, sk, w), w + "." + sk);
    e.identified = r.boolean(r.at(q, "identified", w), w + ".identified");
    e.reason = r.str(r.at(q, "reason", w), w + ".reason");
    out.push_back(std::move(e));
  }
  return out;
}

// joint_errors.joints[i]: joint i's series, matched by its name (an entry moved by hand would apply
// to another joint).
JointHarmonics read_series(const Reader& r, const json& e, const std::string& w, std::size_t i,
                           const std::vector<std::string>& joint_names) {
  if (e.is_object() && e.contains("joint")) {
    const std::string nm = r.str(e["joint"], w + ".joint");
    if (nm != joint_names[i])
      r.fail(w + ".joint", "'" + nm + "' where joint " + std::to_string(i + 1) + " of the robot is '" + joint_names[i] +
                               "': the entries must follow the robot's joint order");
  }
  JointHarmonics h;
  h.harmonics = r.integer(r.at(e, "harmonics", w), w + ".harmonics", -1, 4096);
  if (h.harmonics < 0) return h;
  h.offset_rad = r.num(r.at(e, "offset_rad", w), w + ".offset_rad");
  h.sin_rad = r.vec(r.at(e, "sin_rad", w), w + ".sin_rad", h.harmonics);
  h.cos_rad = r.vec(r.at(e, "cos_rad", w), w + ".cos_rad", h.harmonics);
  const VectorX range = r.vec(r.at(e, "range_rad", w), w + ".range_rad", 2);
  h.lower_rad = range[0];
  h.upper_rad = range[1];
  if (e.contains("coverage_rad")) {  // elmcal 0.3: the fitted range + margin
    const json& cov = e["coverage_rad"];
    if (!cov.is_array()) r.fail(w + ".coverage_rad", "expected an array of [lower, upper] intervals");
    if (cov.size() > detail::kMaxCoverageIntervals)
      r.fail(w + ".coverage_rad", std::to_string(cov.size()) + " intervals: at most " +
                                      std::to_string(detail::kMaxCoverageIntervals));
    for (std::size_t k = 0; k < cov.size(); ++k) {
      const VectorX c = r.vec(cov[k], w + ".coverage_rad[" + std::to_string(k) + "]", 2);
      h.coverage_rad.push_back({c[0], c[1]});
    }
  }
  if (e.contains("correction")) h.correction = read_correction(r, e["correction"], w + ".correction");
  if (e.contains("fade_rad")) h.fade_rad = r.num(e["fade_rad"], w + ".fade_rad");
  return h;
}

// joint_errors.compliance: its terms by joint and body name (base_tilt_1/2 for the base's axes), its
// ranges (elmcal 0.4 and before: none, the compliance applied everywhere) and bound.
GravityCompliance read_compliance(const Reader& r, const json& c, const std::vector<std::string>& names) {
  const std::string w = "joint_errors.compliance";
  const int dof = static_cast<int>(names.size());
  GravityCompliance gc;
  gc.gravity_base = r.vec(r.at(c, "gravity_base", w), w + ".gravity_base", 3);
  const json& terms = r.at(c, "terms", w);
  if (!terms.is_array()) r.fail(w + ".terms", "expected an array");
  auto joint_index = [&](const json& v, const std::string& path, bool base) {
    const std::string n = r.str(v, path);
    if (base && n == "base_tilt_1") return dof;
    if (base && n == "base_tilt_2") return dof + 1;
    const auto it = std::find(names.begin(), names.end(), n);
    if (it == names.end()) r.fail(path, "'" + n + "' is no joint of the robot" + (base ? " (nor base_tilt_1, base_tilt_2)" : ""));
    return static_cast<int>(it - names.begin());
  };
  for (std::size_t k = 0; k < terms.size(); ++k) {
    const std::string tw = w + ".terms[" + std::to_string(k) + "]";
    ComplianceTerm t;
    t.joint = joint_index(r.at(terms[k], "joint", tw), tw + ".joint", true);
    t.body = joint_index(r.at(terms[k], "body", tw), tw + ".body", false);
    t.mass_rad_per_m = r.num(r.at(terms[k], "mass_rad_per_m", tw), tw + ".mass_rad_per_m");
    t.moment_rad = r.vec(r.at(terms[k], "moment_rad", tw), tw + ".moment_rad", 3);
    gc.terms.push_back(t);
  }
  if (c.contains("ranges")) {
    const json& rs = c["ranges"];
    if (!rs.is_array() || rs.size() > static_cast<std::size_t>(dof + 2))
      r.fail(w + ".ranges", "expected an array of at most " + std::to_string(dof + 2) + " ranges");
    for (std::size_t k = 0; k < rs.size(); ++k) {
      const std::string rw = w + ".ranges[" + std::to_string(k) + "]";
      ComplianceRange cr;
      cr.joint = joint_index(r.at(rs[k], "joint", rw), rw + ".joint", true);
      const VectorX d = r.vec(r.at(rs[k], "deflection_rad", rw), rw + ".deflection_rad", 2);
      cr.lower_rad = d[0];
      cr.upper_rad = d[1];
      cr.fade_rad = r.num(r.at(rs[k], "fade_rad", rw), rw + ".fade_rad");
      gc.ranges.push_back(cr);
    }
  }
  if (c.contains("bound_m")) gc.bound_m = r.num(c["bound_m"], w + ".bound_m");
  return gc;
}

// joint_errors: one series entry per joint (or none), the compliance, the term's correction
// (elmcal 0.4 and before: per series, joints[i].correction).
JointErrorModel read_joint_errors(const Reader& r, const json& je, const RobotModel& nominal) {
  const int dof = nominal.dof();
  const json& jj = r.at(je, "joints", "joint_errors");
  if (!jj.is_array() || (!jj.empty() && static_cast<int>(jj.size()) != dof))
    r.fail("joint_errors.joints", "expected " + std::to_string(dof) + " entries (one per joint) or none");
  const auto names = nominal.joint_names();
  std::vector<JointHarmonics> hs;
  for (std::size_t i = 0; i < jj.size(); ++i) hs.push_back(read_series(r, jj[i], "joint_errors.joints[" + std::to_string(i) + "]", i, names));
  GravityCompliance gc;
  if (je.contains("compliance") && !je["compliance"].is_null()) gc = read_compliance(r, je["compliance"], names);
  std::vector<ParamDelta> term_correction;
  if (je.contains("correction")) term_correction = read_correction(r, je["correction"], "joint_errors.correction");
  return JointErrorModel(std::move(hs), r.num(r.at(je, "margin_rad", "joint_errors"), "joint_errors.margin_rad"), std::move(gc),
                         std::move(term_correction));
}

CalibrationCell read_cell(const Reader& r, const json& c) {
  CalibrationCell cell;
  const std::string tf = r.str(r.at(c, "targets_frame", "cell"), "cell.targets_frame");
  if (tf != "measurement" && tf != "user") r.fail("cell.targets_frame", "'" + tf + "': expected measurement or user");
  cell.targets_in_measurement_frame = tf == "measurement";
  cell.T_base_uframe = r.transform(r.at(c, "T_base_uframe_m", "cell"), "cell.T_base_uframe_m");
  cell.cnfg = r.str(r.at(c, "cnfg", "cell"), "cell.cnfg");
  try {
    comau::parse_cnfg(cell.cnfg);  // the flags a controller would be sent
  } catch (const Error& e) {
    r.fail("cell.cnfg", e.what());
  }
  cell.orientation_zyz_deg = r.vec(r.at(c, "orientation_zyz_deg", "cell"), "cell.orientation_zyz_deg", 3);
  if (!(cell.orientation_zyz_deg.cwiseAbs().maxCoeff() <= detail::kMaxAbsDeg))
    r.fail("cell.orientation_zyz_deg", "an angle beyond +-1e5 deg");
  return cell;
}

// reference_joints_rad (elmcal 0.3 and before: none).
MatrixX read_reference_joints(const Reader& r, const json& rj, int dof) {
  if (!rj.is_array()) r.fail("reference_joints_rad", "expected an array of joint vectors");
  if (rj.size() > detail::kMaxReferences)
    r.fail("reference_joints_rad", std::to_string(rj.size()) + " configurations: at most " +
                                       std::to_string(detail::kMaxReferences) + " (searched per target without a seed)");
  MatrixX out(static_cast<Eigen::Index>(rj.size()), dof);
  for (std::size_t i = 0; i < rj.size(); ++i)
    out.row(static_cast<Eigen::Index>(i)) = r.vec(rj[i], "reference_joints_rad[" + std::to_string(i) + "]", dof).transpose();
  return out;
}

// The report section, checked and kept as text.
std::string read_report(const Reader& r, const json& j) {
  if (j.contains("report")) detail::check_report(r, j["report"]);
  return j.contains("report") && !j["report"].is_null() ? j["report"].dump() : "{}";
}

// robot.dof and robot.joint_names, where the file gives them, are the embedded URDF's.
void check_robot_fields(const Reader& r, const json& robot, const RobotModel& nominal) {
  if (robot.contains("dof") && r.integer(robot["dof"], "robot.dof", 0, 1 << 20) != nominal.dof())
    r.fail("robot.dof", "does not match the embedded URDF's " + std::to_string(nominal.dof()) + " joints");
  if (robot.contains("joint_names")) {
    const json& jn = robot["joint_names"];
    const auto names = nominal.joint_names();
    if (!jn.is_array() || jn.size() != names.size())
      r.fail("robot.joint_names", "expected the embedded URDF's " + std::to_string(names.size()) + " joint names");
    for (std::size_t i = 0; i < names.size(); ++i)
      if (r.str(jn[i], "robot.joint_names[" + std::to_string(i) + "]") != names[i])
        r.fail("robot.joint_names[" + std::to_string(i) + "]", "'" + jn[i].get<std::string>() + "' where the embedded URDF's joint " +
                                                                  std::to_string(i + 1) + " is '" + names[i] + "'");
  }
}

// The format and version; version 1 and elmcal-model files answered here.
int read_version(const Reader& r, const json& j) {
  if (!j.is_object() || !j.contains("format")) r.fail("", "not an elmcal calibration file (no 'format' field)");
  const std::string fmt = r.str(j["format"], "format");
  if (fmt == "elmcal-model")
    r.fail("format", "this is an error model of 'elmcal fit' (format elmcal-model), not a calibration: give the "
                     "robot and cell it belongs to (Calibration::from_model_file), or re-run 'elmcal fit' to write a "
                     "calibration file");
  if (fmt != detail::kCalibrationFormat) r.fail("format", "'" + fmt + "': expected '" + detail::kCalibrationFormat + "'");
  const int version = r.integer(r.at(j, "version", ""), "version", 0, 1000000);
  if (version != 1 && version != kCalibrationFormatVersion)
    r.fail("version", std::to_string(version) + " is not supported (this build reads 1 and 2)");
  return version;
}

}  // namespace

std::shared_ptr<const Calibration> Calibration::from_json(const std::string& text, const std::string& src) {
  const Reader r{src};
  const json j = detail::parse_json(text, "calibration file " + src);
  try {
    if (read_version(r, j) == 1) return from_v1(r, j);
    Parts p;
    p.kind = r.str(r.at(j, "kind", ""), "kind");
    const json& robot = r.at(j, "robot", "");
    if (robot.is_null()) {  // an error model without a robot: its residual and nothing else
      const json& res = r.at(j, "residual", "");
      if (res.is_null()) r.fail("residual", "a file without a robot must hold an error model");
      p.residual = read_residual(r, res, -1, "residual");
      p.report_json = read_report(r, j);
      detail::check_plausible(r, p);
      return create(std::move(p));
    }
    p.nominal_urdf = r.str(r.at(robot, "nominal_urdf", "robot"), "robot.nominal_urdf");
    p.base_link = r.str(r.at(robot, "base_link", "robot"), "robot.base_link");
    p.tip_link = r.str(r.at(robot, "tip_link", "robot"), "robot.tip_link");
    const std::string digest = r.str(r.at(robot, "nominal_urdf_digest", "robot"), "robot.nominal_urdf_digest");
    p.parameters = read_parameters(r, r.at(r.at(j, "kinematics", ""), "parameters", "kinematics"));
    const json& reg = r.at(j, "registration", "");
    p.T_meas_base = r.transform(r.at(reg, "T_meas_base_m", "registration"), "registration.T_meas_base_m");
    p.T_tip_tool = r.transform(r.at(reg, "T_tip_tool_m", "registration"), "registration.T_tip_tool_m");
    if (const auto it = reg.find("other_points_m"); it != reg.end()) {
      if (!it->is_array() || it->size() > detail::kMaxOtherPoints)
        r.fail("registration.other_points_m", "expected an array of at most " + std::to_string(detail::kMaxOtherPoints) + " points");
      for (std::size_t i = 0; i < it->size(); ++i)
        p.other_points.push_back(r.vec((*it)[i], "registration.other_points_m[" + std::to_string(i) + "]", 3));
    }
    // The nominal robot first: its dof sizes what follows.
    const RobotModel nominal = RobotModel::from_urdf_string(p.nominal_urdf, p.base_link, p.tip_link, src + " robot.nominal_urdf");
    if (nominal.urdf_digest() != digest)
      r.fail("robot.nominal_urdf_digest", digest + " does not match the embedded URDF (" + nominal.urdf_digest() +
                                               "): the file was edited or is corrupt");
    check_robot_fields(r, robot, nominal);
    p.joint_errors = read_joint_errors(r, r.at(j, "joint_errors", ""), nominal);
    const json& res = r.at(j, "residual", "");
    if (!res.is_null()) p.residual = read_residual(r, res, nominal.dof(), "residual");
    p.cell = read_cell(r, r.at(j, "cell", ""));
    if (j.contains("reference_joints_rad")) p.reference_joints = read_reference_joints(r, j["reference_joints_rad"], nominal.dof());
    p.report_json = read_report(r, j);
    detail::check_plausible(r, p);
    auto cal = create(std::move(p));
    detail::check_predictions(r, *cal);
    return cal;
  } catch (const json::exception& e) {
    throw InputError("calibration file " + src + ": malformed: " + e.what());
  } catch (const UrdfError& e) {
    throw InputError("calibration file " + src + ": " + e.what());
  }
}

std::shared_ptr<const Calibration> Calibration::from_model_file(const std::string& path, const RobotModel& nominal,
                                                                const CalibrationCell& cell, const Transform& T_flange_tcp) {
  ModelMeta meta;
  Elm elm = load_model(path, &meta);
  const std::string src = "model file '" + path + "'";
  if (!meta.robot_urdf_digest.empty() && meta.robot_urdf_digest != nominal.urdf_digest())
    throw InputError(src + " belongs to robot '" + meta.robot_name + "' (URDF digest " + meta.robot_urdf_digest +
                     "), not to '" + nominal.name() + "' (digest " + nominal.urdf_digest() + ")");
  if (meta.inputs.empty() || meta.outputs.size() != 3) throw InputError(src + ": expected named inputs and 3 outputs");
  for (const auto& o : meta.outputs)
    if (o.size() < 3 || o.compare(o.size() - 3, 3, "_mm") != 0)
      throw InputError(src + ": output '" + o + "': only error models in mm (dx_mm, dy_mm, dz_mm) convert");
  const bool joints = meta.inputs[0].size() > 1 && meta.inputs[0][0] == 'j';
  const std::string want = joints ? "_deg" : "_mm";
  for (const auto& n : meta.inputs)
    if (n.size() < want.size() || n.compare(n.size() - want.size(), want.size(), want) != 0)
      throw InputError(src + ": input '" + n + "': expected every input in " + want);
  const json extra = json::parse(meta.extra_json);
  Domain domain;
  if (extra.contains("domain")) domain = Reader{src}.domain(extra["domain"], "extra.domain", elm.n_inputs());
  return from_error_model(std::move(elm), joints ? ResidualInputs::Joints : ResidualInputs::Point, std::move(domain),
                          nominal, cell, T_flange_tcp);
}

}  // namespace elmcal
