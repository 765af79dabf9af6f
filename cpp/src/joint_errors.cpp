// fit_joint_errors: one concept, the joint-error fit's selection -- per-joint series and gravity
// compliance fitted through the Jacobian, together
// with a first-order correction of the first stage; K and the alphas chosen by CV on random and
// blocked folds, each fold scored with the model's own domain rules (a series beyond its coverage
// fades out with its correction, a compliance beyond the loads it saw likewise); a cell is eligible
// only when no worse than the first stage alone on the random folds, the blocked folds and each
// blocked fold, and the chosen one only within the physical bounds.
//
// This file is the selection: the grid of cells, the folds' Grams (shared where folds share rows),
// the CV on both cores, eligibility and the choice. The solve is joint_error_solve.cpp, the term's
// domain and bounds joint_error_domain.cpp, the columns joint_error_design.cpp.
#include "joint_error_fit.hpp"
#include "parallel.hpp"

#include <elmcal/core/error.hpp>
#include <elmcal/calibration/joint_errors.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <sstream>

namespace elmcal {

const char* to_string(JointErrorParts p) noexcept {
  switch (p) {
    case JointErrorParts::None: return "none";
    case JointErrorParts::Harmonics: return "harmonics";
    case JointErrorParts::Compliance: return "compliance";
    case JointErrorParts::Both: return "harmonics+compliance";
  }
  return "?";
}

namespace {

using namespace detail;

// The options: grids, alphas, margins, fades, bounds, gravity.
void check_options(const JointErrorOptions& o) {
  if (o.harmonics_grid.empty() || o.alpha_grid.empty() || o.compliance_alpha_grid.empty())
    throw InputError("joint errors: empty harmonics or alpha grid");
  for (int K : o.harmonics_grid)
    if (K < 0 || K > 4096) throw InputError("joint errors: harmonics must be in 0..4096, got " + std::to_string(K));
  for (const auto* g : {&o.alpha_grid, &o.compliance_alpha_grid})
    for (double l : *g)
      if (!(l > 0) || !std::isfinite(l)) throw InputError("joint errors: alpha must be finite and > 0");
  auto positive = [](double v, const char* what) {
    if (!(v > 0) || !std::isfinite(v)) throw InputError(std::string("joint errors: ") + what + " must be finite and > 0");
  };
  if (!(o.margin_deg >= 0) || !std::isfinite(o.margin_deg)) throw InputError("joint errors: margin_deg must be >= 0");
  if (!(o.order_penalty >= 0) || !std::isfinite(o.order_penalty)) throw InputError("joint errors: order_penalty must be >= 0");
  positive(o.coverage_periods, "coverage_periods");
  positive(o.compliance_fade, "compliance_fade");
  positive(o.compliance_max_deflection_per_reach, "compliance_max_deflection_per_reach");
  positive(o.compliance_max_extrapolation, "compliance_max_extrapolation");
  positive(o.max_series_amplitude_rad, "max_series_amplitude_rad");
  if (!(o.fold_noise_sigmas >= 0) || !std::isfinite(o.fold_noise_sigmas))
    throw InputError("joint errors: fold_noise_sigmas must be >= 0");
  if (!(o.gravity_base.norm() > 0) || !o.gravity_base.allFinite()) throw InputError("joint errors: gravity must be a non-zero vector");
}

void check_inputs(const RobotModel& robot, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& R,
                  const std::vector<CvFold>& folds, const JointErrorOptions& o, const std::vector<MatrixX>* R_per_fold,
                  const MatrixX* first_stage, const std::vector<std::string>* names) {
  const Eigen::Index N = Q.rows();
  if (Q.cols() != robot.dof())
    throw InputError("joint errors: expected " + std::to_string(robot.dof()) + " joint columns, got " + std::to_string(Q.cols()));
  if (R.rows() != N || R.cols() != 3)
    throw InputError("joint errors: residuals must be N x 3 with N = " + std::to_string(N) + ", got " +
                     std::to_string(R.rows()) + " x " + std::to_string(R.cols()));
  if (!Q.allFinite() || !R.allFinite()) throw InputError("joint errors: joints or residuals have non-finite values");
  if (robot.dof() > kMaxJoints) throw InputError("joint errors: at most " + std::to_string(kMaxJoints) + " joints");
  check_options(o);
  if (folds.empty()) throw InputError("joint errors: no CV fold");
  bool random = false;
  for (const auto& f : folds) {
    random = random || !f.blocked;
    if (f.train.empty() || f.test.empty()) throw InputError("joint errors: fold '" + f.name + "' has no training or test rows");
    for (const auto* v : {&f.train, &f.test})
      for (Eigen::Index i : *v)
        if (i < 0 || i >= N) throw InputError("joint errors: fold '" + f.name + "' names row " + std::to_string(i) + " of " + std::to_string(N));
  }
  if (!random) throw InputError("joint errors: need at least one random fold");
  if (R_per_fold && R_per_fold->size() != folds.size())
    throw InputError("joint errors: R_per_fold has " + std::to_string(R_per_fold->size()) + " matrices for " +
                     std::to_string(folds.size()) + " folds");
  if (R_per_fold)
    for (const auto& Rf : *R_per_fold)
      if (Rf.rows() != N || Rf.cols() != 3 || !Rf.allFinite()) throw InputError("joint errors: R_per_fold matrices must be finite N x 3");
  if (first_stage && (first_stage->rows() != 3 * N || !first_stage->allFinite()))
    throw InputError("joint errors: first-stage columns must be a finite 3N x p matrix with N = " + std::to_string(N));
  if (first_stage && first_stage->cols() > 0 && (!names || static_cast<Eigen::Index>(names->size()) != first_stage->cols()))
    throw InputError("joint errors: the first-stage columns need one name each");
}

// The cells of a variant, simplest first (K ascending, then the stronger ridge first).
std::vector<Cell> cells_of(JointErrorParts parts, const std::vector<int>& grid, const JointErrorOptions& o) {
  std::vector<Cell> out;
  std::vector<double> a = o.alpha_grid, ac = o.compliance_alpha_grid;
  std::sort(a.rbegin(), a.rend());
  std::sort(ac.rbegin(), ac.rend());
  if (parts == JointErrorParts::Compliance)
    for (double c : ac) out.push_back({parts, -1, 0.0, c});
  if (has_harmonics(parts))
    for (int K : grid)
      for (double al : a) {
        if (parts == JointErrorParts::Both)
          for (double c : ac) out.push_back({parts, K, al, c});
        else
          out.push_back({parts, K, al, 0.0});
      }
  return out;
}

// What the CV keeps of one (fold, cell): the squared error and the paired difference to the first
// stage alone, per test pose.
struct FoldScore {
  double sse = 0, norms = 0, diff = 0, diff2 = 0;
};

// The series' grid: K with at most max_features_per_equation x 3N features over the modelled joints.
std::vector<int> harmonics_grid(const Design& d, Eigen::Index N, const JointErrorOptions& o) {
  std::vector<int> grid;
  for (int K : o.harmonics_grid)
    if (!d.joints.empty() &&
        static_cast<double>(d.joints.size()) * (1 + 2 * K) <= o.max_features_per_equation * 3.0 * static_cast<double>(N))
      grid.push_back(K);
  std::sort(grid.begin(), grid.end());
  grid.erase(std::unique(grid.begin(), grid.end()), grid.end());
  return grid;
}

// The compliance columns the data see (a vertical joint 1 sees no gravity torque, a body at its
// joint's origin no mass term): each column's energy, sum of (J_j f)^2 over the rows, against the largest.
std::vector<bool> live_compliance_columns(const Design& d, Eigen::Index N) {
  std::vector<bool> live(static_cast<std::size_t>(d.nc()));
  VectorX e = VectorX::Zero(d.nc());
  for (Eigen::Index i = 0; i < N; ++i)
    for (Eigen::Index k = 0; k < d.nc(); ++k)
      e[k] += d.Jt[static_cast<std::size_t>(i)].col(d.ccols[static_cast<std::size_t>(k)].joint).squaredNorm() * d.Fc(i, k) * d.Fc(i, k);
  const double top = e.size() ? e.maxCoeff() : 0.0;
  for (Eigen::Index k = 0; k < d.nc(); ++k) live[static_cast<std::size_t>(k)] = top > 0 && e[k] > 1e-8 * top;
  return live;
}

// Every cell of every variant, the first stage alone first (cells[0]), each once.
struct Grid {
  std::vector<std::vector<Cell>> of_variant;
  std::vector<Cell> cells{Cell{}};
  std::size_t index(const Cell& c) const { return static_cast<std::size_t>(std::find(cells.begin(), cells.end(), c) - cells.begin()); }
};

Grid grid_of(const Design& d, const std::vector<JointErrorParts>& variants, const std::vector<int>& grid,
             const JointErrorOptions& o) {
  Grid g;
  for (auto v : variants) {
    auto cs = cells_of(v, grid, o);
    if (v == JointErrorParts::Compliance && d.nc() == 0) cs.clear();
    if (v == JointErrorParts::Both && d.nc() == 0)  // no compliance column: the harmonics alone
      for (auto& c : cs) c.parts = JointErrorParts::Harmonics, c.alpha_c = 0;
    g.of_variant.push_back(cs);
    for (const auto& c : cs)
      if (std::find(g.cells.begin(), g.cells.end(), c) == g.cells.end()) g.cells.push_back(c);
  }
  return g;
}

// The CV of every cell on every fold: per fold its training system (the right-hand side from the
// fold's own first stage), every cell solved and scored on the test rows with the fold's own domain
// rules. The random folds first: on the blocked ones a (K, alpha) is scored only where some cell of it
// comes within 25 % of the best random-fold error at its K (a ridge far too strong or weak for a K is
// not what extrapolates best there either: fewer, smaller factorizations).
struct CvRun {
  const Design& d;
  const Eigen::Ref<const MatrixX>& Q;
  const Eigen::Ref<const MatrixX>& R;
  const std::vector<CvFold>& folds;
  const JointErrorOptions& o;
  const std::vector<MatrixX>* R_per_fold;
  const std::vector<bool>& live_c;
  const std::vector<Cell>& cells;
  std::vector<std::vector<FoldScore>> score;
  std::vector<std::vector<Solution>> solutions;
  std::vector<bool> scored;

  void run(FoldGrams& grams, const std::map<double, int>& alphas) {
    score.assign(folds.size(), std::vector<FoldScore>(cells.size()));
    solutions.assign(folds.size(), std::vector<Solution>(cells.size()));
    scored.assign(cells.size(), true);
    std::vector<std::size_t> random_f, blocked_f;
    for (std::size_t fi = 0; fi < folds.size(); ++fi) (folds[fi].blocked ? blocked_f : random_f).push_back(fi);
    parallel_for(random_f.size(), o.threads, [&](std::size_t k) { fold(random_f[k], grams, alphas); });
    const std::map<double, int> blocked_alphas = prune(random_f);
    parallel_for(blocked_f.size(), o.threads, [&](std::size_t k) { fold(blocked_f[k], grams, blocked_alphas); });
  }

 private:
  void fold(std::size_t fi, FoldGrams& grams, const std::map<double, int>& a) {
    const CvFold& f = folds[fi];
    const Eigen::Ref<const MatrixX> Rf = R_per_fold ? Eigen::Ref<const MatrixX>((*R_per_fold)[fi]) : R;
    const FoldSystem sys(d, grams.training(fi), rhs(d, f.train, Rf), a, o);
    std::map<int, std::vector<Intervals>> cov;
    std::vector<double> e0, e;
    FoldSystem::Profile cache;
    for (std::size_t ci = 0; ci < cells.size(); ++ci) {
      const Cell& c = cells[ci];
      if (!scored[ci]) continue;
      Solution s = c.parts == JointErrorParts::None ? nothing(d) : sys.solve(c, live_c, cache);
      const int K = std::max(s.K, 0);
      auto it = cov.find(K);
      if (it == cov.end()) it = cov.emplace(K, coverage(d, Q, f.train, coverage_half_width(K, o))).first;
      const std::vector<ComplianceRange> ranges = compliance_ranges(d, s.compliance, f.train, o);
      test_errors(d, Q, Rf, f.test, s, it->second, s.K > 0 ? coverage_half_width(s.K, o) : 0.0, ranges, ci == 0 ? e0 : e);
      const std::vector<double>& ec = ci == 0 ? e0 : e;
      FoldScore& fs = score[fi][ci];
      for (std::size_t t = 0; t < ec.size(); ++t) {
        fs.sse += ec[t] * ec[t];
        fs.norms += ec[t];
        const double dd = ec[t] - e0[t];
        fs.diff += dd;
        fs.diff2 += dd * dd;
      }
      solutions[fi][ci] = std::move(s);
    }
  }
  // The harmonics alphas (each with its largest K) the blocked folds score; the cells left out marked.
  std::map<double, int> prune(const std::vector<std::size_t>& random_f) {
    std::map<int, double> best;  // per K: the best random-fold SSE of a cell with harmonics
    std::vector<double> sse(cells.size(), 0.0);
    for (std::size_t ci = 0; ci < cells.size(); ++ci) {
      for (std::size_t fi : random_f) sse[ci] += score[fi][ci].sse;
      if (has_harmonics(cells[ci].parts))
        best[cells[ci].K] = best.count(cells[ci].K) ? std::min(best[cells[ci].K], sse[ci]) : sse[ci];
    }
    std::map<double, int> out;
    for (std::size_t ci = 0; ci < cells.size(); ++ci) {
      const Cell& c = cells[ci];
      if (has_harmonics(c.parts) && sse[ci] <= 1.25 * 1.25 * best[c.K]) out[c.alpha] = std::max(out.count(c.alpha) ? out[c.alpha] : 0, c.K);
    }
    for (std::size_t ci = 0; ci < cells.size(); ++ci) {
      const Cell& c = cells[ci];
      if (has_harmonics(c.parts) && (!out.count(c.alpha) || c.K > out[c.alpha])) scored[ci] = false;
    }
    return out;
  }
};

// The CV's verdict on the cells: random- and blocked-fold RMS, and per cell its worst blocked fold.
struct Verdict {
  const std::vector<CvFold>& folds;
  const JointErrorOptions& o;
  const CvRun& cv;
  std::vector<double> sse_r, sse_b;
  double n_r = 0, n_b = 0, r0 = 0, b0 = 0;

  Verdict(const std::vector<CvFold>& f, const JointErrorOptions& opt, const CvRun& run)
      : folds(f), o(opt), cv(run), sse_r(run.cells.size(), 0.0), sse_b(run.cells.size(), 0.0) {
    for (std::size_t fi = 0; fi < folds.size(); ++fi) {
      for (std::size_t ci = 0; ci < cv.cells.size(); ++ci) (folds[fi].blocked ? sse_b : sse_r)[ci] += cv.score[fi][ci].sse;
      (folds[fi].blocked ? n_b : n_r) += static_cast<double>(folds[fi].test.size());
    }
    r0 = rms(sse_r[0], n_r);
    b0 = rms(sse_b[0], n_b);
  }
  static double rms(double sse, double n) { return n > 0 ? std::sqrt(std::max(sse, 0.0) / n) : 0.0; }
  double random_rms(std::size_t ci) const { return rms(sse_r[ci], n_r); }
  double blocked_rms(std::size_t ci) const { return rms(sse_b[ci], n_b); }
  //! The score a cell is chosen by: the geometric mean of random and blocked RMS.
  double geo(double r, double b) const { return n_b > 0 ? std::sqrt(r * b) : r; }

  // The worst blocked fold of a cell: of the folds where its mean error exceeds the first stage's by
  // more than the fold's noise (fold_noise_sigmas standard errors of the paired difference, and more
  // than fold_noise_share of the first stage's mean error there), the one of the largest excess in
  // standard errors; that excess [m]. folds.size(): none.
  std::size_t worst_fold(std::size_t ci, double& excess_m, double& z_m) const {
    double worst = -std::numeric_limits<double>::infinity();
    std::size_t at = folds.size();
    for (std::size_t fi = 0; fi < folds.size(); ++fi) {
      if (!folds[fi].blocked) continue;
      const FoldScore& s = cv.score[fi][ci];
      const double n = static_cast<double>(folds[fi].test.size()), mean = s.diff / n;
      const double var = n > 1 ? std::max(0.0, (s.diff2 - s.diff * s.diff / n) / (n - 1)) : 0.0;
      const double z = mean / std::max(std::sqrt(var / n), 1e-15);
      if (z > o.fold_noise_sigmas && mean > o.fold_noise_share * cv.score[fi][0].norms / n && z > worst)
        worst = z, at = fi, excess_m = mean;
    }
    z_m = worst;
    return at;
  }

  //! The CV row of a cell, eligible when its note is empty.
  JointErrorCvRow row(const Cell& c, std::size_t ci) const {
    JointErrorCvRow row{c.parts, has_harmonics(c.parts) ? c.K : -1, c.alpha, c.alpha_c, random_rms(ci), blocked_rms(ci), false, ""};
    std::ostringstream why;
    why.precision(4);
    double excess = 0, z = 0;
    const std::size_t wf = worst_fold(ci, excess, z);
    if (!cv.scored[ci] && n_b > 0)
      why << "not scored on the blocked folds: its random-fold error is more than 25 % above the best at K = " << c.K;
    else if (row.cv_rms_m > r0) why << "worse than the first stage alone on the random folds";
    else if (n_b > 0 && row.blocked_rms_m > b0) why << "worse than the first stage alone on the blocked folds";
    else if (wf < folds.size())
      why << "worse than the first stage alone on '" << folds[wf].name << "' by " << excess * 1e3 << " mm (" << z
          << " standard errors)";
    row.note = why.str();
    row.eligible = row.note.empty();
    return row;
  }
};

// Why an all-data solution is not physics (empty: it is), its bounds out.
std::string unphysical(const Design& d, const Eigen::Ref<const MatrixX>& Q, const std::vector<Eigen::Index>& all,
                       const Solution& sp, const JointErrorOptions& o, double& cb, double& sa) {
  const double reach = d.jlever.size() ? d.jlever[d.dof] : 0.0;
  const double h = coverage_half_width(std::max(sp.K, 0), o);
  cb = compliance_bound(d, sp.compliance);
  sa = series_amplitude(sp, coverage(d, Q, all, h), h);
  std::ostringstream why;
  why.precision(4);
  const double seen = cb > 0 ? compliance_on_rows(d, sp.compliance, all) : 0.0;
  if (cb > o.compliance_max_deflection_per_reach * reach)
    why << "not physics: its compliance deflects the measured point by up to " << cb * 1e3
        << " mm somewhere in the joint space (bound " << o.compliance_max_deflection_per_reach * reach * 1e3 << " mm)";
  else if (cb > o.compliance_max_extrapolation * seen)
    why << "not physics: its compliance could deflect the measured point by " << cb * 1e3
        << " mm somewhere in the joint space, " << cb / std::max(seen, 1e-300) << " times the " << seen * 1e3
        << " mm it does on the poses it was fitted on (dormant masses; at most " << o.compliance_max_extrapolation << " times)";
  else if (sa > o.max_series_amplitude_rad)
    why << "not physics: a series of amplitude " << sa * 180.0 / M_PI << " deg (bound "
        << o.max_series_amplitude_rad * 180.0 / M_PI << " deg)";
  return why.str();
}

}  // namespace

JointErrorFit fit_joint_errors(const RobotModel& robot, const Eigen::Ref<const MatrixX>& Q,
                               const Eigen::Ref<const MatrixX>& R, const std::vector<CvFold>& folds,
                               JointErrorParts parts, const JointErrorOptions& o,
                               const std::vector<MatrixX>* R_per_fold, const MatrixX* first_stage,
                               const std::vector<std::string>* names, const RobotModel* gravity_chain) {
  return fit_joint_errors_variants(robot, Q, R, folds, {parts}, o, R_per_fold, first_stage, names, gravity_chain).front();
}

namespace {

// One variant's choice: the best eligible cell (smallest geometric mean of random and blocked RMS;
// near-ties of 0.5 % to the simpler) whose all-data fit lies within the physical bounds; its model on
// all rows and on each fold's training rows.
JointErrorFit choose(const Design& d, const Eigen::Ref<const MatrixX>& Q, const std::vector<CvFold>& folds,
                     const JointErrorOptions& o, const Grid& grid, std::size_t vi, JointErrorParts variant,
                     const Verdict& v, const FoldSystem& all_sys, const std::vector<bool>& live_c,
                     const std::vector<Eigen::Index>& all, const std::vector<std::string>& names) {
  JointErrorFit fit;
  fit.joints = d.joints;
  fit.cv_rms_none_m = fit.cv_rms_m = v.r0;
  fit.blocked_rms_none_m = fit.blocked_rms_m = v.b0;
  const std::vector<Cell>& vc = grid.of_variant[vi];
  for (const Cell& c : vc) fit.table.push_back(v.row(c, grid.index(c)));
  std::size_t best = 0;
  Solution s = nothing(d);
  for (;;) {
    std::size_t pick = 0, row_at = 0;
    double best_score = v.geo(v.r0, v.b0);
    for (std::size_t r = 0; r < fit.table.size(); ++r) {
      const double g = v.geo(fit.table[r].cv_rms_m, fit.table[r].blocked_rms_m);
      if (fit.table[r].eligible && g < best_score * 0.995) best_score = g, pick = grid.index(vc[r]), row_at = r;
    }
    if (pick == 0) break;
    FoldSystem::Profile cache;
    Solution sp = all_sys.solve(grid.cells[pick], live_c, cache);
    double cb = 0, sa = 0;
    const std::string why = unphysical(d, Q, all, sp, o, cb, sa);
    if (why.empty()) {
      best = pick;
      s = std::move(sp);
      fit.compliance_bound_m = cb;
      fit.series_amplitude_rad = sa;
      break;
    }
    fit.table[row_at].eligible = false;
    fit.table[row_at].note = why;
  }
  const Cell& c = grid.cells[best];
  std::ostringstream why;
  why.precision(4);
  if (best == 0) {
    why << "no " << to_string(variant) << " cell beats the first stage alone on the random (" << v.r0 * 1e3
        << " mm RMS), the blocked folds (" << v.b0 * 1e3 << " mm) and each blocked fold within the physical bounds: nothing modelled";
  } else {
    fit.cv_rms_m = v.random_rms(best);
    fit.blocked_rms_m = v.blocked_rms(best);
    why << "smallest geometric mean of random-fold (" << fit.cv_rms_m * 1e3 << " mm RMS) and blocked-fold ("
        << fit.blocked_rms_m * 1e3 << " mm) CV among the cells no worse than the first stage alone (" << v.r0 * 1e3 << " / "
        << v.b0 * 1e3 << " mm) on them and on each blocked fold, within the physical bounds";
  }
  fit.reason = why.str();
  fit.parts = c.parts;
  fit.harmonics = has_harmonics(c.parts) ? c.K : -1;
  fit.alpha = c.alpha;
  fit.compliance_alpha = c.alpha_c;
  fit.model = model_of(d, s, Q, all, o, names);
  fit.first_stage_correction = s.total;
  for (std::size_t fi = 0; fi < folds.size(); ++fi) {
    const Solution& sf = v.cv.solutions[fi][best];
    fit.fold_models.push_back(model_of(d, sf, Q, folds[fi].train, o, names));
    fit.fold_first_stage_corrections.push_back(sf.total);
  }
  return fit;
}

}  // namespace

std::vector<JointErrorFit> fit_joint_errors_variants(const RobotModel& robot, const Eigen::Ref<const MatrixX>& Q,
                                                     const Eigen::Ref<const MatrixX>& R, const std::vector<CvFold>& folds,
                                                     const std::vector<JointErrorParts>& variants,
                                                     const JointErrorOptions& o, const std::vector<MatrixX>* R_per_fold,
                                                     const MatrixX* first_stage,
                                                     const std::vector<std::string>* first_stage_names,
                                                     const RobotModel* gravity_chain) {
  const auto t0 = std::chrono::steady_clock::now();
  check_inputs(robot, Q, R, folds, o, R_per_fold, first_stage, first_stage_names);
  if (gravity_chain && gravity_chain->dof() != robot.dof())
    throw InputError("joint errors: the gravity chain has " + std::to_string(gravity_chain->dof()) + " joints, the robot " +
                     std::to_string(robot.dof()));
  const Eigen::Index N = Q.rows();
  bool want_h = false, want_c = false;
  for (auto v : variants) {
    want_h = want_h || has_harmonics(v);
    want_c = want_c || has_compliance(v);
  }
  const RobotModel& gravity = gravity_chain ? *gravity_chain : robot;
  Design d;
  build_design(d, robot, gravity, Q, o, false, -1);  // the joints a series is for, then the grid they allow
  const std::vector<int> grid = want_h ? harmonics_grid(d, N, o) : std::vector<int>{};
  build_design(d, robot, gravity, Q, o, want_c, grid.empty() ? -1 : grid.back());
  if (grid.empty()) d.joints.clear();  // no series
  std::vector<std::string> names;
  if (first_stage && first_stage->cols() > 0) {
    d.X = first_stage;
    d.p = first_stage->cols();
    names = *first_stage_names;
  }
  std::vector<Eigen::Index> all(static_cast<std::size_t>(N));
  std::iota(all.begin(), all.end(), 0);
  const std::vector<bool> live_c = live_compliance_columns(d, N);
  const Grid cells = grid_of(d, variants, grid, o);
  std::map<double, int> alphas;  // each harmonics alpha and the largest K of its cells
  if (want_h && d.m > 0)
    for (double al : o.alpha_grid) alphas[al] = grid.back();

  FoldGrams grams(d, folds, N, o.threads);
  CvRun cv{d, Q, R, folds, o, R_per_fold, live_c, cells.cells, {}, {}, {}};
  cv.run(grams, alphas);
  const Verdict verdict(folds, o, cv);
  if (grams.all().size() == 0) grams.all() = gram(d, all);
  const FoldSystem all_sys(d, std::move(grams.all()), rhs(d, all, R), alphas, o);
  std::vector<JointErrorFit> out;
  for (std::size_t vi = 0; vi < variants.size(); ++vi) {
    out.push_back(choose(d, Q, folds, o, cells, vi, variants[vi], verdict, all_sys, live_c, all, names));
    out.back().time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  return out;
}

}  // namespace elmcal
