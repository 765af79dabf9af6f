// elmcal-bench-calibration: where a compensation step's time goes for a calibration file, and the
// slowest answers (unreachable, singular, far, joint-limit targets).
// Joints are the calibration's measured configurations when the file has them, else uniform inside
// the harmonic ranges. Prints median, p99 and worst [us] of predict_base (joint errors, learned
// residual, domain check), of the whole Compensator::update (fixed point or Newton + IK) seeded
// near the answer, of CompensationStream::next without seeds and seeded on nominal targets (as
// elmcal-controller runs it), and of the hard inputs, each re-timed.
#include <elmcal/compensation/compensator.hpp>
#include <elmcal/core/error.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

using namespace elmcal;
using Clock = std::chrono::steady_clock;

namespace {
void report(const char* what, std::vector<double> t) {
  std::sort(t.begin(), t.end());
  std::printf("  %-52s median %8.3f  p99 %8.3f  max %9.3f us\n", what, t[t.size() / 2],
              t[static_cast<std::size_t>(0.99 * static_cast<double>(t.size() - 1))], t.back());
}

template <typename F>
double time_us(F&& f) {
  const auto t0 = Clock::now();
  f();
  return std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
}

// The joints of the benchmark: the calibration's measured configurations, else uniform in the ranges.
std::vector<JointVector> samples(const Calibration& cal, int n) {
  std::vector<JointVector> qs;
  const MatrixX& R = cal.reference_joints();
  std::mt19937_64 rng(3);
  for (int i = 0; i < n; ++i) {
    JointVector q(cal.dof());
    if (R.rows() > 0) {
      q = R.row(i % R.rows()).transpose();
    } else {
      for (int j = 0; j < cal.dof(); ++j) {
        const auto& js = cal.joint_errors().joints();
        const bool h = !js.empty() && js[static_cast<std::size_t>(j)].harmonics >= 0;
        const double lo = h ? js[static_cast<std::size_t>(j)].lower_rad : -1.0, hi = h ? js[static_cast<std::size_t>(j)].upper_rad : 1.0;
        q[j] = std::uniform_real_distribution<double>(lo, hi)(rng);
      }
    }
    qs.push_back(q);
  }
  return qs;
}

// The machine's own jitter for work of `us` microseconds: a fixed arithmetic loop (no memory
// traffic, no branches to mispredict) timed n times the same way; its median, p99 and max.
void machine_jitter(double us, int n) {
  volatile double sink = 0;
  long iters = 64;
  auto work = [&] {
    double x = 1;
    for (long i = 0; i < iters; ++i) x = std::sqrt(x + static_cast<double>(i));
    sink = x;
  };
  while (time_us(work) < us) iters = iters * 5 / 4 + 1;
  std::vector<double> t(static_cast<std::size_t>(n));
  for (auto& v : t) v = time_us(work);
  report("machine: fixed work of that median, timed alike", t);
}

// The slowest inputs a cell meets: each timed `reps` times with and without a seed; the worst.
void hard_inputs(const Compensator& comp, const std::vector<JointVector>& qs) {
  const RobotModel& robot = comp.robot();
  const Transform Tbt_inv = comp.T_base_targets().inverse();
  const int n = robot.dof();
  struct Case {
    std::string name;
    Transform T;
    JointVector seed;
  };
  std::vector<Case> cases;
  const JointVector& q0 = qs[qs.size() / 2];  // an ordinary configuration (the first may be a home pose)
  const Transform F0 = robot.fk(q0);
  auto add = [&](const std::string& name, const Transform& T_base) { cases.push_back({name, Tbt_inv * T_base, q0}); };
  for (double d : {5.0, 100.0}) {
    Transform T = F0;
    T.translation() = F0.translation().normalized() * d;
    add("far target, " + std::to_string(static_cast<int>(d)) + " m", T);
  }
  Transform beyond = F0;  // just beyond the reach, straight out from the first joint
  beyond.translation() = F0.translation().normalized() * (comp.reach_m() + 0.005);
  add("just beyond the reach (+5 mm)", beyond);
  add("the zero pose (stretched out)", robot.fk(JointVector::Zero(n)));
  for (int j : {2, 4}) {  // elbow and wrist singularities where the arm has those joints
    if (j >= n) continue;
    JointVector q = q0;
    q[j] = 0.0;
    add(std::string(j == 2 ? "elbow" : "wrist") + " singularity (joint " + std::to_string(j + 1) + " at 0)", robot.fk(q));
  }
  for (int j = 0; j < n; ++j) {  // a joint beyond its limit
    const Segment& s = robot.joint(j);
    if (!std::isfinite(s.upper)) continue;
    JointVector q = q0;
    q[j] = s.upper + 0.2;
    add("joint " + std::to_string(j + 1) + " 0.2 rad beyond its upper limit", robot.fk(q));
    break;
  }
  std::printf("  hard inputs, each timed 200 times (median / max [us]) with the seed of a normal target, without a\n"
              "  seed, and in a stream after a normal target (seeded by its command, then retried):\n");
  double worst_median = 0, worst_max = 0;
  auto med = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };
  for (const Case& c : cases) {
    std::vector<double> t_seed, t_none, t_stream;
    CompStatus st_seed = CompStatus::Ok, st_none = CompStatus::Ok, st_stream = CompStatus::Ok;
    CompensationStream stream(comp);
    StreamTarget normal;
    normal.T_frame_target = Tbt_inv * F0;
    for (int r = 0; r < 200; ++r) {
      CompensatorInput in;
      in.T_frame_target = c.T;
      CompensatorOutput out;
      in.q_seed = c.seed;
      t_seed.push_back(time_us([&] { st_seed = comp.update(in, out); }));
      in.q_seed.resize(0);
      t_none.push_back(time_us([&] { st_none = comp.update(in, out); }));
      stream.next(normal, out);
      StreamTarget t;
      t.T_frame_target = c.T;
      t_stream.push_back(time_us([&] { st_stream = stream.next(t, out); }));
    }
    for (const auto* v : {&t_seed, &t_none, &t_stream}) {
      worst_median = std::max(worst_median, med(*v));
      worst_max = std::max(worst_max, *std::max_element(v->begin(), v->end()));
    }
    std::printf("    %-44s seeded %-14s %6.1f / %6.1f; no seed %-14s %6.1f / %6.1f; stream %-14s %6.1f / %6.1f\n",
                c.name.c_str(), to_string(st_seed), med(t_seed), *std::max_element(t_seed.begin(), t_seed.end()),
                to_string(st_none), med(t_none), *std::max_element(t_none.begin(), t_none.end()), to_string(st_stream),
                med(t_stream), *std::max_element(t_stream.begin(), t_stream.end()));
  }
  std::printf("  slowest hard input: median %.1f us, max %.1f us (the max includes the machine's own pre-emption)\n",
              worst_median, worst_max);
}
}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: elmcal-bench-calibration CALIBRATION.json [N [TOLERANCE_M]]\n");
    return 2;
  }
  try {
    const auto cal = Calibration::load(argv[1]);
    const int n = argc > 2 ? std::max(10, std::atoi(argv[2])) : 2000;
    const std::vector<JointVector> qs = samples(*cal, n);
    const auto& res = cal->residual();
    std::printf("calibration '%s' of %s, %d joints (%d samples)%s%s%s\n", cal->kind().c_str(), cal->nominal().name().c_str(),
                cal->dof(), n, cal->joint_errors().has_series() ? ", joint harmonics" : "",
                cal->joint_errors().compliance().empty() ? "" : ", gravity compliance", res ? ", learned residual" : "");
    std::vector<double> t(static_cast<std::size_t>(n));
    Vector3 sink = Vector3::Zero();
    for (int i = 0; i < n; ++i)
      t[static_cast<std::size_t>(i)] = time_us([&] { sink += cal->predict_base(qs[static_cast<std::size_t>(i)].data()); });
    report("Calibration::predict_base", t);
    const PredictionFlags inside;
    for (int i = 0; i < n; ++i)
      t[static_cast<std::size_t>(i)] = time_us([&] {
        sink += cal->predict_base_known(qs[static_cast<std::size_t>(i)].data(), DomainPolicy::Skip, inside);
      });
    report("  ... without the domain search (known inside)", t);
    for (int i = 0; i < n; ++i)
      t[static_cast<std::size_t>(i)] = time_us([&] {
        sink += cal->chain().fk_chain(qs[static_cast<std::size_t>(i)]) * cal->T_tip_tool().translation();
      });
    report("  ... calibrated chain FK alone", t);
    double dq[kMaxJoints];
    for (int i = 0; i < n; ++i)
      t[static_cast<std::size_t>(i)] = time_us([&] {
        cal->joint_errors_at(qs[static_cast<std::size_t>(i)].data(), dq);
        sink[0] += dq[0];
      });
    report("  ... joint errors alone (series + compliance)", t);
    if (res && res->inputs == ResidualInputs::Joints && res->input_joints.empty()) {
      double x[kMaxJoints], y[3];
      for (int i = 0; i < n; ++i) {
        for (int j = 0; j < cal->dof(); ++j) x[j] = qs[static_cast<std::size_t>(i)][j] * 57.29577951308232;
        t[static_cast<std::size_t>(i)] = time_us([&] { res->elm.predict_one(x, y); });
        sink[1] += y[0];
      }
      report(("  ... learned residual alone (ELM, " + std::to_string(res->elm.options().hidden) + " neurons)").c_str(), t);
    }
    CompensatorOptions copt;
    if (argc > 3) copt.tolerance_m = std::atof(argv[3]);
    const Compensator comp(cal, copt);
    std::printf("  fixed-point tolerance %.3g m\n", copt.tolerance_m);
    // Targets: where the calibration says joints q land; seeds: q itself (a controller's last command
    // is that close), so each step does the whole correction.
    int ok = 0, iters = 0;
    for (int i = 0; i < n; ++i) {
      const JointVector& q = qs[static_cast<std::size_t>(i)];
      CompensatorInput in;
      in.T_frame_target = comp.T_base_targets().inverse() * comp.robot().fk(q);
      in.T_frame_target.translation() = cal->T_base_targets().inverse() * cal->predict_base(q.data());
      in.q_seed = q;
      CompensatorOutput out;
      ok += comp.update(in, out) == CompStatus::Ok;
      iters += out.iterations;
      t[static_cast<std::size_t>(i)] = out.calculation_duration_us;
    }
    report(comp.analytic_ik() ? "Compensator::update (closed-form IK), seeded" : "Compensator::update (Newton), seeded", t);
    std::printf("  status ok %d of %d, %.2f iterations per step; (checksum %.3g)\n", ok, n,
                static_cast<double>(iters) / n, sink.sum());
    // The same targets as a stream without seeds (the first-seed rule, the seed carry).
    CompensationStream stream(comp);
    for (int i = 0; i < n; ++i) {
      const JointVector& q = qs[static_cast<std::size_t>(i)];
      StreamTarget st;
      st.T_frame_target = comp.T_base_targets().inverse() * comp.robot().fk(q);
      st.T_frame_target.translation() = cal->T_base_targets().inverse() * cal->predict_base(q.data());
      CompensatorOutput out;
      t[static_cast<std::size_t>(i)] = time_us([&] { stream.next(st, out); });
    }
    report("CompensationStream::next, no seeds", t);
    std::printf("  status ok %d of %d without seeds\n", stream.counts()[0], n);
    // As elmcal-controller runs it: the target where the nominal robot puts joints q (a commanded
    // pose: the step does the whole correction), seeded by q, with the pose's orientation or
    // without (the orientation rule: the nominal's at the seed).
    for (const bool orient : {true, false}) {
      CompensationStream s2(comp);
      iters = 0;
      for (int i = 0; i < n; ++i) {
        const JointVector& q = qs[static_cast<std::size_t>(i)];
        StreamTarget st;
        st.T_frame_target = comp.T_base_targets().inverse() * comp.robot().fk(q);
        st.T_frame_target.translation() = cal->T_base_targets().inverse() * (comp.robot().fk_chain(q) * cal->T_tip_tool().translation());
        st.has_orientation = orient;
        st.q_seed = q;
        CompensatorOutput out;
        t[static_cast<std::size_t>(i)] = time_us([&] { s2.next(st, out); });
        iters += out.iterations;
      }
      report(orient ? "CompensationStream::next, seeded, nominal targets" : "  ... without orientation (the rule)", t);
      std::printf("  status ok %d of %d, %.2f iterations per step\n", s2.counts()[0], n, static_cast<double>(iters) / n);
      if (!orient) {  // the floor a p99 meets here: this machine's jitter for work of that length
        std::sort(t.begin(), t.end());
        machine_jitter(t[t.size() / 2], n);
      }
    }
    hard_inputs(comp, qs);
  } catch (const Error& e) {
    std::fprintf(stderr, "elmcal-bench-calibration: error: %s\n", e.what());
    return 2;
  }
  return 0;
}
