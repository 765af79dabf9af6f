#include <elmcal/core/error.hpp>
#include <elmcal/calibration/identification.hpp>

#include <gtest/gtest.h>

#include <random>

using namespace elmcal;

namespace {
struct Synthetic {
  RobotModel nominal = RobotModel::preset("ns12-185");
  RobotModel real = nominal;
  Transform T = Transform::Identity();
  Vector3 p{0.002, -0.001, 0.15};
  MatrixX Q, P;
  explicit Synthetic(int n) {
    GeometricPerturbation g = GeometricPerturbation::thesis();
    g.joints["joint2"].zero_offset = 0.001;
    g.joints["joint4"].origin_xyz_m = Vector3(0.0005, -0.0004, 0);
    real = nominal.perturbed(g);
    T.linear() = rpy_to_matrix(0.02, -0.01, 1.2);
    T.translation() = Vector3(3.0, -0.5, 0.4);
    std::mt19937_64 rng(2);
    Q.resize(n, 6);
    P.resize(n, 3);
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < 6; ++j) {
        const double lo = std::max(nominal.joint(j).lower, -M_PI), hi = std::min(nominal.joint(j).upper, M_PI);
        Q(i, j) = std::uniform_real_distribution<double>(lo, hi)(rng);
      }
      P.row(i) = (T * (real.fk_chain(Q.row(i).transpose()) * p)).transpose();
    }
  }
};
}  // namespace

TEST(Identification, RecoversAnExactModelAndNamesWhatItCannot) {
  const Synthetic s(300);
  // start: right frame to ~1 cm, 1 cm off on the point
  Transform T0 = s.T;
  T0.translation() += Vector3(0.01, -0.01, 0.005);
  const IdentificationResult r = identify(s.nominal, s.Q, s.P, T0, s.p + Vector3(0, 0, 0.01));
  EXPECT_GT(r.rms_start_m, 1e-3);
  EXPECT_LT(r.rms_final_m, 1e-8);
  EXPECT_LT((r.predict(s.Q) - s.P).cwiseAbs().maxCoeff(), 1e-7);
  int dropped = 0;
  for (const ParamEstimate& p : r.params)
    if (!p.identified) {
      ++dropped;
      EXPECT_FALSE(p.reason.empty()) << p.name;
    }
  EXPECT_GT(dropped, 0);
  EXPECT_EQ(r.rank + dropped, static_cast<int>(r.params.size()));
  EXPECT_GT(r.observability_index, 0);
}

TEST(Identification, BadInputAndOutliers) {
  Synthetic s(60);
  EXPECT_THROW(identify(s.nominal, s.Q.topRows(5), s.P.topRows(5), s.T, s.p), InputError);
  EXPECT_THROW(identify(s.nominal, s.Q, s.P.leftCols(2), s.T, s.p), InputError);
  s.P(10, 0) += 0.02;  // 20 mm off
  IdentificationOptions o;
  o.huber_m = 3e-4;
  const IdentificationResult r = identify(s.nominal, s.Q, s.P, s.T, s.p, o);
  ASSERT_FALSE(r.outliers.empty());
  EXPECT_EQ(r.outliers.front(), 10);
}
