// Per-call timing of FK, analytic IK and KDL IK on the NS 12-1.85:
// median, p99 and worst over N calls on random configurations.
// Usage: elmcal-bench-kinematics [--quick] [--robot PRESET]
#include <elmcal/kinematics/ik.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <random>
#include <vector>

using namespace elmcal;
using Clock = std::chrono::steady_clock;

namespace {

struct Stats {
  double median_us, p99_us, worst_us;
  std::size_t n;
};

Stats stats(std::vector<double> t) {
  std::sort(t.begin(), t.end());
  const auto at = [&](double f) { return t[std::min(t.size() - 1, static_cast<std::size_t>(f * (t.size() - 1) + 0.5))]; };
  return {at(0.5), at(0.99), t.back(), t.size()};
}

template <class F>
Stats time_each(std::size_t n, F&& f) {
  std::vector<double> t(n);
  for (std::size_t i = 0; i < std::min<std::size_t>(n, 200); ++i) f(i);  // warm-up
  for (std::size_t i = 0; i < n; ++i) {
    const auto t0 = Clock::now();
    f(i);
    t[i] = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
  }
  return stats(std::move(t));
}

void row(const char* name, const Stats& s) {
  std::printf("  %-24s %12.3f %10.3f %11.2f %8zu\n", name, s.median_us, s.p99_us, s.worst_us, s.n);
}

volatile double g_sink = 0;  // keeps the optimiser from dropping the work

}  // namespace

int main(int argc, char** argv) {
  bool quick = false;
  std::string preset = "ns12-185";
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--quick")) quick = true;
    else if (!std::strcmp(argv[i], "--robot") && i + 1 < argc) preset = argv[++i];
    else {
      std::fprintf(stderr, "usage: %s [--quick] [--robot PRESET]\n", argv[0]);
      return 2;
    }
  }
  const RobotModel robot = RobotModel::preset(preset);
  const AnalyticIK ik(robot);
  const NumericIK nik(robot);
  const std::size_t n = quick ? 20000 : 200000, n_kdl = quick ? 300 : 2000;

  std::mt19937_64 rng(1);
  std::vector<Vector6> qs(n);
  std::vector<Transform> Ts(n);
  std::vector<comau::Config> cfgs(n);
  for (std::size_t i = 0; i < n; ++i) {
    for (int j = 0; j < 6; ++j)
      qs[i][j] = std::uniform_real_distribution<double>(std::max(robot.joint(j).lower, -M_PI),
                                                        std::min(robot.joint(j).upper, M_PI))(rng);
    Ts[i] = robot.fk(qs[i]);
    cfgs[i] = ik.config_of(qs[i]);
  }
  Matrix6X J(6, 6);
  Vector6 out;
  const Stats fk = time_each(n, [&](std::size_t i) { g_sink = g_sink + robot.fk_unchecked(qs[i]).translation().x(); });
  const Stats jac = time_each(n, [&](std::size_t i) { robot.jacobian(qs[i], J); g_sink = g_sink + J(0, 0); });
  const Stats ik1 = time_each(n, [&](std::size_t i) { ik.solve(Ts[i], cfgs[i], out); g_sink = g_sink + out[0]; });
  const Stats ik8 = time_each(n, [&](std::size_t i) { g_sink = g_sink + ik.solve_all(Ts[i])[0].q[0]; });
  const Stats kdl = time_each(n_kdl, [&](std::size_t i) {
    const Vector6 seed = qs[i] + Vector6::Constant(0.2);
    g_sink = g_sink + nik.solve(Ts[i], seed).q[0];
  });

  std::printf("elmcal C++ kinematics benchmark, robot '%s' (%s build)\n", preset.c_str(),
#ifdef NDEBUG
              "release"
#else
              "debug"
#endif
  );
  std::printf("  %-24s %12s %10s %11s %8s\n", "call", "median [us]", "p99 [us]", "worst [us]", "n");
  row("fk (TCP pose)", fk);
  row("jacobian (6x6)", jac);
  row("analytic IK (1 branch)", ik1);
  row("analytic IK (8 branches)", ik8);
  row("KDL LMA IK (seed +0.2)", kdl);
  std::printf("  analytic IK is %.0fx faster than KDL LMA IK (median)\n", kdl.median_us / ik1.median_us);
  return 0;
}
