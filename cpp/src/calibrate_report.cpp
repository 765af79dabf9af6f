// What a calibration file says about how it was made (its "report"): the CV table over random and
// blocked folds, the choice and why, the identification summary, the joint-error fits, the held-out
// figures -- in mm and degrees, the units in the keys. Written by the core, read by the report.
// Also the calibrated URDF and the one format detector.
#include "json_read.hpp"

#include <elmcal/calibration/calibrate.hpp>
#include <elmcal/core/error.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <sstream>

namespace elmcal {

using json = nlohmann::json;

namespace {

// The pairs of identified parameters correlated beyond |r| >= 0.5, strongest first (at most 12).
json correlations_json(const IdentificationResult& id) {
  std::vector<std::tuple<double, int, int>> pairs;
  const Eigen::Index n = id.correlation.rows();
  for (Eigen::Index a = 0; a < n; ++a)
    for (Eigen::Index b = a + 1; b < n; ++b) {
      const double r = id.correlation(a, b);
      if (std::isfinite(r) && std::abs(r) >= 0.5) pairs.emplace_back(std::abs(r), static_cast<int>(a), static_cast<int>(b));
    }
  std::sort(pairs.rbegin(), pairs.rend());
  json out = json::array();
  for (std::size_t k = 0; k < pairs.size() && k < 12; ++k) {
    const auto [r, a, b] = pairs[k];
    (void)r;
    out.push_back({{"a", id.params[static_cast<std::size_t>(id.identified[static_cast<std::size_t>(a)])].name},
                   {"b", id.params[static_cast<std::size_t>(id.identified[static_cast<std::size_t>(b)])].name},
                   {"r", id.correlation(a, b)}});
  }
  return out;
}

json joint_errors_json(const JointErrorFit& f) {
  json table = json::array();
  for (const auto& r : f.table)
    table.push_back({{"parts", to_string(r.parts)}, {"harmonics", r.harmonics}, {"alpha", r.alpha},
                     {"compliance_alpha", r.compliance_alpha}, {"cv_rms_mm", r.cv_rms_m * 1e3},
                     {"blocked_rms_mm", r.blocked_rms_m * 1e3}, {"eligible", r.eligible}, {"note", r.note}});
  std::vector<int> joints;
  for (int j : f.joints) joints.push_back(j + 1);
  return {{"parts", to_string(f.parts)}, {"harmonics", f.harmonics}, {"alpha", f.alpha},
          {"compliance_alpha", f.compliance_alpha}, {"joints", joints}, {"cv_rms_mm", f.cv_rms_m * 1e3},
          {"blocked_rms_mm", f.blocked_rms_m * 1e3}, {"cv_rms_none_mm", f.cv_rms_none_m * 1e3},
          {"blocked_rms_none_mm", f.blocked_rms_none_m * 1e3}, {"reason", f.reason}, {"time_s", f.time_s},
          {"compliance_bound_mm", f.compliance_bound_m * 1e3}, {"series_amplitude_deg", f.series_amplitude_rad * 180.0 / M_PI},
          {"table", table}};
}

}  // namespace

std::string CalibrateReport::to_json() const {
  json cvj = json::object();
  for (const auto& s : cv) {
    json folds_mean = json::object();
    for (std::size_t f = 0; f < fold_names.size() && f < s.fold_mean_m.size(); ++f) folds_mean[fold_names[f]] = s.fold_mean_m[f] * 1e3;
    cvj[s.kind] = {{"mean_mm", s.mean_m * 1e3}, {"rms_mm", s.rms_m * 1e3}, {"p95_mm", s.p95_m * 1e3},
                   {"max_mm", s.max_m * 1e3}, {"blocked_mean_mm", s.blocked_mean_m * 1e3}, {"eligible", s.eligible},
                   {"base", s.base}, {"note", s.note}, {"time_s", s.time_s}, {"folds_mean_mm", folds_mean}};
    if (s.residual_fitted_m > 0)
      cvj[s.kind]["residual_peak_mm"] = s.residual_peak_m * 1e3, cvj[s.kind]["residual_fitted_mm"] = s.residual_fitted_m * 1e3;
  }
  json folds_j = json::array();
  for (std::size_t f = 0; f < fold_names.size(); ++f)
    folds_j.push_back({{"name", fold_names[f]}, {"blocked", f < fold_blocked.size() && fold_blocked[f]}});
  json j = {{"cv", cvj}, {"chosen", chosen}, {"reason", reason}, {"n", n}, {"k", folds}, {"time_s", time_s},
            {"folds", folds_j}, {"registration_rms_mm", registration_rms_m * 1e3},
            {"tool_point_mm", {tool_point_m.x() * 1e3, tool_point_m.y() * 1e3, tool_point_m.z() * 1e3}},
            {"tool_point_std_mm", {tool_point_std_m.x() * 1e3, tool_point_std_m.y() * 1e3, tool_point_std_m.z() * 1e3}}};
  if (identification) {
    const auto& id = *identification;
    j["identification"] = {{"rank", id.rank}, {"observability_index", id.observability_index},
                           {"condition_number", id.condition_number}, {"rms_start_mm", id.rms_start_m * 1e3},
                           {"rms_final_mm", id.rms_final_m * 1e3}, {"outliers", id.outliers.size()},
                           {"time_s", id.time_s}, {"correlations", correlations_json(id)}};
  }
  if (joint_errors) j["joint_errors"] = joint_errors_json(*joint_errors);
  json fits = json::object();
  for (const auto& [k, f] : joint_error_fits) fits[k] = joint_errors_json(f);
  j["joint_error_fits"] = fits;
  json ho = json::object();
  for (const auto& h : holdout)
    ho[h.kind] = {{"mean_mm", h.mean_m * 1e3}, {"rms_mm", h.rms_m * 1e3}, {"p95_mm", h.p95_m * 1e3}, {"max_mm", h.max_m * 1e3}};
  j["holdout"] = ho;
  j["n_holdout"] = n_holdout;
  j["holdout_every"] = holdout_every;
  if (!data_name.empty()) j["data"] = data_name;
  if (!measurements_note.empty()) j["measurements"] = measurements_note;
  j["points_per_pose"] = points_per_pose;
  j["weighted_by_pose_std"] = pose_std;
  return j.dump();
}

std::string detect_format(const std::string& text) {
  try {
    const json j = detail::parse_json(text, "file");
    if (!j.is_object() || !j.contains("format") || !j["format"].is_string()) return "";
    const std::string f = j["format"].get<std::string>();
    return f == "elmcal-calibration" || f == "elmcal-model" ? f : "";
  } catch (const Error&) {
    return "";
  }
}

namespace {

// The text of one joint element's origin attributes replaced (the element is found by name).
std::string set_origin(std::string urdf, const std::string& joint, const Transform& T) {
  const std::string key = "name=\"" + joint + "\"";
  std::size_t at = 0;
  while ((at = urdf.find(key, at)) != std::string::npos) {
    const std::size_t open = urdf.rfind('<', at);
    if (urdf.compare(open, 6, "<joint") == 0) break;
    at += key.size();
  }
  if (at == std::string::npos) throw InputError("calibrated URDF: joint '" + joint + "' not found in the URDF text");
  const std::size_t end = urdf.find("</joint>", at);
  const Matrix3 R = T.linear();
  std::ostringstream os;
  os.precision(15);
  os << "<origin xyz=\"" << T.translation().x() << " " << T.translation().y() << " " << T.translation().z() << "\" rpy=\""
     << std::atan2(R(2, 1), R(2, 2)) << " " << -std::asin(std::max(-1.0, std::min(1.0, R(2, 0)))) << " "
     << std::atan2(R(1, 0), R(0, 0)) << "\"/>";
  const std::size_t o = urdf.find("<origin", at);
  if (o != std::string::npos && o < end) {
    const std::size_t c = urdf.find('>', o);
    std::size_t stop = c + 1;
    if (urdf[c - 1] != '/') stop = urdf.find("</origin>", c) + 9;  // <origin ...></origin>
    urdf.replace(o, stop - o, os.str());
  } else {
    const std::size_t tag_end = urdf.find('>', at);
    urdf.insert(tag_end + 1, os.str());
  }
  return urdf;
}

}  // namespace

std::string calibrated_urdf(const Calibration& cal, const std::string& note) {
  std::string urdf = cal.nominal().urdf();
  const auto& nominal = cal.nominal().segments();
  const auto& calibrated = cal.chain().segments();
  std::string lost;  // what a URDF cannot hold: a prismatic joint's scale
  for (const Segment& s : calibrated)
    if (s.scale != 0.0) {
      std::ostringstream os;
      os.precision(4);
      os << (lost.empty() ? "" : ", ") << s.joint_name << " scale " << s.scale * 1e6 << " ppm";
      lost += os.str();
    }
  for (std::size_t k = 0; k < calibrated.size(); ++k) {
    const Segment& s = calibrated[k];
    const Segment& n = nominal[k];
    Transform T = s.T_parent_joint;
    if (s.zero_offset != 0.0) {  // folded into the origin: a rotation (translation) about (along) the axis
      if (s.type == JointType::Prismatic) T.translation() += T.linear() * (s.axis * s.zero_offset);
      else T.linear() = T.linear() * Eigen::AngleAxisd(s.zero_offset, s.axis).toRotationMatrix();
    }
    if (T.isApprox(n.T_parent_joint, 0.0) && n.zero_offset == 0.0) continue;  // unchanged
    urdf = set_origin(std::move(urdf), s.joint_name, T);
  }
  const std::string full = lost.empty() ? note
                                        : note + (note.empty() ? "" : "; ") + "not in this URDF (it has no joint scale; " +
                                              "the calibration file carries it): " + lost;
  if (!full.empty()) {  // after the XML declaration, if any; "--" may not appear in a comment
    std::string text = full;
    for (std::size_t at; (at = text.find("--")) != std::string::npos;) text.replace(at, 2, "- -");
    std::size_t pos = 0;
    if (urdf.compare(0, 5, "<?xml") == 0) pos = urdf.find("?>") == std::string::npos ? 0 : urdf.find("?>") + 2;
    urdf.insert(pos, (pos ? "\n" : "") + std::string("<!-- ") + text + " -->" + (pos ? "" : "\n"));
  }
  return urdf;
}

}  // namespace elmcal
