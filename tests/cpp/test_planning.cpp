#include <elmcal/calibration/joint_errors.hpp>
#include <elmcal/calibration/planning.hpp>
#include <elmcal/core/error.hpp>

#include <gtest/gtest.h>

#include <random>

using namespace elmcal;

namespace {

MatrixX uniform_pool(const RobotModel& robot, int n, unsigned seed) {
  std::mt19937_64 rng(seed);
  MatrixX Q(n, robot.dof());
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < robot.dof(); ++j) {
      const double lo = std::max(robot.joint(j).lower, -M_PI), hi = std::min(robot.joint(j).upper, M_PI);
      Q(i, j) = std::uniform_real_distribution<double>(lo, hi)(rng);
    }
  return Q;
}

MatrixX rows(const MatrixX& Q, const std::vector<Eigen::Index>& idx) {
  MatrixX out(static_cast<Eigen::Index>(idx.size()), Q.cols());
  for (std::size_t k = 0; k < idx.size(); ++k) out.row(static_cast<Eigen::Index>(k)) = Q.row(idx[k]);
  return out;
}

// RMS over the pool of the identified model's position error, from noisy measurements of an exact
// nominal at the chosen poses (Monte Carlo of what plan_poses predicts).
double monte_carlo_rms(const RobotModel& robot, const MatrixX& pool, const MatrixX& Qs, const Vector3& p,
                       double noise, int draws) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n01;
  MatrixX truth(pool.rows(), 3);
  for (Eigen::Index i = 0; i < pool.rows(); ++i) truth.row(i) = (robot.fk_chain(pool.row(i).transpose()) * p).transpose();
  double ss = 0;
  for (int d = 0; d < draws; ++d) {
    MatrixX P(Qs.rows(), 3);
    for (Eigen::Index i = 0; i < Qs.rows(); ++i)
      P.row(i) = (robot.fk_chain(Qs.row(i).transpose()) * p).transpose() + Eigen::RowVector3d(n01(rng), n01(rng), n01(rng)) * noise;
    const IdentificationResult r = identify(robot, Qs, P, Transform::Identity(), p);
    ss += (r.predict(pool) - truth).rowwise().squaredNorm().mean();
  }
  return std::sqrt(ss / draws);
}

}  // namespace

TEST(Planning, PlannedPosesBeatRandomOnesAndThePredictionHolds) {
  const RobotModel robot = RobotModel::preset("ns12-185");
  const MatrixX pool = uniform_pool(robot, 1500, 3);
  const Vector3 p(0.0, 0.0, 0.1);
  PlanOptions o;
  o.poses = 40;
  o.noise_m = 50e-6;
  o.harmonics = 0;  // the information criterion alone (coverage is tested below)
  const PlanResult r = plan_poses(robot, pool, Transform::Identity(), p, o);
  ASSERT_EQ(r.selected.size(), 40u);
  EXPECT_GT(r.rank, 20);
  EXPECT_LE(r.rank, static_cast<int>(r.params.size()));
  // the prediction: parameter noise alone, and as measured with the noise of one more point
  EXPECT_GT(r.predicted_rms_m, 0);
  EXPECT_NEAR(r.predicted_measured_rms_m, std::sqrt(r.predicted_rms_m * r.predicted_rms_m + 3 * o.noise_m * o.noise_m), 1e-12);
  const double mc = monte_carlo_rms(robot, pool.topRows(300), rows(pool, r.selected), p, o.noise_m, 20);
  EXPECT_GT(mc / r.predicted_rms_m, 0.67) << mc << " vs " << r.predicted_rms_m;
  EXPECT_LT(mc / r.predicted_rms_m, 1.5) << mc << " vs " << r.predicted_rms_m;
  // random choices of the same N: a larger expected error (the covariance of each, evaluated exactly)
  const IdentificationJacobian ij = identification_jacobian(robot, pool, Transform::Identity(), p);
  auto expected_rms = [&](const std::vector<Eigen::Index>& idx) {
    const Eigen::Index k = static_cast<Eigen::Index>(ij.identified.size());
    MatrixX J(ij.J.rows(), k);
    for (Eigen::Index c = 0; c < k; ++c) J.col(c) = ij.J.col(ij.identified[static_cast<std::size_t>(c)]);
    MatrixX info = MatrixX::Zero(k, k);
    for (Eigen::Index i : idx) info += J.middleRows(3 * i, 3).transpose() * J.middleRows(3 * i, 3);
    const MatrixX cov = o.noise_m * o.noise_m * info.inverse();
    return std::sqrt((J * cov).cwiseProduct(J).sum() / static_cast<double>(pool.rows()));
  };
  EXPECT_EQ(static_cast<int>(ij.identified.size()), r.rank);
  EXPECT_NEAR(expected_rms(r.selected) / r.predicted_rms_m, 1.0, 1e-3);
  std::mt19937_64 rng(11);
  double random_rms = 0;
  for (int d = 0; d < 10; ++d) {
    std::vector<Eigen::Index> all(static_cast<std::size_t>(pool.rows()));
    for (Eigen::Index i = 0; i < pool.rows(); ++i) all[static_cast<std::size_t>(i)] = i;
    std::shuffle(all.begin(), all.end(), rng);
    all.resize(40);
    random_rms += expected_rms(all) / 10;
  }
  EXPECT_LT(r.predicted_rms_m, 0.9 * random_rms) << r.predicted_rms_m << " vs random " << random_rms;
  // the D-optimal criterion: the most information, a larger mean prediction variance than I-optimal's
  o.criterion = PlanCriterion::DOptimal;
  const PlanResult d = plan_poses(robot, pool, Transform::Identity(), p, o);
  EXPECT_GT(d.predicted_rms_m, r.predicted_rms_m);
  // the greedy sequence's prediction never grows with N once everything is identified
  for (std::size_t k = static_cast<std::size_t>(r.rank); k < r.predicted_rms_by_n_m.size(); ++k)
    EXPECT_LE(r.predicted_rms_by_n_m[k], r.predicted_rms_by_n_m[k - 1] * (1 + 1e-9)) << k;
  // each chosen pose once
  std::vector<Eigen::Index> s = r.selected;
  std::sort(s.begin(), s.end());
  EXPECT_EQ(std::unique(s.begin(), s.end()), s.end());
}

TEST(Planning, CoversEachJointsRangeAndOrdersForTravel) {
  const RobotModel robot = RobotModel::preset("ur10");
  const MatrixX pool = uniform_pool(robot, 2000, 5);
  PlanOptions o;
  o.poses = 150;
  o.harmonics = 16;
  const PlanResult r = plan_poses(robot, pool, Transform::Identity(), Vector3(0, 0, 0.05), o);
  const double cell = JointErrorOptions{}.coverage_periods * 2 * M_PI / o.harmonics;
  ASSERT_EQ(r.coverage.size(), 6u);
  int covered = 0;
  for (const PlanCoverage& c : r.coverage) {
    EXPECT_EQ(c.covered, c.cells) << c.joint;
    EXPECT_LE(c.max_gap_rad, 2 * cell + 1e-12) << c.joint;
    covered += c.covered;
  }
  // without the coverage rule, the same number of poses leaves cells empty
  o.harmonics = 0;
  const PlanResult d = plan_poses(robot, pool, Transform::Identity(), Vector3(0, 0, 0.05), o);
  EXPECT_TRUE(d.coverage.empty());
  int covered_without = 0;
  for (int j = 0; j < 6; ++j) {
    const double lo = pool.col(j).minCoeff();
    std::vector<char> hit(static_cast<std::size_t>((pool.col(j).maxCoeff() - lo) / cell) + 1, 0);
    for (Eigen::Index i : d.selected) hit[static_cast<std::size_t>((pool(i, j) - lo) / cell)] = 1;
    covered_without += static_cast<int>(std::count(hit.begin(), hit.end(), 1));
  }
  EXPECT_LT(covered_without, covered - 12) << covered_without << " vs " << covered;
  // the order: shorter than the order of the pool's rows
  std::vector<Eigen::Index> by_row = r.selected;
  std::sort(by_row.begin(), by_row.end());
  double travel_rows = 0;
  for (std::size_t k = 1; k < by_row.size(); ++k)
    travel_rows += (pool.row(by_row[k]) - pool.row(by_row[k - 1])).cwiseAbs().maxCoeff();
  EXPECT_LT(r.travel_rad, 0.6 * travel_rows);
}

TEST(Planning, TargetGivesTheFewestPosesThatReachIt) {
  const RobotModel robot = RobotModel::preset("ns12-185");
  const MatrixX pool = uniform_pool(robot, 800, 9);
  PlanOptions o;
  o.poses = 60;
  const PlanResult ref = plan_poses(robot, pool, Transform::Identity(), Vector3::Zero(), o);
  PlanOptions t;
  t.target_m = ref.predicted_rms_m * 1.01;
  const PlanResult r = plan_poses(robot, pool, Transform::Identity(), Vector3::Zero(), t);
  const int n = static_cast<int>(r.selected.size());
  EXPECT_LE(n, 60);
  EXPECT_LE(r.predicted_rms_m, t.target_m);
  o.poses = n - 1;  // one pose fewer does not reach it
  EXPECT_GT(plan_poses(robot, pool, Transform::Identity(), Vector3::Zero(), o).predicted_rms_m, t.target_m);
}

TEST(Planning, SevenJoints) {
  const RobotModel robot = RobotModel::preset("wam7");
  const MatrixX pool = uniform_pool(robot, 1000, 4);
  PlanOptions o;
  o.poses = 80;
  const PlanResult r = plan_poses(robot, pool, Transform::Identity(), Vector3(0, 0, 0.05), o);
  EXPECT_EQ(r.selected.size(), 80u);
  EXPECT_EQ(r.coverage.size(), 7u);
  EXPECT_TRUE(std::isfinite(r.predicted_rms_m));
}

// The progress callback is called as the plan goes (greedy and exchange), with fractions in [0, 1],
// and an exception it throws ends plan_poses (the Python binding's Ctrl-C).
TEST(Planning, ProgressIsReportedAndAnExceptionFromItEndsThePlan) {
  const RobotModel robot = RobotModel::preset("ns12-185");
  const MatrixX pool = uniform_pool(robot, 800, 5);
  PlanOptions o;
  o.poses = 30;
  std::vector<std::pair<std::string, double>> calls;
  o.progress = [&](const std::string& s, double f) { calls.emplace_back(s, f); };
  plan_poses(robot, pool, Transform::Identity(), Vector3(0, 0, 0.1), o);
  ASSERT_GE(calls.size(), 30u);
  bool greedy = false, exchange = false;
  for (const auto& c : calls) {
    EXPECT_GE(c.second, 0.0);
    EXPECT_LE(c.second, 1.0);
    greedy = greedy || c.first == "choosing poses";
    exchange = exchange || c.first == "exchange";
  }
  EXPECT_TRUE(greedy && exchange);
  struct Stop {};
  int n = 0;
  o.progress = [&](const std::string&, double) {
    if (++n == 5) throw Stop{};
  };
  EXPECT_THROW(plan_poses(robot, pool, Transform::Identity(), Vector3(0, 0, 0.1), o), Stop);
  EXPECT_EQ(n, 5);
}

TEST(Planning, BadInputIsNamed) {
  const RobotModel robot = RobotModel::preset("ns12-185");
  const MatrixX pool = uniform_pool(robot, 300, 1);
  auto message = [&](const MatrixX& Q, const PlanOptions& o) -> std::string {
    try {
      plan_poses(robot, Q, Transform::Identity(), Vector3::Zero(), o);
    } catch (const InputError& e) {
      return e.what();
    }
    return "";
  };
  PlanOptions o;
  o.poses = 10;
  EXPECT_NE(message(pool, o).find("fewer than the"), std::string::npos) << message(pool, o);
  o.poses = 301;
  EXPECT_NE(message(pool, o).find("only 300"), std::string::npos);
  o.poses = 50;
  EXPECT_NE(message(MatrixX(0, 6), o).find("empty"), std::string::npos);
  MatrixX bad = pool;
  bad(7, 1) = std::nan("");
  EXPECT_NE(message(bad, o).find("non-finite"), std::string::npos);
  bad = pool;
  bad(4, 1) = 3.0;  // A2 beyond +155 deg
  EXPECT_NE(message(bad, o).find("pool pose 5"), std::string::npos) << message(bad, o);
  PlanOptions t;
  t.target_m = 1e-9;
  EXPECT_NE(message(pool, t).find("no plan of up to"), std::string::npos) << message(pool, t);
  o.noise_m = -1;
  EXPECT_NE(message(pool, o).find("noise"), std::string::npos);
  PlanOptions none;
  EXPECT_NE(message(pool, none).find("give a number of poses"), std::string::npos);
}
