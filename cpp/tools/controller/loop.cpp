#include "loop.hpp"

#include <elmcal/core/error.hpp>

#include <sched.h>
#include <sys/mman.h>
#include <sys/prctl.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <exception>
#include <memory>
#include <thread>

namespace elmcal::controller {

using Clock = std::chrono::steady_clock;

void LatencyHistogram::add(double us) noexcept {
  const double b = us / kBinUs;
  bins[static_cast<std::size_t>(b >= 0 && b < kBins ? b : kBins)] += 1;
  ++n;
  max_us = std::max(max_us, us);
}

double LatencyHistogram::percentile(double p) const noexcept {
  if (n == 0) return 0;
  const auto want = static_cast<std::uint64_t>(p * static_cast<double>(n - 1)) + 1;
  std::uint64_t seen = 0;
  for (int i = 0; i <= kBins; ++i) {
    seen += bins[static_cast<std::size_t>(i)];
    if (seen >= want) return i < kBins ? (i + 0.5) * kBinUs : max_us;
  }
  return max_us;
}

namespace {

// A single-producer, single-consumer ring of fixed capacity (lock-free: atomics only).
template <typename T>
class Ring {
 public:
  explicit Ring(std::size_t capacity) : buf_(capacity + 1) {}
  bool push(const T& v) {
    const std::size_t h = head_.load(std::memory_order_relaxed), n = (h + 1) % buf_.size();
    if (n == tail_.load(std::memory_order_acquire)) return false;
    buf_[h] = v;
    head_.store(n, std::memory_order_release);
    return true;
  }
  bool pop(T& v) {
    const std::size_t t = tail_.load(std::memory_order_relaxed);
    if (t == head_.load(std::memory_order_acquire)) return false;
    v = buf_[t];
    tail_.store((t + 1) % buf_.size(), std::memory_order_release);
    return true;
  }

 private:
  std::vector<T> buf_;
  std::atomic<std::size_t> head_{0}, tail_{0};
};

constexpr std::size_t kRing = 4096;

}  // namespace

LoopResult run_loop(const Compensator& comp, TargetReader& reader, const LoopOptions& o,
                    const std::function<void(const BadLine&)>& bad_line,
                    const std::function<void(const CycleResult&)>& result) {
  LoopResult r;
  r.scheduling = "normal scheduling";
  Ring<Target> in(kRing);
  Ring<CycleResult> out(kRing);
  std::atomic<bool> read_done{false}, loop_done{false};
  std::exception_ptr read_error, write_error;
  std::atomic<std::size_t> bad{0};
  std::thread rd([&] {
    try {
      Target t;
      BadLine b;
      while (reader.next(t, b)) {
        if (b.line) {
          ++bad;
          bad_line(b);
          continue;
        }
        while (!in.push(t)) std::this_thread::sleep_for(std::chrono::microseconds(50));
      }
    } catch (...) {
      read_error = std::current_exception();
    }
    read_done = true;
  });
  std::thread wr([&] {
    try {
      CycleResult c;
      while (true) {
        if (out.pop(c)) {
          result(c);
          continue;
        }
        if (loop_done) {
          if (!out.pop(c)) break;
          result(c);
          continue;
        }
        std::this_thread::sleep_for(std::chrono::microseconds(100));
      }
    } catch (...) {
      write_error = std::current_exception();
      loop_done = true;
    }
  });
  if (o.rt) {
    sched_param sp{};
    sp.sched_priority = 80;
    const bool fifo = sched_setscheduler(0, SCHED_FIFO, &sp) == 0;
    const bool locked = mlockall(MCL_CURRENT | MCL_FUTURE) == 0;
    prctl(PR_SET_TIMERSLACK, 1UL, 0, 0, 0);
    r.scheduling = std::string(fifo ? "SCHED_FIFO 80" : "SCHED_FIFO refused") + (locked ? ", memory locked" : ", mlockall refused");
  }
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double, std::milli>(o.cycle_ms));
  CompensationStream stream(comp);
  auto next = Clock::now();
  CycleResult c;
  while (!write_error) {
    if (!in.pop(c.target)) {  // nothing read yet: the reader is behind, or done
      if (read_done && !in.pop(c.target)) break;
      if (!read_done) {
        ++r.starved;
        std::this_thread::sleep_for(std::chrono::microseconds(20));
        continue;
      }
    }
    if (!o.fast) {
      next += period;
      std::this_thread::sleep_until(next);
    }
    const auto t0 = Clock::now();
    StreamTarget st;
    st.T_frame_target = c.target.T;
    st.has_orientation = c.target.has_orientation;
    st.q_seed = c.target.q_seed;
    c.status = stream.next(st, c.out);
    const auto t1 = Clock::now();
    r.latency.add(std::chrono::duration<double, std::micro>(t1 - t0).count());
    if (!o.fast) {
      r.wake_late.add(std::chrono::duration<double, std::micro>(t0 - next).count());
      if (t1 - next > period) ++r.deadline_misses;
    }
    ++r.cycles;
    while (!out.push(c) && !write_error) std::this_thread::sleep_for(std::chrono::microseconds(20));
  }
  loop_done = true;
  rd.join();  // the reader ends at the end of its input
  wr.join();
  if (read_error) std::rethrow_exception(read_error);
  if (write_error) std::rethrow_exception(write_error);
  r.counts = stream.counts();
  r.bad_lines = bad;
  return r;
}

}  // namespace elmcal::controller
