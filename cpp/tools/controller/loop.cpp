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

namespace {

// The reader's thread: targets into the ring (bad lines reported and skipped) until the input ends.
struct ReaderThread {
  explicit ReaderThread(Ring<Target>& r) : ring(r) {}
  Ring<Target>& ring;
  std::atomic<bool> done{false};
  std::atomic<std::size_t> bad{0};
  std::exception_ptr error;
  void operator()(TargetReader& reader, const std::function<void(const BadLine&)>& bad_line) {
    try {
      Target t;
      BadLine b;
      while (reader.next(t, b)) {
        if (b.line) {
          ++bad;
          bad_line(b);
          continue;
        }
        while (!ring.push(t)) std::this_thread::sleep_for(std::chrono::microseconds(50));
      }
    } catch (...) {
      error = std::current_exception();
    }
    done = true;
  }
};

// The writer's thread: results out of the ring, in order, until the loop is done and the ring empty.
struct WriterThread {
  WriterThread(Ring<CycleResult>& r, std::atomic<bool>& done) : ring(r), loop_done(done) {}
  Ring<CycleResult>& ring;
  std::atomic<bool>& loop_done;
  std::exception_ptr error;
  void operator()(const std::function<void(const CycleResult&)>& result) {
    try {
      CycleResult c;
      while (true) {
        if (ring.pop(c)) {
          result(c);
          continue;
        }
        if (loop_done) {
          if (!ring.pop(c)) break;
          result(c);
          continue;
        }
        std::this_thread::sleep_for(std::chrono::microseconds(100));
      }
    } catch (...) {
      error = std::current_exception();
      loop_done = true;
    }
  }
};

std::string go_realtime() {
  sched_param sp{};
  sp.sched_priority = 80;
  const bool fifo = sched_setscheduler(0, SCHED_FIFO, &sp) == 0;
  const bool locked = mlockall(MCL_CURRENT | MCL_FUTURE) == 0;
  prctl(PR_SET_TIMERSLACK, 1UL, 0, 0, 0);
  return std::string(fifo ? "SCHED_FIFO 80" : "SCHED_FIFO refused") + (locked ? ", memory locked" : ", mlockall refused");
}

double us_between(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double, std::micro>(b - a).count(); }

}  // namespace

LoopResult run_loop(const Compensator& comp, TargetReader& reader, const LoopOptions& o,
                    const std::function<void(const BadLine&)>& bad_line,
                    const std::function<void(const CycleResult&)>& result) {
  LoopResult r;
  r.scheduling = "normal scheduling";
  Ring<Target> in(kRing);
  Ring<CycleResult> out(kRing);
  std::atomic<bool> loop_done{false};
  ReaderThread rdr(in);
  WriterThread wtr(out, loop_done);
  std::thread rd([&] { rdr(reader, bad_line); });
  std::thread wr([&] { wtr(result); });
  if (o.rt) r.scheduling = go_realtime();
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double, std::milli>(o.cycle_ms));
  CompensationStream stream(comp);
  auto next = Clock::now();
  CycleResult c;
  while (!wtr.error) {
    if (!in.pop(c.target)) {  // nothing read yet: the reader is behind, or done
      if (rdr.done && !in.pop(c.target)) break;
      if (!rdr.done) {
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
    while (!out.push(c) && !wtr.error) std::this_thread::sleep_for(std::chrono::microseconds(20));
    r.cycle.add(us_between(t0, Clock::now()));
    r.latency.add(us_between(t0, t1));
    if (!o.fast) {
      r.wake_late.add(us_between(next, t0));
      if (t1 - next > period) ++r.deadline_misses;
    }
    ++r.cycles;
  }
  loop_done = true;
  rd.join();  // the reader ends at the end of its input
  wr.join();
  if (rdr.error) std::rethrow_exception(rdr.error);
  if (wtr.error) std::rethrow_exception(wtr.error);
  r.counts = stream.counts();
  r.bad_lines = rdr.bad;
  return r;
}

}  // namespace elmcal::controller
