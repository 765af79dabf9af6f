#include "test_support.hpp"

#include <elmcal/elm.hpp>
#include <elmcal/error.hpp>
#include <elmcal/model_file.hpp>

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
