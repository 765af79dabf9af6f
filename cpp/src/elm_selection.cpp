// Model selection and validation of the ELM: closed-form leave-one-out (PRESS) over a grid of
// hidden sizes and ridge alphas, leave-one-out residuals, k-fold RMSE.
#include <elmcal/elm/elm.hpp>
#include <elmcal/core/error.hpp>

#include "elm_detail.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>

namespace elmcal {

using detail::check_finite;
using detail::check_xy;
using detail::rmse_of;

Selection select_by_loo(const Eigen::Ref<const MatrixX>& X, const Eigen::Ref<const MatrixX>& Y,
                        const std::vector<int>& hidden_grid, const std::vector<double>& alpha_grid,
                        ElmOptions base) {
  if (hidden_grid.empty() || alpha_grid.empty()) throw InputError("select_by_loo: empty grid");
  check_xy(X, Y.rows(), 1);
  check_finite(Y, "ELM targets Y");
  Selection best;
  best.loo_rmse = std::numeric_limits<double>::infinity();
  for (int L : hidden_grid) {
    base.hidden = L;
    Elm e(base);
    e.initialize(X);
    const MatrixX H = e.hidden_output(X);
    Eigen::SelfAdjointEigenSolver<MatrixX> eig(H.transpose() * H);
    const MatrixX P = H * eig.eigenvectors();     // N x L
    const MatrixX Q = P.transpose() * Y;          // L x n_out
    const Eigen::ArrayXXd P2 = P.array().square();
    const Eigen::VectorXd s = eig.eigenvalues().cwiseMax(0.0);
    for (double lam : alpha_grid) {
      if (!(lam > 0)) throw InputError("select_by_loo: alpha must be > 0, got " + std::to_string(lam));
      const Eigen::VectorXd d = (s.array() + lam).inverse();
      const MatrixX Yhat = P * d.asDiagonal() * Q;
      const Eigen::VectorXd h = (P2.matrix() * d);
      const MatrixX Eloo = ((Y - Yhat).array().colwise() / (1.0 - h.array())).matrix();
      const double r = rmse_of(Eloo);
      best.table.push_back({L, lam, r});
      if (r < best.loo_rmse) {
        best.loo_rmse = r;
        best.hidden = L;
        best.alpha = lam;
      }
    }
  }
  if (best.hidden < 1)
    throw InputError("ELM model selection: every hidden size and alpha gave a non-finite leave-one-out error "
                     "(targets too large to square in double precision?); scale the targets");
  return best;
}

MatrixX loo_residuals(const Eigen::Ref<const MatrixX>& X, const Eigen::Ref<const MatrixX>& Y,
                      const ElmOptions& options) {
  check_xy(X, Y.rows(), options.hidden);
  Elm e(options);
  e.initialize(X);
  const MatrixX H = e.hidden_output(X);
  MatrixX A = H.transpose() * H;
  A.diagonal().array() += options.alpha;
  Eigen::LDLT<MatrixX> ldlt(A);
  const MatrixX Z = ldlt.solve(H.transpose());  // L x N = A^-1 H^T
  const MatrixX Yhat = H * (Z * Y);
  const Eigen::VectorXd h = (H.array() * Z.transpose().array()).rowwise().sum();
  return ((Y - Yhat).array().colwise() / (1.0 - h.array())).matrix();
}

double kfold_rmse(const Eigen::Ref<const MatrixX>& X, const Eigen::Ref<const MatrixX>& Y, int k,
                  const ElmOptions& options, std::uint64_t shuffle_seed) {
  check_xy(X, Y.rows(), options.hidden);
  const Eigen::Index N = X.rows();
  if (k < 2 || k > N) throw InputError("kfold: k must be in [2, " + std::to_string(N) + "], got " + std::to_string(k));
  std::vector<Eigen::Index> idx(static_cast<std::size_t>(N));
  std::iota(idx.begin(), idx.end(), 0);
  std::mt19937_64 rng(shuffle_seed);
  std::shuffle(idx.begin(), idx.end(), rng);
  double sse = 0;
  for (int f = 0; f < k; ++f) {
    std::vector<Eigen::Index> tr, te;
    for (Eigen::Index i = 0; i < N; ++i) (i % k == f ? te : tr).push_back(idx[static_cast<std::size_t>(i)]);
    Elm e(options);
    e.fit(X(tr, Eigen::all), Y(tr, Eigen::all));
    sse += (Y(te, Eigen::all) - e.predict(X(te, Eigen::all))).squaredNorm();
  }
  return std::sqrt(sse / static_cast<double>(N * Y.cols()));
}

}  // namespace elmcal
