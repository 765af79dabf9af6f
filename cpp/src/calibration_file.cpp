// The calibration file (elmcal-calibration, JSON): writing version 2, reading versions 2 and 1,
// and the conversion of elmcal 0.1's error models (elmcal-model). Every error names the field.
#include "atomic_file.hpp"
#include "json_read.hpp"

#include <elmcal/calibration/calibration.hpp>
#include <elmcal/core/error.hpp>
#include <elmcal/elm/model_file.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <sstream>

namespace elmcal {

using json = nlohmann::json;

namespace {

constexpr const char* kFormat = "elmcal-calibration";

json transform_json(const Transform& T) {
  json rows = json::array();
  for (int r = 0; r < 4; ++r) rows.push_back({T(r, 0), T(r, 1), T(r, 2), T(r, 3)});
  return rows;
}

json vec_json(const Eigen::Ref<const VectorX>& v) {
  json a = json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) a.push_back(v[i]);
  return a;
}

json domain_json(const Domain& d) {
  json s = json::array();
  for (Eigen::Index i = 0; i < d.samples.rows(); ++i) s.push_back(vec_json(d.samples.row(i).transpose()));
  return {{"lower", vec_json(d.lower)}, {"upper", vec_json(d.upper)}, {"samples", s}, {"max_distance", d.max_distance}};
}

// Reads fields with errors that name the file and the field.
struct Reader {
  std::string src;
  [[noreturn]] void fail(const std::string& path, const std::string& what) const {
    throw InputError("calibration file " + src + ": " + (path.empty() ? "" : "field '" + path + "': ") + what);
  }
  const json& at(const json& j, const std::string& key, const std::string& path) const {
    if (!j.is_object()) fail(path, "expected an object");
    auto it = j.find(key);
    if (it == j.end()) fail(path.empty() ? key : path + "." + key, "missing");
    return *it;
  }
  double num(const json& j, const std::string& path) const {
    if (!j.is_number()) fail(path, "expected a number, got " + std::string(j.type_name()));
    const double v = j.get<double>();
    if (!std::isfinite(v)) fail(path, "not finite");
    return v;
  }
  std::string str(const json& j, const std::string& path) const {
    if (!j.is_string()) fail(path, "expected a string, got " + std::string(j.type_name()));
    return j.get<std::string>();
  }
  bool boolean(const json& j, const std::string& path) const {
    if (!j.is_boolean()) fail(path, "expected true or false");
    return j.get<bool>();
  }
  int integer(const json& j, const std::string& path, int lo, int hi) const {
    const double v = num(j, path);
    if (v != std::floor(v) || v < lo || v > hi)
      fail(path, "expected a whole number in " + std::to_string(lo) + ".." + std::to_string(hi));
    return static_cast<int>(v);
  }
  VectorX vec(const json& j, const std::string& path, Eigen::Index n = -1) const {
    if (!j.is_array()) fail(path, "expected an array");
    if (n >= 0 && static_cast<Eigen::Index>(j.size()) != n)
      fail(path, "expected " + std::to_string(n) + " values, got " + std::to_string(j.size()));
    VectorX v(static_cast<Eigen::Index>(j.size()));
    for (std::size_t i = 0; i < j.size(); ++i) v[static_cast<Eigen::Index>(i)] = num(j[i], path + "[" + std::to_string(i) + "]");
    return v;
  }
  Transform transform(const json& j, const std::string& path) const {
    if (!j.is_array() || j.size() != 4) fail(path, "expected a 4 x 4 matrix");
    Eigen::Matrix4d M;
    for (int r = 0; r < 4; ++r) M.row(r) = vec(j[static_cast<std::size_t>(r)], path, 4).transpose();
    const Matrix3 R = M.topLeftCorner<3, 3>();
    if ((R.transpose() * R - Matrix3::Identity()).norm() > 1e-6 || R.determinant() < 0 ||
        (M.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).norm() > 1e-12)
      fail(path, "not a rigid transform (rotation part not orthonormal, or last row not 0 0 0 1)");
    Transform T = Transform::Identity();
    T.linear() = R;
    T.translation() = M.topRightCorner<3, 1>();
    return T;
  }
  Domain domain(const json& j, const std::string& path, Eigen::Index n) const {
    Domain d;
    d.lower = vec(at(j, "lower", path), path + ".lower", n);
    d.upper = vec(at(j, "upper", path), path + ".upper", n);
    const json& s = at(j, "samples", path);
    if (!s.is_array()) fail(path + ".samples", "expected an array of rows");
    d.samples.resize(static_cast<Eigen::Index>(s.size()), n);
    for (std::size_t i = 0; i < s.size(); ++i)
      d.samples.row(static_cast<Eigen::Index>(i)) = vec(s[i], path + ".samples[" + std::to_string(i) + "]", n).transpose();
    d.max_distance = num(at(j, "max_distance", path), path + ".max_distance");
    if (d.max_distance < 0) fail(path + ".max_distance", "must be >= 0");
    return d;
  }
};

std::shared_ptr<const RobotModel> preset_by_digest(const std::string& digest) {
  for (const auto& name : RobotModel::preset_names()) {
    auto r = std::make_shared<const RobotModel>(RobotModel::preset(name));
    if (r->urdf_digest() == digest) return r;
  }
  return nullptr;
}


}  // namespace

std::string Calibration::to_json() const {
  json params = json::array();
  for (const auto& p : p_.parameters)  // the unit in the keys: value_m / std_m or value_rad / std_rad
    params.push_back({{"name", p.name}, {"value_" + p.unit, p.value}, {"std_" + p.unit, p.std},
                      {"identified", p.identified}, {"reason", p.reason}});
  json joints = json::array();
  const auto names = nominal_ ? nominal_->joint_names() : std::vector<std::string>{};
  for (std::size_t j = 0; j < p_.joint_errors.joints().size(); ++j) {
    const JointHarmonics& h = p_.joint_errors.joints()[j];
    json e = {{"joint", names[j]}, {"harmonics", h.harmonics}};
    if (h.harmonics >= 0) {
      e["offset_rad"] = h.offset_rad;
      e["sin_rad"] = vec_json(h.sin_rad);
      e["cos_rad"] = vec_json(h.cos_rad);
      e["range_rad"] = {h.lower_rad, h.upper_rad};
      json cov = json::array();
      for (const auto& c : h.coverage_rad) cov.push_back({c[0], c[1]});
      e["coverage_rad"] = cov;
      json corr = json::object();
      for (const auto& d : h.correction) corr[d.name] = d.value;
      e["correction"] = corr;
      e["fade_rad"] = h.fade_rad;
    }
    joints.push_back(e);
  }
  json term_correction = json::object();
  for (const auto& d : p_.joint_errors.correction()) term_correction[d.name] = d.value;
  const GravityCompliance& gc = p_.joint_errors.compliance();
  json compliance = nullptr;
  if (!gc.empty()) {
    json terms = json::array();
    auto joint_name = [&](int j) {
      return j < dof() ? names[static_cast<std::size_t>(j)] : "base_tilt_" + std::to_string(j - dof() + 1);
    };
    for (const auto& t : gc.terms)
      terms.push_back({{"joint", joint_name(t.joint)}, {"body", names[static_cast<std::size_t>(t.body)]},
                       {"mass_rad_per_m", t.mass_rad_per_m}, {"moment_rad", vec_json(t.moment_rad)}});
    json ranges = json::array();
    for (const auto& r : gc.ranges)
      ranges.push_back({{"joint", joint_name(r.joint)}, {"deflection_rad", {r.lower_rad, r.upper_rad}}, {"fade_rad", r.fade_rad}});
    compliance = {{"gravity_base", vec_json(gc.gravity_base)}, {"terms", terms}, {"ranges", ranges}, {"bound_m", gc.bound_m}};
  }
  json residual = nullptr;
  if (p_.residual) {
    const LearnedResidual& r = *p_.residual;
    ModelMeta meta;
    for (int i = 0; i < r.elm.n_inputs(); ++i)
      meta.inputs.push_back(r.inputs == ResidualInputs::Joints ? "j" + std::to_string(i + 1) + "_deg"
                                                               : std::string(1, "xyz"[i]) + "_mm");
    if (r.inputs == ResidualInputs::Joints && !r.input_joints.empty()) {
      meta.inputs.clear();
      for (int j : r.input_joints) meta.inputs.push_back("j" + std::to_string(j + 1) + "_deg");
    }
    meta.outputs = {"dx_mm", "dy_mm", "dz_mm"};
    meta.created = "-";
    residual = {{"inputs", residual_inputs_name(r.inputs)}, {"T_base_frame_m", transform_json(r.T_base_frame)},
                {"model", json::parse(model_to_json(r.elm, meta))},
                {"domain", r.domain.empty() ? json(nullptr) : domain_json(r.domain)},
                {"domain_inputs", residual_inputs_name(r.domain_inputs)}, {"input_joints", r.input_joints}};
  }
  const auto& c = p_.cell;
  json j = {{"format", kFormat},
            {"version", kCalibrationFormatVersion},
            {"kind", p_.kind},
            {"created", detail::now_utc()},
            {"robot", nominal_ ? json{{"name", nominal_->name()}, {"base_link", nominal_->base_link()},
                                      {"tip_link", nominal_->tip_link()}, {"dof", dof()}, {"joint_names", names},
                                      {"nominal_urdf_digest", digest_}, {"nominal_urdf", p_.nominal_urdf}}
                               : json(nullptr)},
            {"kinematics", {{"parameters", params}}},
            {"registration", {{"T_meas_base_m", transform_json(p_.T_meas_base)},
                              {"T_tip_tool_m", transform_json(p_.T_tip_tool)}}},
            {"joint_errors", {{"margin_rad", p_.joint_errors.margin_rad()}, {"joints", joints}, {"compliance", compliance},
                              {"correction", term_correction}}},
            {"residual", residual},
            {"cell", {{"targets_frame", c.targets_in_measurement_frame ? "measurement" : "user"},
                      {"T_base_uframe_m", transform_json(c.T_base_uframe)},
                      {"cnfg", c.cnfg},
                      {"orientation_zyz_deg", vec_json(c.orientation_zyz_deg)}}},
            {"reference_joints_rad", [&] {
               json a = json::array();
               for (Eigen::Index i = 0; i < p_.reference_joints.rows(); ++i) a.push_back(vec_json(p_.reference_joints.row(i).transpose()));
               return a;
             }()},
            {"report", json::parse(p_.report_json)}};
  return j.dump(1);
}

void Calibration::save(const std::string& path) const { detail::write_file_atomic(path, to_json(), "calibration file"); }

std::shared_ptr<const Calibration> Calibration::load(const std::string& path) {
  return from_json(detail::read_file(path, "calibration file"), "'" + path + "'");
}

namespace {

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

// The report section (how the calibration was made): the fields a report shows, each of the type
// it must have. Unknown fields are kept as they are (a later elmcal may add some).
void check_report(const Reader& r, const json& rep) {
  if (rep.is_null()) return;
  if (!rep.is_object()) r.fail("report", "expected an object, got " + std::string(rep.type_name()));
  auto obj = [&](const json& j, const std::string& path) {
    if (!j.is_object()) r.fail(path, "expected an object, got " + std::string(j.type_name()));
  };
  auto num = [&](const json& j, const std::string& path) { r.num(j, path); };
  auto text = [&](const json& j, const std::string& key, const std::string& path) {
    if (j.contains(key)) r.str(j[key], path + "." + key);
  };
  auto numbers_of = [&](const json& j, const std::string& path) {  // an object whose *_mm, *_s, ... are numbers
    obj(j, path);
    for (auto it = j.begin(); it != j.end(); ++it) {
      const std::string& k = it.key();
      if (!(k.size() > 3 && (k.compare(k.size() - 3, 3, "_mm") == 0 || k.compare(k.size() - 2, 2, "_s") == 0))) continue;
      if (it.value().is_object())  // a table of figures by name (folds_mean_mm)
        for (auto f = it.value().begin(); f != it.value().end(); ++f) num(f.value(), path + "." + k + "." + f.key());
      else
        num(it.value(), path + "." + k);
    }
  };
  for (const char* table : {"cv", "holdout"})
    if (rep.contains(table)) {
      obj(rep[table], std::string("report.") + table);
      for (auto it = rep[table].begin(); it != rep[table].end(); ++it)
        numbers_of(it.value(), std::string("report.") + table + "." + it.key());
    }
  for (const char* k : {"chosen", "reason", "data"}) text(rep, k, "report");
  for (const char* k : {"n", "k", "n_holdout", "holdout_every"})
    if (rep.contains(k)) r.integer(rep[k], std::string("report.") + k, 0, 1 << 30);
  if (rep.contains("identification")) {
    const json& id = rep["identification"];
    numbers_of(id, "report.identification");
    for (const char* k : {"rank", "outliers"})
      if (id.contains(k)) r.integer(id[k], std::string("report.identification.") + k, 0, 1 << 30);
    for (const char* k : {"observability_index", "condition_number"})
      if (id.contains(k)) num(id[k], std::string("report.identification.") + k);
    if (id.contains("correlations")) {
      const json& c = id["correlations"];
      if (!c.is_array()) r.fail("report.identification.correlations", "expected an array");
      for (std::size_t i = 0; i < c.size(); ++i) {
        const std::string w = "report.identification.correlations[" + std::to_string(i) + "]";
        obj(c[i], w);
        r.str(r.at(c[i], "a", w), w + ".a");
        r.str(r.at(c[i], "b", w), w + ".b");
        num(r.at(c[i], "r", w), w + ".r");
      }
    }
  }
  if (rep.contains("joint_errors")) {
    const json& je = rep["joint_errors"];
    numbers_of(je, "report.joint_errors");
    if (je.contains("harmonics")) r.integer(je["harmonics"], "report.joint_errors.harmonics", -1, 4096);
    if (je.contains("joints")) r.vec(je["joints"], "report.joint_errors.joints");
    text(je, "parts", "report.joint_errors");
  }
  if (rep.contains("folds")) {
    const json& f = rep["folds"];
    if (!f.is_array()) r.fail("report.folds", "expected an array");
    for (std::size_t i = 0; i < f.size(); ++i) {
      const std::string w = "report.folds[" + std::to_string(i) + "]";
      obj(f[i], w);
      r.str(r.at(f[i], "name", w), w + ".name");
      r.boolean(r.at(f[i], "blocked", w), w + ".blocked");
    }
  }
}

// Physical plausibility of what a calibration says (a file can be valid JSON and still nonsense):
// parameter changes within +-0.1 m and +-2 pi, standard errors >= 0, the registration within 100 m,
// the measured point within 10 m of the tip.
void check_plausible(const Reader& r, const Calibration::Parts& p) {
  for (std::size_t i = 0; i < p.parameters.size(); ++i) {
    const ParamEstimate& e = p.parameters[i];
    const std::string w = "kinematics.parameters[" + std::to_string(i) + "] (" + e.name + ")";
    const bool m = e.unit == "m";
    const double bound = m ? 0.1 : 2 * M_PI;
    if (!(std::abs(e.value) <= bound))
      r.fail(w, "a change of " + std::to_string(e.value) + (m ? " m" : " rad") + " is beyond any calibration (|value| <= " +
                    (m ? std::string("0.1 m") : std::string("2 pi rad")) + ")");
    if (!(e.std >= 0)) r.fail(w, "a standard error must be >= 0");
  }
  if (!(p.T_meas_base.translation().norm() <= 100.0))
    r.fail("registration.T_meas_base_m", "the tracker is " + std::to_string(p.T_meas_base.translation().norm()) +
                                             " m from the robot: beyond 100 m no tracker measures");
  if (!(p.T_tip_tool.translation().norm() <= 10.0))
    r.fail("registration.T_tip_tool_m", "the measured point is " + std::to_string(p.T_tip_tool.translation().norm()) +
                                            " m from the tip link: beyond 10 m");
  for (std::size_t j = 0; j < p.joint_errors.joints().size(); ++j) {
    const JointHarmonics& h = p.joint_errors.joints()[j];
    if (h.harmonics < 0) continue;
    const double big = std::max({std::abs(h.offset_rad), h.sin_rad.size() ? h.sin_rad.cwiseAbs().maxCoeff() : 0.0,
                                 h.cos_rad.size() ? h.cos_rad.cwiseAbs().maxCoeff() : 0.0});
    if (!(big <= 0.1))
      r.fail("joint_errors.joints[" + std::to_string(j) + "]", "a coefficient of " + std::to_string(big) +
                                                                     " rad: no gear errs by more than 0.1 rad");
  }
  for (std::size_t k = 0; k < p.joint_errors.compliance().terms.size(); ++k) {
    const ComplianceTerm& t = p.joint_errors.compliance().terms[k];
    if (!(std::abs(t.mass_rad_per_m) <= 1.0 && t.moment_rad.cwiseAbs().maxCoeff() <= 1.0))
      r.fail("joint_errors.compliance.terms[" + std::to_string(k) + "]", "a deflection coefficient beyond 1 rad (per m)");
  }
  if (p.residual && !p.residual->domain.empty()) {
    const Domain& d = p.residual->domain;
    for (Eigen::Index i = 0; i < d.lower.size(); ++i)
      if (!(d.lower[i] <= d.upper[i]))
        r.fail("residual.domain", "input " + std::to_string(i + 1) + ": lower " + std::to_string(d.lower[i]) +
                                      " above upper " + std::to_string(d.upper[i]));
    if (d.max_distance > 0 && d.samples.rows() == 0)
      r.fail("residual.domain.samples", "empty, but max_distance > 0 needs the samples it is measured from");
  }
}

// What the parts mean together: at the configurations the file knows (its reference joints, the
// residual's domain samples and bounds, the middle of the joint limits) the calibrated point must
// lie within kMaxCorrection of the nominal's -- a file that moves the tool by more is no calibration
// (a weight or coefficient edited beyond reason), whatever each field says alone.
constexpr double kMaxCorrection_m = 0.1;

void check_predictions(const Reader& r, const Calibration& cal) {
  if (cal.robot_free()) return;
  const RobotModel& nom = cal.nominal();
  const int dof = nom.dof();
  std::vector<VectorX> qs;
  const VectorX lo = nom.lower_limits(), hi = nom.upper_limits();
  VectorX mid(dof);
  for (int j = 0; j < dof; ++j)
    mid[j] = std::isfinite(lo[j]) && std::isfinite(hi[j]) ? 0.5 * (lo[j] + hi[j]) : 0.0;
  qs.push_back(mid);
  for (Eigen::Index i = 0; i < cal.reference_joints().rows(); ++i) qs.push_back(cal.reference_joints().row(i).transpose());
  if (const auto& res = cal.residual(); res && !res->domain.empty() && res->domain_inputs == ResidualInputs::Joints &&
                                         res->domain.lower.size() == dof) {
    const double rad = M_PI / 180.0;
    qs.push_back(res->domain.lower * rad);
    qs.push_back(res->domain.upper * rad);
    qs.push_back(0.5 * (res->domain.lower + res->domain.upper) * rad);
    for (Eigen::Index i = 0; i < res->domain.samples.rows() && i < 500; ++i)
      qs.push_back(res->domain.samples.row(i).transpose() * rad);
  }
  for (const VectorX& q : qs) {
    if (!q.allFinite()) continue;
    const Vector3 nominal = nom.fk_chain(q) * cal.T_tip_tool().translation();
    for (const DomainPolicy policy : {DomainPolicy::Skip, DomainPolicy::Clamp}) {
      const Vector3 p = cal.predict_base(q.data(), policy);
      const double d = (p - nominal).norm();
      if (!(d <= kMaxCorrection_m)) {
        std::ostringstream os;
        os << "the calibrated point lies " << d << " m from the nominal's at joints [";
        for (int j = 0; j < dof; ++j) os << (j ? ", " : "") << q[j] * 180.0 / M_PI;
        os << "] deg: beyond " << kMaxCorrection_m << " m no calibration corrects (a coefficient or weight is "
           << "beyond reason)";
        r.fail("", os.str());
      }
    }
  }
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
    e.unit = q.contains("value_rad") ? "rad" : q.contains("value_m") ? "m"
             : q.contains("unit") ? r.str(q["unit"], w + ".unit") : "m";
    if (e.unit != "m" && e.unit != "rad") r.fail(w + ".unit", "'" + e.unit + "' is not m or rad");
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

}  // namespace

std::shared_ptr<const Calibration> Calibration::from_json(const std::string& text, const std::string& src) {
  const Reader r{src};
  const json j = detail::parse_json(text, "calibration file " + src);
  try {
    if (!j.is_object() || !j.contains("format")) r.fail("", "not an elmcal calibration file (no 'format' field)");
    const std::string fmt = r.str(j["format"], "format");
    if (fmt == "elmcal-model")
      r.fail("format", "this is an error model of 'elmcal fit' (format elmcal-model), not a calibration: give the "
                       "robot and cell it belongs to (Calibration::from_model_file), or re-run 'elmcal fit' to write a "
                       "calibration file");
    if (fmt != kFormat) r.fail("format", "'" + fmt + "': expected '" + kFormat + "'");
    const int version = r.integer(r.at(j, "version", ""), "version", 0, 1000000);
    if (version == 1) return from_v1(r, j);
    if (version != kCalibrationFormatVersion)
      r.fail("version", std::to_string(version) + " is not supported (this build reads 1 and 2)");
    Parts p;
    p.kind = r.str(r.at(j, "kind", ""), "kind");
    const json& robot = r.at(j, "robot", "");
    if (robot.is_null()) {  // an error model without a robot: its residual and nothing else
      const json& res = r.at(j, "residual", "");
      if (res.is_null()) r.fail("residual", "a file without a robot must hold an error model");
      p.residual = read_residual(r, res, -1, "residual");
      if (j.contains("report")) check_report(r, j["report"]);
      p.report_json = j.contains("report") && !j["report"].is_null() ? j["report"].dump() : "{}";
      check_plausible(r, p);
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
    // The nominal robot first: its dof sizes what follows.
    const RobotModel nominal = RobotModel::from_urdf_string(p.nominal_urdf, p.base_link, p.tip_link, src + " robot.nominal_urdf");
    if (nominal.urdf_digest() != digest)
      r.fail("robot.nominal_urdf_digest", digest + " does not match the embedded URDF (" + nominal.urdf_digest() +
                                               "): the file was edited or is corrupt");
    const int dof = nominal.dof();
    const json& je = r.at(j, "joint_errors", "");
    const json& jj = r.at(je, "joints", "joint_errors");
    if (!jj.is_array() || (!jj.empty() && static_cast<int>(jj.size()) != dof))
      r.fail("joint_errors.joints", "expected " + std::to_string(dof) + " entries (one per joint) or none");
    std::vector<JointHarmonics> hs;
    const auto joint_names = nominal.joint_names();
    for (std::size_t i = 0; i < jj.size(); ++i) {
      const std::string w = "joint_errors.joints[" + std::to_string(i) + "]";
      // entry i is joint i's: matched by its name (an entry moved by hand would apply to another joint)
      if (jj[i].is_object() && jj[i].contains("joint")) {
        const std::string nm = r.str(jj[i]["joint"], w + ".joint");
        if (nm != joint_names[i])
          r.fail(w + ".joint", "'" + nm + "' where joint " + std::to_string(i + 1) + " of the robot is '" + joint_names[i] +
                                   "': the entries must follow the robot's joint order");
      }
      JointHarmonics h;
      h.harmonics = r.integer(r.at(jj[i], "harmonics", w), w + ".harmonics", -1, 4096);
      if (h.harmonics >= 0) {
        h.offset_rad = r.num(r.at(jj[i], "offset_rad", w), w + ".offset_rad");
        h.sin_rad = r.vec(r.at(jj[i], "sin_rad", w), w + ".sin_rad", h.harmonics);
        h.cos_rad = r.vec(r.at(jj[i], "cos_rad", w), w + ".cos_rad", h.harmonics);
        const VectorX range = r.vec(r.at(jj[i], "range_rad", w), w + ".range_rad", 2);
        h.lower_rad = range[0];
        h.upper_rad = range[1];
        if (jj[i].contains("coverage_rad")) {  // elmcal 0.3: the fitted range + margin
          const json& cov = jj[i]["coverage_rad"];
          if (!cov.is_array()) r.fail(w + ".coverage_rad", "expected an array of [lower, upper] intervals");
          for (std::size_t k = 0; k < cov.size(); ++k) {
            const VectorX c = r.vec(cov[k], w + ".coverage_rad[" + std::to_string(k) + "]", 2);
            h.coverage_rad.push_back({c[0], c[1]});
          }
        }
        if (jj[i].contains("correction")) h.correction = read_correction(r, jj[i]["correction"], w + ".correction");
        if (jj[i].contains("fade_rad")) h.fade_rad = r.num(jj[i]["fade_rad"], w + ".fade_rad");
      }
      hs.push_back(h);
    }
    GravityCompliance gc;
    if (je.contains("compliance") && !je["compliance"].is_null()) {
      const json& c = je["compliance"];
      const std::string w = "joint_errors.compliance";
      gc.gravity_base = r.vec(r.at(c, "gravity_base", w), w + ".gravity_base", 3);
      const json& terms = r.at(c, "terms", w);
      if (!terms.is_array()) r.fail(w + ".terms", "expected an array");
      const auto names = nominal.joint_names();
      auto joint_index = [&](const json& v, const std::string& path, bool base) {
        const std::string n = r.str(v, path);
        if (base && n == "base_tilt_1") return dof;
        if (base && n == "base_tilt_2") return dof + 1;
        const auto it = std::find(names.begin(), names.end(), n);
        if (it == names.end())
          r.fail(path, "'" + n + "' is no joint of the robot" + (base ? " (nor base_tilt_1, base_tilt_2)" : ""));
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
      if (c.contains("ranges")) {  // elmcal 0.4 and before: none (the compliance applies everywhere)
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
    }
    std::vector<ParamDelta> term_correction;  // elmcal 0.4 and before: per series (joints[i].correction)
    if (je.contains("correction")) term_correction = read_correction(r, je["correction"], "joint_errors.correction");
    p.joint_errors = JointErrorModel(std::move(hs), r.num(r.at(je, "margin_rad", "joint_errors"), "joint_errors.margin_rad"),
                                     std::move(gc), std::move(term_correction));
    const json& res = r.at(j, "residual", "");
    if (!res.is_null()) p.residual = read_residual(r, res, dof, "residual");
    const json& c = r.at(j, "cell", "");
    const std::string tf = r.str(r.at(c, "targets_frame", "cell"), "cell.targets_frame");
    if (tf != "measurement" && tf != "user") r.fail("cell.targets_frame", "'" + tf + "': expected measurement or user");
    p.cell.targets_in_measurement_frame = tf == "measurement";
    p.cell.T_base_uframe = r.transform(r.at(c, "T_base_uframe_m", "cell"), "cell.T_base_uframe_m");
    p.cell.cnfg = r.str(r.at(c, "cnfg", "cell"), "cell.cnfg");
    p.cell.orientation_zyz_deg = r.vec(r.at(c, "orientation_zyz_deg", "cell"), "cell.orientation_zyz_deg", 3);
    if (j.contains("reference_joints_rad")) {  // elmcal 0.3 and before: none
      const json& rj = j["reference_joints_rad"];
      if (!rj.is_array()) r.fail("reference_joints_rad", "expected an array of joint vectors");
      p.reference_joints.resize(static_cast<Eigen::Index>(rj.size()), dof);
      for (std::size_t i = 0; i < rj.size(); ++i)
        p.reference_joints.row(static_cast<Eigen::Index>(i)) =
            r.vec(rj[i], "reference_joints_rad[" + std::to_string(i) + "]", dof).transpose();
    }
    if (j.contains("report")) check_report(r, j["report"]);
    p.report_json = j.contains("report") && !j["report"].is_null() ? j["report"].dump() : "{}";
    check_plausible(r, p);
    auto cal = create(std::move(p));
    check_predictions(r, *cal);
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
