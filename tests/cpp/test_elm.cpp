#include "test_support.hpp"

#include <elmcal/elm/elm.hpp>
#include <elmcal/core/error.hpp>
#include <elmcal/elm/model_file.hpp>

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <random>

using namespace elmcal;

namespace {
void toy(int n, MatrixX& X, MatrixX& Y) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-1, 1);
  X.resize(n, 3);
  Y.resize(n, 2);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < 3; ++j) X(i, j) = u(rng);
    Y(i, 0) = std::sin(2 * X(i, 0)) + X(i, 1) * X(i, 2);
    Y(i, 1) = X(i, 0) - X(i, 2);
  }
}
}  // namespace

TEST(Elm, PredictOneMatchesBatchAndDoesNotAllocate) {
  MatrixX X, Y;
  toy(500, X, Y);
  for (Solver s : {Solver::Cod, Solver::Ridge}) {
    ElmOptions o;
    o.hidden = 40;
    o.solver = s;
    o.init = Init::Standardized;
    Elm e(o);
    const FitReport r = e.fit(X, Y);
    EXPECT_LT(r.train_rmse, 0.05);
    const MatrixX P = e.predict(X);
    double y[2];
    double x[3];
    const long before = elmcal_test::allocation_count();
    double worst = 0;
    for (int i = 0; i < 500; ++i) {
      for (int j = 0; j < 3; ++j) x[j] = X(i, j);
      e.predict_one(x, y);
      worst = std::max({worst, std::abs(y[0] - P(i, 0)), std::abs(y[1] - P(i, 1))});
    }
    EXPECT_EQ(elmcal_test::allocation_count() - before, 0);
    EXPECT_LT(worst, 1e-12);
  }
}

TEST(Elm, ModelFileRoundTripFromCpp) {
  MatrixX X, Y;
  toy(200, X, Y);
  ElmOptions o;
  o.hidden = 17;
  Elm e(o);
  e.fit(X, Y);
  ModelMeta meta;
  meta.inputs = {"a_m", "b_m", "c_m"};
  meta.outputs = {"u_mm", "v_mm"};
  meta.n_train = 200;
  const std::string path = ::testing::TempDir() + "/elmcal_model_test.json";
  save_model(path, e, meta);
  ModelMeta back;
  const Elm l = load_model(path, &back);
  EXPECT_EQ(back.inputs, meta.inputs);
  EXPECT_FALSE(back.created.empty());
  EXPECT_TRUE((l.predict(X).array() == e.predict(X).array()).all());  // bit-identical
  std::remove(path.c_str());
  EXPECT_THROW(load_model(path), Error);
  EXPECT_THROW(model_from_json("{\"format\": \"elmcal-model\", \"version\": 2}"), Error);
}

TEST(Elm, BadInput) {
  MatrixX X, Y;
  toy(20, X, Y);
  ElmOptions o;
  o.hidden = 0;
  EXPECT_THROW(Elm{o}, InputError);
  o.hidden = 5;
  Elm e(o);
  EXPECT_THROW(e.predict(X), InputError);
  EXPECT_THROW(e.fit(X, Y.topRows(10)), InputError);
  X(3, 1) = std::nan("");
  EXPECT_THROW(e.fit(X, Y), InputError);
}

TEST(Elm, CodIsMoorePenroseThroughTheTallSkinnyQr) {
  // fit() reaches the COD through a tall-skinny QR of H (several row blocks for N = 5000) and
  // the COD of R; the answer must be the one a COD of H itself gives: same rank, same predictions,
  // same (minimum) norm -- also for a numerically rank-deficient H (20 sigmoids of one input).
  std::mt19937_64 g(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int n_in : {3, 1}) {
    MatrixX X(5000, n_in), Y(5000, 2);
    for (Eigen::Index i = 0; i < X.rows(); ++i) {
      for (int j = 0; j < n_in; ++j) X(i, j) = u(g);
      Y(i, 0) = std::sin(3 * X(i, 0));
      Y(i, 1) = X(i, 0) * X(i, 0) + 0.01 * u(g);
    }
    ElmOptions o;
    o.hidden = 20;
    Elm e(o);
    const FitReport rep = e.fit(X, Y);
    const MatrixX H = e.hidden_output(X);
    const double tol = 5000 * std::numeric_limits<double>::epsilon();
    Eigen::CompleteOrthogonalDecomposition<MatrixX> cod;
    cod.setThreshold(tol);
    cod.compute(H);
    const MatrixX beta_cod = cod.solve(Y);
    // The SVD pinv, singular values below tol * sigma_max dropped: the reference for both.
    const Eigen::JacobiSVD<MatrixX> svd(H, Eigen::ComputeThinU | Eigen::ComputeThinV);
    const Eigen::VectorXd sv = svd.singularValues();
    Eigen::VectorXd inv = Eigen::VectorXd::Zero(sv.size());
    for (Eigen::Index i = 0; i < sv.size(); ++i)
      if (sv[i] > tol * sv[0]) inv[i] = 1.0 / sv[i];
    const MatrixX beta_svd = svd.matrixV() * inv.asDiagonal() * svd.matrixU().transpose() * Y;
    EXPECT_EQ(rep.rank, cod.rank()) << "inputs " << n_in;
    EXPECT_EQ(rep.rank, (inv.array() > 0).count()) << "inputs " << n_in;
    if (n_in == 1) EXPECT_LT(rep.rank, 20);
    // As close to the SVD answer as Eigen's COD of H is (the truncated problem is ill-conditioned
    // for one input: beta ~ 1e6), and exact to rounding when H has full rank.
    const auto gap = [&](const MatrixX& b) { return (H * b - H * beta_svd).cwiseAbs().maxCoeff(); };
    EXPECT_LE(gap(e.output_weights()), 10 * gap(beta_cod) + 1e-10) << "inputs " << n_in;
    const double dn = std::abs(e.output_weights().norm() - beta_svd.norm());
    EXPECT_LE(dn, 10 * std::abs(beta_cod.norm() - beta_svd.norm()) + 1e-9 * beta_svd.norm()) << "inputs " << n_in;
  }
}
