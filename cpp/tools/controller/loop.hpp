#pragma once
// elmcal-controller: the fixed-cycle loop. Compensator::update once per cycle, nothing else.
#include "targets.hpp"

#include <elmcal/compensator.hpp>

#include <string>
#include <vector>

namespace elmcal::controller {

struct LoopOptions {
  double cycle_ms = 2.0;  //!< cycle time (the C5G's 2 ms)
  bool fast = false;      //!< no waiting: as fast as possible
  bool rt = false;        //!< SCHED_FIFO 80 with memory locked (needs root or CAP_SYS_NICE)
};

struct LoopResult {
  std::vector<CompensatorOutput> outputs;
  std::vector<CompStatus> status;
  std::vector<double> latency_us;    //!< per cycle: the update call
  std::vector<double> wake_late_us;  //!< per cycle: how late the loop woke up (not with fast)
  int deadline_misses = 0;
  std::string scheduling;            //!< what the loop ran as
};

//! Run the loop over the targets, each seeded by its own j*_deg or by the last command
//! (`first_seed` for the first). Allocates before the loop only.
LoopResult run_loop(const Compensator& comp, const std::vector<Target>& targets, const Vector6& first_seed,
                    const LoopOptions& options);

//! The seed of the first target: its own joints, the closed-form IK with the cell's
//! configuration, or the numerical IK from zero (before the loop: may allocate).
Vector6 first_seed(const Compensator& comp, const std::vector<Target>& targets);

}  // namespace elmcal::controller
