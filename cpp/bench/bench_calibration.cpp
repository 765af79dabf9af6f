// elmcal-bench-calibration: where a compensation step's time goes for a calibration file.
// Joints are the residual domain's samples (training poses) when the file has them, else
// uniform inside the harmonic ranges. Prints median, p99 and worst [us] of
// predict_base (joint harmonics, learned residual, domain check) and of the whole
// Compensator::update (fixed point + IK), seeded by the joints themselves.
#include <elmcal/compensator.hpp>
#include <elmcal/error.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

using namespace elmcal;
using Clock = std::chrono::steady_clock;

namespace {
void report(const char* what, std::vector<double> t) {
  std::sort(t.begin(), t.end());
  std::printf("  %-44s median %8.3f  p99 %8.3f  max %9.3f us\n", what, t[t.size() / 2],
              t[static_cast<std::size_t>(0.99 * static_cast<double>(t.size() - 1))], t.back());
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
    if (cal->dof() != 6) throw InputError("this bench takes 6-joint calibrations");
    std::vector<Vector6> qs;
    std::mt19937_64 rng(3);
    const auto& res = cal->residual();
    if (res && res->domain_inputs == ResidualInputs::Joints && res->domain.samples.rows() > 0) {
      const MatrixX& S = res->domain.samples;
      for (int i = 0; i < n; ++i) qs.push_back(S.row(i % S.rows()).transpose() * (M_PI / 180.0));
    } else {
      for (int i = 0; i < n; ++i) {
        Vector6 q;
        for (int j = 0; j < 6; ++j) {
          const auto& h = cal->joint_errors().joints().empty() ? JointHarmonics{} : cal->joint_errors().joints()[j];
          const double lo = h.harmonics >= 0 ? h.lower_rad : -1.0, hi = h.harmonics >= 0 ? h.upper_rad : 1.0;
          q[j] = std::uniform_real_distribution<double>(lo, hi)(rng);
        }
        qs.push_back(q);
      }
    }
    std::printf("calibration '%s' of %s (%d samples)%s%s\n", cal->kind().c_str(), cal->nominal().name().c_str(), n,
                cal->joint_errors().empty() ? "" : ", joint harmonics", res ? ", learned residual" : "");
    std::vector<double> t(static_cast<std::size_t>(n));
    Vector3 sink = Vector3::Zero();
    for (const auto policy : {DomainPolicy::Skip}) {
      for (int i = 0; i < n; ++i) {
        const auto t0 = Clock::now();
        sink += cal->predict_base(qs[static_cast<std::size_t>(i)].data(), policy);
        t[static_cast<std::size_t>(i)] = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
      }
      report("Calibration::predict_base", t);
      const PredictionFlags inside;
      for (int i = 0; i < n; ++i) {
        const auto t0 = Clock::now();
        sink += cal->predict_base_known(qs[static_cast<std::size_t>(i)].data(), policy, inside);
        t[static_cast<std::size_t>(i)] = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
      }
      report("  ... without the domain search (known inside)", t);
      for (int i = 0; i < n; ++i) {
        const auto t0 = Clock::now();
        sink += cal->chain().fk_chain(qs[static_cast<std::size_t>(i)]) * cal->T_tip_tool().translation();
        t[static_cast<std::size_t>(i)] = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
      }
      report("  ... calibrated chain FK alone", t);
      double dq[kMaxJoints];
      for (int i = 0; i < n; ++i) {
        const auto t0 = Clock::now();
        cal->joint_errors().delta(qs[static_cast<std::size_t>(i)].data(), dq, policy);
        sink[0] += dq[0];
        t[static_cast<std::size_t>(i)] = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
      }
      report("  ... joint harmonics alone", t);
      if (res) {
        double x[6], y[3];
        for (int i = 0; i < n; ++i) {
          for (int j = 0; j < 6; ++j) x[j] = qs[static_cast<std::size_t>(i)][j] * 57.29577951308232;
          const auto t0 = Clock::now();
          res->elm.predict_one(x, y);
          sink[1] += y[0];
          t[static_cast<std::size_t>(i)] = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
        }
        report(("  ... learned residual alone (ELM, " + std::to_string(res->elm.options().hidden) + " neurons)").c_str(), t);
      }
    }
    CompensatorOptions copt;
    if (argc > 3) copt.tolerance_m = std::atof(argv[3]);
    const Compensator comp(cal, copt);
    std::printf("  fixed-point tolerance %.3g m\n", copt.tolerance_m);
    // Targets: where the calibration says joints q land; seeds: the nominal IK of the target (what a
    // controller without the calibration would command), so each step does the whole correction.
    const NumericIK nik(comp.robot());
    int ok = 0, iters = 0;
    for (int i = 0; i < n; ++i) {
      CompensatorInput in;
      const Vector6& q = qs[static_cast<std::size_t>(i)];
      in.T_frame_target = comp.T_world_frame().inverse() * comp.robot().fk(q);
      in.T_frame_target.translation() = cal->T_base_targets().inverse() * cal->predict_base(q.data());
      const NumericIkResult r = nik.solve(comp.T_world_frame() * in.T_frame_target, q);
      in.q_seed = r.status == IkStatus::Ok ? Vector6(r.q) : q;
      CompensatorOutput out;
      ok += comp.update(in, out) == CompStatus::Ok;
      iters += out.iterations;
      t[static_cast<std::size_t>(i)] = out.calculation_duration_us;
    }
    report(comp.analytic_ik() ? "Compensator::update (closed-form IK)" : "Compensator::update (Newton IK)", t);
    std::printf("  status ok %d of %d, %.2f iterations per step; (checksum %.3g)\n", ok, n,
                static_cast<double>(iters) / n, sink.sum());
  } catch (const Error& e) {
    std::fprintf(stderr, "elmcal-bench-calibration: error: %s\n", e.what());
    return 2;
  }
  return 0;
}
