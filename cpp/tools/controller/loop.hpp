#pragma once
// elmcal-controller: the fixed-cycle loop. Targets stream in (a reader thread fills a bounded ring),
// each cycle runs one CompensationStream::next, results stream out (a writer thread empties
// another ring): memory does not depend on the number of targets, and the loop does no I/O.
#include "targets.hpp"

#include <elmcal/compensation/compensator.hpp>

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace elmcal::controller {

struct LoopOptions {
  double cycle_ms = 2.0;  //!< cycle time (the C5G's 2 ms)
  bool fast = false;      //!< no waiting: as fast as possible
  bool rt = false;        //!< SCHED_FIFO 80 with memory locked (needs root or CAP_SYS_NICE)
};

//! Latencies [us] as a histogram (0.05 us bins up to 5 ms, then one overflow bin): percentiles
//! in constant memory.
struct LatencyHistogram {
  static constexpr double kBinUs = 0.05;
  static constexpr int kBins = 100000;
  std::vector<std::uint32_t> bins = std::vector<std::uint32_t>(kBins + 1, 0);
  std::uint64_t n = 0;
  double max_us = 0;
  void add(double us) noexcept;
  double percentile(double p) const noexcept;
};

//! One cycle's result, as the writer gets it.
struct CycleResult {
  Target target;
  CompStatus status = CompStatus::InvalidInput;
  CompensatorOutput out;
};

struct LoopResult {
  std::size_t cycles = 0, bad_lines = 0;
  std::array<int, kCompStatusCount> counts{};
  LatencyHistogram latency;    //!< the compensation alone: CompensationStream::next
  LatencyHistogram cycle;      //!< the loop's whole cycle: the target from the reader's ring, the
                               //!< compensation, the result into the writer's ring (not the wait for the period)
  LatencyHistogram wake_late;  //!< how late the loop woke (not with fast)
  int deadline_misses = 0, starved = 0;  //!< starved: cycles that waited for the reader
  std::string scheduling;
};

//! Run the loop over the reader's targets. `bad_line` is called (on the reader's thread) for each
//! line skipped; `result` (on the writer's thread) for each cycle, in order. Rethrows a reader error.
LoopResult run_loop(const Compensator& comp, TargetReader& reader, const LoopOptions& options,
                    const std::function<void(const BadLine&)>& bad_line,
                    const std::function<void(const CycleResult&)>& result);

}  // namespace elmcal::controller
