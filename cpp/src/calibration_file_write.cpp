// Writing the calibration file (elmcal-calibration, JSON, version 2), a function per section.
#include "atomic_file.hpp"
#include "calibration_file_json.hpp"

#include <elmcal/elm/model_file.hpp>

namespace elmcal {

using detail::json;

namespace {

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

// The measurement frame, the measured point and the rigid body's other points (only when there are).
json registration_json(const Calibration::Parts& p) {
  json j = {{"T_meas_base_m", transform_json(p.T_meas_base)}, {"T_tip_tool_m", transform_json(p.T_tip_tool)}};
  if (!p.other_points.empty()) {
    json pts = json::array();
    for (const Vector3& v : p.other_points) pts.push_back(vec_json(v));
    j["other_points_m"] = pts;
  }
  return j;
}

json parameters_json(const std::vector<ParamEstimate>& parameters) {
  json params = json::array();
  for (const auto& p : parameters)  // the unit in the keys: value_m / std_m or value_rad / std_rad
    params.push_back({{"name", p.name}, {"value_" + p.unit, p.value}, {"std_" + p.unit, p.std},
                      {"identified", p.identified}, {"reason", p.reason}});
  return params;
}

json correction_json(const std::vector<ParamDelta>& correction) {
  json corr = json::object();
  for (const auto& d : correction) corr[d.name] = d.value;
  return corr;
}

json series_json(const JointHarmonics& h, const std::string& joint) {
  json e = {{"joint", joint}, {"harmonics", h.harmonics}};
  if (h.harmonics < 0) return e;
  e["offset_rad"] = h.offset_rad;
  e["sin_rad"] = vec_json(h.sin_rad);
  e["cos_rad"] = vec_json(h.cos_rad);
  e["range_rad"] = {h.lower_rad, h.upper_rad};
  json cov = json::array();
  for (const auto& c : h.coverage_rad) cov.push_back({c[0], c[1]});
  e["coverage_rad"] = cov;
  e["correction"] = correction_json(h.correction);
  e["fade_rad"] = h.fade_rad;
  return e;
}

json compliance_json(const GravityCompliance& gc, const std::vector<std::string>& names) {
  if (gc.empty()) return nullptr;
  const int dof = static_cast<int>(names.size());
  auto joint_name = [&](int j) { return j < dof ? names[static_cast<std::size_t>(j)] : "base_tilt_" + std::to_string(j - dof + 1); };
  json terms = json::array();
  for (const auto& t : gc.terms)
    terms.push_back({{"joint", joint_name(t.joint)}, {"body", names[static_cast<std::size_t>(t.body)]},
                     {"mass_rad_per_m", t.mass_rad_per_m}, {"moment_rad", vec_json(t.moment_rad)}});
  json ranges = json::array();
  for (const auto& r : gc.ranges)
    ranges.push_back({{"joint", joint_name(r.joint)}, {"deflection_rad", {r.lower_rad, r.upper_rad}}, {"fade_rad", r.fade_rad}});
  return {{"gravity_base", vec_json(gc.gravity_base)}, {"terms", terms}, {"ranges", ranges}, {"bound_m", gc.bound_m}};
}

json joint_errors_json(const JointErrorModel& m, const std::vector<std::string>& names) {
  json joints = json::array();
  for (std::size_t j = 0; j < m.joints().size(); ++j) joints.push_back(series_json(m.joints()[j], names[j]));
  return {{"margin_rad", m.margin_rad()}, {"joints", joints}, {"compliance", compliance_json(m.compliance(), names)},
          {"correction", correction_json(m.correction())}};
}

json residual_json(const LearnedResidual& r) {
  ModelMeta meta;
  for (int i = 0; i < r.elm.n_inputs(); ++i)
    meta.inputs.push_back(r.inputs == ResidualInputs::Joints ? "j" + std::to_string(i + 1) + "_deg" : std::string(1, "xyz"[i]) + "_mm");
  if (r.inputs == ResidualInputs::Joints && !r.input_joints.empty()) {
    meta.inputs.clear();
    for (int j : r.input_joints) meta.inputs.push_back("j" + std::to_string(j + 1) + "_deg");
  }
  meta.outputs = {"dx_mm", "dy_mm", "dz_mm"};
  meta.created = "-";
  return {{"inputs", residual_inputs_name(r.inputs)}, {"T_base_frame_m", transform_json(r.T_base_frame)},
          {"model", json::parse(model_to_json(r.elm, meta))},
          {"domain", r.domain.empty() ? json(nullptr) : domain_json(r.domain)},
          {"domain_inputs", residual_inputs_name(r.domain_inputs)}, {"input_joints", r.input_joints}};
}

json cell_json(const CalibrationCell& c) {
  return {{"targets_frame", c.targets_in_measurement_frame ? "measurement" : "user"},
          {"T_base_uframe_m", transform_json(c.T_base_uframe)},
          {"cnfg", c.cnfg},
          {"orientation_zyz_deg", vec_json(c.orientation_zyz_deg)}};
}

}  // namespace

std::string Calibration::to_json() const {
  const auto names = nominal_ ? nominal_->joint_names() : std::vector<std::string>{};
  json reference = json::array();
  for (Eigen::Index i = 0; i < p_.reference_joints.rows(); ++i) reference.push_back(vec_json(p_.reference_joints.row(i).transpose()));
  json j = {{"format", detail::kCalibrationFormat},
            {"version", kCalibrationFormatVersion},
            {"kind", p_.kind},
            {"created", detail::now_utc()},
            {"robot", nominal_ ? json{{"name", nominal_->name()}, {"base_link", nominal_->base_link()},
                                      {"tip_link", nominal_->tip_link()}, {"dof", dof()}, {"joint_names", names},
                                      {"nominal_urdf_digest", digest_}, {"nominal_urdf", p_.nominal_urdf}}
                               : json(nullptr)},
            {"kinematics", {{"parameters", parameters_json(p_.parameters)}}},
            {"registration", registration_json(p_)},
            {"joint_errors", joint_errors_json(p_.joint_errors, names)},
            {"residual", p_.residual ? residual_json(*p_.residual) : json(nullptr)},
            {"cell", cell_json(p_.cell)},
            {"reference_joints_rad", reference},
            {"report", json::parse(p_.report_json)}};
  return j.dump(1);
}

void Calibration::save(const std::string& path) const { detail::write_file_atomic(path, to_json(), "calibration file"); }

}  // namespace elmcal
