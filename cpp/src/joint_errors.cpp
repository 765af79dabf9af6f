// fit_joint_errors: per-joint series and gravity compliance fitted through the Jacobian,
// together with a first-order correction of the first stage; K and the alphas by CV on
// random and blocked folds (the blocked ones score extrapolation, with the coverage rule
// of the model itself: a series outside its coverage is left out with its correction).
#include <elmcal/core/error.hpp>
#include <elmcal/calibration/joint_errors.hpp>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <random>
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

bool has(JointErrorParts p, JointErrorParts q) { return (static_cast<int>(p) & static_cast<int>(q)) != 0; }

// Basis of one joint at K harmonics: [1, sin x, cos x, sin 2x, cos 2x, ...] (1 + 2K),
// so that the basis at K is a prefix of the basis at any larger K.
void basis_row(double x, int K, double* out) {
  out[0] = 1.0;
  const double s1 = std::sin(x), c1 = std::cos(x);
  double s = s1, c = c1;
  for (int k = 0; k < K; ++k) {
    out[1 + 2 * k] = s;
    out[2 + 2 * k] = c;
    const double sn = s * c1 + c * s1;
    c = c * c1 - s * s1;
    s = sn;
  }
}

// f(0..n-1) on up to `threads` threads (0: the hardware's, at most 4). Exceptions are rethrown.
void parallel_for(std::size_t n, int threads, const std::function<void(std::size_t)>& f) {
  std::size_t t = threads > 0 ? static_cast<std::size_t>(threads) : std::min<std::size_t>(4, std::max(1u, std::thread::hardware_concurrency()));
  t = std::min(t, n);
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
        }
      }
    });
  for (auto& th : pool) th.join();
  if (err) std::rethrow_exception(err);
}

// Coverage of a series with K harmonics: within h(K) of a sample.
double coverage_half_width(int K, const JointErrorOptions& o) {
  const double margin = o.margin_deg * M_PI / 180.0;
  if (K <= 0) return 2.0 * M_PI;  // an offset applies at every angle
  return std::max(margin, o.coverage_periods * 2.0 * M_PI / K);
}

// Merged intervals [v - h, v + h] of the sorted values v.
std::vector<std::array<double, 2>> intervals(const std::vector<double>& sorted, double h) {
  std::vector<std::array<double, 2>> out;
  for (double v : sorted) {
    if (!out.empty() && v - h <= out.back()[1]) out.back()[1] = std::max(out.back()[1], v + h);
    else out.push_back({v - h, v + h});
  }
  return out;
}

bool inside(const std::vector<std::array<double, 2>>& iv, double x) {
  auto it = std::upper_bound(iv.begin(), iv.end(), x, [](double v, const std::array<double, 2>& c) { return v < c[0]; });
  return it != iv.begin() && x <= (it - 1)->at(1);
}

// Everything the fit needs per pose, computed once: Jacobians, bases, compliance features.
struct Design {
  int dof = 0, m = 0, Kmax = 0, nb = 1;
  std::vector<int> joints;                  // modelled joints (series)
  std::vector<std::array<int, 3>> ccols;    // compliance columns: (joint, body, feature 0..3)
  std::vector<Eigen::Matrix<double, 3, Eigen::Dynamic>> Jt;  // per pose: 3 x dof
  std::vector<MatrixX> Phi;                 // per modelled joint: N x nb
  MatrixX Fc;                               // N x nc compliance feature values
  const MatrixX* X = nullptr;               // 3N x p first-stage columns
  Eigen::Index p = 0;

  Eigen::Index nh() const { return static_cast<Eigen::Index>(m) * nb; }
  Eigen::Index nc() const { return static_cast<Eigen::Index>(ccols.size()); }
  Eigen::Index cols() const { return nh() + nc() + p; }
  Eigen::Index hcol(int jj, int a) const { return static_cast<Eigen::Index>(jj) * nb + a; }

  // The 3 rows of pose i (3 x cols()).
  void rows(Eigen::Index i, Eigen::Ref<MatrixX> out) const {
    const auto& J = Jt[static_cast<std::size_t>(i)];
    for (int jj = 0; jj < m; ++jj)
      out.middleCols(hcol(jj, 0), nb).noalias() =
          J.col(joints[static_cast<std::size_t>(jj)]) * Phi[static_cast<std::size_t>(jj)].row(i);
    for (Eigen::Index c = 0; c < nc(); ++c) out.col(nh() + c) = J.col(ccols[static_cast<std::size_t>(c)][0]) * Fc(i, c);
    if (p) out.rightCols(p) = X->middleRows(3 * i, 3);
  }
};

// G = sum over rows of D_i^T D_i, from the structure of D: a series or compliance column is a
// joint's Jacobian column times a scalar feature, so each block is F_a^T diag(J_a . J_b) F_b over
// the rows (one weighted product instead of three); the first-stage columns are dense.
MatrixX gram(const Design& d, const std::vector<Eigen::Index>& rows) {
  const Eigen::Index n = d.cols(), nr = static_cast<Eigen::Index>(rows.size()), nh = d.nh(), nc = d.nc();
  MatrixX G = MatrixX::Zero(n, n);
  if (nr == 0) return G;
  // the scalar features of every series/compliance column over the rows, and each column's joint
  MatrixX F(nr, nh + nc);
  std::vector<int> joint_of(static_cast<std::size_t>(nh + nc));
  for (int jj = 0; jj < d.m; ++jj) {
    for (Eigen::Index r = 0; r < nr; ++r) F.block(r, d.hcol(jj, 0), 1, d.nb) = d.Phi[static_cast<std::size_t>(jj)].row(rows[static_cast<std::size_t>(r)]);
    for (int a = 0; a < d.nb; ++a) joint_of[static_cast<std::size_t>(d.hcol(jj, a))] = d.joints[static_cast<std::size_t>(jj)];
  }
  for (Eigen::Index c = 0; c < nc; ++c) {
    for (Eigen::Index r = 0; r < nr; ++r) F(r, nh + c) = d.Fc(rows[static_cast<std::size_t>(r)], c);
    joint_of[static_cast<std::size_t>(nh + c)] = d.ccols[static_cast<std::size_t>(c)][0];
  }
  // column groups of one joint each (contiguous runs of joint_of)
  std::vector<std::pair<Eigen::Index, Eigen::Index>> groups;  // (start, length)
  for (Eigen::Index c = 0; c < nh + nc; ++c)
    if (c == 0 || joint_of[static_cast<std::size_t>(c)] != joint_of[static_cast<std::size_t>(c - 1)]) groups.push_back({c, 1});
    else ++groups.back().second;
  VectorX w(nr);
  MatrixX WF;
  for (std::size_t a = 0; a < groups.size(); ++a)
    for (std::size_t b = a; b < groups.size(); ++b) {
      const int ja = joint_of[static_cast<std::size_t>(groups[a].first)], jb = joint_of[static_cast<std::size_t>(groups[b].first)];
      for (Eigen::Index r = 0; r < nr; ++r) {
        const auto& J = d.Jt[static_cast<std::size_t>(rows[static_cast<std::size_t>(r)])];
        w[r] = J.col(ja).dot(J.col(jb));
      }
      WF = w.asDiagonal() * F.middleCols(groups[b].first, groups[b].second);
      G.block(groups[a].first, groups[b].first, groups[a].second, groups[b].second).noalias() =
          F.middleCols(groups[a].first, groups[a].second).transpose() * WF;
      if (b != a)
        G.block(groups[b].first, groups[a].first, groups[b].second, groups[a].second) =
            G.block(groups[a].first, groups[b].first, groups[a].second, groups[b].second).transpose();
    }
  if (d.p) {  // first-stage columns: X^T X and X^T D (D_i = J_a f_a)
    const Eigen::Index x0 = nh + nc;
    for (std::size_t a = 0; a < groups.size(); ++a) {
      const int ja = joint_of[static_cast<std::size_t>(groups[a].first)];
      MatrixX A(nr, d.p);  // J_a^T X_i per row
      for (Eigen::Index r = 0; r < nr; ++r) {
        const Eigen::Index i = rows[static_cast<std::size_t>(r)];
        A.row(r) = d.Jt[static_cast<std::size_t>(i)].col(ja).transpose() * d.X->middleRows(3 * i, 3);
      }
      G.block(x0, groups[a].first, d.p, groups[a].second).noalias() = A.transpose() * F.middleCols(groups[a].first, groups[a].second);
      G.block(groups[a].first, x0, groups[a].second, d.p) = G.block(x0, groups[a].first, d.p, groups[a].second).transpose();
    }
    for (Eigen::Index i : rows) G.bottomRightCorner(d.p, d.p).noalias() += d.X->middleRows(3 * i, 3).transpose() * d.X->middleRows(3 * i, 3);
  }
  return G;
}

// b = sum over rows of D_i^T r_i.
VectorX rhs(const Design& d, const std::vector<Eigen::Index>& rows, const Eigen::Ref<const MatrixX>& R) {
  VectorX b = VectorX::Zero(d.cols());
  MatrixX M(3, d.cols());
  for (Eigen::Index i : rows) {
    d.rows(i, M);
    b.noalias() += M.transpose() * R.row(i).transpose();
  }
  return b;
}

// One cell of the grid: which columns, with which ridge.
struct Cell {
  JointErrorParts parts = JointErrorParts::None;
  int K = -1;
  double alpha = 0, alpha_c = 0;
};

struct Columns {
  std::vector<Eigen::Index> idx;  // into the design's columns
  Eigen::Index n_h = 0, n_c = 0;  // harmonic and compliance columns among them (then the first stage)
  std::vector<int> kk;            // harmonic order of each harmonic column
  std::vector<Eigen::Index> c_used;  // design compliance column of each compliance column
};

Columns columns_of(const Design& d, const Cell& c, const std::vector<bool>& live_c) {
  Columns out;
  if (has(c.parts, JointErrorParts::Harmonics))
    for (int jj = 0; jj < d.m; ++jj)
      for (int a = 0; a < 1 + 2 * c.K; ++a) {
        out.idx.push_back(d.hcol(jj, a));
        out.kk.push_back((a + 1) / 2);
      }
  out.n_h = static_cast<Eigen::Index>(out.idx.size());
  if (has(c.parts, JointErrorParts::Compliance))
    for (Eigen::Index k = 0; k < d.nc(); ++k)
      if (live_c[static_cast<std::size_t>(k)]) {
        out.idx.push_back(d.nh() + k);
        out.c_used.push_back(k);
      }
  out.n_c = static_cast<Eigen::Index>(out.idx.size()) - out.n_h;
  for (Eigen::Index k = 0; k < d.p; ++k) out.idx.push_back(d.nh() + d.nc() + k);
  return out;
}

MatrixX sub(const MatrixX& G, const std::vector<Eigen::Index>& idx) {
  const Eigen::Index n = static_cast<Eigen::Index>(idx.size());
  MatrixX S(n, n);
  for (Eigen::Index c = 0; c < n; ++c)
    for (Eigen::Index r = 0; r < n; ++r) S(r, c) = G(idx[static_cast<std::size_t>(r)], idx[static_cast<std::size_t>(c)]);
  return S;
}

VectorX sub(const VectorX& b, const std::vector<Eigen::Index>& idx) {
  VectorX s(static_cast<Eigen::Index>(idx.size()));
  for (std::size_t r = 0; r < idx.size(); ++r) s[static_cast<Eigen::Index>(r)] = b[idx[r]];
  return s;
}

// Ridge: harmonic k gets alpha (1 + k^2)^s x their mean diagonal, compliance alpha_c x its own, the
// first-stage columns a scaled 1e-6 of their own diagonal (it keeps them out of directions the data
// hardly see, where a linear step is no valid correction of a nonlinear chain).
VectorX solve_cell(const MatrixX& G, const VectorX& b, const Columns& cols, const Cell& cell, double order_penalty) {
  MatrixX A = G;
  const Eigen::Index nh = cols.n_h, nc = cols.n_c, n = A.rows();
  if (nh > 0) {
    const double dh = std::max(G.diagonal().head(nh).mean(), 1e-300);
    for (Eigen::Index k = 0; k < nh; ++k)
      A(k, k) += cell.alpha * dh * std::pow(1.0 + static_cast<double>(cols.kk[static_cast<std::size_t>(k)]) *
                                                      cols.kk[static_cast<std::size_t>(k)], order_penalty);
  }
  // compliance: each column relative to its own diagonal (a wrist's small torques are not shrunk
  // more than a shoulder's large ones)
  for (Eigen::Index k = nh; k < nh + nc; ++k) A(k, k) += cell.alpha_c * std::max(G(k, k), 1e-300);
  for (Eigen::Index k = nh + nc; k < n; ++k) A(k, k) += 1e-6 * std::max(G(k, k), 1e-300);
  Eigen::LLT<MatrixX> llt(A);
  if (llt.info() == Eigen::Success) return llt.solve(b);
  return A.ldlt().solve(b);
}

// A solution split into what it means: per modelled joint its series and the first-stage change it
// owns (joint parameters, the measured point and the registration: taken off with the series where
// it does not apply), the compliance, and c0 (the rest of the first-stage change).
struct Solution {
  std::vector<VectorX> series;   // per modelled joint: 1 + 2K
  std::vector<VectorX> owned;    // per modelled joint: p (first-stage change it owns)
  VectorX compliance;            // over the design's compliance columns (zeros where unused)
  VectorX c0;                    // p
  VectorX total;                 // p: every first-stage change
};

Solution split(const Design& d, const MatrixX& Gtr, const Columns& cols, const Cell& cell, const VectorX& w) {
  Solution s;
  const int n = has(cell.parts, JointErrorParts::Harmonics) ? 1 + 2 * cell.K : 0;
  s.compliance = VectorX::Zero(d.nc());
  for (Eigen::Index k = 0; k < cols.n_c; ++k) s.compliance[cols.c_used[static_cast<std::size_t>(k)]] = w[cols.n_h + k];
  s.total = w.tail(d.p);
  s.c0 = s.total;
  if (n == 0) return s;
  // the change joint jj owns: what the first stage absorbs of its series, -(X'X)^-1 X' D_j w_j
  MatrixX XX;
  Eigen::LDLT<MatrixX> ldlt;
  if (d.p) {
    const Eigen::Index x0 = d.nh() + d.nc();
    XX = Gtr.block(x0, x0, d.p, d.p);
    XX.diagonal() += 1e-6 * XX.diagonal().cwiseMax(1e-300);
    ldlt.compute(XX);
  }
  for (int jj = 0; jj < d.m; ++jj) {
    const VectorX wj = w.segment(static_cast<Eigen::Index>(jj) * n, n);
    s.series.push_back(wj);
    VectorX cj = VectorX::Zero(d.p);
    if (d.p) {
      const Eigen::Index x0 = d.nh() + d.nc();
      cj = -ldlt.solve(Gtr.block(x0, d.hcol(jj, 0), d.p, n) * wj);
    }
    s.c0 -= cj;
    s.owned.push_back(cj);
  }
  return s;
}

// Coverage of each modelled joint from rows (at half-width h).
std::vector<std::vector<std::array<double, 2>>> coverage(const Design& d, const Eigen::Ref<const MatrixX>& Q,
                                                         const std::vector<Eigen::Index>& rows, double h) {
  std::vector<std::vector<std::array<double, 2>>> out;
  for (int j : d.joints) {
    std::vector<double> v;
    v.reserve(rows.size());
    for (Eigen::Index i : rows) v.push_back(Q(i, j));
    std::sort(v.begin(), v.end());
    out.push_back(intervals(v, h));
  }
  return out;
}

// Squared error of the test rows of fold f for a solution, with the coverage of the fold's training rows.
double test_sse(const Design& d, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& Rf,
                const std::vector<Eigen::Index>& test, const Solution& s, int K,
                const std::vector<std::vector<std::array<double, 2>>>& cov) {
  double sse = 0;
  const int n = 1 + 2 * K;
  std::vector<double> phi(static_cast<std::size_t>(std::max(n, 1)));
  for (Eigen::Index i : test) {
    Vector3 pred = Vector3::Zero();
    VectorX c = s.c0;
    const auto& J = d.Jt[static_cast<std::size_t>(i)];
    for (std::size_t jj = 0; jj < s.series.size(); ++jj) {
      const int j = d.joints[jj];
      if (!inside(cov[jj], Q(i, j))) continue;
      const double v = d.Phi[jj].row(i).head(n).dot(s.series[jj]);
      pred += J.col(j) * v;
      c += s.owned[jj];
    }
    for (Eigen::Index k = 0; k < d.nc(); ++k)
      if (s.compliance[k] != 0.0) pred += J.col(d.ccols[static_cast<std::size_t>(k)][0]) * (d.Fc(i, k) * s.compliance[k]);
    if (d.p) pred += d.X->middleRows(3 * i, 3) * c;
    sse += (Rf.row(i).transpose() - pred).squaredNorm();
  }
  return sse;
}

// The model of a solution: series with their coverage and owned corrections, and the compliance.
JointErrorModel model_of(const Design& d, const Solution& s, int K, const Eigen::Ref<const MatrixX>& Q,
                         const std::vector<Eigen::Index>& rows, const JointErrorOptions& o,
                         const std::vector<std::string>& names) {
  const double margin = o.margin_deg * M_PI / 180.0;
  std::vector<JointHarmonics> hs(static_cast<std::size_t>(d.dof));
  if (!s.series.empty()) {
    const auto cov = coverage(d, Q, rows, coverage_half_width(K, o));
    for (int jj = 0; jj < d.m; ++jj) {
      const int j = d.joints[static_cast<std::size_t>(jj)];
      JointHarmonics& h = hs[static_cast<std::size_t>(j)];
      const VectorX& w = s.series[static_cast<std::size_t>(jj)];
      h.harmonics = K;
      h.offset_rad = w[0];
      h.sin_rad.resize(K);
      h.cos_rad.resize(K);
      for (int k = 0; k < K; ++k) {
        h.sin_rad[k] = w[1 + 2 * k];
        h.cos_rad[k] = w[2 + 2 * k];
      }
      double lo = std::numeric_limits<double>::infinity(), hi = -lo;
      for (Eigen::Index i : rows) {
        lo = std::min(lo, Q(i, j));
        hi = std::max(hi, Q(i, j));
      }
      h.lower_rad = lo;
      h.upper_rad = hi;
      h.coverage_rad = cov[static_cast<std::size_t>(jj)];
      const VectorX& c = s.owned[static_cast<std::size_t>(jj)];
      for (Eigen::Index k = 0; k < c.size(); ++k)
        if (c[k] != 0.0) h.correction.push_back({names[static_cast<std::size_t>(k)], c[k]});
    }
  }
  GravityCompliance gc;
  gc.gravity_base = o.gravity_base.normalized();
  std::map<std::pair<int, int>, ComplianceTerm> terms;  // by (joint, body), in that order
  for (std::size_t k = 0; k < d.ccols.size(); ++k) {
    const double v = s.compliance.size() ? s.compliance[static_cast<Eigen::Index>(k)] : 0.0;
    if (v == 0.0) continue;
    ComplianceTerm& t = terms[{d.ccols[k][0], d.ccols[k][1]}];
    t.joint = d.ccols[k][0];
    t.body = d.ccols[k][1];
    if (d.ccols[k][2] == 0) t.mass_rad_per_m = v;
    else t.moment_rad[d.ccols[k][2] - 1] = v;
  }
  for (const auto& [key, t] : terms) gc.terms.push_back(t);
  return JointErrorModel(std::move(hs), margin, std::move(gc));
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
  if (robot.dof() > 32) throw InputError("joint errors: at most 32 joints");
  if (o.harmonics_grid.empty() || o.alpha_grid.empty() || o.compliance_alpha_grid.empty())
    throw InputError("joint errors: empty harmonics or alpha grid");
  for (int K : o.harmonics_grid)
    if (K < 0 || K > 4096) throw InputError("joint errors: harmonics must be in 0..4096, got " + std::to_string(K));
  for (const auto* g : {&o.alpha_grid, &o.compliance_alpha_grid})
    for (double l : *g)
      if (!(l > 0) || !std::isfinite(l)) throw InputError("joint errors: alpha must be finite and > 0");
  if (!(o.margin_deg >= 0) || !std::isfinite(o.margin_deg)) throw InputError("joint errors: margin_deg must be >= 0");
  if (!(o.order_penalty >= 0) || !std::isfinite(o.order_penalty)) throw InputError("joint errors: order_penalty must be >= 0");
  if (!(o.coverage_periods > 0) || !std::isfinite(o.coverage_periods))
    throw InputError("joint errors: coverage_periods must be > 0");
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

// Translational Jacobians of every pose, the joints with a lever worth a series, the compliance
// columns the data see.
void build(Design& d, const RobotModel& robot, const RobotModel& gravity_chain, const Eigen::Ref<const MatrixX>& Q,
           const JointErrorOptions& o, bool compliance) {
  const Eigen::Index N = Q.rows();
  const int dof = robot.dof();
  d.dof = dof;
  d.Jt.resize(static_cast<std::size_t>(N));
  VectorX lever = VectorX::Zero(dof);
  Matrix6X J(6, dof);
  Vector3 a1, a2;  // the base tilt's axes: their "Jacobian columns" a x p (rotation about the root)
  base_tilt_axes(o.gravity_base.normalized(), a1, a2);
  for (Eigen::Index i = 0; i < N; ++i) {
    robot.jacobian(Q.row(i).transpose(), J);
    const Vector3 p = robot.fk_unchecked(Q.row(i).transpose()).translation();
    auto& Jt = d.Jt[static_cast<std::size_t>(i)];
    Jt.resize(3, dof + 2);
    Jt.leftCols(dof) = J.topRows<3>();
    Jt.col(dof) = a1.cross(p);
    Jt.col(dof + 1) = a2.cross(p);
    lever += J.topRows<3>().colwise().squaredNorm().transpose();
  }
  lever = (lever / static_cast<double>(N)).cwiseSqrt();
  for (int j = 0; j < dof; ++j)
    if (robot.joint(j).type != JointType::Prismatic && robot.joint(j).type != JointType::Fixed &&
        lever[j] >= o.min_lever_ratio * lever.maxCoeff() && lever[j] > 0)
      d.joints.push_back(j);
  d.m = static_cast<int>(d.joints.size());
  if (!compliance) return;
  const Vector3 g = o.gravity_base.normalized();
  // Point masses at the bodies' origins (motors, housings) and the last body's centre of mass (the
  // tool and the payload): the free first moments of every body would let the compliance take on
  // errors of other kinds in the measured configurations, and extrapolate them wrongly.
  // Which joints (and base axes) carry a gravity torque worth a model: the RMS over the poses of the
  // torque lever of equal masses on every body beyond them, at least compliance_min_lever_ratio of
  // the largest (a wrist's small torques give its lumped terms freedom to take on errors of other kinds).
  std::vector<Transform> F(static_cast<std::size_t>(dof + 2));
  std::vector<Vector3> ax(static_cast<std::size_t>(dof + 2));
  VectorX tl = VectorX::Zero(dof + 2);
  for (Eigen::Index i = 0; i < N; ++i) {
    const VectorX q = Q.row(i).transpose();
    gravity_chain.body_frames(q.data(), F.data(), ax.data());
    with_base_tilt(F.data(), ax.data(), dof, g);
    for (int j = 0; j < dof + 2; ++j) {
      double sum = 0, f[4];
      for (int b = j < dof ? j : 0; b < dof; ++b) {
        compliance_features(F.data(), ax.data(), dof, g, j, b, f);
        sum += f[0];
      }
      tl[j] += sum * sum;
    }
  }
  tl = (tl / static_cast<double>(N)).cwiseSqrt();
  for (int j = 0; j < dof + 2; ++j)  // the joints, then the base tilt's two axes (every body)
    if ((j >= dof || robot.joint(j).type != JointType::Prismatic) && tl[j] > 0 &&
        tl[j] >= o.compliance_min_lever_ratio * tl.maxCoeff())
      for (int i = j < dof ? j : 0; i < dof; ++i)
        for (int f = 0; f < (i == dof - 1 ? 4 : 1); ++f) d.ccols.push_back({j, i, f});
  d.Fc.resize(N, d.nc());
  for (Eigen::Index i = 0; i < N; ++i) {
    const VectorX q = Q.row(i).transpose();
    gravity_chain.body_frames(q.data(), F.data(), ax.data());
    with_base_tilt(F.data(), ax.data(), dof, g);
    for (std::size_t k = 0; k < d.ccols.size(); ++k) {
      double f[4];
      compliance_features(F.data(), ax.data(), dof, g, d.ccols[k][0], d.ccols[k][1], f);
      d.Fc(i, static_cast<Eigen::Index>(k)) = f[d.ccols[k][2]];
    }
  }
}

void fill_basis(Design& d, const Eigen::Ref<const MatrixX>& Q) {
  const Eigen::Index N = Q.rows();
  d.nb = 1 + 2 * d.Kmax;
  d.Phi.assign(static_cast<std::size_t>(d.m), MatrixX(N, d.nb));
  std::vector<double> row(static_cast<std::size_t>(d.nb));
  for (int jj = 0; jj < d.m; ++jj)
    for (Eigen::Index i = 0; i < N; ++i) {
      basis_row(Q(i, d.joints[static_cast<std::size_t>(jj)]), d.Kmax, row.data());
      for (int a = 0; a < d.nb; ++a) d.Phi[static_cast<std::size_t>(jj)](i, a) = row[static_cast<std::size_t>(a)];
    }
}

// The cells of a variant, simplest first (K ascending, then the stronger ridge first).
std::vector<Cell> cells_of(JointErrorParts parts, const std::vector<int>& grid, const JointErrorOptions& o) {
  std::vector<Cell> out;
  std::vector<double> a = o.alpha_grid, ac = o.compliance_alpha_grid;
  std::sort(a.rbegin(), a.rend());
  std::sort(ac.rbegin(), ac.rend());
  if (parts == JointErrorParts::Compliance)
    for (double c : ac) out.push_back({parts, -1, 0.0, c});
  if (has(parts, JointErrorParts::Harmonics))
    for (int K : grid)
      for (double al : a) {
        if (parts == JointErrorParts::Both)
          for (double c : ac) out.push_back({parts, K, al, c});
        else
          out.push_back({parts, K, al, 0.0});
      }
  return out;
}

// k-means of the rows `rows` of X: farthest-point start (deterministic), 20 Lloyd iterations.
std::vector<int> kmeans(const MatrixX& X, const std::vector<Eigen::Index>& rows, int clusters) {
  const std::size_t n = rows.size();
  std::vector<VectorX> c{VectorX(X.row(rows[0]).transpose())};
  while (static_cast<int>(c.size()) < clusters) {
    double best = -1;
    VectorX far = c[0];
    for (Eigen::Index i : rows) {
      double dmin = std::numeric_limits<double>::infinity();
      for (const auto& x : c) dmin = std::min(dmin, (VectorX(X.row(i).transpose()) - x).squaredNorm());
      if (dmin > best) {
        best = dmin;
        far = X.row(i).transpose();
      }
    }
    c.push_back(far);
  }
  std::vector<int> lab(n, 0);
  for (int it = 0; it < 20; ++it) {
    for (std::size_t k = 0; k < n; ++k) {
      double best = std::numeric_limits<double>::infinity();
      for (int q = 0; q < clusters; ++q) {
        const double dd = (VectorX(X.row(rows[k]).transpose()) - c[static_cast<std::size_t>(q)]).squaredNorm();
        if (dd < best) {
          best = dd;
          lab[k] = q;
        }
      }
    }
    std::vector<VectorX> s(static_cast<std::size_t>(clusters), VectorX::Zero(X.cols()));
    std::vector<int> cnt(static_cast<std::size_t>(clusters), 0);
    for (std::size_t k = 0; k < n; ++k) {
      s[static_cast<std::size_t>(lab[k])] += X.row(rows[k]).transpose();
      ++cnt[static_cast<std::size_t>(lab[k])];
    }
    for (int q = 0; q < clusters; ++q)
      if (cnt[static_cast<std::size_t>(q)]) c[static_cast<std::size_t>(q)] = s[static_cast<std::size_t>(q)] / cnt[static_cast<std::size_t>(q)];
  }
  return lab;
}

}  // namespace

std::vector<CvFold> random_folds(Eigen::Index N, int k, std::uint64_t seed) {
  if (k < 2 || N < k) throw InputError("random folds: need 2 <= k <= N, got k = " + std::to_string(k) + ", N = " + std::to_string(N));
  std::vector<Eigen::Index> perm(static_cast<std::size_t>(N));
  std::iota(perm.begin(), perm.end(), 0);
  std::mt19937_64 rng(seed);
  std::shuffle(perm.begin(), perm.end(), rng);
  std::vector<int> fold(static_cast<std::size_t>(N));
  for (Eigen::Index r = 0; r < N; ++r) fold[static_cast<std::size_t>(perm[static_cast<std::size_t>(r)])] = static_cast<int>(r * k / N);
  std::vector<CvFold> out(static_cast<std::size_t>(k));
  for (int f = 0; f < k; ++f) out[static_cast<std::size_t>(f)].name = "random " + std::to_string(f + 1) + "/" + std::to_string(k);
  for (Eigen::Index i = 0; i < N; ++i)
    for (int f = 0; f < k; ++f) (fold[static_cast<std::size_t>(i)] == f ? out[static_cast<std::size_t>(f)].test : out[static_cast<std::size_t>(f)].train).push_back(i);
  return out;
}

std::vector<CvFold> blocked_folds(const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P,
                                  double min_range_rad, int clusters, int max_rows, int first_partition) {
  const Eigen::Index N = Q.rows();
  if (P.rows() != N || P.cols() != 3) throw InputError("blocked folds: points must be N x 3");
  std::vector<Eigen::Index> rows(static_cast<std::size_t>(N));
  std::iota(rows.begin(), rows.end(), 0);
  if (max_rows > 1 && N > max_rows) {
    std::vector<Eigen::Index> s;
    for (int k = 0; k < max_rows; ++k) s.push_back(static_cast<Eigen::Index>(static_cast<double>(k) * static_cast<double>(N - 1) / (max_rows - 1)));
    rows = s;
  }
  const std::size_t n = rows.size();
  std::vector<CvFold> out;
  int part = first_partition;
  const std::size_t min_block = std::max<std::size_t>(12, n / 10);
  for (Eigen::Index j = 0; j < Q.cols(); ++j) {
    std::vector<double> v;
    for (Eigen::Index i : rows) v.push_back(Q(i, j));
    std::vector<double> s = v;
    std::sort(s.begin(), s.end());
    if (s.back() - s.front() < min_range_rad) continue;
    const double med = s[s.size() / 2];
    CvFold lo, hi;
    for (std::size_t k = 0; k < n; ++k) {
      (v[k] < med ? lo.test : hi.test).push_back(rows[k]);
      (v[k] < med ? hi.train : lo.train).push_back(rows[k]);
    }
    if (lo.test.size() < min_block || hi.test.size() < min_block) continue;
    lo.name = "joint " + std::to_string(j + 1) + " lower half";
    hi.name = "joint " + std::to_string(j + 1) + " upper half";
    for (CvFold* f : {&lo, &hi}) {
      f->partition = part;
      f->blocked = true;
      out.push_back(std::move(*f));
    }
    ++part;
  }
  // Workspace halves: along each principal axis of the points, the two sides of the median.
  {
    MatrixX X(static_cast<Eigen::Index>(n), 3);
    for (std::size_t k = 0; k < n; ++k) X.row(static_cast<Eigen::Index>(k)) = P.row(rows[k]);
    const MatrixX Xc = X.rowwise() - X.colwise().mean();
    Eigen::SelfAdjointEigenSolver<Matrix3> es(Matrix3(Xc.transpose() * Xc));
    for (int a = 2; a >= 0; --a) {  // the largest spread first
      const VectorX v = Xc * es.eigenvectors().col(a);
      std::vector<double> sv(v.data(), v.data() + v.size());
      std::nth_element(sv.begin(), sv.begin() + static_cast<std::ptrdiff_t>(n / 2), sv.end());
      const double med = sv[n / 2];
      CvFold lo, hi;
      for (std::size_t k = 0; k < n; ++k) {
        (v[static_cast<Eigen::Index>(k)] < med ? lo.test : hi.test).push_back(rows[k]);
        (v[static_cast<Eigen::Index>(k)] < med ? hi.train : lo.train).push_back(rows[k]);
      }
      if (lo.test.size() < min_block || hi.test.size() < min_block) continue;
      lo.name = "workspace axis " + std::to_string(3 - a) + " lower half";
      hi.name = "workspace axis " + std::to_string(3 - a) + " upper half";
      for (CvFold* f : {&lo, &hi}) {
        f->partition = part;
        f->blocked = true;
        out.push_back(std::move(*f));
      }
      ++part;
    }
  }
  // Clusters of the workspace (the points) and of joint space (the joint vectors): leave one out.
  if (clusters >= 2 && n >= static_cast<std::size_t>(clusters) * min_block)
    for (const bool joints : {false, true}) {
      const MatrixX X = joints ? MatrixX(Q) : MatrixX(P);
      const std::vector<int> lab = kmeans(X, rows, clusters);
      std::vector<CvFold> cf(static_cast<std::size_t>(clusters));
      for (std::size_t k = 0; k < n; ++k)
        for (int q = 0; q < clusters; ++q) (lab[k] == q ? cf[static_cast<std::size_t>(q)].test : cf[static_cast<std::size_t>(q)].train).push_back(rows[k]);
      bool any = false;
      for (int q = 0; q < clusters; ++q) {
        CvFold& f = cf[static_cast<std::size_t>(q)];
        if (f.test.size() < min_block || f.train.size() < min_block) continue;
        f.name = std::string(joints ? "joint-space" : "workspace") + " cluster " + std::to_string(q + 1) + "/" + std::to_string(clusters);
        f.partition = part;
        f.blocked = true;
        out.push_back(std::move(f));
        any = true;
      }
      if (any) ++part;
    }
  return out;
}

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
  const Eigen::Index N = Q.rows();
  bool want_h = false, want_c = false;
  for (auto v : variants) {
    want_h = want_h || has(v, JointErrorParts::Harmonics);
    want_c = want_c || has(v, JointErrorParts::Compliance);
  }
  Design d;
  if (gravity_chain && gravity_chain->dof() != robot.dof())
    throw InputError("joint errors: the gravity chain has " + std::to_string(gravity_chain->dof()) + " joints, the robot " +
                     std::to_string(robot.dof()));
  build(d, robot, gravity_chain ? *gravity_chain : robot, Q, o, want_c);
  std::vector<std::string> names;
  if (first_stage && first_stage->cols() > 0) {
    d.X = first_stage;
    d.p = first_stage->cols();
    names = *first_stage_names;
  }
  std::vector<int> grid;  // K with at most max_features_per_equation x 3N features
  if (want_h)
    for (int K : o.harmonics_grid)
      if (d.m > 0 && static_cast<double>(d.m) * (1 + 2 * K) <= o.max_features_per_equation * 3.0 * static_cast<double>(N))
        grid.push_back(K);
  std::sort(grid.begin(), grid.end());
  grid.erase(std::unique(grid.begin(), grid.end()), grid.end());
  d.Kmax = grid.empty() ? 0 : grid.back();
  if (grid.empty()) d.m = 0, d.joints.clear();
  fill_basis(d, Q);
  std::vector<Eigen::Index> all(static_cast<std::size_t>(N));
  std::iota(all.begin(), all.end(), 0);
  MatrixX Gall;  // the Gram of all rows: the random partition's universe (below)
  const VectorX ball = rhs(d, all, R);
  // compliance columns the data see (a vertical joint 1 sees no gravity torque, a body at its joint's origin no mass term)
  std::vector<bool> live_c(static_cast<std::size_t>(d.nc()));
  {
    VectorX e = VectorX::Zero(d.nc());  // each column's energy: sum of (J_j f)^2 over the rows
    for (Eigen::Index i = 0; i < N; ++i)
      for (Eigen::Index k = 0; k < d.nc(); ++k)
        e[k] += d.Jt[static_cast<std::size_t>(i)].col(d.ccols[static_cast<std::size_t>(k)][0]).squaredNorm() * d.Fc(i, k) * d.Fc(i, k);
    const double top = e.size() ? e.maxCoeff() : 0.0;
    for (Eigen::Index k = 0; k < d.nc(); ++k) live_c[static_cast<std::size_t>(k)] = top > 0 && e[k] > 1e-8 * top;
  }
  // every cell of every variant, plus the first stage alone
  std::vector<std::vector<Cell>> vcells;
  std::vector<Cell> cells{Cell{}};
  for (auto v : variants) {
    auto cs = cells_of(v, grid, o);
    if (v == JointErrorParts::Compliance && d.nc() == 0) cs.clear();
    vcells.push_back(cs);
    for (const auto& c : cs)
      if (std::none_of(cells.begin(), cells.end(), [&](const Cell& x) {
            return x.parts == c.parts && x.K == c.K && x.alpha == c.alpha && x.alpha_c == c.alpha_c; }))
        cells.push_back(c);
  }
  auto cell_index = [&](const Cell& c) {
    for (std::size_t k = 0; k < cells.size(); ++k)
      if (cells[k].parts == c.parts && cells[k].K == c.K && cells[k].alpha == c.alpha && cells[k].alpha_c == c.alpha_c) return k;
    return std::size_t{0};
  };
  // CV: per fold, the training Gram (universe minus test), its right-hand side from the fold's own
  // first stage, every cell solved and scored on the test rows with the fold's coverage. The folds of
  // a partition share their rows (training + test); their test Grams sum to the universe's Gram.
  std::vector<double> sse_r(cells.size(), 0.0), sse_b(cells.size(), 0.0);
  double n_r = 0, n_b = 0;
  std::map<int, std::vector<std::size_t>> parts_of;
  for (std::size_t fi = 0; fi < folds.size(); ++fi) parts_of[folds[fi].partition].push_back(fi);
  std::vector<std::vector<Solution>> fold_solutions(folds.size(), std::vector<Solution>(cells.size()));
  std::vector<std::vector<double>> fold_sse(folds.size(), std::vector<double>(cells.size(), 0.0));
  for (const auto& pm : parts_of) {  // no structured binding: C++17 lambdas cannot capture one (clang refuses)
    const int part = pm.first;
    const std::vector<std::size_t>& members = pm.second;
    std::vector<Eigen::Index> u = folds[members[0]].train;
    u.insert(u.end(), folds[members[0]].test.begin(), folds[members[0]].test.end());
    std::sort(u.begin(), u.end());
    if (std::adjacent_find(u.begin(), u.end()) != u.end())
      throw InputError("joint errors: fold '" + folds[members[0]].name + "' has rows both in training and test");
    std::size_t covered = 0;
    for (std::size_t fi : members) {
      if (folds[fi].train.size() + folds[fi].test.size() != u.size())
        throw InputError("joint errors: the folds of partition " + std::to_string(part) + " do not share their rows");
      covered += folds[fi].test.size();
    }
    std::vector<MatrixX> Gt(members.size());
    parallel_for(members.size(), o.threads, [&](std::size_t k) { Gt[k] = gram(d, folds[members[k]].test); });
    MatrixX Gu;
    if (covered == u.size()) {  // the test sets tile the universe
      Gu = Gt[0];
      for (std::size_t k = 1; k < Gt.size(); ++k) Gu += Gt[k];
    } else {
      Gu = gram(d, u);
    }
    if (u.size() == static_cast<std::size_t>(N) && Gall.size() == 0) Gall = Gu;
    parallel_for(members.size(), o.threads, [&](std::size_t k) {
      const std::size_t fi = members[k];
      const CvFold& f = folds[fi];
      const Eigen::Ref<const MatrixX> Rf = R_per_fold ? Eigen::Ref<const MatrixX>((*R_per_fold)[fi]) : R;
      const MatrixX Gtr = Gu - Gt[k];
      const VectorX btr = rhs(d, f.train, Rf);
      std::map<int, std::vector<std::vector<std::array<double, 2>>>> cov;
      for (std::size_t ci = 0; ci < cells.size(); ++ci) {
        const Cell& c = cells[ci];
        Solution s;
        if (c.parts == JointErrorParts::None) {
          s.compliance = VectorX::Zero(d.nc());
          s.c0 = s.total = VectorX::Zero(d.p);
        } else {
          const Columns cols = columns_of(d, c, live_c);
          const VectorX w = solve_cell(sub(Gtr, cols.idx), sub(btr, cols.idx), cols, c, o.order_penalty);
          s = split(d, Gtr, cols, c, w);
        }
        const int K = has(c.parts, JointErrorParts::Harmonics) ? c.K : 0;
        auto it = cov.find(K);
        if (it == cov.end()) it = cov.emplace(K, coverage(d, Q, f.train, coverage_half_width(K, o))).first;
        fold_sse[fi][ci] = test_sse(d, Q, Rf, f.test, s, K, it->second);
        fold_solutions[fi][ci] = std::move(s);
      }
    });
  }
  for (std::size_t fi = 0; fi < folds.size(); ++fi) {
    for (std::size_t ci = 0; ci < cells.size(); ++ci) (folds[fi].blocked ? sse_b : sse_r)[ci] += fold_sse[fi][ci];
    (folds[fi].blocked ? n_b : n_r) += static_cast<double>(folds[fi].test.size());
  }
  if (Gall.size() == 0) Gall = gram(d, all);
  auto rms = [](double sse, double n) { return n > 0 ? std::sqrt(std::max(sse, 0.0) / n) : 0.0; };
  const double r0 = rms(sse_r[0], n_r), b0 = rms(sse_b[0], n_b);
  std::vector<JointErrorFit> out;
  for (std::size_t vi = 0; vi < variants.size(); ++vi) {
    JointErrorFit fit;
    fit.joints = d.joints;
    fit.cv_rms_none_m = r0;
    fit.blocked_rms_none_m = b0;
    fit.cv_rms_m = r0;
    fit.blocked_rms_m = b0;
    std::size_t best = 0;
    double best_score = n_b > 0 ? std::sqrt(r0 * b0) : r0;
    for (const Cell& c : vcells[vi]) {
      const std::size_t ci = cell_index(c);
      JointErrorCvRow row{c.parts, has(c.parts, JointErrorParts::Harmonics) ? c.K : -1, c.alpha, c.alpha_c,
                          rms(sse_r[ci], n_r), rms(sse_b[ci], n_b), false};
      row.eligible = row.cv_rms_m <= r0 && (n_b == 0 || row.blocked_rms_m <= b0);
      const double score = n_b > 0 ? std::sqrt(row.cv_rms_m * row.blocked_rms_m) : row.cv_rms_m;
      if (row.eligible && score < best_score * 0.995) {  // near-ties (0.5 %) go to the simpler cell
        best_score = score;
        best = ci;
      }
      fit.table.push_back(row);
    }
    const Cell& c = cells[best];
    std::ostringstream why;
    why.precision(4);
    if (best == 0) {
      why << "no " << to_string(variants[vi]) << " cell beats the first stage alone on both the random (" << r0 * 1e3
          << " mm RMS) and the blocked folds (" << b0 * 1e3 << " mm): nothing modelled";
    } else {
      fit.cv_rms_m = rms(sse_r[best], n_r);
      fit.blocked_rms_m = rms(sse_b[best], n_b);
      why << "smallest geometric mean of random-fold (" << fit.cv_rms_m * 1e3 << " mm RMS) and blocked-fold (" << fit.blocked_rms_m * 1e3
          << " mm) CV among the cells no worse than the first stage alone (" << r0 * 1e3 << " / " << b0 * 1e3 << " mm)";
    }
    fit.reason = why.str();
    fit.parts = c.parts;
    fit.harmonics = has(c.parts, JointErrorParts::Harmonics) ? c.K : -1;
    fit.alpha = c.alpha;
    fit.compliance_alpha = c.alpha_c;
    // the chosen cell on all rows, and per fold
    Solution s;
    if (best == 0) {
      s.compliance = VectorX::Zero(d.nc());
      s.c0 = s.total = VectorX::Zero(d.p);
    } else {
      const Columns cols = columns_of(d, c, live_c);
      s = split(d, Gall, cols, c, solve_cell(sub(Gall, cols.idx), sub(ball, cols.idx), cols, c, o.order_penalty));
    }
    const int K = fit.harmonics;
    fit.model = model_of(d, s, K, Q, all, o, names);
    fit.first_stage_correction = s.total;
    for (std::size_t fi = 0; fi < folds.size(); ++fi) {
      const Solution& sf = fold_solutions[fi][best];
      fit.fold_models.push_back(model_of(d, sf, K, Q, folds[fi].train, o, names));
      fit.fold_first_stage_corrections.push_back(sf.total);
    }
    fit.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    out.push_back(std::move(fit));
  }
  return out;
}

}  // namespace elmcal
