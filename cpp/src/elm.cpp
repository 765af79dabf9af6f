#include <elmcal/elm/elm.hpp>
#include <elmcal/core/error.hpp>

#include "elm_detail.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>
#include <sstream>

namespace elmcal {

namespace {

using Clock = std::chrono::steady_clock;

// Up to this many neurons the fused one-pass kernel (hidden layer, H^T H and H^T Y per cache-sized
// row block) builds the normal equations; above it Eigen's blocked rank update, which packs H, is
// faster (N = 4000, AVX-512: fused 5.1 ms vs Eigen 5.8 ms at L = 128, 17.7 vs 12.2 ms at L = 192).
constexpr Eigen::Index kFusedMaxHidden = 128;


}  // namespace

namespace detail {

void check_finite(const Eigen::Ref<const MatrixX>& M, const char* what) {
  const auto& k = detail::kernels();
  bool finite = true;
  for (Eigen::Index j = 0; j < M.cols() && finite; ++j)
    finite = k.all_finite(M.data() + j * M.outerStride(), static_cast<std::size_t>(M.rows()));
  if (finite) return;
  for (Eigen::Index j = 0; j < M.cols(); ++j)
    for (Eigen::Index i = 0; i < M.rows(); ++i)
      if (!std::isfinite(M(i, j))) {
        std::ostringstream os;
        os << what << ": non-finite value " << M(i, j) << " at row " << i << ", column " << j;
        throw InputError(os.str());
      }
}

void check_xy(const Eigen::Ref<const MatrixX>& X, Eigen::Index y_rows, int hidden) {
  if (hidden < 1) throw InputError("ELM: the number of hidden neurons must be at least 1, got " + std::to_string(hidden));
  if (X.rows() < 1 || X.cols() < 1)
    throw InputError("ELM: X must have at least one row and one column, got " + std::to_string(X.rows()) +
                     " x " + std::to_string(X.cols()));
  if (X.rows() != y_rows)
    throw InputError("ELM: X has " + std::to_string(X.rows()) + " rows but the targets have " +
                     std::to_string(y_rows));
  check_finite(X, "ELM inputs X");
}

}  // namespace detail

using detail::check_finite;
using detail::check_xy;
using detail::rmse_of;

const char* to_string(Activation a) noexcept {
  switch (a) {
    case Activation::Sigmoid: return "sig";
    case Activation::Sine: return "sin";
    case Activation::HardLimit: return "hardlim";
    case Activation::Tanh: return "tanh";
    case Activation::Gaussian: return "rbf";
  }
  return "?";
}
const char* to_string(Init i) noexcept { return i == Init::Huang ? "huang" : "standardized"; }
const char* to_string(Solver s) noexcept { return s == Solver::Cod ? "cod" : "ridge"; }
const char* to_string(Task t) noexcept { return t == Task::Regression ? "regression" : "classification"; }

Activation parse_activation(const std::string& s) {
  if (s == "sig" || s == "sigmoid") return Activation::Sigmoid;
  if (s == "sin" || s == "sine") return Activation::Sine;
  if (s == "hardlim") return Activation::HardLimit;
  if (s == "tanh") return Activation::Tanh;
  if (s == "rbf" || s == "gaussian") return Activation::Gaussian;
  throw InputError("unknown activation '" + s + "' (expected sig, sin, hardlim, tanh or rbf)");
}
Init parse_init(const std::string& s) {
  if (s == "huang") return Init::Huang;
  if (s == "standardized" || s == "standardised" || s == "recommended") return Init::Standardized;
  throw InputError("unknown init '" + s + "' (expected huang or standardized)");
}
Solver parse_solver(const std::string& s) {
  if (s == "cod" || s == "pinv") return Solver::Cod;
  if (s == "ridge") return Solver::Ridge;
  throw InputError("unknown solver '" + s + "' (expected cod or ridge)");
}
Task parse_task(const std::string& s) {
  if (s == "regression" || s == "0") return Task::Regression;
  if (s == "classification" || s == "1") return Task::Classification;
  throw InputError("unknown task '" + s + "' (expected regression or classification)");
}

Elm::Elm(const ElmOptions& o) : opt_(o) {
  if (o.hidden < 1) throw InputError("ELM: the number of hidden neurons must be at least 1, got " + std::to_string(o.hidden));
  if (o.solver == Solver::Ridge && !(o.alpha >= 0.0)) throw InputError("ELM: ridge alpha must be >= 0");
  if (o.chunk_rows < 1) throw InputError("ELM: chunk_rows must be at least 1");
  detail::kernels();  // a bad ELMCAL_SIMD is reported here, not in predict_one
}

const char* simd_level() { return detail::kernels().name; }

detail::HiddenLayer Elm::layer() const noexcept {
  return {W_.data(), b_.data(), static_cast<std::size_t>(W_.rows()), static_cast<std::size_t>(W_.cols()),
          opt_.activation};
}

MatrixX Elm::standardized(const Eigen::Ref<const MatrixX>& X) const {
  return (X.rowwise() - mean_.transpose()).array().rowwise() / scale_.transpose().array();
}

void Elm::initialize(const Eigen::Ref<const MatrixX>& X) {
  check_xy(X, X.rows(), opt_.hidden);
  draw(X);
}

void Elm::draw(const Eigen::Ref<const MatrixX>& X) {
  const Eigen::Index n_in = X.cols();
  const Eigen::Index L = opt_.hidden;
  // Input scaler; a constant column is an error whatever the init.
  mean_ = Eigen::VectorXd::Zero(n_in);
  scale_ = Eigen::VectorXd::Ones(n_in);
  for (Eigen::Index j = 0; j < n_in; ++j) {
    double mu = 0.0, sd = 0.0;
    detail::kernels().moments(X.data() + j * X.outerStride(), static_cast<std::size_t>(X.rows()), &mu, &sd);
    if (!(sd > 1e-12 * std::max(1.0, std::abs(mu))) && X.rows() > 1) {
      std::ostringstream os;
      os << "ELM inputs X: column " << j << " is constant (" << mu << "): it carries no information; drop it";
      throw InputError(os.str());
    }
    if (opt_.init == Init::Standardized && X.rows() > 1) {
      mean_[j] = mu;
      scale_[j] = sd;
    }
  }
  // Random hidden layer, drawn row by row (neuron by neuron).
  std::mt19937_64 rng(opt_.seed);
  W_.resize(L, n_in);
  b_.resize(L);
  std::uniform_real_distribution<double> u11(-1.0, 1.0), u01(0.0, 1.0);
  std::normal_distribution<double> n01(0.0, 1.0);
  for (Eigen::Index i = 0; i < L; ++i) {
    for (Eigen::Index j = 0; j < n_in; ++j) W_(i, j) = opt_.init == Init::Huang ? u11(rng) : n01(rng);
    b_[i] = opt_.init == Init::Huang ? u01(rng) : u11(rng);
  }
  initialized_ = true;
}

void Elm::hidden_into(const Eigen::Ref<const MatrixX>& X, Eigen::Ref<MatrixX> H) const {
  const MatrixX Xs = standardized(X);
  detail::kernels().hidden(layer(), Xs.data(), static_cast<std::size_t>(Xs.rows()),
                           static_cast<std::size_t>(Xs.rows()), H.data(), static_cast<std::size_t>(H.outerStride()));
}

void Elm::output_into(const Eigen::Ref<const MatrixX>& H, Eigen::Ref<MatrixX> Y) const {
  detail::kernels().output(H.data(), static_cast<std::size_t>(H.outerStride()), static_cast<std::size_t>(H.rows()),
                           static_cast<std::size_t>(H.cols()), beta_.data(), static_cast<std::size_t>(beta_.cols()),
                           Y.data(), static_cast<std::size_t>(Y.outerStride()));
}

MatrixX Elm::hidden_output(const Eigen::Ref<const MatrixX>& X) const {
  if (!initialized_) throw InputError("ELM: hidden_output() before initialize() or fit()");
  if (X.cols() != W_.cols())
    throw InputError("ELM: X has " + std::to_string(X.cols()) + " columns, expected " + std::to_string(W_.cols()));
  MatrixX H(X.rows(), W_.rows());
  hidden_into(X, H);
  return H;
}

// Moore-Penrose output weights (MATLAB pinv's tolerance); Yhat = H beta.
void Elm::fit_cod(const Eigen::Ref<const MatrixX>& X, const Eigen::Ref<const MatrixX>& Y,
                  std::chrono::steady_clock::time_point t0, FitReport& rep, MatrixX& Yhat) {
  const Eigen::Index N = X.rows(), L = opt_.hidden;
  // [H | Y]: H is built in place in the left columns, the QR below reads the whole block.
  MatrixX HY(N, L + Y.cols());
  hidden_into(X, HY.leftCols(L));
  HY.rightCols(Y.cols()) = Y;
  const auto H = HY.leftCols(L);
  Eigen::CompleteOrthogonalDecomposition<MatrixX> cod;
  // MATLAB pinv: singular values below max(N, L) * eps * sigma_max count as zero.
  cod.setThreshold(static_cast<double>(std::max(N, L)) * std::numeric_limits<double>::epsilon());
  if (N >= L) {
    // H = Q R first (tall-skinny QR by our Householder kernel), then the COD of the small R:
    // pinv(H) = pinv(R) Q^T as Q has orthonormal columns, and R's column-pivoted QR has H's
    // pivots and rank (both are invariant under Q^T). Faster than Eigen's COD of H at every size
    // measured (0.87 vs 3.1 s at 100,000 x 200; 0.80 vs 2.28 s at 20,000 x 500; 0.87 vs 1.56 s at
    // 5,000 x 1,000).
    const MatrixX top = detail::tsqr_top(detail::kernels(), HY, L);
    cod.compute(top.leftCols(L));
    beta_ = cod.solve(top.rightCols(Y.cols()));
  } else {
    cod.compute(H);
    beta_ = cod.solve(Y);
  }
  rep.rank = static_cast<int>(cod.rank());
  rep.train_time_s = std::chrono::duration<double>(Clock::now() - t0).count();
  output_into(H, Yhat);
}

// Ridge output weights from the normal equations, accumulated over row chunks (memory L^2 +
// chunk * L); Yhat = H beta.
void Elm::fit_ridge(const Eigen::Ref<const MatrixX>& X, const Eigen::Ref<const MatrixX>& Y,
                    std::chrono::steady_clock::time_point t0, FitReport& rep, MatrixX& Yhat) {
  const Eigen::Index N = X.rows(), L = opt_.hidden;
  MatrixX A = MatrixX::Zero(L, L), B = MatrixX::Zero(L, Y.cols());
  const Eigen::Index chunk = static_cast<Eigen::Index>(opt_.chunk_rows);
  const bool fused = L <= kFusedMaxHidden;
  MatrixX Hc;
  for (Eigen::Index r = 0; r < N; r += chunk) {
    const Eigen::Index m = std::min(chunk, N - r);
    Hc.resize(m, L);
    if (fused) {
      const MatrixX Xs = standardized(X.middleRows(r, m));
      detail::kernels().normal_equations(layer(), Xs.data(), static_cast<std::size_t>(m), static_cast<std::size_t>(m),
                                         Y.data() + r, static_cast<std::size_t>(Y.outerStride()),
                                         static_cast<std::size_t>(Y.cols()), Hc.data(), A.data(), B.data());
    } else {
      hidden_into(X.middleRows(r, m), Hc);
      A.selfadjointView<Eigen::Lower>().rankUpdate(Hc.transpose());
      B.noalias() += Hc.transpose() * Y.middleRows(r, m);
    }
  }
  A.triangularView<Eigen::StrictlyUpper>() = A.transpose();
  A.diagonal().array() += opt_.alpha;
  Eigen::LLT<MatrixX> llt(A);
  if (llt.info() == Eigen::Success) {
    beta_ = llt.solve(B);
  } else {
    Eigen::CompleteOrthogonalDecomposition<MatrixX> cod(A);
    beta_ = cod.solve(B);
    rep.warning = "ridge: H^T H + alpha I is not positive definite (alpha too small?); solved by COD";
  }
  rep.rank = static_cast<int>(L);
  rep.train_time_s = std::chrono::duration<double>(Clock::now() - t0).count();
  if (N <= chunk) {  // one chunk: H is still in Hc, no second pass
    output_into(Hc, Yhat);
  } else for (Eigen::Index r = 0; r < N; r += chunk) {
    const Eigen::Index m = std::min(chunk, N - r);
    Hc.resize(m, L);
    hidden_into(X.middleRows(r, m), Hc);
    output_into(Hc, Yhat.middleRows(r, m));
  }
}

FitReport Elm::fit(const Eigen::Ref<const MatrixX>& X, const Eigen::Ref<const MatrixX>& Y) {
  check_xy(X, Y.rows(), opt_.hidden);
  if (Y.cols() < 1) throw InputError("ELM: targets need at least one column");
  check_finite(Y, "ELM targets Y");
  FitReport rep;
  fitted_ = false;
  const auto t0 = Clock::now();
  draw(X);  // X was checked above
  const Eigen::Index N = X.rows(), L = opt_.hidden;
  MatrixX Yhat(N, Y.cols());
  if (opt_.solver == Solver::Cod) fit_cod(X, Y, t0, rep, Yhat);
  else fit_ridge(X, Y, t0, rep, Yhat);
  if (N < L) {
    rep.underdetermined = true;
    std::string w = "fewer samples (" + std::to_string(N) + ") than hidden neurons (" + std::to_string(L) +
                    "): the fit interpolates; " +
                    (opt_.solver == Solver::Cod ? "minimum-norm solution" : "ridge-regularised solution");
    rep.warning = rep.warning.empty() ? w : rep.warning + "; " + w;
  }
  const MatrixX E = Y - Yhat;
  rep.train_rmse = rmse_of(E);
  rep.train_rmse_per_output = (E.colwise().squaredNorm() / static_cast<double>(N)).array().sqrt().transpose();
  fitted_ = true;
  prepare_buffers();
  return rep;
}

FitReport Elm::fit_labels(const Eigen::Ref<const MatrixX>& X, const std::vector<long>& labels) {
  if (static_cast<Eigen::Index>(labels.size()) != X.rows())
    throw InputError("ELM: X has " + std::to_string(X.rows()) + " rows but there are " +
                     std::to_string(labels.size()) + " labels");
  std::vector<long> classes = labels;
  std::sort(classes.begin(), classes.end());
  classes.erase(std::unique(classes.begin(), classes.end()), classes.end());
  if (classes.size() < 2) throw InputError("ELM classification needs at least 2 distinct labels");
  MatrixX T = MatrixX::Constant(X.rows(), static_cast<Eigen::Index>(classes.size()), -1.0);
  for (std::size_t i = 0; i < labels.size(); ++i) {
    const auto k = std::lower_bound(classes.begin(), classes.end(), labels[i]) - classes.begin();
    T(static_cast<Eigen::Index>(i), k) = 1.0;
  }
  const Task saved = opt_.task;
  opt_.task = Task::Classification;
  FitReport rep;
  try {
    rep = fit(X, T);
  } catch (...) {
    opt_.task = saved;
    throw;
  }
  labels_ = classes;
  const std::vector<long> pred = predict_labels(X);
  std::size_t correct = 0;
  for (std::size_t i = 0; i < labels.size(); ++i) correct += pred[i] == labels[i];
  rep.train_accuracy = static_cast<double>(correct) / static_cast<double>(labels.size());
  return rep;
}

void Elm::prepare_buffers() {
  xs_buf_.resize(W_.cols());
  h_buf_.resize(W_.rows());
}

void Elm::check_fitted(const char* what) const {
  if (!fitted_) throw InputError(std::string("ELM: ") + what + " before fit (no model)");
}

MatrixX Elm::predict(const Eigen::Ref<const MatrixX>& X) const {
  check_fitted("predict");
  if (X.cols() != W_.cols())
    throw InputError("ELM predict: X has " + std::to_string(X.cols()) + " columns, the model expects " +
                     std::to_string(W_.cols()));
  check_finite(X, "ELM predict X");
  MatrixX Y(X.rows(), beta_.cols());
  const Eigen::Index chunk = static_cast<Eigen::Index>(opt_.chunk_rows);
  MatrixX Hc;
  for (Eigen::Index r = 0; r < X.rows(); r += chunk) {
    const Eigen::Index m = std::min(chunk, X.rows() - r);
    Hc.resize(m, W_.rows());
    hidden_into(X.middleRows(r, m), Hc);
    output_into(Hc, Y.middleRows(r, m));
  }
  return Y;
}

std::vector<long> Elm::predict_labels(const Eigen::Ref<const MatrixX>& X) const {
  if (labels_.empty()) throw InputError("ELM: predict_labels on a model that is not a classifier");
  const MatrixX Y = predict(X);
  std::vector<long> out(static_cast<std::size_t>(Y.rows()));
  for (Eigen::Index i = 0; i < Y.rows(); ++i) {
    Eigen::Index k;
    Y.row(i).maxCoeff(&k);
    out[static_cast<std::size_t>(i)] = labels_[static_cast<std::size_t>(k)];
  }
  return out;
}

void Elm::predict_one(const double* x, double* y) const noexcept {
  const Eigen::Index n = W_.cols();
  xs_buf_ = (Eigen::Map<const Eigen::VectorXd>(x, n) - mean_).cwiseQuotient(scale_);
  detail::kernels().one(layer(), xs_buf_.data(), beta_.data(), static_cast<std::size_t>(beta_.cols()),
                        h_buf_.data(), y);
}

Elm Elm::from_parameters(const ElmOptions& options, MatrixX W, Eigen::VectorXd b, MatrixX beta,
                         Eigen::VectorXd mean, Eigen::VectorXd scale, std::vector<long> labels) {
  Elm e(options);
  const auto L = static_cast<Eigen::Index>(options.hidden);
  auto bad = [](const std::string& what, Eigen::Index got, Eigen::Index want) {
    throw InputError("ELM parameters: " + what + " is " + std::to_string(got) + ", expected " + std::to_string(want));
  };
  if (W.rows() != L) bad("input_weights rows", W.rows(), L);
  if (b.size() != L) bad("biases length", b.size(), L);
  if (beta.rows() != L) bad("output_weights rows", beta.rows(), L);
  if (W.cols() < 1) bad("input_weights columns", W.cols(), 1);
  if (beta.cols() < 1) bad("output_weights columns", beta.cols(), 1);
  if (mean.size() != W.cols()) bad("scaler mean length", mean.size(), W.cols());
  if (scale.size() != W.cols()) bad("scaler scale length", scale.size(), W.cols());
  if (!labels.empty() && static_cast<Eigen::Index>(labels.size()) != beta.cols())
    bad("number of labels", static_cast<Eigen::Index>(labels.size()), beta.cols());
  if (!(scale.array() > 0).all()) throw InputError("ELM parameters: scaler scale must be positive");
  e.W_ = std::move(W);
  e.b_ = std::move(b);
  e.beta_ = std::move(beta);
  e.mean_ = std::move(mean);
  e.scale_ = std::move(scale);
  e.labels_ = std::move(labels);
  e.initialized_ = e.fitted_ = true;
  e.prepare_buffers();
  return e;
}

namespace detail {

// Tall-skinny QR: each row block small enough for L1 is reduced by Householder to L rows, the
// stacked blocks are reduced again, until one block is left. Backward stable like a single
// Householder QR, but every pass stays in cache.
MatrixX tsqr_top(const Kernels& k, const MatrixX& HY, Eigen::Index L) {
  const Eigen::Index N = HY.rows(), C = HY.cols();
  const Eigen::Index block = std::max<Eigen::Index>(2 * L, 4096 / C);
  Eigen::VectorXd tau(L), work;
  MatrixX M;
  auto reduce = [&](const MatrixX& A, Eigen::Index r, Eigen::Index m, MatrixX& out, Eigen::Index at) {
    M = A.middleRows(r, m);
    work.resize(4 * (m + C));
    k.householder_qr(M.data(), static_cast<std::size_t>(m), static_cast<std::size_t>(L),
                     static_cast<std::size_t>(C - L), tau.data(), work.data());
    out.middleRows(at, L) = M.topRows(L);
    out.block(at, 0, L, L).triangularView<Eigen::StrictlyLower>().setZero();  // drop the reflectors
  };
  if (N <= block) {
    MatrixX top(L, C);
    reduce(HY, 0, N, top, 0);
    return top;
  }
  const Eigen::Index nb = N / block;  // the last block takes the remainder (>= block rows)
  MatrixX stack(nb * L, C);
  for (Eigen::Index b = 0; b < nb; ++b) {
    const Eigen::Index r = b * block, m = b + 1 < nb ? block : N - r;
    reduce(HY, r, m, stack, b * L);
  }
  return tsqr_top(k, stack, L);
}

}  // namespace detail

}  // namespace elmcal
