// The SIMD kernels of the ELM, every level this CPU runs, against plain Eigen/std references.
#include "elm_kernels.hpp"

#include <elmcal/elm/elm.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

using namespace elmcal;

namespace {

const char* const kLevels[] = {"baseline", "x86-64-v3", "x86-64-v4"};
const Activation kActivations[] = {Activation::Sigmoid, Activation::Sine, Activation::HardLimit, Activation::Tanh,
                                   Activation::Gaussian};

double reference_activation(Activation a, double z) {
  switch (a) {
    case Activation::Sigmoid: return 1.0 / (1.0 + std::exp(-z));
    case Activation::Sine: return std::sin(z);
    case Activation::HardLimit: return z >= 0.0 ? 1.0 : 0.0;
    case Activation::Tanh: return std::tanh(z);
    case Activation::Gaussian: return std::exp(-z * z);
  }
  return 0.0;
}

struct Problem {
  MatrixX Xs, W, Y;
  Eigen::VectorXd b;
  detail::HiddenLayer layer(Activation a) const {
    return {W.data(), b.data(), static_cast<std::size_t>(W.rows()), static_cast<std::size_t>(W.cols()), a};
  }
  MatrixX reference_hidden(Activation a) const {
    MatrixX Z = (Xs * W.transpose()).rowwise() + b.transpose();
    return Z.unaryExpr([a](double z) { return reference_activation(a, z); });
  }
};

// Sizes that are not multiples of any vector width or tile size.
Problem make_problem(Eigen::Index N, Eigen::Index n, Eigen::Index L, Eigen::Index K, unsigned seed) {
  std::mt19937_64 g(seed);
  std::normal_distribution<double> nd(0.0, 1.5);
  Problem p;
  p.Xs = MatrixX::NullaryExpr(N, n, [&] { return nd(g); });
  p.W = MatrixX::NullaryExpr(L, n, [&] { return nd(g); });
  p.b = Eigen::VectorXd::NullaryExpr(L, [&] { return nd(g); });
  p.Y = MatrixX::NullaryExpr(N, K, [&] { return nd(g); });
  return p;
}

std::vector<const detail::Kernels*> available() {
  std::vector<const detail::Kernels*> out;
  for (const char* name : kLevels)
    if (const detail::Kernels* k = detail::kernels_named(name)) out.push_back(k);
  return out;
}

}  // namespace

TEST(ElmKernels, LevelsByName) {
  ASSERT_NE(detail::kernels_named("baseline"), nullptr);  // every CPU runs the baseline
  EXPECT_EQ(detail::kernels_named("avx9"), nullptr);
  EXPECT_STREQ(detail::kernels().name, simd_level());
  EXPECT_EQ(detail::kernels_named(simd_level()), &detail::kernels());
  // Unless ELMCAL_SIMD lowers it, the level in use is the widest this CPU runs.
  if (!std::getenv("ELMCAL_SIMD")) EXPECT_STREQ(simd_level(), available().back()->name);
}

TEST(ElmKernels, HiddenLayerMatchesReferenceForEveryActivation) {
  for (const auto* k : available())
    for (Eigen::Index L : {1, 7, 20, 37})
      for (Activation a : kActivations) {
        const Problem p = make_problem(203, 3, L, 2, 11);
        MatrixX H(203, L);
        k->hidden(p.layer(a), p.Xs.data(), 203, 203, H.data(), 203);
        const MatrixX R = p.reference_hidden(a);
        // Only the last bits may differ: FMA in the linear part, our exp against std::exp.
        // (Hard limit may flip only where z rounds to 0; the draws keep z away from 0.)
        EXPECT_LE((H - R).cwiseAbs().maxCoeff(), 1e-14) << k->name << " L=" << L << " " << to_string(a);
      }
}

TEST(ElmKernels, SigmoidAndExpAcrossTheWholeRange) {
  // z from -800 to 800: no NaN, no overflow, and no cancellation for large negative z where
  // sigmoid(z) ~ e^z is tiny. Gaussian exp(-z^2) down to e^-700 checks exp() itself.
  const int M = 4001;
  MatrixX Xs(M, 1);
  for (int i = 0; i < M; ++i) Xs(i, 0) = -800.0 + 0.4 * i;
  const MatrixX W = MatrixX::Ones(1, 1);
  const Eigen::VectorXd b = Eigen::VectorXd::Zero(1);
  for (const auto* k : available()) {
    MatrixX H(M, 1);
    k->hidden({W.data(), b.data(), 1, 1, Activation::Sigmoid}, Xs.data(), M, M, H.data(), M);
    for (int i = 0; i < M; ++i) {
      const double z = Xs(i, 0), want = 1.0 / (1.0 + std::exp(-z)), got = H(i, 0);
      ASSERT_TRUE(std::isfinite(got)) << k->name << " z=" << z;
      ASSERT_GE(got, 0.0);
      ASSERT_LE(got, 1.0);
      if (z > -708.0) ASSERT_LE(std::abs(got - want), 4e-16 * want) << k->name << " z=" << z;
      else ASSERT_LE(got, 4e-308) << k->name << " z=" << z;  // e^-708 at most: still normal
    }
    MatrixX Z(M, 1);
    for (int i = 0; i < M; ++i) Z(i, 0) = std::sqrt(700.0) * i / (M - 1);
    k->hidden({W.data(), b.data(), 1, 1, Activation::Gaussian}, Z.data(), M, M, H.data(), M);
    for (int i = 0; i < M; ++i) {
      const double want = std::exp(-Z(i, 0) * Z(i, 0));
      ASSERT_LE(std::abs(H(i, 0) - want), 5e-16 * want) << k->name << " z=" << Z(i, 0);
    }
  }
}

TEST(ElmKernels, NormalEquationsAccumulateLowerGramAndCrossProduct) {
  for (const auto* k : available())
    for (Eigen::Index N : {5, 203, 1000})
      for (Eigen::Index L : {1, 6, 20, 37}) {
        const Problem p = make_problem(N, 4, L, 3, static_cast<unsigned>(N + L));
        MatrixX H(N, L), G = MatrixX::Zero(L, L), B = MatrixX::Zero(L, 3);
        const auto run = [&] {
          k->normal_equations(p.layer(Activation::Sigmoid), p.Xs.data(), N, N, p.Y.data(), N, 3, H.data(), G.data(),
                              B.data());
        };
        run();
        const MatrixX R = p.reference_hidden(Activation::Sigmoid);
        EXPECT_LE((H - R).cwiseAbs().maxCoeff(), 1e-14) << k->name;
        const MatrixX G_ref = R.transpose() * R, B_ref = R.transpose() * p.Y;
        const MatrixX G_lower = G.triangularView<Eigen::Lower>();
        EXPECT_LE((G_lower - MatrixX(G_ref.triangularView<Eigen::Lower>())).norm(), 1e-13 * G_ref.norm())
            << k->name << " N=" << N << " L=" << L;
        EXPECT_EQ(MatrixX(G.triangularView<Eigen::StrictlyUpper>()).norm(), 0.0) << "upper triangle was written";
        EXPECT_LE((B - B_ref).norm(), 1e-13 * B_ref.norm()) << k->name;
        run();  // accumulates (for row chunks)
        EXPECT_LE((B - 2 * B_ref).norm(), 2e-13 * B_ref.norm()) << k->name;
      }
}

TEST(ElmKernels, OutputLayerAndOneSample) {
  for (const auto* k : available()) {
    const Problem p = make_problem(203, 3, 37, 2, 5);
    const MatrixX H = p.reference_hidden(Activation::Tanh);
    for (Eigen::Index K : {1, 4, 5}) {  // one pass of four outputs, and a remainder
      const MatrixX betaK = MatrixX::Random(37, K);
      MatrixX YK(203, K);
      k->output(H.data(), 203, 203, 37, betaK.data(), static_cast<std::size_t>(K), YK.data(), 203);
      EXPECT_LE((YK - H * betaK).norm(), 1e-13 * (H * betaK).norm()) << k->name << " K=" << K;
    }
    const MatrixX beta = MatrixX::Random(37, 2);
    Eigen::VectorXd h(37), x = p.Xs.row(17).transpose();
    double y[2];
    k->one(p.layer(Activation::Tanh), x.data(), beta.data(), 2, h.data(), y);
    EXPECT_LE((h - H.row(17).transpose()).cwiseAbs().maxCoeff(), 1e-14) << k->name;
    EXPECT_NEAR(y[0], (H.row(17) * beta.col(0))(0), 1e-13) << k->name;
    EXPECT_NEAR(y[1], (H.row(17) * beta.col(1))(0), 1e-13) << k->name;
  }
}

TEST(ElmKernels, LevelsAgreeOnAFit) {
  // What a user sees: the same data through every level gives the same network to rounding.
  const auto levels = available();
  const Problem p = make_problem(800, 3, 20, 3, 3);
  std::vector<MatrixX> Hs;
  for (const auto* k : levels) {
    MatrixX H(800, 20), G = MatrixX::Zero(20, 20), B = MatrixX::Zero(20, 3);
    k->normal_equations(p.layer(Activation::Sigmoid), p.Xs.data(), 800, 800, p.Y.data(), 800, 3, H.data(), G.data(),
                        B.data());
    Hs.push_back(H);
  }
  for (std::size_t i = 1; i < Hs.size(); ++i)
    EXPECT_LE((Hs[i] - Hs[0]).cwiseAbs().maxCoeff(), 1e-15) << levels[i]->name << " vs " << levels[0]->name;
}

TEST(ElmKernels, HouseholderQrMatchesEigenAndCarriesY) {
  for (const auto* k : available())
    for (Eigen::Index N : {9, 203})
      for (Eigen::Index L : {1, 4, 7, 9}) {  // N = L = 9: square  // one panel, exact panels, a partial last panel
        const Problem p = make_problem(N, 3, L, 2, static_cast<unsigned>(N * L));
        const MatrixX A = p.reference_hidden(Activation::Sigmoid);
        MatrixX QR(N, L + 2);
        QR << A, p.Y;
        Eigen::VectorXd tau(L), work(4 * (N + L + 2));
        k->householder_qr(QR.data(), N, L, 2, tau.data(), work.data());
        const MatrixX QtY = QR.rightCols(2);
        const Eigen::HouseholderQR<MatrixX> ref(A);  // same sign convention as LAPACK's dlarfg
        const MatrixX R = QR.topLeftCorner(L, L).triangularView<Eigen::Upper>();  // the first L columns only
        const MatrixX R_ref = ref.matrixQR().topRows(L).triangularView<Eigen::Upper>();
        EXPECT_LE((R - R_ref).norm(), 1e-12 * R_ref.norm()) << k->name << " N=" << N << " L=" << L;
        const MatrixX QtY_ref = ref.householderQ().transpose() * p.Y;
        EXPECT_LE((QtY - QtY_ref).norm(), 1e-12 * p.Y.norm()) << k->name;
      }
}

TEST(ElmKernels, FiniteCheckAndMoments) {
  std::mt19937_64 g(9);
  std::normal_distribution<double> nd(3.0, 2.0);
  for (const auto* k : available())
    for (std::size_t n : {1, 7, 64, 803}) {
      std::vector<double> x(n);
      for (double& v : x) v = nd(g);
      EXPECT_TRUE(k->all_finite(x.data(), n)) << k->name;
      // A bad value is seen wherever it sits: head, vector body, tail.
      for (std::size_t at : {std::size_t{0}, n / 2, n - 1})
        for (double bad : {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
                           -std::numeric_limits<double>::infinity()}) {
          std::vector<double> y = x;
          y[at] = bad;
          EXPECT_FALSE(k->all_finite(y.data(), n)) << k->name << " n=" << n << " at " << at << " " << bad;
        }
      double mean = 0, sd = 0;
      k->moments(x.data(), n, &mean, &sd);
      const Eigen::Map<const Eigen::ArrayXd> a(x.data(), static_cast<Eigen::Index>(n));
      EXPECT_NEAR(mean, a.mean(), 1e-13) << k->name;
      EXPECT_NEAR(sd, std::sqrt((a - a.mean()).square().mean()), 1e-13) << k->name;
    }
}
