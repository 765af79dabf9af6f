#include "report.hpp"

#include <elmcal/core/error.hpp>
#include <elmcal/kinematics/comau.hpp>

#include <algorithm>
#include <cmath>
#include <sstream>

namespace elmcal::controller {

std::string commands_header(const RobotModel& robot) {
  std::string h = "pose,status";
  for (const std::string& c : robot.joint_columns()) h += "," + c;
  return h + ",x_mm,y_mm,z_mm,e1_deg,e2_deg,e3_deg,iterations,calc_us,outside\n";
}

std::string command_line(const CycleResult& c, const VectorX& si_per_file_unit) {
  const int dof = static_cast<int>(si_per_file_unit.size());
  std::ostringstream csv;
  csv.setf(std::ios::fixed);
  csv << c.target.pose << "," << to_string(c.status);
  csv.precision(6);
  const bool joints = executable(c.status) && c.out.q_command.size() == dof;
  for (int j = 0; j < dof; ++j) {
    csv << ",";
    if (joints) csv << c.out.q_command[j] / si_per_file_unit[j];
  }
  const comau::Pos pos = joints ? comau::transform_to_pos(c.out.T_frame_command) : comau::Pos{};
  const double fields[6] = {pos.x_mm, pos.y_mm, pos.z_mm, pos.e1_deg, pos.e2_deg, pos.e3_deg};
  for (double v : fields) {
    csv << ",";
    if (joints) csv << v;
  }
  csv.precision(3);
  csv << "," << c.out.iterations << "," << c.out.calculation_duration_us << ",";
  if (joints) csv << outside_parts(c.out.domain);  // the parts that fell back to their parent stage here
  csv << "\n";
  return csv.str();
}

ThesisTwin::ThesisTwin(const Compensator& comp)
    : comp_(comp), real_(comp.robot().perturbed(GeometricPerturbation::thesis())),
      cfg_(comau::parse_cnfg(comp.calibration().cell().cnfg)) {
  try {
    ik_ = std::make_unique<AnalyticIK>(comp.robot());
  } catch (const KinematicsError&) {  // no closed form: no nominal command to compare with
  }
}

void ThesisTwin::add(const CycleResult& c) {
  if (!ik_ || !executable(c.status)) return;
  const Transform& T_bt = comp_.T_base_targets();
  Vector6 q0;
  Transform T = c.target.T;
  T.linear() = c.out.T_frame_command.linear();  // the orientation the target got (its own, or the rule's)
  if (ik_->solve(T_bt * T, cfg_, q0) != IkStatus::Ok) return;
  const Vector3 p = T.translation();
  const double eb = ((T_bt.inverse() * real_.fk(q0)).translation() - p).norm() * 1000.0;
  const double ea = ((T_bt.inverse() * real_.fk(c.out.q_command)).translation() - p).norm() * 1000.0;
  before_mean = (before_mean * n + eb) / (n + 1);
  after_mean = (after_mean * n + ea) / (n + 1);
  before_max = std::max(before_max, eb);
  after_max = std::max(after_max, ea);
  ++n;
}

Stats stats(const LoopResult& r, const LoopOptions& o, const ThesisTwin* twin) {
  Stats s;
  s.cycles = r.cycles;
  s.cycle_ms = o.fast ? 0.0 : o.cycle_ms;
  auto percentiles = [](const LatencyHistogram& h) { return Percentiles{h.percentile(0.5), h.percentile(0.99), h.max_us}; };
  s.compensation = percentiles(r.latency);
  s.cycle = percentiles(r.cycle);
  s.wake_late_p99_us = r.wake_late.percentile(0.99);
  s.deadline_misses = r.deadline_misses;
  s.scheduling = r.scheduling;
  for (int k = 0; k < kCompStatusCount; ++k)
    if (r.counts[static_cast<std::size_t>(k)]) s.status[to_string(static_cast<CompStatus>(k))] = r.counts[static_cast<std::size_t>(k)];
  if (r.bad_lines) s.status["bad_line"] = static_cast<int>(r.bad_lines);
  s.twin = twin;
  return s;
}

nlohmann::json to_json(const Stats& s) {
  nlohmann::json j = {{"cycles", s.cycles},
                      {"cycle_ms", s.cycle_ms > 0 ? nlohmann::json(s.cycle_ms) : nlohmann::json(nullptr)},
                      {"compensation_us", {{"p50", s.compensation.p50}, {"p99", s.compensation.p99}, {"max", s.compensation.max}}},
                      {"cycle_us", {{"p50", s.cycle.p50}, {"p99", s.cycle.p99}, {"max", s.cycle.max}}},
                      {"deadline_misses", s.deadline_misses},
                      {"scheduling", s.scheduling},
                      {"status", s.status}};
  if (s.twin && s.twin->n)
    j["error_mm"] = {{"before", {{"mean", s.twin->before_mean}, {"max", s.twin->before_max}}},
                     {"after", {{"mean", s.twin->after_mean}, {"max", s.twin->after_max}}}};
  return j;
}

std::string to_text(const Stats& s) {
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(3);
  os << "elmcal-controller: " << s.cycles << " cycles ("
     << (s.cycle_ms > 0 ? "cycle " + std::to_string(s.cycle_ms) + " ms" : std::string("as fast as possible"))
     << "), compensation (CompensationStream::next) p50 " << s.compensation.p50 << " us, p99 " << s.compensation.p99
     << " us, max " << s.compensation.max << " us; whole cycle (rings in and out) p50 " << s.cycle.p50 << " us, p99 "
     << s.cycle.p99 << " us; deadline misses "
     << s.deadline_misses << "; wake-up lateness p99 ";
  os.precision(1);
  os << s.wake_late_p99_us << " us; " << s.scheduling << "\n  status:";
  for (const auto& kv : s.status) os << " " << kv.first << " " << kv.second;
  os << "\n";
  if (s.twin && s.twin->n) {
    os.precision(4);
    os << "  twin 'thesis': error before mean " << s.twin->before_mean << " max " << s.twin->before_max
       << " mm, after mean " << s.twin->after_mean << " max " << s.twin->after_max << " mm\n";
  }
  return os.str();
}

}  // namespace elmcal::controller
