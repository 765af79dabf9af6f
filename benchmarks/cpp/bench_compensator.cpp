// Timing of one compensation step (ELM predict + fixed point + analytic IK) on the
// NS 12-1.85 with an XYZ error model of 20 sigmoid neurons trained on the thesis
// twin's errors: median, p99 and worst over N steps.
// Usage: elmcal-bench-compensator [--quick] [--hidden L]
#include <elmcal/compensation/compensator.hpp>

#include <sched.h>
#include <sys/mman.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <random>
#include <string>
#include <vector>

using namespace elmcal;

int main(int argc, char** argv) {
  bool quick = false, rt = false;
  int hidden = 20;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--quick")) quick = true;
    else if (!std::strcmp(argv[i], "--rt")) rt = true;
    else if (!std::strcmp(argv[i], "--hidden") && i + 1 < argc) hidden = std::atoi(argv[++i]);
    else {
      std::fprintf(stderr, "usage: %s [--quick] [--hidden L] [--rt]\n", argv[0]);
      return 2;
    }
  }
  auto robot = std::make_shared<const RobotModel>(RobotModel::preset("ns12-185"));
  const RobotModel real = robot->perturbed(GeometricPerturbation::thesis());
  const AnalyticIK ik(*robot);
  const Transform uf = comau::pos_to_transform({0, 0, 0, 0, 0, 30, ""});
  const comau::Config W = comau::parse_cnfg("W");
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> ux(800, 1400), uy(-600, 399), uz(312, 1311);
  auto sample = [&](int n, MatrixX& X, MatrixX& E, std::vector<Transform>* T) {
    X.resize(n, 3);
    E.resize(n, 3);
    int k = 0;
    while (k < n) {
      const Transform t = comau::pos_to_transform({ux(rng), uy(rng), uz(rng), 0, 90, 0, ""});
      Vector6 q;
      if (ik.solve(uf * t, W, q) != IkStatus::Ok) continue;
      const Vector3 m = (uf.inverse() * real.fk(q)).translation();
      X.row(k) = 1000.0 * t.translation().transpose();
      E.row(k) = 1000.0 * (m - t.translation()).transpose();
      if (T) T->push_back(t);
      ++k;
    }
  };
  MatrixX X, E, Xt, Et;
  sample(800, X, E, nullptr);
  ElmOptions o;
  o.hidden = hidden;
  o.init = Init::Standardized;
  o.solver = Solver::Ridge;
  o.alpha = 1e-8;
  Elm elm(o);
  elm.fit(X, E);
  // The ELM as a calibration's learned residual on the point in the user frame, as `elmcal fit` makes it.
  CalibrationCell cell;
  cell.targets_in_measurement_frame = false;
  cell.T_base_uframe = uf;
  cell.cnfg = "W";
  const Compensator comp(Calibration::from_error_model(elm, ResidualInputs::Point, Domain::from_samples(X), *robot, cell), {});
  const int n = quick ? 20000 : 200000;
  std::vector<Transform> targets;
  sample(n, Xt, Et, &targets);
  std::vector<double> t(static_cast<std::size_t>(n));
  std::vector<int> iters(static_cast<std::size_t>(n));
  CompensatorInput in;
  CompensatorOutput out;
  Vector6 q0;
  ik.solve(uf * targets[0], W, q0);
  in.q_seed = q0;
  std::string sched = "normal scheduling";
  if (rt) {  // as a controller would run: SCHED_FIFO, memory locked
    sched_param sp{};
    sp.sched_priority = 80;
    const bool fifo = sched_setscheduler(0, SCHED_FIFO, &sp) == 0;
    const bool locked = mlockall(MCL_CURRENT | MCL_FUTURE) == 0;
    sched = std::string(fifo ? "SCHED_FIFO 80" : "SCHED_FIFO refused") + (locked ? ", mlockall" : ", mlockall refused");
  }
  int ok = 0;
  for (int i = 0; i < n; ++i) {
    in.T_frame_target = targets[static_cast<std::size_t>(i)];
    const auto t0 = std::chrono::steady_clock::now();
    ok += comp.update(in, out) == CompStatus::Ok;
    t[static_cast<std::size_t>(i)] = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
    iters[static_cast<std::size_t>(i)] = out.iterations;
    in.q_seed = out.q_command;
  }
  // Steps over 50 us, re-run at once with the same input (and seed): if they are
  // the machine's (pre-emption, interrupts), the re-runs take the usual ~2 us.
  double rerun_worst = 0;
  int spikes = 0;
  {
    CompensatorInput rin;
    rin.q_seed = q0;
    for (int i = 0; i < n; ++i) {
      rin.T_frame_target = targets[static_cast<std::size_t>(i)];
      if (t[static_cast<std::size_t>(i)] > 50.0) {
        ++spikes;
        std::vector<double> r(25);
        for (auto& v : r) {
          CompensatorOutput o2;
          const auto a = std::chrono::steady_clock::now();
          comp.update(rin, o2);
          v = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - a).count();
        }
        std::sort(r.begin(), r.end());
        rerun_worst = std::max(rerun_worst, r[r.size() / 2]);
      }
      CompensatorOutput o3;
      comp.update(rin, o3);  // advance the seed as in the timed run
      rin.q_seed = o3.q_command;
    }
  }
  // The machine's own jitter: the same loop timing nothing but the two clock reads
  // and a fixed 2 us of arithmetic-free spinning is measured right after.
  std::vector<double> idle(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    while (std::chrono::steady_clock::now() - t0 < std::chrono::microseconds(2)) {
    }
    idle[static_cast<std::size_t>(i)] = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
  }
  std::sort(idle.begin(), idle.end());
  const long over50 = std::count_if(t.begin(), t.end(), [](double v) { return v > 50.0; });
  std::sort(t.begin(), t.end());
  std::sort(iters.begin(), iters.end());
  std::printf("elmcal C++ compensation step benchmark: XYZ model, %d sigmoid neurons, analytic IK, %d steps, %s\n",
              hidden, n, sched.c_str());
  std::printf("  step (predict + fixed point + IK): median %.3f us, p99 %.3f us, worst %.2f us; "
              "fixed-point iterations median %d, max %d; status ok %d/%d\n",
              t[t.size() / 2], t[static_cast<std::size_t>(0.99 * (t.size() - 1))], t.back(), iters[iters.size() / 2],
              iters.back(), ok, n);
  std::printf("  steps over 50 us: %ld of %d (%.4f %%); re-run 25 times each with the same input, their median "
              "took at most %.3f us (%d inputs)\n",
              over50, n, 100.0 * static_cast<double>(over50) / n, rerun_worst, spikes);
  std::printf("  machine jitter, a 2 us busy-wait timed the same way: median %.3f us, p99 %.3f us, worst %.2f us, over 50 us: %ld\n",
              idle[idle.size() / 2], idle[static_cast<std::size_t>(0.99 * (idle.size() - 1))], idle.back(),
              static_cast<long>(std::count_if(idle.begin(), idle.end(), [](double v) { return v > 50.0; })));
  return 0;
}
