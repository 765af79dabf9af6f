// fit_joint_errors: the per-joint series fitted through the Jacobian, K and alpha by CV.
#include <elmcal/error.hpp>
#include <elmcal/joint_errors.hpp>

#include <Eigen/Cholesky>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

namespace elmcal {

namespace {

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

// Everything the CV needs, computed once at K_max: per-fold Grams and right-hand sides.
struct Design {
  int m = 0, Kmax = 0, nb = 0, folds = 0;  // modelled joints, harmonics, basis size per joint
  std::vector<int> joints;
  std::vector<std::vector<Eigen::Index>> rows;  // rows of each fold
  std::vector<MatrixX> Phi;                     // per joint: N x nb
  std::vector<MatrixX> Jt;                      // per pose: 3 x m translational Jacobian columns
  std::vector<MatrixX> G;                       // per fold: (m nb + p) x (m nb + p)
  const MatrixX* X = nullptr;                   // 3N x p first-stage columns (unpenalised), or none
  Eigen::Index p = 0;

  Eigen::Index col(int jj, int a) const { return static_cast<Eigen::Index>(jj) * nb + a; }
  Eigen::Index nf() const { return static_cast<Eigen::Index>(m) * nb; }

  // b_f = sum_{i in f} D_i^T r_i at K_max.
  Eigen::VectorXd rhs(const Eigen::Ref<const MatrixX>& R, int f) const {
    Eigen::VectorXd b = Eigen::VectorXd::Zero(nf() + p);
    for (Eigen::Index i : rows[static_cast<std::size_t>(f)]) {
      const Eigen::VectorXd u = Jt[static_cast<std::size_t>(i)].transpose() * R.row(i).transpose();
      for (int jj = 0; jj < m; ++jj) b.segment(col(jj, 0), nb) += u[jj] * Phi[static_cast<std::size_t>(jj)].row(i).transpose();
      if (p) b.tail(p) += X->middleRows(3 * i, 3).transpose() * R.row(i).transpose();
    }
    return b;
  }
  std::vector<Eigen::Index> index(int K) const {
    std::vector<Eigen::Index> idx;
    for (int jj = 0; jj < m; ++jj)
      for (int a = 0; a < 1 + 2 * K; ++a) idx.push_back(col(jj, a));
    for (Eigen::Index c = 0; c < p; ++c) idx.push_back(nf() + c);
    return idx;
  }
  // Prediction of the residual at row i with weights w over index(K).
  Vector3 predict(Eigen::Index i, const Eigen::VectorXd& w, int K) const {
    Eigen::VectorXd s(m);
    const int n = 1 + 2 * K;
    for (int jj = 0; jj < m; ++jj)
      s[jj] = Phi[static_cast<std::size_t>(jj)].row(i).head(n).dot(w.segment(static_cast<Eigen::Index>(jj) * n, n));
    Vector3 v = Jt[static_cast<std::size_t>(i)] * s;
    if (p) v += X->middleRows(3 * i, 3) * w.tail(p);
    return v;
  }
};

// Ridge on the first n - p entries (alpha relative to their mean Gram diagonal); the last p
// (first-stage corrections) carry a scaled ridge of 1e-6 of their own diagonal: it keeps them
// out of directions the data hardly see (where a linear step is no valid correction of a
// nonlinear chain), and is negligible elsewhere.
Eigen::VectorXd solve_ridge(const MatrixX& G, const Eigen::VectorXd& b, double alpha_rel, Eigen::Index p = 0) {
  const Eigen::Index n = G.rows(), h = n - p;
  MatrixX A = G;
  if (h > 0) A.diagonal().head(h).array() += alpha_rel * std::max(G.diagonal().head(h).mean(), 1e-300);
  for (Eigen::Index c = h; c < n; ++c) A(c, c) += 1e-6 * std::max(G(c, c), 1e-300);
  Eigen::LLT<MatrixX> llt(A);
  if (llt.info() == Eigen::Success) return llt.solve(b);
  return A.ldlt().solve(b);
}

MatrixX sub(const MatrixX& G, const std::vector<Eigen::Index>& idx) {
  MatrixX S(static_cast<Eigen::Index>(idx.size()), static_cast<Eigen::Index>(idx.size()));
  for (std::size_t c = 0; c < idx.size(); ++c)
    for (std::size_t r = 0; r < idx.size(); ++r) S(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) = G(idx[r], idx[c]);
  return S;
}

Eigen::VectorXd sub(const Eigen::VectorXd& b, const std::vector<Eigen::Index>& idx) {
  Eigen::VectorXd s(static_cast<Eigen::Index>(idx.size()));
  for (std::size_t r = 0; r < idx.size(); ++r) s[static_cast<Eigen::Index>(r)] = b[idx[r]];
  return s;
}

// The inputs checked; the folds' rows and the first-stage columns in d.
void prepare(Design& d, const RobotModel& robot, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& R,
             const std::vector<int>& fold, const JointErrorOptions& o, const std::vector<MatrixX>* R_per_fold,
             const MatrixX* first_stage) {
  const Eigen::Index N = Q.rows();
  const int dof = robot.dof();
  if (Q.cols() != dof)
    throw InputError("joint errors: expected " + std::to_string(dof) + " joint columns, got " + std::to_string(Q.cols()));
  if (R.rows() != N || R.cols() != 3)
    throw InputError("joint errors: residuals must be N x 3 with N = " + std::to_string(N) + ", got " +
                     std::to_string(R.rows()) + " x " + std::to_string(R.cols()));
  if (static_cast<Eigen::Index>(fold.size()) != N)
    throw InputError("joint errors: " + std::to_string(fold.size()) + " fold labels for " + std::to_string(N) + " rows");
  if (!Q.allFinite() || !R.allFinite()) throw InputError("joint errors: joints or residuals have non-finite values");
  if (o.harmonics_grid.empty() || o.alpha_grid.empty()) throw InputError("joint errors: empty harmonics or alpha grid");
  for (int K : o.harmonics_grid)
    if (K < 0 || K > 4096) throw InputError("joint errors: harmonics must be in 0..4096, got " + std::to_string(K));
  for (double l : o.alpha_grid)
    if (!(l > 0) || !std::isfinite(l)) throw InputError("joint errors: alpha must be finite and > 0");
  if (!(o.margin_deg >= 0) || !std::isfinite(o.margin_deg)) throw InputError("joint errors: margin_deg must be >= 0");
  d.folds = fold.empty() ? 0 : *std::max_element(fold.begin(), fold.end()) + 1;
  if (d.folds < 2 || *std::min_element(fold.begin(), fold.end()) < 0)
    throw InputError("joint errors: need fold labels 0..k-1 with k >= 2");
  d.rows.resize(static_cast<std::size_t>(d.folds));
  for (Eigen::Index i = 0; i < N; ++i) d.rows[static_cast<std::size_t>(fold[static_cast<std::size_t>(i)])].push_back(i);
  for (const auto& r : d.rows)
    if (r.empty()) throw InputError("joint errors: a CV fold is empty (fewer rows than folds?)");
  if (first_stage && (first_stage->rows() != 3 * N || !first_stage->allFinite()))
    throw InputError("joint errors: first-stage columns must be a finite 3N x p matrix with N = " + std::to_string(N));
  if (first_stage && first_stage->cols() > 0) {
    d.X = first_stage;
    d.p = first_stage->cols();
  }
  if (R_per_fold && static_cast<int>(R_per_fold->size()) != d.folds)
    throw InputError("joint errors: R_per_fold has " + std::to_string(R_per_fold->size()) + " matrices for " +
                     std::to_string(d.folds) + " folds");
}

// Translational Jacobians of every pose (returned) and the joints with a lever worth modelling (in d).
std::vector<Matrix6X> select_joints(Design& d, const RobotModel& robot, const Eigen::Ref<const MatrixX>& Q,
                                    const JointErrorOptions& o) {
  const Eigen::Index N = Q.rows();
  const int dof = robot.dof();
  std::vector<Matrix6X> J(static_cast<std::size_t>(N));
  VectorX lever = VectorX::Zero(dof);
  for (Eigen::Index i = 0; i < N; ++i) {
    J[static_cast<std::size_t>(i)] = robot.jacobian(Q.row(i).transpose());
    lever += J[static_cast<std::size_t>(i)].topRows<3>().colwise().squaredNorm().transpose();
  }
  lever = (lever / static_cast<double>(N)).cwiseSqrt();
  for (int j = 0; j < dof; ++j)
    if (robot.joint(j).type != JointType::Prismatic && robot.joint(j).type != JointType::Fixed &&
        lever[j] >= o.min_lever_ratio * lever.maxCoeff() && lever[j] > 0)
      d.joints.push_back(j);
  d.m = static_cast<int>(d.joints.size());
  return J;
}

// The basis of every modelled joint at K_max and the Jacobian columns of those joints, per pose.
void fill_basis(Design& d, const Eigen::Ref<const MatrixX>& Q, const std::vector<Matrix6X>& J) {
  const Eigen::Index N = Q.rows();
  d.nb = 1 + 2 * d.Kmax;
  d.Phi.assign(static_cast<std::size_t>(d.m), MatrixX(N, d.nb));
  d.Jt.resize(static_cast<std::size_t>(N));
  std::vector<double> row(static_cast<std::size_t>(d.nb));
  for (Eigen::Index i = 0; i < N; ++i) {
    d.Jt[static_cast<std::size_t>(i)].resize(3, d.m);
    for (int jj = 0; jj < d.m; ++jj) {
      const int j = d.joints[static_cast<std::size_t>(jj)];
      d.Jt[static_cast<std::size_t>(i)].col(jj) = J[static_cast<std::size_t>(i)].block<3, 1>(0, j);
      basis_row(Q(i, j), d.Kmax, row.data());
      for (int a = 0; a < d.nb; ++a) d.Phi[static_cast<std::size_t>(jj)](i, a) = row[static_cast<std::size_t>(a)];
    }
  }
}

// Per-fold Grams: block (j, j') = Phi_j^T diag(J_j . J_j') Phi_j' over the fold's rows, and the
// first-stage blocks X^T D and X^T X.
void fold_grams(Design& d) {
  const Eigen::Index nf = d.nf(), nt = nf + d.p;
  d.G.assign(static_cast<std::size_t>(d.folds), MatrixX::Zero(nt, nt));
  for (int f = 0; f < d.folds; ++f) {
    const auto& rows = d.rows[static_cast<std::size_t>(f)];
    const Eigen::Index nr = static_cast<Eigen::Index>(rows.size());
    std::vector<MatrixX> P(static_cast<std::size_t>(d.m), MatrixX(nr, d.nb));
    for (int jj = 0; jj < d.m; ++jj)
      for (Eigen::Index r = 0; r < nr; ++r) P[static_cast<std::size_t>(jj)].row(r) = d.Phi[static_cast<std::size_t>(jj)].row(rows[static_cast<std::size_t>(r)]);
    MatrixX& G = d.G[static_cast<std::size_t>(f)];
    for (int a = 0; a < d.m; ++a)
      for (int b = a; b < d.m; ++b) {
        Eigen::VectorXd w(nr);
        for (Eigen::Index r = 0; r < nr; ++r)
          w[r] = d.Jt[static_cast<std::size_t>(rows[static_cast<std::size_t>(r)])].col(a).dot(
              d.Jt[static_cast<std::size_t>(rows[static_cast<std::size_t>(r)])].col(b));
        const MatrixX blk = P[static_cast<std::size_t>(a)].transpose() * (w.asDiagonal() * P[static_cast<std::size_t>(b)]);
        G.block(d.col(a, 0), d.col(b, 0), d.nb, d.nb) = blk;
        if (b != a) G.block(d.col(b, 0), d.col(a, 0), d.nb, d.nb) = blk.transpose();
      }
    if (d.p) {  // first-stage blocks: X^T X and X^T D (D_i = J_i (x) phi_i)
      for (int a = 0; a < d.m; ++a) {
        MatrixX A(nr, d.p);
        for (Eigen::Index r = 0; r < nr; ++r) {
          const Eigen::Index i = rows[static_cast<std::size_t>(r)];
          A.row(r) = (d.X->middleRows(3 * i, 3).transpose() * d.Jt[static_cast<std::size_t>(i)].col(a)).transpose();
        }
        const MatrixX blk = A.transpose() * P[static_cast<std::size_t>(a)];
        G.block(nf, d.col(a, 0), d.p, d.nb) = blk;
        G.block(d.col(a, 0), nf, d.nb, d.p) = blk.transpose();
      }
      for (Eigen::Index i : rows) G.bottomRightCorner(d.p, d.p) += d.X->middleRows(3 * i, 3).transpose() * d.X->middleRows(3 * i, 3);
    }
  }
}

// The Grams and right-hand sides summed over all rows, and per fold.
struct Sums {
  MatrixX Gall;
  Eigen::VectorXd ball;
  std::vector<Eigen::VectorXd> bf;
  std::vector<double> rr;  // per fold: r'r
};

Sums sums(const Design& d, const Eigen::Ref<const MatrixX>& R) {
  const Eigen::Index nt = d.nf() + d.p;
  Sums S;
  S.Gall = MatrixX::Zero(nt, nt);
  for (const auto& G : d.G) S.Gall += G;
  S.bf.resize(static_cast<std::size_t>(d.folds));
  S.rr.assign(static_cast<std::size_t>(d.folds), 0.0);
  S.ball = Eigen::VectorXd::Zero(nt);
  for (int f = 0; f < d.folds; ++f) {
    S.bf[static_cast<std::size_t>(f)] = d.rhs(R, f);
    S.ball += S.bf[static_cast<std::size_t>(f)];
    for (Eigen::Index i : d.rows[static_cast<std::size_t>(f)]) S.rr[static_cast<std::size_t>(f)] += R.row(i).squaredNorm();
  }
  return S;
}

// CV over (K, alpha): held-out SSE = r'r - 2 w'b_f + w'G_f w, from the Grams alone. Fills the
// table and the choice (ties and near-ties, 0.5 %, go to the smaller K).
void cross_validate(const Design& d, const Sums& S, const std::vector<int>& grid, const JointErrorOptions& o,
                    Eigen::Index N, JointErrorFit& out) {
  const MatrixX& Gall = S.Gall;
  const Eigen::VectorXd& ball = S.ball;
  const auto& bf = S.bf;
  const auto& rr = S.rr;
  double best = std::numeric_limits<double>::infinity();
  for (int K : grid) {
    const auto idx = d.index(K);
    const MatrixX GK = sub(Gall, idx);
    const Eigen::VectorXd bK = sub(ball, idx);
    std::vector<MatrixX> GfK;
    std::vector<Eigen::VectorXd> bfK;
    for (int f = 0; f < d.folds; ++f) {
      GfK.push_back(sub(d.G[static_cast<std::size_t>(f)], idx));
      bfK.push_back(sub(bf[static_cast<std::size_t>(f)], idx));
    }
    for (double lam : o.alpha_grid) {
      double sse = 0;
      for (int f = 0; f < d.folds; ++f) {
        const auto fs = static_cast<std::size_t>(f);
        const Eigen::VectorXd w = solve_ridge(GK - GfK[fs], bK - bfK[fs], lam, d.p);
        sse += rr[fs] - 2 * w.dot(bfK[fs]) + w.dot(GfK[fs] * w);
      }
      const double rms = std::sqrt(std::max(sse, 0.0) / static_cast<double>(N));
      out.table.push_back({K, lam, rms});
      // ties and near-ties (0.5 %) go to the simpler model: the grid is sorted by K
      if (rms < best * 0.995 || (rms < best && K == out.harmonics)) {
        best = rms;
        out.harmonics = K;
        out.alpha = lam;
      }
    }
  }
  out.cv_rms_m = best;
}

// The series of the modelled joints from the solution wk at K harmonics (ranges from Q).
JointErrorModel model_of(const Design& d, const Eigen::VectorXd& wk, int K, const Eigen::Ref<const MatrixX>& Q, int dof,
                         double margin_rad) {
  const int n = 1 + 2 * K;
  std::vector<JointHarmonics> hs(static_cast<std::size_t>(dof));
  for (int jj = 0; jj < d.m; ++jj) {
    const int j = d.joints[static_cast<std::size_t>(jj)];
    JointHarmonics& h = hs[static_cast<std::size_t>(j)];
    h.harmonics = K;
    h.offset_rad = wk[static_cast<Eigen::Index>(jj) * n];
    h.sin_rad.resize(K);
    h.cos_rad.resize(K);
    for (int k = 0; k < K; ++k) {
      h.sin_rad[k] = wk[static_cast<Eigen::Index>(jj) * n + 1 + 2 * k];
      h.cos_rad[k] = wk[static_cast<Eigen::Index>(jj) * n + 2 + 2 * k];
    }
    h.lower_rad = Q.col(j).minCoeff();
    h.upper_rad = Q.col(j).maxCoeff();
  }
  return JointErrorModel(std::move(hs), margin_rad);
}

}  // namespace

JointErrorFit fit_joint_errors(const RobotModel& robot, const Eigen::Ref<const MatrixX>& Q,
                               const Eigen::Ref<const MatrixX>& R, const std::vector<int>& fold,
                               const JointErrorOptions& o, const std::vector<MatrixX>* R_per_fold,
                               const MatrixX* first_stage) {
  const auto t0 = std::chrono::steady_clock::now();
  const Eigen::Index N = Q.rows();
  const int dof = robot.dof();
  const double margin = o.margin_deg * M_PI / 180.0;
  Design d;
  prepare(d, robot, Q, R, fold, o, R_per_fold, first_stage);
  JointErrorFit out;
  const std::vector<Matrix6X> J = select_joints(d, robot, Q, o);
  out.joints = d.joints;
  out.cv_rms_none_m = std::sqrt(R.rowwise().squaredNorm().sum() / static_cast<double>(N));
  std::vector<int> grid;  // K with at most max_features_per_equation x 3N features
  for (int K : o.harmonics_grid)
    if (d.m > 0 && static_cast<double>(d.m) * (1 + 2 * K) <= o.max_features_per_equation * 3.0 * static_cast<double>(N))
      grid.push_back(K);
  std::sort(grid.begin(), grid.end());
  if (grid.empty()) {  // nothing to model (no lever, or too few poses for even the offsets)
    out.model = JointErrorModel(std::vector<JointHarmonics>(static_cast<std::size_t>(dof)), margin);
    out.cv_rms_m = out.cv_rms_none_m;
    out.out_of_fold_m = MatrixX::Zero(N, 3);
    out.fold_models.assign(static_cast<std::size_t>(d.folds), out.model);
    if (d.p) {
      out.first_stage_correction = VectorX::Zero(d.p);
      out.fold_first_stage_corrections.assign(static_cast<std::size_t>(d.folds), VectorX::Zero(d.p));
    }
    out.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return out;
  }
  d.Kmax = grid.back();
  fill_basis(d, Q, J);
  fold_grams(d);
  const Sums S = sums(d, R);
  cross_validate(d, S, grid, o, N, out);
  // The chosen model on all rows, and per fold (out-of-fold predictions) at (K, alpha).
  const int K = out.harmonics;
  const auto idx = d.index(K);
  const MatrixX GK = sub(S.Gall, idx);
  const Eigen::VectorXd w = solve_ridge(GK, sub(S.ball, idx), out.alpha, d.p);
  if (d.p) out.first_stage_correction = w.tail(d.p);
  out.model = model_of(d, w, K, Q, dof, margin);
  out.out_of_fold_m.resize(N, 3);
  for (int f = 0; f < d.folds; ++f) {
    const auto fs = static_cast<std::size_t>(f);
    Eigen::VectorXd btr;
    if (R_per_fold) {  // the fold's own first stage: its residuals on the other folds
      btr = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(idx.size()));
      for (int g = 0; g < d.folds; ++g)
        if (g != f) btr += sub(d.rhs((*R_per_fold)[fs], g), idx);
    } else {
      btr = sub(S.ball, idx) - sub(S.bf[fs], idx);
    }
    const Eigen::VectorXd wf = solve_ridge(GK - sub(d.G[fs], idx), btr, out.alpha, d.p);
    if (d.p) out.fold_first_stage_corrections.push_back(wf.tail(d.p));
    for (Eigen::Index i : d.rows[fs]) out.out_of_fold_m.row(i) = d.predict(i, wf, K).transpose();
    out.fold_models.push_back(model_of(d, wf, K, Q, dof, margin));
  }
  out.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace elmcal
