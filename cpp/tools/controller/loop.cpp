#include "loop.hpp"

#include <elmcal/error.hpp>

#include <sched.h>
#include <sys/mman.h>
#include <sys/prctl.h>

#include <chrono>
#include <memory>
#include <thread>

namespace elmcal::controller {

using Clock = std::chrono::steady_clock;

Vector6 first_seed(const Compensator& comp, const std::vector<Target>& targets) {
  Vector6 seed = Vector6::Zero();
  if (targets.empty()) return seed;
  if (targets.front().has_seed) return targets.front().q_seed;
  const Transform T = comp.T_world_frame() * targets.front().T;
  try {
    const AnalyticIK ik(comp.robot());
    if (ik.solve(T, comau::parse_cnfg(comp.calibration().cell().cnfg), seed) != IkStatus::Ok) seed.setZero();
  } catch (const KinematicsError&) {  // no closed form: the numerical IK
    const NumericIkResult r = NumericIK(comp.robot()).solve(T, Vector6::Zero());
    if (r.status == IkStatus::Ok) seed = r.q;
  }
  return seed;
}

LoopResult run_loop(const Compensator& comp, const std::vector<Target>& targets, const Vector6& seed0,
                    const LoopOptions& o) {
  const std::size_t n = targets.size();
  LoopResult r;
  r.outputs.resize(n);
  r.status.resize(n);
  r.latency_us.resize(n);
  r.wake_late_us.resize(n);
  r.scheduling = "normal scheduling";
  if (o.rt) {
    sched_param sp{};
    sp.sched_priority = 80;
    const bool fifo = sched_setscheduler(0, SCHED_FIFO, &sp) == 0;
    const bool locked = mlockall(MCL_CURRENT | MCL_FUTURE) == 0;
    prctl(PR_SET_TIMERSLACK, 1UL, 0, 0, 0);
    r.scheduling = std::string(fifo ? "SCHED_FIFO 80" : "SCHED_FIFO refused") + (locked ? ", memory locked" : ", mlockall refused");
  }
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double, std::milli>(o.cycle_ms));
  Vector6 seed = seed0;
  auto next = Clock::now();
  for (std::size_t i = 0; i < n; ++i) {
    if (!o.fast) {
      next += period;
      std::this_thread::sleep_until(next);
    }
    const auto t0 = Clock::now();
    CompensatorInput in;
    in.T_frame_target = targets[i].T;
    in.q_seed = targets[i].has_seed ? targets[i].q_seed : seed;
    r.status[i] = comp.update(in, r.outputs[i]);
    const auto t1 = Clock::now();
    r.latency_us[i] = std::chrono::duration<double, std::micro>(t1 - t0).count();
    if (!o.fast) {
      r.wake_late_us[i] = std::chrono::duration<double, std::micro>(t0 - next).count();
      if (t1 - next > period) ++r.deadline_misses;
    }
    if (r.status[i] != CompStatus::Unreachable && r.status[i] != CompStatus::InvalidInput) seed = r.outputs[i].q_command;
  }
  return r;
}

}  // namespace elmcal::controller
