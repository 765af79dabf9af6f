#pragma once
// Internal: the one way the core spreads independent work over threads (the CV's folds). Results
// never depend on the number of threads: each index writes its own slot. Not installed.
#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace elmcal::detail {

//! The threads parallel_for uses for `requested` (0: the hardware's, at most 4).
inline std::size_t worker_threads(int requested) {
  return requested > 0 ? static_cast<std::size_t>(requested)
                       : std::min<std::size_t>(4, std::max(1u, std::thread::hardware_concurrency()));
}

//! f(0..n-1) on up to worker_threads(threads) threads; the first exception stops the hand-out of new
//! indices (an interrupt from a progress callback ends the work at once) and is rethrown after all end.
inline void parallel_for(std::size_t n, int threads, const std::function<void(std::size_t)>& f) {
  const std::size_t t = std::min(worker_threads(threads), n);
  if (t <= 1) {
    for (std::size_t i = 0; i < n; ++i) f(i);
    return;
  }
  std::atomic<std::size_t> next{0};
  std::exception_ptr err;
  std::mutex m;
  std::vector<std::thread> pool;
  for (std::size_t k = 0; k < t; ++k)
    pool.emplace_back([&] {
      for (std::size_t i; (i = next++) < n;) {
        try {
          f(i);
        } catch (...) {
          std::lock_guard<std::mutex> g(m);
          if (!err) err = std::current_exception();
          next = n;
        }
      }
    });
  for (auto& th : pool) th.join();
  if (err) std::rethrow_exception(err);
}

}  // namespace elmcal::detail
