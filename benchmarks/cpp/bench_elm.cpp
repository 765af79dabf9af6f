// ELM timings in C++: fit 800 x 20 (huang/cod, the thesis's size, and ridge), predict one
// sample, where the time of a fit goes at every SIMD level this CPU runs, and ridge fits at
// 10k x 200 and 100k x 1000 (time and peak memory).
// Usage: elmcal-bench-elm [--quick]
#include <elmcal/elm/elm.hpp>

#include "elm_detail.hpp"  // the per-level kernels, for the anatomy of a fit

#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <random>
#include <vector>

using namespace elmcal;
using Clock = std::chrono::steady_clock;

namespace {
double peak_rss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;
}
void data(Eigen::Index n, Eigen::Index d, MatrixX& X, MatrixX& Y) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  X.resize(n, d);
  Y.resize(n, 3);
  for (Eigen::Index j = 0; j < d; ++j)
    for (Eigen::Index i = 0; i < n; ++i) X(i, j) = u(rng);
  Y.col(0) = (2 * X.col(0)).array().sin();
  Y.col(1) = X.col(1).array() * X.col(d - 1).array();
  Y.col(2) = X.rowwise().sum();
}
struct Stats { double median, p99, worst; };
Stats stats(std::vector<double> t) {
  std::sort(t.begin(), t.end());
  return {t[t.size() / 2], t[static_cast<std::size_t>(0.99 * (t.size() - 1))], t.back()};
}
volatile double g_sink = 0;
}  // namespace

int main(int argc, char** argv) {
  const bool quick = argc > 1 && !std::strcmp(argv[1], "--quick");
  MatrixX X, Y;
  data(800, 3, X, Y);
  // Fit times [us] over fresh networks (seeds 1, 2, ...) with the options given.
  const auto time_fits = [&](ElmOptions opt) {
    std::vector<double> us;
    for (int r = 0; r < (quick ? 50 : 300); ++r) {
      opt.seed = static_cast<std::uint64_t>(r + 1);
      Elm fresh(opt);
      const auto t0 = Clock::now();
      fresh.fit(X, Y);
      us.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
    }
    return stats(us);
  };
  ElmOptions o;  // 20 sigmoid neurons, huang, cod
  ElmOptions ro = o;
  ro.solver = Solver::Ridge;
  ro.alpha = 1e-8;
  const Stats f = time_fits(o), rf = time_fits(ro);
  Elm e(o);
  e.fit(X, Y);
  std::vector<double> pred_us;
  double y[3];
  const int n_pred = quick ? 20000 : 200000;
  for (int i = 0; i < n_pred; ++i) {
    const double xr[3] = {X(i % 800, 0), X(i % 800, 1), X(i % 800, 2)};
    const auto t0 = Clock::now();
    e.predict_one(xr, y);
    pred_us.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
    g_sink = g_sink + y[0];
  }
  const Stats p = stats(pred_us);
  std::printf("elmcal C++ ELM benchmark (kernels in use: %s)\n", simd_level());
  std::printf("  %-40s %12s %10s %11s\n", "call", "median [us]", "p99 [us]", "worst [us]");
  std::printf("  %-40s %12.1f %10.1f %11.1f\n", "fit 800 x 20 (huang, cod)", f.median, f.p99, f.worst);
  std::printf("  %-40s %12.1f %10.1f %11.1f\n", "fit 800 x 20 (huang, ridge 1e-8)", rf.median, rf.p99, rf.worst);
  std::printf("  %-40s %12.3f %10.3f %11.2f\n", "predict one sample (3 -> 20 -> 3)", p.median, p.p99, p.worst);

  // Anatomy of the 800 x 20 fit: the kernels alone, median of repeated calls, at every level.
  {
    const detail::HiddenLayer hl{e.input_weights().data(), e.biases().data(), 20, 3, Activation::Sigmoid};
    MatrixX H(800, 20), G(20, 20), B(20, 3), QR(800, 23), Yhat(800, 3);
    const auto median_us = [&](auto&& f) {
      std::vector<double> t;
      for (int r = 0; r < (quick ? 50 : 400); ++r) {
        const auto t0 = Clock::now();
        f();
        t.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
      }
      return stats(t).median;
    };
    std::printf("  where an 800 x 20 fit goes, kernels alone, median [us]:\n");
    std::printf("  %-10s %14s %18s %16s %14s\n", "level", "hidden layer", "+ H^T H, H^T Y", "[H|Y] + TSQR",
                "H * beta");
    for (const char* name : {"baseline", "x86-64-v3", "x86-64-v4"}) {
      const detail::Kernels* k = detail::kernels_named(name);
      if (!k) continue;
      const double th = median_us([&] { k->hidden(hl, X.data(), 800, 800, H.data(), 800); });
      const double tn = median_us([&] {
        G.setZero();
        B.setZero();
        k->normal_equations(hl, X.data(), 800, 800, Y.data(), 800, 3, H.data(), G.data(), B.data());
      });
      const double tq = median_us([&] {
        QR << H, Y;
        g_sink = g_sink + detail::tsqr_top(*k, QR, 20)(0, 0);
      });
      const double to = median_us([&] { k->output(H.data(), 800, 800, 20, B.data(), 3, Yhat.data(), 800); });
      std::printf("  %-10s %14.1f %18.1f %16.1f %14.1f\n", name, th, tn, tq, to);
      g_sink = g_sink + Yhat(0, 0) + QR(0, 0);
    }
  }
  struct Case { Eigen::Index n, L; };
  std::vector<Case> cases = {{10000, 200}};
  if (!quick) cases.push_back({100000, 1000});
  for (const Case& c : cases) {
    MatrixX Xb, Yb;
    data(c.n, 6, Xb, Yb);
    const double rss0 = peak_rss_mb();
    ElmOptions r;
    r.hidden = static_cast<int>(c.L);
    r.solver = Solver::Ridge;
    r.init = Init::Standardized;
    r.alpha = 1e-6;
    Elm big(r);
    const auto t0 = Clock::now();
    const FitReport rep = big.fit(Xb, Yb);
    const double s = std::chrono::duration<double>(Clock::now() - t0).count();
    std::printf("  ridge fit %zu x %zu: %.2f s (train_time_s %.2f), train RMSE %.2e, peak RSS %.0f MB "
                "(data alone %.0f MB; a full H would be %.0f MB)\n",
                static_cast<std::size_t>(c.n), static_cast<std::size_t>(c.L), s, rep.train_time_s, rep.train_rmse,
                peak_rss_mb(), rss0, 8.0 * c.n * c.L / 1e6);
  }
  // The Moore-Penrose (cod) solver at larger sizes: tall-skinny QR of [H | Y], then the COD of R.
  std::vector<Case> cod_cases = {{20000, 100}};
  if (!quick) cod_cases.push_back({20000, 500});
  for (const Case& c : cod_cases) {
    MatrixX Xb, Yb;
    data(c.n, 6, Xb, Yb);
    ElmOptions r;
    r.hidden = static_cast<int>(c.L);
    r.init = Init::Standardized;
    Elm big(r);
    const auto t0 = Clock::now();
    const FitReport rep = big.fit(Xb, Yb);
    const double s = std::chrono::duration<double>(Clock::now() - t0).count();
    std::printf("  cod fit %zu x %zu: %.2f s, rank %d, train RMSE %.2e\n", static_cast<std::size_t>(c.n),
                static_cast<std::size_t>(c.L), s, rep.rank, rep.train_rmse);
  }
  return 0;
}
