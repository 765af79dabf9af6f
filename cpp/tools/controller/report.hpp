#pragma once
// elmcal-controller: what the loop did, as a commands CSV (one line per cycle, streamed) and as
// statistics (text or JSON).
#include "loop.hpp"

#include <nlohmann/json.hpp>

#include <map>
#include <memory>
#include <ostream>
#include <string>

namespace elmcal::controller {

//! The commands CSV header: the one commands format (as `elmcal compensate` writes it: pose, status,
//! the joints' columns (RobotModel::joint_columns: j<i>_deg, j<i>_mm for a prismatic joint), x_mm,
//! y_mm, z_mm, e1_deg, e2_deg, e3_deg) and the loop's iterations, calc_us, outside.
std::string commands_header(const RobotModel& robot);
//! One command line, the joints in their file units (`si_per_file_unit`: RobotModel::joint_file_units).
//! A status that is not executable (not_converged, unreachable, invalid_input) leaves the joint and
//! position fields empty: no joints a robot could execute.
std::string command_line(const CycleResult& c, const VectorX& si_per_file_unit);

//! The error a thesis twin of the robot reaches before (nominal IK) and after (the commands) [mm],
//! accumulated cycle by cycle (needs the closed-form IK of the nominal robot).
class ThesisTwin {
 public:
  explicit ThesisTwin(const Compensator& comp);
  void add(const CycleResult& c);
  int n = 0;
  double before_mean = 0, before_max = 0, after_mean = 0, after_max = 0;

 private:
  const Compensator& comp_;
  std::unique_ptr<AnalyticIK> ik_;
  RobotModel real_;
  comau::Config cfg_;
};

//! p50, p99 and max of a histogram [us].
struct Percentiles {
  double p50 = 0, p99 = 0, max = 0;
};

struct Stats {
  std::size_t cycles = 0;
  double cycle_ms = 0;  //!< 0: as fast as possible
  Percentiles compensation;  //!< CompensationStream::next alone (no I/O: the reader and writer threads fill and empty rings)
  Percentiles cycle;         //!< the loop's whole cycle: ring in, compensation, ring out (not the wait for the period)
  double wake_late_p99_us = 0;
  int deadline_misses = 0;
  std::string scheduling;
  std::map<std::string, int> status;
  const ThesisTwin* twin = nullptr;
};
Stats stats(const LoopResult& r, const LoopOptions& o, const ThesisTwin* twin);
nlohmann::json to_json(const Stats& s);
std::string to_text(const Stats& s);

}  // namespace elmcal::controller
