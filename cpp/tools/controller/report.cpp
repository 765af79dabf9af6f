#include "report.hpp"

#include <elmcal/error.hpp>

#include <algorithm>
#include <cmath>
#include <sstream>

namespace elmcal::controller {

namespace {
double pct(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(p * static_cast<double>(v.size() - 1) + 0.5))];
}
}  // namespace

std::string commands_csv(const std::vector<Target>& targets, const LoopResult& r) {
  std::ostringstream csv;
  csv << "line,status,j1_deg,j2_deg,j3_deg,j4_deg,j5_deg,j6_deg,x_mm,y_mm,z_mm,iterations,calc_us\n";
  csv.setf(std::ios::fixed);
  for (std::size_t i = 0; i < targets.size(); ++i) {
    const CompensatorOutput& o = r.outputs[i];
    csv << targets[i].line << "," << to_string(r.status[i]);
    csv.precision(6);
    for (int j = 0; j < 6; ++j) csv << "," << o.q_command[j] * 180.0 / M_PI;
    for (int j = 0; j < 3; ++j) csv << "," << o.T_frame_command.translation()[j] * 1000.0;
    csv.precision(3);
    csv << "," << o.iterations << "," << o.calculation_duration_us << "\n";
  }
  return csv.str();
}

std::map<std::string, int> status_counts(const LoopResult& r, std::size_t bad_lines) {
  std::map<std::string, int> counts;
  for (CompStatus s : r.status) ++counts[to_string(s)];
  if (bad_lines) counts["bad_line"] = static_cast<int>(bad_lines);
  return counts;
}

TwinError thesis_twin_error(const Compensator& comp, const std::vector<Target>& targets, const LoopResult& r) {
  TwinError t;
  std::unique_ptr<AnalyticIK> ik;
  try {
    ik = std::make_unique<AnalyticIK>(comp.robot());
  } catch (const KinematicsError&) {
    return t;
  }
  const RobotModel real = comp.robot().perturbed(GeometricPerturbation::thesis());
  const Transform& T_wf = comp.T_world_frame();
  const comau::Config cfg = comau::parse_cnfg(comp.calibration().cell().cnfg);
  for (std::size_t i = 0; i < targets.size(); ++i) {
    Vector6 q0;
    if (r.status[i] == CompStatus::Unreachable || ik->solve(T_wf * targets[i].T, cfg, q0) != IkStatus::Ok) continue;
    const Vector3 p = targets[i].T.translation();
    const double eb = ((T_wf.inverse() * real.fk(q0)).translation() - p).norm() * 1000.0;
    const double ea = ((T_wf.inverse() * real.fk(r.outputs[i].q_command)).translation() - p).norm() * 1000.0;
    t.before_mean += eb;
    t.after_mean += ea;
    t.before_max = std::max(t.before_max, eb);
    t.after_max = std::max(t.after_max, ea);
    ++t.n;
  }
  if (t.n) {
    t.before_mean /= t.n;
    t.after_mean /= t.n;
  }
  return t;
}

Stats stats(const LoopResult& r, const LoopOptions& o, std::map<std::string, int> counts, const TwinError& twin) {
  Stats s;
  s.cycles = r.status.size();
  s.cycle_ms = o.fast ? 0.0 : o.cycle_ms;
  s.p50_us = pct(r.latency_us, 0.5);
  s.p99_us = pct(r.latency_us, 0.99);
  s.max_us = r.latency_us.empty() ? 0.0 : *std::max_element(r.latency_us.begin(), r.latency_us.end());
  s.wake_late_p99_us = pct(r.wake_late_us, 0.99);
  s.deadline_misses = r.deadline_misses;
  s.scheduling = r.scheduling;
  s.status = std::move(counts);
  s.twin = twin;
  return s;
}

nlohmann::json to_json(const Stats& s) {
  nlohmann::json j = {{"cycles", s.cycles},
                      {"cycle_ms", s.cycle_ms > 0 ? nlohmann::json(s.cycle_ms) : nlohmann::json(nullptr)},
                      {"latency_us", {{"p50", s.p50_us}, {"p99", s.p99_us}, {"max", s.max_us}}},
                      {"deadline_misses", s.deadline_misses},
                      {"scheduling", s.scheduling},
                      {"status", s.status}};
  if (s.twin.n)
    j["error_mm"] = {{"before", {{"mean", s.twin.before_mean}, {"max", s.twin.before_max}}},
                     {"after", {{"mean", s.twin.after_mean}, {"max", s.twin.after_max}}}};
  return j;
}

std::string to_text(const Stats& s) {
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(3);
  os << "elmcal-controller: " << s.cycles << " cycles ("
     << (s.cycle_ms > 0 ? "cycle " + std::to_string(s.cycle_ms) + " ms" : std::string("as fast as possible"))
     << "), latency p50 " << s.p50_us << " us, p99 " << s.p99_us << " us, max " << s.max_us << " us; deadline misses "
     << s.deadline_misses << "; wake-up lateness p99 ";
  os.precision(1);
  os << s.wake_late_p99_us << " us; " << s.scheduling << "\n  status:";
  for (const auto& kv : s.status) os << " " << kv.first << " " << kv.second;
  os << "\n";
  if (s.twin.n) {
    os.precision(4);
    os << "  twin 'thesis': error before mean " << s.twin.before_mean << " max " << s.twin.before_max
       << " mm, after mean " << s.twin.after_mean << " max " << s.twin.after_max << " mm\n";
  }
  return os.str();
}

}  // namespace elmcal::controller
