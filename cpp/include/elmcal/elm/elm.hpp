#pragma once
//! \file elm.hpp
//! Extreme Learning Machine (Huang, Zhu, Siew 2006): one hidden layer with
//! random input weights and biases, output weights by least squares.
//! Regression and classification (one-hot +-1 targets, label = argmax), as in
//! the thesis's Appendix B (elm_train / elm_predict).

#include <elmcal/core/types.hpp>
#include <elmcal/elm/activation.hpp>

#include <chrono>
#include <cstdint>
#include <string>
#include <vector>

namespace elmcal {



//! How input weights are drawn and inputs preprocessed.
enum class Init {
  Huang,        //!< W ~ U[-1, 1], b ~ U[0, 1], raw inputs (the thesis's MATLAB code)
  Standardized, //!< inputs z-scored on the training set, W ~ N(0, 1), b ~ U[-1, 1]
};

//! How output weights are solved.
enum class Solver {
  Cod,   //!< complete orthogonal decomposition of H: Moore-Penrose solution, MATLAB pinv tolerance
  Ridge, //!< (H^T H + alpha I) beta = H^T T by Cholesky (fallback: COD of the normal matrix); H^T H built in chunks
};

enum class Task { Regression, Classification };

const char* to_string(Init i) noexcept;
const char* to_string(Solver s) noexcept;
const char* to_string(Task t) noexcept;

//! The SIMD level the ELM's inner loops run at: "x86-64-v4" (AVX-512), "x86-64-v3" (AVX2 + FMA) or
//! "baseline", the widest this CPU supports unless the environment variable ELMCAL_SIMD names a lower
//! one. Levels agree to rounding. Throws InputError if ELMCAL_SIMD names no level.
const char* simd_level();

namespace detail {
struct HiddenLayer;
}
//! Parse "sig"/"sigmoid", "sin"/"sine", "hardlim", "tanh", "rbf"/"gaussian". \throws InputError
Init parse_init(const std::string& s);
Solver parse_solver(const std::string& s);
Task parse_task(const std::string& s);

struct ElmOptions {
  int hidden = 20;                          //!< number of hidden neurons L
  Activation activation = Activation::Sigmoid;
  Init init = Init::Huang;
  Solver solver = Solver::Cod;
  double alpha = 1e-8;                     //!< ridge parameter (Solver::Ridge)
  std::uint64_t seed = 1;                   //!< weights generator (std::mt19937_64)
  Task task = Task::Regression;
  std::size_t chunk_rows = 4096;            //!< rows of H formed at once (Ridge)
};

//! What fit() measured.
struct FitReport {
  double train_time_s = 0;      //!< weights + H + output weights (the thesis's TrainingTime)
  double train_rmse = 0;        //!< RMSE over all outputs (regression)
  Eigen::VectorXd train_rmse_per_output;
  double train_accuracy = 0;    //!< correct rate (classification)
  int rank = 0;                 //!< numerical rank of H (Cod) or L (Ridge)
  bool underdetermined = false; //!< fewer samples than neurons: minimum-norm solution
  std::string warning;          //!< non-empty when something deserves a look
};

class Elm {
 public:
  Elm() = default;
  explicit Elm(const ElmOptions& options);

  //! Regression fit, X: N x n_in, Y: N x n_out. \throws InputError on NaN/inf,
  //! constant input columns (Standardized init), mismatched shapes or hidden < 1.
  FitReport fit(const Eigen::Ref<const MatrixX>& X, const Eigen::Ref<const MatrixX>& Y);
  //! Classification fit with integer labels (one output neuron per distinct label).
  FitReport fit_labels(const Eigen::Ref<const MatrixX>& X, const std::vector<long>& labels);

  //! Outputs for many samples (N x n_out). \throws InputError before fit / on shape mismatch.
  MatrixX predict(const Eigen::Ref<const MatrixX>& X) const;
  //! Labels (argmax of the outputs) for a classifier.
  std::vector<long> predict_labels(const Eigen::Ref<const MatrixX>& X) const;
  //! One sample, allocation-free and noexcept: x has n_inputs, y has n_outputs entries.
  //! Uses internal buffers: one Elm per thread.
  void predict_one(const double* x, double* y) const noexcept;

  //! Draw the random weights and fit the input scaler for X without solving
  //! (what fit() does first); hidden_output() works after it.
  void initialize(const Eigen::Ref<const MatrixX>& X);
  //! Hidden-layer output H (N x L) for X, as used in the fit.
  MatrixX hidden_output(const Eigen::Ref<const MatrixX>& X) const;

  bool is_fitted() const noexcept { return fitted_; }
  const ElmOptions& options() const noexcept { return opt_; }
  int n_inputs() const noexcept { return static_cast<int>(W_.cols()); }
  int n_outputs() const noexcept { return static_cast<int>(beta_.cols()); }
  const MatrixX& input_weights() const noexcept { return W_; }     //!< L x n_in
  const Eigen::VectorXd& biases() const noexcept { return b_; }    //!< L
  const MatrixX& output_weights() const noexcept { return beta_; } //!< L x n_out
  const Eigen::VectorXd& input_mean() const noexcept { return mean_; }
  const Eigen::VectorXd& input_scale() const noexcept { return scale_; }
  const std::vector<long>& labels() const noexcept { return labels_; }

  //! Rebuild from stored parameters (model files). \throws InputError on inconsistent sizes.
  static Elm from_parameters(const ElmOptions& options, MatrixX W, Eigen::VectorXd b, MatrixX beta,
                             Eigen::VectorXd mean, Eigen::VectorXd scale, std::vector<long> labels = {});

 private:
  void draw(const Eigen::Ref<const MatrixX>& X);  // initialize() without the input checks
  void fit_cod(const Eigen::Ref<const MatrixX>& X, const Eigen::Ref<const MatrixX>& Y,
               std::chrono::steady_clock::time_point t0, FitReport& rep, MatrixX& Yhat);
  void fit_ridge(const Eigen::Ref<const MatrixX>& X, const Eigen::Ref<const MatrixX>& Y,
                 std::chrono::steady_clock::time_point t0, FitReport& rep, MatrixX& Yhat);
  void hidden_into(const Eigen::Ref<const MatrixX>& X, Eigen::Ref<MatrixX> H) const;
  void output_into(const Eigen::Ref<const MatrixX>& H, Eigen::Ref<MatrixX> Y) const;
  MatrixX standardized(const Eigen::Ref<const MatrixX>& X) const;
  detail::HiddenLayer layer() const noexcept;
  void check_fitted(const char* what) const;
  void prepare_buffers();

  ElmOptions opt_;
  bool fitted_ = false;
  bool initialized_ = false;
  MatrixX W_;              // L x n_in
  Eigen::VectorXd b_;      // L
  MatrixX beta_;           // L x n_out
  Eigen::VectorXd mean_, scale_;  // input scaler (identity for Huang)
  std::vector<long> labels_;
  mutable Eigen::VectorXd xs_buf_, h_buf_;  // predict_one scratch
};

//! One row of a model-selection table.
struct SelectionRow {
  int hidden = 0;
  double alpha = 0;
  double loo_rmse = 0;  //!< leave-one-out RMSE by the PRESS statistic (or k-fold RMSE)
};

//! Hidden size and alpha chosen by the closed-form leave-one-out error (PRESS)
//! of ridge ELMs: e_loo_i = e_i / (1 - h_ii), h_ii = H_i (H^T H + alpha I)^-1 H_i^T.
//! One eigendecomposition of H^T H per hidden size serves every alpha.
struct Selection {
  int hidden = 0;
  double alpha = 0;
  double loo_rmse = 0;
  std::vector<SelectionRow> table;
};
Selection select_by_loo(const Eigen::Ref<const MatrixX>& X, const Eigen::Ref<const MatrixX>& Y,
                        const std::vector<int>& hidden_grid, const std::vector<double>& alpha_grid,
                        ElmOptions base);

//! The grid a selection tries unless told otherwise (a general regressor; capped at N/2 by the
//! caller). The calibration's learned residual has its own in CalibrateOptions.
struct SelectionGrid {
  std::vector<int> hidden = {10, 20, 40, 80, 160, 320, 640, 1280};
  std::vector<double> alpha = {1e-10, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0};
  //! Beyond this many rows the selection runs on a seeded random subset of them (its memory is
  //! rows x hidden; the final ridge fit on all rows accumulates in chunks, memory hidden^2).
  int max_rows = 10000;
};

//! Leave-one-out residuals (N x n_out) of a ridge ELM with the given options, by PRESS.
MatrixX loo_residuals(const Eigen::Ref<const MatrixX>& X, const Eigen::Ref<const MatrixX>& Y,
                      const ElmOptions& options);

//! k-fold cross-validated RMSE (folds in order of the rows after a seeded shuffle).
double kfold_rmse(const Eigen::Ref<const MatrixX>& X, const Eigen::Ref<const MatrixX>& Y, int k,
                  const ElmOptions& options, std::uint64_t shuffle_seed = 1);

}  // namespace elmcal
