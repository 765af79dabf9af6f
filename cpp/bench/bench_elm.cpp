// ELM timings in C++: fit 800 x 20 (huang/cod, the thesis's size), predict one
// sample, and ridge fits at 10k x 200 and 100k x 1000 (time and peak memory).
// Usage: elmcal-bench-elm [--quick]
#include <elmcal/elm.hpp>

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
  ElmOptions o;  // 20 sigmoid neurons, huang, cod
  std::vector<double> fit_s;
  for (int r = 0; r < (quick ? 50 : 300); ++r) {
    o.seed = static_cast<std::uint64_t>(r + 1);
    Elm e(o);
    const auto t0 = Clock::now();
    e.fit(X, Y);
    fit_s.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
  }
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
  const Stats f = stats(fit_s), p = stats(pred_us);
  std::printf("elmcal C++ ELM benchmark\n");
  std::printf("  %-40s %12s %10s %11s\n", "call", "median [us]", "p99 [us]", "worst [us]");
  std::printf("  %-40s %12.1f %10.1f %11.1f\n", "fit 800 x 20 (huang, cod)", f.median, f.p99, f.worst);
  std::printf("  %-40s %12.3f %10.3f %11.2f\n", "predict one sample (3 -> 20 -> 3)", p.median, p.p99, p.worst);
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
    r.lambda = 1e-6;
    Elm big(r);
    const auto t0 = Clock::now();
    const FitReport rep = big.fit(Xb, Yb);
    const double s = std::chrono::duration<double>(Clock::now() - t0).count();
    std::printf("  ridge fit %zu x %zu: %.2f s (train_time_s %.2f), train RMSE %.2e, peak RSS %.0f MB "
                "(data alone %.0f MB; a full H would be %.0f MB)\n",
                static_cast<std::size_t>(c.n), static_cast<std::size_t>(c.L), s, rep.train_time_s, rep.train_rmse,
                peak_rss_mb(), rss0, 8.0 * c.n * c.L / 1e6);
  }
  return 0;
}
