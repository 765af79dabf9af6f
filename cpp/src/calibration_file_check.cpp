// The checks of what a calibration file says, once read: the report section's fields and types,
// each part's physical plausibility, and the parts together (the calibrated point near the nominal's
// wherever the file knows joints). Every error names the field.
#include "calibration_file_json.hpp"

#include <algorithm>
#include <sstream>

namespace elmcal::detail {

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
  for (const char* k : {"chosen", "reason", "data", "measurements"}) text(rep, k, "report");
  if (rep.contains("weighted_by_pose_std")) r.boolean(rep["weighted_by_pose_std"], "report.weighted_by_pose_std");
  for (const char* k : {"n", "k", "n_holdout", "holdout_every", "points_per_pose"})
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
  for (std::size_t i = 0; i < p.other_points.size(); ++i)
    if (!(p.other_points[i].norm() <= 10.0))
      r.fail("registration.other_points_m[" + std::to_string(i) + "]", "the measured point is " +
                                                                         std::to_string(p.other_points[i].norm()) + " m from the tip link: beyond 10 m");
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
namespace {
constexpr double kMaxCorrection_m = 0.1;
}  // namespace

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

}  // namespace elmcal::detail
