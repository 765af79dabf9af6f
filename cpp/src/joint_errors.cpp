// fit_joint_errors: per-joint series and gravity compliance fitted through the Jacobian, together
// with a first-order correction of the first stage; K and the alphas chosen by CV on random and
// blocked folds, each fold scored with the model's own domain rules (a series beyond its coverage
// fades out with its correction, a compliance beyond the loads it saw likewise); a cell is eligible
// only when no worse than the first stage alone on the random folds, the blocked folds and each
// blocked fold, and the chosen one only within the physical bounds.
//
// The solve: per fold and harmonics alpha, one Cholesky factor of the free columns (first stage and
// harmonics, order-major) at the largest K serves every K (its leading blocks); the compliance's
// lumped masses are non-negative (a joint's compliance and a body's mass are), solved on the Schur
// complement of the free columns by active set, for every compliance alpha at the cost of a small system.
#include "joint_error_design.hpp"
#include "parallel.hpp"

#include <elmcal/core/error.hpp>
#include <elmcal/calibration/joint_errors.hpp>

#include <Eigen/Cholesky>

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

using detail::Design;
using detail::parallel_for;

// Coverage of a series with K harmonics: within h(K) of a sample (and its fade: another h(K)).
double coverage_half_width(int K, const JointErrorOptions& o) {
  const double margin = o.margin_deg * M_PI / 180.0;
  if (K <= 0) return 2.0 * M_PI;  // an offset applies at every angle
  return std::max(margin, o.coverage_periods * 2.0 * M_PI / K);
}

using Intervals = std::vector<std::array<double, 2>>;

// Merged intervals [v - h, v + h] of the sorted values v.
Intervals intervals(const std::vector<double>& sorted, double h) {
  Intervals out;
  for (double v : sorted) {
    if (!out.empty() && v - h <= out.back()[1]) out.back()[1] = std::max(out.back()[1], v + h);
    else out.push_back({v - h, v + h});
  }
  return out;
}

// Distance from x to the nearest interval (0 inside one).
double distance_to(const Intervals& iv, double x) {
  auto it = std::upper_bound(iv.begin(), iv.end(), x, [](double v, const std::array<double, 2>& c) { return v < c[0]; });
  double d = std::numeric_limits<double>::infinity();
  if (it != iv.begin()) d = std::max(0.0, x - (it - 1)->at(1));
  if (it != iv.end()) d = std::min(d, (*it)[0] - x);
  return d;
}

// Coverage of each modelled joint from rows (at half-width h).
std::vector<Intervals> coverage(const Design& d, const Eigen::Ref<const MatrixX>& Q, const std::vector<Eigen::Index>& rows,
                                double h) {
  std::vector<Intervals> out;
  for (int j : d.joints) {
    std::vector<double> v;
    v.reserve(rows.size());
    for (Eigen::Index i : rows) v.push_back(Q(i, j));
    std::sort(v.begin(), v.end());
    out.push_back(intervals(v, h));
  }
  return out;
}

// One cell of the grid: which columns, with which ridge.
struct Cell {
  JointErrorParts parts = JointErrorParts::None;
  int K = -1;  // harmonics (-1: none)
  double alpha = 0, alpha_c = 0;
  bool operator==(const Cell& c) const { return parts == c.parts && K == c.K && alpha == c.alpha && alpha_c == c.alpha_c; }
};

// A solution split into what it means: per modelled joint its series, the compliance, and the
// first-stage change fitted with them (the term's: taken off with it where it does not apply).
struct Solution {
  int K = -1;
  std::vector<VectorX> series;  // per modelled joint: 1 + 2K
  VectorX compliance;           // over the design's compliance columns (zeros where unused), >= 0
  VectorX total;                // p
};

Solution nothing(const Design& d) {
  Solution s;
  s.compliance = VectorX::Zero(d.nc());
  s.total = VectorX::Zero(d.p);
  return s;
}

// min 1/2 c'Sc - b'c subject to c >= 0 (S symmetric positive definite, small): Lawson-Hanson's active set.
VectorX nonnegative_qp(const MatrixX& S, const VectorX& b) {
  const Eigen::Index n = b.size();
  VectorX c = VectorX::Zero(n);
  std::vector<bool> free(static_cast<std::size_t>(n), false);
  const double tol = 1e-12 * std::max(b.cwiseAbs().maxCoeff(), 1e-300);
  for (Eigen::Index outer = 0; outer < 3 * n + 3; ++outer) {
    const VectorX g = b - S * c;  // the descent direction's gradient
    Eigen::Index t = -1;
    double best = tol;
    for (Eigen::Index k = 0; k < n; ++k)
      if (!free[static_cast<std::size_t>(k)] && g[k] > best) best = g[k], t = k;
    if (t < 0) break;
    free[static_cast<std::size_t>(t)] = true;
    for (Eigen::Index inner = 0; inner <= n; ++inner) {
      std::vector<Eigen::Index> P;
      for (Eigen::Index k = 0; k < n; ++k)
        if (free[static_cast<std::size_t>(k)]) P.push_back(k);
      MatrixX Spp(static_cast<Eigen::Index>(P.size()), static_cast<Eigen::Index>(P.size()));
      VectorX bp(static_cast<Eigen::Index>(P.size()));
      for (std::size_t a = 0; a < P.size(); ++a) {
        bp[static_cast<Eigen::Index>(a)] = b[P[a]];
        for (std::size_t e = 0; e < P.size(); ++e) Spp(static_cast<Eigen::Index>(a), static_cast<Eigen::Index>(e)) = S(P[a], P[e]);
      }
      const VectorX z = Spp.ldlt().solve(bp);
      if ((z.array() > 0).all()) {
        c.setZero();
        for (std::size_t a = 0; a < P.size(); ++a) c[P[a]] = z[static_cast<Eigen::Index>(a)];
        break;
      }
      double step = 1.0;  // toward z until a free variable reaches 0
      for (std::size_t a = 0; a < P.size(); ++a) {
        const double za = z[static_cast<Eigen::Index>(a)], ca = c[P[a]];
        if (za <= 0 && ca - za > 0) step = std::min(step, ca / (ca - za));
      }
      for (std::size_t a = 0; a < P.size(); ++a) c[P[a]] += step * (z[static_cast<Eigen::Index>(a)] - c[P[a]]);
      for (std::size_t a = 0; a < P.size(); ++a)
        if (c[P[a]] <= 1e-300) {
          c[P[a]] = 0;
          free[static_cast<std::size_t>(P[a])] = false;
        }
    }
  }
  return c;
}

// One fold's training system, factored once for every cell: per harmonics alpha the Cholesky factor
// of the free columns at Kmax (the factor of any K is its leading block), the first stage's own.
// `alphas`: each harmonics alpha with the largest K its cells need (the factor's size).
class FoldSystem {
 public:
  FoldSystem(const Design& d, MatrixX G, VectorX b, const std::map<double, int>& alphas, const JointErrorOptions& o)
      : d_(d), G_(std::move(G)), b_(std::move(b)), order_penalty_(o.order_penalty) {
    const Eigen::Index p = d.p, nh = d.nh();
    dh_ = nh > 0 ? std::max(G_.diagonal().segment(p, nh).mean(), 1e-300) : 1.0;
    MatrixX A = G_.topLeftCorner(p, p);
    for (Eigen::Index k = 0; k < p; ++k) A(k, k) += 1e-6 * std::max(G_(k, k), 1e-300);
    factor(A, fs_);
    if (nh == 0) return;
    for (const auto& ak : alphas) {
      const double al = ak.first;
      const Eigen::Index n = d.free_cols(ak.second), nhk = n - p;
      MatrixX F = G_.topLeftCorner(n, n);
      for (Eigen::Index k = 0; k < p; ++k) F(k, k) += 1e-6 * std::max(G_(k, k), 1e-300);
      for (Eigen::Index c = 0; c < nhk; ++c) {
        const double kk = static_cast<double>(((c / d.m) + 1) / 2);  // harmonic order of basis element c / m
        F(p + c, p + c) += al * dh_ * std::pow(1.0 + kk * kk, order_penalty_);
      }
      factor(F, free_[al]);
    }
  }

  //! The cell's solution. Cells of one (K, alpha) share the profiling of the free columns (the
  //! compliance alphas only change a small system): pass the same `cache` for them.
  struct Profile {
    int K = -2;
    double alpha = -1;
    VectorX f;       // A_ff^-1 b_f
    MatrixX Afc, Y;  // A_fc and A_ff^-1 A_fc over the live compliance columns
  };
  Solution solve(const Cell& c, const std::vector<bool>& live_c, Profile& cache) const {
    const int K = has_harmonics(c.parts) ? c.K : -1;
    const Eigen::Index n = d_.free_cols(K), p = d_.p;
    const Factor& L = K < 0 ? fs_ : free_.at(c.alpha);
    const bool hit = cache.K == K && (K < 0 || cache.alpha == c.alpha);
    if (!hit) {
      cache = Profile{};
      cache.K = K;
      cache.alpha = c.alpha;
      cache.f = L.solve(b_.head(n), n);
    }
    VectorX f = cache.f;
    Solution s;
    s.K = K;
    s.compliance = VectorX::Zero(d_.nc());
    if (has_compliance(c.parts)) {
      std::vector<Eigen::Index> C;
      for (Eigen::Index k = 0; k < d_.nc(); ++k)
        if (live_c[static_cast<std::size_t>(k)]) C.push_back(k);
      const Eigen::Index nc = static_cast<Eigen::Index>(C.size());
      if (nc > 0) {
        MatrixX S(nc, nc);
        VectorX bc(nc);
        if (cache.Y.size() == 0) {
          cache.Afc.resize(n, nc);
          for (Eigen::Index a = 0; a < nc; ++a) cache.Afc.col(a) = G_.col(d_.ccol(C[static_cast<std::size_t>(a)])).head(n);
          cache.Y = L.solve(cache.Afc, n);  // A_ff^-1 A_fc: the free columns profiled out
        }
        const MatrixX& Afc = cache.Afc;
        const MatrixX& Y = cache.Y;
        for (Eigen::Index a = 0; a < nc; ++a) {
          bc[a] = b_[d_.ccol(C[static_cast<std::size_t>(a)])];
          for (Eigen::Index e = 0; e < nc; ++e) S(a, e) = G_(d_.ccol(C[static_cast<std::size_t>(a)]), d_.ccol(C[static_cast<std::size_t>(e)]));
        }
        for (Eigen::Index a = 0; a < nc; ++a) S(a, a) += c.alpha_c * std::max(S(a, a), 1e-300);
        S.noalias() -= Afc.transpose() * Y;
        const VectorX cc = nonnegative_qp(S, bc - Afc.transpose() * f);
        f.noalias() -= Y * cc;
        for (Eigen::Index a = 0; a < nc; ++a) s.compliance[C[static_cast<std::size_t>(a)]] = cc[a];
      }
    }
    s.total = f.head(p);
    if (K >= 0)
      for (int jj = 0; jj < d_.m; ++jj) {
        VectorX w(1 + 2 * K);
        for (int a = 0; a < 1 + 2 * K; ++a) w[a] = f[d_.hcol(jj, a)];
        s.series.push_back(w);
      }
    return s;
  }

 private:
  // A Cholesky factor whose leading blocks solve the leading systems (LDLT of the whole where it is not SPD).
  struct Factor {
    MatrixX L;
    MatrixX A;  // kept for the fallback
    bool llt = true;
    MatrixX solve(const MatrixX& B, Eigen::Index n) const {
      if (n == 0) return MatrixX(0, B.cols());
      if (!llt) return A.topLeftCorner(n, n).ldlt().solve(B);
      MatrixX Y = B;
      const auto Ln = L.topLeftCorner(n, n);
      Ln.triangularView<Eigen::Lower>().solveInPlace(Y);
      Ln.transpose().triangularView<Eigen::Upper>().solveInPlace(Y);
      return Y;
    }
  };
  static void factor(const MatrixX& A, Factor& f) {
    Eigen::LLT<MatrixX> llt(A);
    f.llt = llt.info() == Eigen::Success;
    if (f.llt) f.L = llt.matrixLLT();
    else f.A = A;
  }
  const Design& d_;
  MatrixX G_;
  VectorX b_;
  double dh_ = 1, order_penalty_ = 1;
  Factor fs_;
  std::map<double, Factor> free_;
};

// The compliance's deflection of every joint (and tilt axis) at pose i: u (dof + 2 entries).
void compliance_at(const Design& d, const VectorX& c, Eigen::Index i, double* u) {
  for (int j = 0; j < d.dof + 2; ++j) u[j] = 0;
  for (Eigen::Index k = 0; k < d.nc(); ++k)
    if (c[k] != 0) u[d.ccols[static_cast<std::size_t>(k)].joint] += d.Fc(i, k) * c[k];
}

// Per joint (and tilt axis) with compliance: the deflections over `rows` [lo, hi] and the fade width.
std::vector<ComplianceRange> compliance_ranges(const Design& d, const VectorX& c, const std::vector<Eigen::Index>& rows,
                                               const JointErrorOptions& o) {
  std::vector<ComplianceRange> out;
  if (c.size() == 0 || !(c.array() != 0).any()) return out;
  std::vector<bool> has(static_cast<std::size_t>(d.dof + 2), false);
  for (Eigen::Index k = 0; k < d.nc(); ++k)
    if (c[k] != 0) has[static_cast<std::size_t>(d.ccols[static_cast<std::size_t>(k)].joint)] = true;
  std::vector<double> lo(static_cast<std::size_t>(d.dof + 2), std::numeric_limits<double>::infinity()),
      hi(static_cast<std::size_t>(d.dof + 2), -std::numeric_limits<double>::infinity());
  std::vector<double> u(static_cast<std::size_t>(d.dof + 2));
  for (Eigen::Index i : rows) {
    compliance_at(d, c, i, u.data());
    for (int j = 0; j < d.dof + 2; ++j) {
      lo[static_cast<std::size_t>(j)] = std::min(lo[static_cast<std::size_t>(j)], u[static_cast<std::size_t>(j)]);
      hi[static_cast<std::size_t>(j)] = std::max(hi[static_cast<std::size_t>(j)], u[static_cast<std::size_t>(j)]);
    }
  }
  for (int j = 0; j < d.dof + 2; ++j)
    if (has[static_cast<std::size_t>(j)] && !rows.empty()) {
      const double a = lo[static_cast<std::size_t>(j)], b = hi[static_cast<std::size_t>(j)];
      out.push_back({j, a, b, std::max(o.compliance_fade * (b - a), 1e-12)});
    }
  return out;
}

// Per-pose errors of a solution on the test rows of a fold (residuals Rf), with the domain rules of
// the model fitted on the fold's training rows: the term applies with the smallest of the weights of
// its series' coverage (and fade) and of its compliance's ranges, its first-stage change with it.
void test_errors(const Design& d, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& Rf,
                 const std::vector<Eigen::Index>& test, const Solution& s, const std::vector<Intervals>& cov, double fade,
                 const std::vector<ComplianceRange>& ranges, std::vector<double>& e) {
  e.resize(test.size());
  const int n = 1 + 2 * std::max(s.K, 0);
  std::vector<double> u(static_cast<std::size_t>(d.dof + 2));
  const bool comp = s.compliance.size() && (s.compliance.array() != 0).any();
  for (std::size_t t = 0; t < test.size(); ++t) {
    const Eigen::Index i = test[t];
    Vector3 pred = Vector3::Zero();
    const auto& J = d.Jt[static_cast<std::size_t>(i)];
    double w = 1.0;
    for (std::size_t jj = 0; jj < s.series.size() && w > 0; ++jj) {
      const int j = d.joints[jj];
      w = std::min(w, fade_weight(distance_to(cov[jj], Q(i, j)), fade));
      pred += J.col(j) * d.Phi[jj].row(i).head(n).dot(s.series[jj]);
    }
    if (comp && w > 0) {
      compliance_at(d, s.compliance, i, u.data());
      for (const ComplianceRange& r : ranges) {
        const double x = u[static_cast<std::size_t>(r.joint)];
        w = std::min(w, fade_weight(x < r.lower_rad ? r.lower_rad - x : x - r.upper_rad, r.fade_rad));
      }
      for (int j = 0; j < d.dof + 2; ++j) pred += J.col(j) * u[static_cast<std::size_t>(j)];
    }
    if (d.p && w > 0) pred += d.X->middleRows(3 * i, 3) * s.total;
    e[t] = (Rf.row(i).transpose() - w * pred).norm();
  }
}

// The physical bounds of a solution: the compliance's largest deflection of the point anywhere (its
// lumped masses >= 0 at their largest levers at once) and the series' largest amplitude over a turn.
// The compliance's largest deflection of the measured point on the rows [m].
double compliance_on_rows(const Design& d, const VectorX& c, const std::vector<Eigen::Index>& rows) {
  double top = 0;
  std::vector<double> u(static_cast<std::size_t>(d.dof + 2));
  for (Eigen::Index i : rows) {
    compliance_at(d, c, i, u.data());
    Vector3 p = Vector3::Zero();
    for (int j = 0; j < d.dof + 2; ++j) p += d.Jt[static_cast<std::size_t>(i)].col(j) * u[static_cast<std::size_t>(j)];
    top = std::max(top, p.norm());
  }
  return top;
}

double compliance_bound(const Design& d, const VectorX& c) {
  std::vector<double> dq(static_cast<std::size_t>(d.dof + 2), 0.0);
  for (Eigen::Index k = 0; k < d.nc() && c.size(); ++k)
    dq[static_cast<std::size_t>(d.ccols[static_cast<std::size_t>(k)].joint)] += std::abs(c[k]) * d.clever[k];
  double b = 0;
  for (int j = 0; j < d.dof + 2; ++j) b += dq[static_cast<std::size_t>(j)] * d.jlever[j];
  return b;
}

// The series' largest amplitude over its domain (its coverage and fade) [rad], from the second harmonic
// on: the offset and the first harmonic trade with the kinematic stage (a zero offset, a tilted axis)
// and are bounded with it; what is left is the gears' own error.
double series_amplitude(const Solution& s, const std::vector<Intervals>& cov, double fade) {
  double top = 0;
  for (std::size_t jj = 0; jj < s.series.size(); ++jj) {
    const VectorX& w = s.series[jj];
    const int K = static_cast<int>((w.size() - 1) / 2);
    if (K <= 1) continue;
    const double step = 2.0 * M_PI / (16.0 * K + 64);  // several samples per period of the highest harmonic
    for (const auto& iv : cov[jj])
      for (double x = iv[0] - fade; x <= iv[1] + fade; x += step) {
        double v = 0;
        for (int k = 2; k <= K; ++k) v += w[2 * k - 1] * std::sin(k * x) + w[2 * k] * std::cos(k * x);
        top = std::max(top, std::abs(v));
      }
  }
  return top;
}

// The model of a solution: series with their coverage and fade, the compliance
// (lumped point masses; the one at the measured point as the last body's mass and first moment) with
// its ranges, correction and bound.
JointErrorModel model_of(const Design& d, const Solution& s, const Eigen::Ref<const MatrixX>& Q,
                         const std::vector<Eigen::Index>& rows, const JointErrorOptions& o,
                         const std::vector<std::string>& names) {
  const double margin = o.margin_deg * M_PI / 180.0;
  const int K = s.K;
  std::vector<JointHarmonics> hs(static_cast<std::size_t>(d.dof));
  if (!s.series.empty()) {
    const double h = coverage_half_width(K, o);
    const auto cov = coverage(d, Q, rows, h);
    for (int jj = 0; jj < d.m; ++jj) {
      const int j = d.joints[static_cast<std::size_t>(jj)];
      JointHarmonics& jh = hs[static_cast<std::size_t>(j)];
      const VectorX& w = s.series[static_cast<std::size_t>(jj)];
      jh.harmonics = K;
      jh.offset_rad = w[0];
      jh.sin_rad.resize(K);
      jh.cos_rad.resize(K);
      for (int k = 0; k < K; ++k) {
        jh.sin_rad[k] = w[1 + 2 * k];
        jh.cos_rad[k] = w[2 + 2 * k];
      }
      double lo = std::numeric_limits<double>::infinity(), hi = -lo;
      for (Eigen::Index i : rows) {
        lo = std::min(lo, Q(i, j));
        hi = std::max(hi, Q(i, j));
      }
      jh.lower_rad = lo;
      jh.upper_rad = hi;
      jh.coverage_rad = cov[static_cast<std::size_t>(jj)];
      jh.fade_rad = K > 0 ? h : 0.0;
    }
  }
  GravityCompliance gc;
  gc.gravity_base = o.gravity_base.normalized();
  std::map<std::pair<int, int>, ComplianceTerm> terms;  // by (joint, body), in that order
  for (std::size_t k = 0; k < d.ccols.size(); ++k) {
    const double v = s.compliance.size() ? s.compliance[static_cast<Eigen::Index>(k)] : 0.0;
    if (v == 0.0) continue;
    const detail::ComplianceColumn& cc = d.ccols[k];
    ComplianceTerm& t = terms[{cc.joint, cc.body}];
    t.joint = cc.joint;
    t.body = cc.body;
    t.mass_rad_per_m += v;
    if (cc.tool) t.moment_rad += v * d.p_last;  // a point mass at the measured point: mass and first moment
  }
  for (const auto& kv : terms) gc.terms.push_back(kv.second);
  if (!gc.terms.empty()) {
    gc.ranges = compliance_ranges(d, s.compliance, rows, o);
    gc.bound_m = compliance_bound(d, s.compliance);
  }
  std::vector<ParamDelta> correction;
  if (!s.series.empty() || !gc.terms.empty())
    for (Eigen::Index k = 0; k < s.total.size(); ++k)
      if (s.total[k] != 0.0) correction.push_back({names[static_cast<std::size_t>(k)], s.total[k]});
  return JointErrorModel(std::move(hs), margin, std::move(gc), std::move(correction));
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

}  // namespace

JointErrorFit fit_joint_errors(const RobotModel& robot, const Eigen::Ref<const MatrixX>& Q,
                               const Eigen::Ref<const MatrixX>& R, const std::vector<CvFold>& folds,
                               JointErrorParts parts, const JointErrorOptions& o,
                               const std::vector<MatrixX>* R_per_fold, const MatrixX* first_stage,
                               const std::vector<std::string>* names, const RobotModel* gravity_chain) {
  return fit_joint_errors_variants(robot, Q, R, folds, {parts}, o, R_per_fold, first_stage, names, gravity_chain).front();
}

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
  // K with at most max_features_per_equation x 3N features (the modelled joints are known after the design's levers)
  Design d;
  build_design(d, robot, gravity_chain ? *gravity_chain : robot, Q, o, false, -1);  // the joints a series is for
  std::vector<int> grid;
  if (want_h)
    for (int K : o.harmonics_grid)
      if (!d.joints.empty() &&
          static_cast<double>(d.joints.size()) * (1 + 2 * K) <= o.max_features_per_equation * 3.0 * static_cast<double>(N))
        grid.push_back(K);
  std::sort(grid.begin(), grid.end());
  grid.erase(std::unique(grid.begin(), grid.end()), grid.end());
  build_design(d, robot, gravity_chain ? *gravity_chain : robot, Q, o, want_c, grid.empty() ? -1 : grid.back());
  if (grid.empty()) d.joints.clear();  // no series
  std::vector<std::string> names;
  if (first_stage && first_stage->cols() > 0) {
    d.X = first_stage;
    d.p = first_stage->cols();
    names = *first_stage_names;
  }
  std::vector<Eigen::Index> all(static_cast<std::size_t>(N));
  std::iota(all.begin(), all.end(), 0);
  // compliance columns the data see (a vertical joint 1 sees no gravity torque, a body at its joint's origin no mass term)
  std::vector<bool> live_c(static_cast<std::size_t>(d.nc()));
  {
    VectorX e = VectorX::Zero(d.nc());  // each column's energy: sum of (J_j f)^2 over the rows
    for (Eigen::Index i = 0; i < N; ++i)
      for (Eigen::Index k = 0; k < d.nc(); ++k)
        e[k] += d.Jt[static_cast<std::size_t>(i)].col(d.ccols[static_cast<std::size_t>(k)].joint).squaredNorm() * d.Fc(i, k) * d.Fc(i, k);
    const double top = e.size() ? e.maxCoeff() : 0.0;
    for (Eigen::Index k = 0; k < d.nc(); ++k) live_c[static_cast<std::size_t>(k)] = top > 0 && e[k] > 1e-8 * top;
  }
  // every cell of every variant, the first stage alone first
  std::vector<std::vector<Cell>> vcells;
  std::vector<Cell> cells{Cell{}};
  for (auto v : variants) {
    auto cs = cells_of(v, grid, o);
    if (v == JointErrorParts::Compliance && d.nc() == 0) cs.clear();
    if (v == JointErrorParts::Both && d.nc() == 0)  // no compliance column: the harmonics alone
      for (auto& c : cs) c.parts = JointErrorParts::Harmonics, c.alpha_c = 0;
    vcells.push_back(cs);
    for (const auto& c : cs)
      if (std::find(cells.begin(), cells.end(), c) == cells.end()) cells.push_back(c);
  }
  auto cell_index = [&](const Cell& c) { return static_cast<std::size_t>(std::find(cells.begin(), cells.end(), c) - cells.begin()); };
  std::map<double, int> alphas;  // each harmonics alpha and the largest K of its cells
  if (want_h && d.m > 0)
    for (double al : o.alpha_grid) alphas[al] = grid.back();
  auto system_of = [&](MatrixX& G, const std::vector<Eigen::Index>& rows, const Eigen::Ref<const MatrixX>& Rr,
                       const std::map<double, int>& a) {
    return FoldSystem(d, std::move(G), rhs(d, rows, Rr), a, o);
  };

  std::vector<std::vector<FoldScore>> score(folds.size(), std::vector<FoldScore>(cells.size()));
  std::vector<std::vector<Solution>> fold_solutions(folds.size(), std::vector<Solution>(cells.size()));
  std::map<int, std::vector<std::size_t>> parts_of;
  for (std::size_t fi = 0; fi < folds.size(); ++fi) parts_of[folds[fi].partition].push_back(fi);
  // The plan: per partition its universe (training + test rows), and which Grams to compute: the test
  // Grams, all but the last where the universe's Gram is already known and the tests tile it (the last
  // is the rest), the universe's own where the tests do not tile it.
  struct Part {
    std::vector<std::size_t> members;
    std::vector<Eigen::Index> u;
    bool tiles = false;
    int source = -1;  // index of the partition whose universe Gram this one shares (-1: its own)
    MatrixX Gu;
  };
  std::vector<Part> plan;
  for (const auto& pm : parts_of) {
    Part pt;
    pt.members = pm.second;
    pt.u = folds[pt.members[0]].train;
    pt.u.insert(pt.u.end(), folds[pt.members[0]].test.begin(), folds[pt.members[0]].test.end());
    std::sort(pt.u.begin(), pt.u.end());
    if (std::adjacent_find(pt.u.begin(), pt.u.end()) != pt.u.end())
      throw InputError("joint errors: fold '" + folds[pt.members[0]].name + "' has rows both in training and test");
    std::size_t covered = 0;
    for (std::size_t fi : pt.members) {
      if (folds[fi].train.size() + folds[fi].test.size() != pt.u.size())
        throw InputError("joint errors: the folds of partition " + std::to_string(pm.first) + " do not share their rows");
      covered += folds[fi].test.size();
    }
    pt.tiles = covered == pt.u.size();
    for (std::size_t q = 0; q < plan.size(); ++q)
      if (plan[q].source < 0 && plan[q].u == pt.u) pt.source = static_cast<int>(q);
    plan.push_back(std::move(pt));
  }
  std::vector<MatrixX> Gt(folds.size());
  std::vector<std::pair<std::size_t, std::size_t>> jobs;  // (partition, member index; members.size(): its universe)
  for (std::size_t q = 0; q < plan.size(); ++q) {
    const Part& pt = plan[q];
    const std::size_t k = pt.source >= 0 && pt.tiles ? pt.members.size() - 1 : pt.members.size();
    for (std::size_t m = 0; m < k; ++m) jobs.push_back({q, m});
    if (pt.source < 0 && !pt.tiles) jobs.push_back({q, pt.members.size()});
  }
  parallel_for(jobs.size(), o.threads, [&](std::size_t j) {
    Part& pt = plan[jobs[j].first];
    if (jobs[j].second == pt.members.size()) pt.Gu = gram(d, pt.u);
    else Gt[pt.members[jobs[j].second]] = gram(d, folds[pt.members[jobs[j].second]].test);
  });
  MatrixX Gall;
  for (Part& pt : plan) {  // in order: a shared universe's own partition comes first
    if (pt.source >= 0) pt.Gu = plan[static_cast<std::size_t>(pt.source)].Gu;
    else if (pt.tiles) {
      pt.Gu = Gt[pt.members[0]];
      for (std::size_t m = 1; m < pt.members.size(); ++m) pt.Gu += Gt[pt.members[m]];
    }
    if (pt.source >= 0 && pt.tiles) {
      MatrixX& last = Gt[pt.members.back()];
      last = pt.Gu;
      for (std::size_t m = 0; m + 1 < pt.members.size(); ++m) last -= Gt[pt.members[m]];
    }
    if (pt.u.size() == static_cast<std::size_t>(N) && Gall.size() == 0) Gall = pt.Gu;
  }
  std::vector<const MatrixX*> universe_of(folds.size());
  for (const Part& pt : plan)
    for (std::size_t fi : pt.members) universe_of[fi] = &pt.Gu;
  // CV: per fold, the training Gram (universe minus test), its right-hand side from the fold's own
  // first stage, every cell solved and scored on the test rows with the fold's own domain rules. The
  // random folds first: on the blocked ones a (K, alpha) is scored only where some cell of it comes
  // within 25 % of the best random-fold error at its K (a ridge far too strong or weak for a K is
  // not what extrapolates best there either: fewer, smaller factorizations).
  std::vector<bool> scored(cells.size(), true);
  auto run_fold = [&](std::size_t fi, const std::map<double, int>& a) {
    const CvFold& f = folds[fi];
    const Eigen::Ref<const MatrixX> Rf = R_per_fold ? Eigen::Ref<const MatrixX>((*R_per_fold)[fi]) : R;
    MatrixX Gtr = *universe_of[fi] - Gt[fi];
    Gt[fi] = MatrixX();
    const FoldSystem sys = system_of(Gtr, f.train, Rf, a);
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
      fold_solutions[fi][ci] = std::move(s);
    }
  };
  std::vector<std::size_t> random_f, blocked_f;
  for (std::size_t fi = 0; fi < folds.size(); ++fi) (folds[fi].blocked ? blocked_f : random_f).push_back(fi);
  parallel_for(random_f.size(), o.threads, [&](std::size_t k) { run_fold(random_f[k], alphas); });
  std::map<double, int> blocked_alphas;
  {
    std::map<int, double> best;  // per K: the best random-fold SSE of a cell with harmonics
    std::vector<double> sse(cells.size(), 0.0);
    for (std::size_t ci = 0; ci < cells.size(); ++ci) {
      for (std::size_t fi : random_f) sse[ci] += score[fi][ci].sse;
      if (has_harmonics(cells[ci].parts))
        best[cells[ci].K] = best.count(cells[ci].K) ? std::min(best[cells[ci].K], sse[ci]) : sse[ci];
    }
    for (std::size_t ci = 0; ci < cells.size(); ++ci) {
      const Cell& c = cells[ci];
      if (!has_harmonics(c.parts)) continue;
      if (sse[ci] <= 1.25 * 1.25 * best[c.K]) blocked_alphas[c.alpha] = std::max(blocked_alphas.count(c.alpha) ? blocked_alphas[c.alpha] : 0, c.K);
    }
    for (std::size_t ci = 0; ci < cells.size(); ++ci) {
      const Cell& c = cells[ci];
      if (has_harmonics(c.parts) && (!blocked_alphas.count(c.alpha) || c.K > blocked_alphas[c.alpha])) scored[ci] = false;
    }
  }
  parallel_for(blocked_f.size(), o.threads, [&](std::size_t k) { run_fold(blocked_f[k], blocked_alphas); });
  if (Gall.size() == 0) Gall = gram(d, all);
  std::vector<double> sse_r(cells.size(), 0.0), sse_b(cells.size(), 0.0);
  double n_r = 0, n_b = 0;
  for (std::size_t fi = 0; fi < folds.size(); ++fi) {
    for (std::size_t ci = 0; ci < cells.size(); ++ci) (folds[fi].blocked ? sse_b : sse_r)[ci] += score[fi][ci].sse;
    (folds[fi].blocked ? n_b : n_r) += static_cast<double>(folds[fi].test.size());
  }
  auto rms = [](double sse, double n) { return n > 0 ? std::sqrt(std::max(sse, 0.0) / n) : 0.0; };
  const double r0 = rms(sse_r[0], n_r), b0 = rms(sse_b[0], n_b);
  // The worst blocked fold of a cell: of the folds where its mean error exceeds the first stage's by
  // more than the fold's noise (fold_noise_sigmas standard errors of the paired difference, and more
  // than fold_noise_share of the first stage's mean error there), the one of the largest excess in
  // standard errors; that excess [m]. folds.size(): none.
  auto worst_fold = [&](std::size_t ci, double& excess_m, double& z_m) {
    double worst = -std::numeric_limits<double>::infinity();
    std::size_t at = folds.size();
    for (std::size_t fi = 0; fi < folds.size(); ++fi) {
      if (!folds[fi].blocked) continue;
      const FoldScore& s = score[fi][ci];
      const double n = static_cast<double>(folds[fi].test.size()), mean = s.diff / n;
      const double var = n > 1 ? std::max(0.0, (s.diff2 - s.diff * s.diff / n) / (n - 1)) : 0.0;
      const double z = mean / std::max(std::sqrt(var / n), 1e-15);
      if (z > o.fold_noise_sigmas && mean > o.fold_noise_share * score[fi][0].norms / n && z > worst)
        worst = z, at = fi, excess_m = mean;
    }
    z_m = worst;
    return at;
  };
  const FoldSystem all_sys = system_of(Gall, all, R, alphas);  // Gall moved in
  std::vector<JointErrorFit> out;
  for (std::size_t vi = 0; vi < variants.size(); ++vi) {
    JointErrorFit fit;
    fit.joints = d.joints;
    fit.cv_rms_none_m = r0;
    fit.blocked_rms_none_m = b0;
    fit.cv_rms_m = r0;
    fit.blocked_rms_m = b0;
    auto geo = [&](const JointErrorCvRow& row) { return n_b > 0 ? std::sqrt(row.cv_rms_m * row.blocked_rms_m) : row.cv_rms_m; };
    for (const Cell& c : vcells[vi]) {
      const std::size_t ci = cell_index(c);
      JointErrorCvRow row{c.parts, has_harmonics(c.parts) ? c.K : -1, c.alpha, c.alpha_c, rms(sse_r[ci], n_r),
                          rms(sse_b[ci], n_b), false, ""};
      std::ostringstream why;
      why.precision(4);
      double excess = 0, z = 0;
      const std::size_t wf = worst_fold(ci, excess, z);
      if (!scored[ci] && n_b > 0)
        why << "not scored on the blocked folds: its random-fold error is more than 25 % above the best at K = " << c.K;
      else if (row.cv_rms_m > r0) why << "worse than the first stage alone on the random folds";
      else if (n_b > 0 && row.blocked_rms_m > b0) why << "worse than the first stage alone on the blocked folds";
      else if (wf < folds.size())
        why << "worse than the first stage alone on '" << folds[wf].name << "' by " << excess * 1e3 << " mm (" << z
            << " standard errors)";
      row.note = why.str();
      row.eligible = row.note.empty();
      fit.table.push_back(row);
    }
    // the best eligible cell (smallest geometric mean of random and blocked RMS; near-ties of 0.5 % to
    // the simpler) whose all-data fit lies within the physical bounds
    std::size_t best = 0;
    Solution s = nothing(d);
    const double reach = d.jlever.size() ? d.jlever[d.dof] : 0.0;
    for (;;) {
      std::size_t pick = 0, row_at = 0;
      double best_score = n_b > 0 ? std::sqrt(r0 * b0) : r0;
      for (std::size_t r = 0; r < fit.table.size(); ++r)
        if (fit.table[r].eligible && geo(fit.table[r]) < best_score * 0.995) {
          best_score = geo(fit.table[r]);
          pick = cell_index(vcells[vi][r]);
          row_at = r;
        }
      if (pick == 0) break;
      FoldSystem::Profile cache;
      Solution sp = all_sys.solve(cells[pick], live_c, cache);
      const double h = coverage_half_width(std::max(sp.K, 0), o);
      const double cb = compliance_bound(d, sp.compliance), sa = series_amplitude(sp, coverage(d, Q, all, h), h);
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
      if (why.str().empty()) {
        best = pick;
        s = std::move(sp);
        fit.compliance_bound_m = cb;
        fit.series_amplitude_rad = sa;
        break;
      }
      fit.table[row_at].eligible = false;
      fit.table[row_at].note = why.str();
    }
    const Cell& c = cells[best];
    std::ostringstream why;
    why.precision(4);
    if (best == 0) {
      why << "no " << to_string(variants[vi]) << " cell beats the first stage alone on the random (" << r0 * 1e3
          << " mm RMS), the blocked folds (" << b0 * 1e3 << " mm) and each blocked fold within the physical bounds: nothing modelled";
    } else {
      fit.cv_rms_m = rms(sse_r[best], n_r);
      fit.blocked_rms_m = rms(sse_b[best], n_b);
      why << "smallest geometric mean of random-fold (" << fit.cv_rms_m * 1e3 << " mm RMS) and blocked-fold ("
          << fit.blocked_rms_m * 1e3 << " mm) CV among the cells no worse than the first stage alone (" << r0 * 1e3 << " / "
          << b0 * 1e3 << " mm) on them and on each blocked fold, within the physical bounds";
    }
    fit.reason = why.str();
    fit.parts = c.parts;
    fit.harmonics = has_harmonics(c.parts) ? c.K : -1;
    fit.alpha = c.alpha;
    fit.compliance_alpha = c.alpha_c;
    fit.model = model_of(d, s, Q, all, o, names);
    fit.first_stage_correction = s.total;
    for (std::size_t fi = 0; fi < folds.size(); ++fi) {
      const Solution& sf = fold_solutions[fi][best];
      fit.fold_models.push_back(model_of(d, sf, Q, folds[fi].train, o, names));
      fit.fold_first_stage_corrections.push_back(sf.total);
    }
    fit.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    out.push_back(std::move(fit));
  }
  return out;
}

}  // namespace elmcal
