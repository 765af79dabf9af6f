#pragma once
// elmcal-controller: what the loop did, as a commands CSV and as statistics (text or JSON).
#include "loop.hpp"

#include <nlohmann/json.hpp>

#include <map>
#include <string>

namespace elmcal::controller {

//! The error a thesis twin of the robot reaches before (nominal IK) and after (the commands) [mm].
struct TwinError {
  int n = 0;
  double before_mean = 0, before_max = 0, after_mean = 0, after_max = 0;
};

//! Per target: line, status, joints [deg], commanded TCP position [mm], iterations, calc time [us].
std::string commands_csv(const std::vector<Target>& targets, const LoopResult& r);
//! Status name -> count (with "bad_line" for the lines skipped).
std::map<std::string, int> status_counts(const LoopResult& r, std::size_t bad_lines);
//! The thesis twin's error (needs the closed-form IK of the nominal robot; n = 0 without it).
TwinError thesis_twin_error(const Compensator& comp, const std::vector<Target>& targets, const LoopResult& r);

struct Stats {
  std::size_t cycles = 0;
  double cycle_ms = 0;  //!< 0: as fast as possible
  double p50_us = 0, p99_us = 0, max_us = 0, wake_late_p99_us = 0;
  int deadline_misses = 0;
  std::string scheduling;
  std::map<std::string, int> status;
  TwinError twin;
};
Stats stats(const LoopResult& r, const LoopOptions& o, std::map<std::string, int> counts, const TwinError& twin);
nlohmann::json to_json(const Stats& s);
std::string to_text(const Stats& s);

}  // namespace elmcal::controller
