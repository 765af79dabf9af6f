#include "test_support.hpp"

#include <elmcal/kinematics/comau.hpp>
#include <elmcal/core/error.hpp>
#include <elmcal/kinematics/ik.hpp>

#include <gtest/gtest.h>

#include <random>

using namespace elmcal;

namespace {

constexpr double kDeg = M_PI / 180.0;

comau::Frames thesis_frames() {
  comau::Frames f;
  f.uframe = comau::pos_to_transform({0, 0, 0, 0, 0, 30, ""});
  return f;
}

double rot_err(const Transform& a, const Transform& b) {
  return Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle();
}

Vector6 random_q(std::mt19937_64& rng, const RobotModel& r, double wrist_range) {
  Vector6 q;
  for (int i = 0; i < 6; ++i) {
    double lo = std::max(r.joint(i).lower, -2 * M_PI), hi = std::min(r.joint(i).upper, 2 * M_PI);
    if (i == 3 || i == 5) {
      lo = std::max(lo, -wrist_range);
      hi = std::min(hi, wrist_range);
    }
    q[i] = std::uniform_real_distribution<double>(lo, hi)(rng);
  }
  return q;
}

}  // namespace

TEST(AnalyticIK, DerivedNs12Parameters) {
  const AnalyticIK ik(RobotModel::preset("ns12-185"));
  const OrthoParallelParams& p = ik.params();
  EXPECT_NEAR(p.a1, 0.300, 1e-12);
  EXPECT_NEAR(p.c1, 0.600, 1e-12);
  EXPECT_NEAR(p.b, 0.0, 1e-12);
  EXPECT_NEAR(p.u.norm(), 0.700, 1e-12);
  EXPECT_NEAR(p.w.norm(), std::hypot(0.830, 0.185), 1e-12);
  EXPECT_NEAR(p.d_tip.norm(), 0.135, 1e-12);
  EXPECT_EQ(p.s1, -1.0);
  EXPECT_EQ(p.s3, -1.0);
}

TEST(AnalyticIK, ThesisAppendixAPairsReproduce) {
  const RobotModel robot = RobotModel::preset("ns12-185");
  const AnalyticIK ik(robot);
  const comau::Frames f = thesis_frames();
  const auto pairs = elmcal_test::appendix_a();
  ASSERT_EQ(pairs.size(), 7u);
  for (const auto& pr : pairs) {
    SCOPED_TRACE("point " + std::to_string(pr.point));
    // FK in the 30 deg user frame
    const Vector6 q = pr.q_deg * kDeg;
    const comau::Pos pos = comau::transform_to_pos(f.uframe_tcp(robot.fk(q)));
    EXPECT_NEAR(pos.x_mm, pr.pos[0], 0.02);
    EXPECT_NEAR(pos.y_mm, pr.pos[1], 0.02);
    EXPECT_NEAR(pos.z_mm, pr.pos[2], 0.02);
    EXPECT_NEAR(pos.e2_deg, 90.0, 0.005);
    const Transform T = f.uframe_tcp(robot.fk(q));
    const Transform Tn = comau::pos_to_transform({pr.pos[0], pr.pos[1], pr.pos[2], 0, 90, 0, ""});
    EXPECT_LT(rot_err(T, Tn) / kDeg, 0.005);
    EXPECT_EQ(comau::format_cnfg(ik.config_of(q)).substr(0, 1), "W");
    // IK with 'W' returns the printed joints
    Vector6 qi;
    ASSERT_EQ(ik.solve(robot.T_world_base() * f.base_flange(Tn) * robot.T_flange_tcp(),
                       comau::parse_cnfg(pr.cnfg), qi),
              IkStatus::Ok);
    for (int i = 0; i < 6; ++i) EXPECT_NEAR(qi[i] / kDeg, pr.q_deg[i], 0.005) << "joint " << i + 1;
  }
}

TEST(AnalyticIK, RoundTripTenThousandConfigurationsAllBranches) {
  const RobotModel robot = RobotModel::preset("ns12-185")
                               .with_base(Transform(Eigen::Translation3d(0.1, -0.2, 0.3)))
                               .with_tool(comau::pos_to_transform({10, 20, 180, 0, 30, 0, ""}));
  const AnalyticIK ik(robot);
  std::mt19937_64 rng(2024);
  std::array<int, 8> branch_seen{};
  double worst_p = 0, worst_r = 0;
  for (int n = 0; n < 10000; ++n) {
    const Vector6 q = random_q(rng, robot, 3 * M_PI);
    const Transform T = robot.fk(q);
    // The branch of q, with its turns, gives q back.
    const comau::Config cfg = ik.config_of(q);
    Vector6 qs;
    ASSERT_EQ(ik.solve(T, cfg, qs), IkStatus::Ok) << "q = " << q.transpose();
    if (std::abs(std::sin(q[4])) > 1e-3) {
      EXPECT_LT((qs - q).cwiseAbs().maxCoeff(), 1e-7) << "q = " << q.transpose();
    }
    // Every valid branch reaches the target.
    for (std::size_t k = 0; k < 8; ++k) {
      const IkSolution s = ik.solve_all(T)[k];
      if (!s.is_valid()) continue;
      ++branch_seen[k];
      EXPECT_EQ(ik.config_of(s.q).branch(), static_cast<int>(k));
      const Transform Tk = robot.fk(s.q);
      worst_p = std::max(worst_p, (Tk.translation() - T.translation()).norm());
      worst_r = std::max(worst_r, rot_err(Tk, T));
    }
    Vector6 qn;
    ASSERT_EQ(ik.solve_nearest(T, q, qn), IkStatus::Ok);
    EXPECT_LT((robot.fk(qn).translation() - T.translation()).norm(), 1e-9);
  }
  EXPECT_LT(worst_p, 1e-9);
  EXPECT_LT(worst_r, 1e-9);
  for (std::size_t k = 0; k < 8; ++k) EXPECT_GT(branch_seen[k], 100) << "branch " << k;
}

TEST(AnalyticIK, SolveDoesNotAllocate) {
  const RobotModel robot = RobotModel::preset("ns12-185");
  const AnalyticIK ik(robot);
  Vector6 q;
  q << 0.1, 0.2, -1.3, 0.4, -0.5, 0.6;
  const Transform T = robot.fk(q);
  const comau::Config cfg = comau::parse_cnfg("W");
  Vector6 out;
  IkSolutions all;
  int ok = 0;
  const long before = elmcal_test::allocation_count();
  for (int i = 0; i < 100; ++i) {
    all = ik.solve_all(T);
    ok += ik.solve(T, cfg, out) == IkStatus::Ok;
    ok += ik.solve_nearest(T, q, out) == IkStatus::Ok;
  }
  EXPECT_EQ(elmcal_test::allocation_count() - before, 0);
  EXPECT_EQ(ok, 200);
}

TEST(AnalyticIK, RejectsChainsOfAnotherShape) {
  const std::string head = "<?xml version=\"1.0\"?><robot name=\"t\">";
  auto link = [](int i) { return "<link name=\"l" + std::to_string(i) + "\"/>"; };
  auto joint = [](int i, const std::string& xyz, const std::string& axis) {
    return "<joint name=\"j" + std::to_string(i) + "\" type=\"revolute\"><parent link=\"l" + std::to_string(i - 1) +
           "\"/><child link=\"l" + std::to_string(i) + "\"/><origin xyz=\"" + xyz + "\"/><axis xyz=\"" + axis +
           "\"/><limit lower=\"-3\" upper=\"3\" effort=\"1\" velocity=\"1\"/></joint>";
  };
  auto robot = [&](const std::vector<std::pair<std::string, std::string>>& j) {
    std::string s = head + link(0);
    for (std::size_t i = 0; i < j.size(); ++i) s += link(static_cast<int>(i + 1)) + joint(static_cast<int>(i + 1), j[i].first, j[i].second);
    return RobotModel::from_urdf_string(s + "</robot>");
  };
  auto expect = [](const RobotModel& r, const std::string& needle) {
    try {
      AnalyticIK ik(r);
      ADD_FAILURE() << "accepted; expected '" << needle << "'";
    } catch (const KinematicsError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  // 5 joints
  expect(robot({{"0 0 0", "0 0 1"}, {"0.3 0 0.6", "0 1 0"}, {"0 0 0.7", "0 1 0"}, {"0 0 0.8", "0 0 1"}, {"0 0 0", "0 1 0"}}),
         "needs 6 joints");
  // UR-like wrist: axes 4 and 5 do not intersect
  expect(robot({{"0 0 0", "0 0 1"}, {"0 0 0.1", "0 1 0"}, {"0.6 0 0", "0 1 0"}, {"0.57 0 0", "0 1 0"},
                {"0 0.11 0", "0 0 1"}, {"0 0 0.09", "0 1 0"}}),
         "no spherical wrist");
  // Axis 2 tilted
  expect(robot({{"0 0 0", "0 0 1"}, {"0.3 0 0.6", "0 1 1"}, {"0 0 0.7", "0 1 0"}, {"0 0 0.8", "0 0 1"},
                {"0 0 0", "0 1 0"}, {"0 0 0", "0 0 1"}}),
         "axis 2 is not perpendicular");
  // Axis 1 horizontal
  expect(robot({{"0 0 0", "1 0 0"}, {"0.3 0 0.6", "0 1 0"}, {"0 0 0.7", "0 1 0"}, {"0 0 0.8", "0 0 1"},
                {"0 0 0", "0 1 0"}, {"0 0 0", "0 0 1"}}),
         "axis 1 is not along the z axis");
}

TEST(AnalyticIK, AcceptsOtherOrthoParallelRobots) {
  // A candle-type arm with different signs and a lateral offset b, plus a tip off axis 6.
  const std::string s =
      "<?xml version=\"1.0\"?><robot name=\"other\"><link name=\"l0\"/><link name=\"l1\"/><link name=\"l2\"/>"
      "<link name=\"l3\"/><link name=\"l4\"/><link name=\"l5\"/><link name=\"l6\"/><link name=\"tip\"/>"
      "<joint name=\"j1\" type=\"revolute\"><parent link=\"l0\"/><child link=\"l1\"/><origin xyz=\"0 0 0.2\"/><axis xyz=\"0 0 1\"/><limit lower=\"-3\" upper=\"3\" effort=\"1\" velocity=\"1\"/></joint>"
      "<joint name=\"j2\" type=\"revolute\"><parent link=\"l1\"/><child link=\"l2\"/><origin xyz=\"0.15 0.05 0.3\"/><axis xyz=\"0 -1 0\"/><limit lower=\"-3\" upper=\"3\" effort=\"1\" velocity=\"1\"/></joint>"
      "<joint name=\"j3\" type=\"continuous\"><parent link=\"l2\"/><child link=\"l3\"/><origin xyz=\"0 0 0.6\"/><axis xyz=\"0 1 0\"/></joint>"
      "<joint name=\"j4\" type=\"revolute\"><parent link=\"l3\"/><child link=\"l4\"/><origin xyz=\"0.12 0 0.1\"/><axis xyz=\"0 0 1\"/><limit lower=\"-6\" upper=\"6\" effort=\"1\" velocity=\"1\"/></joint>"
      "<joint name=\"j5\" type=\"revolute\"><parent link=\"l4\"/><child link=\"l5\"/><origin xyz=\"0 0 0.5\"/><axis xyz=\"0 -1 0\"/><limit lower=\"-2\" upper=\"2\" effort=\"1\" velocity=\"1\"/></joint>"
      "<joint name=\"j6\" type=\"revolute\"><parent link=\"l5\"/><child link=\"l6\"/><origin xyz=\"0 0 0.08\" rpy=\"0 0 0.4\"/><axis xyz=\"0 0 1\"/><limit lower=\"-6\" upper=\"6\" effort=\"1\" velocity=\"1\"/></joint>"
      "<joint name=\"jt\" type=\"fixed\"><parent link=\"l6\"/><child link=\"tip\"/><origin xyz=\"0.03 0 0.05\" rpy=\"0.2 0 0\"/></joint>"
      "</robot>";
  const RobotModel robot = RobotModel::from_urdf_string(s);
  const AnalyticIK ik(robot);
  EXPECT_NEAR(std::abs(ik.params().b), 0.05, 1e-12);
  std::mt19937_64 rng(5);
  int solved = 0;
  for (int n = 0; n < 2000; ++n) {
    const Vector6 q = random_q(rng, robot, 6);
    const Transform T = robot.fk(q);
    for (const IkSolution& sol : ik.solve_all(T)) {
      if (!sol.is_valid()) continue;
      ++solved;
      EXPECT_LT((robot.fk(sol.q).translation() - T.translation()).norm(), 1e-9);
      EXPECT_LT(rot_err(robot.fk(sol.q), T), 1e-9);
    }
  }
  EXPECT_GT(solved, 2000);
}

TEST(NumericIK, AgreesWithAnalytic) {
  const RobotModel robot = RobotModel::preset("ns12-185");
  const AnalyticIK ik(robot);
  const NumericIK nik(robot);
  std::mt19937_64 rng(9);
  int converged = 0;
  const int n = 200;
  for (int k = 0; k < n; ++k) {
    const Vector6 q = random_q(rng, robot, M_PI);
    const Transform T = robot.fk(q);
    // Seed 0.1 rad away on every joint: the numeric solution is that branch.
    const NumericIkResult r = nik.solve(T, q + Vector6::Constant(0.1));
    if (r.status != IkStatus::Ok) continue;
    ++converged;
    EXPECT_LE(r.position_error_m, nik.options().tol_position_m);
    EXPECT_LE(r.orientation_error_rad, nik.options().tol_orientation_rad);
    EXPECT_TRUE(robot.within_limits(r.q));
    Vector6 qa;
    ASSERT_EQ(ik.solve(T, ik.config_of(Vector6(r.q)), qa), IkStatus::Ok);
    EXPECT_LT((qa - r.q).cwiseAbs().maxCoeff(), 1e-4);
  }
  EXPECT_GE(converged, n * 95 / 100);
}

TEST(NumericIK, MeetsLooseAndTightTolerances) {
  const RobotModel robot = RobotModel::preset("ns12-185");
  for (double tol : {1e-4, 1e-9}) {
    NumericIkOptions o;
    o.tol_position_m = tol;
    o.tol_orientation_rad = tol;
    const NumericIK nik(robot, o);
    Vector6 q;
    q << 0.3, 0.4, -1.2, 0.5, -0.7, 0.2;
    const NumericIkResult r = nik.solve(robot.fk(q), Vector6::Zero());
    ASSERT_EQ(r.status, IkStatus::Ok) << "tol " << tol;
    const Transform F = robot.fk(r.q);
    EXPECT_LE((F.translation() - robot.fk(q).translation()).norm(), tol);
    EXPECT_LE(rot_err(F, robot.fk(q)), tol);
  }
}

TEST(NumericIK, UnreachableIsNotConverged) {
  const RobotModel robot = RobotModel::preset("ns12-185");
  NumericIkOptions o;
  o.restarts = 2;
  const NumericIK nik(robot, o);
  Transform far = Transform::Identity();
  far.translation() = Vector3(5, 0, 1);
  const NumericIkResult r = nik.solve(far, Vector6::Zero());
  EXPECT_EQ(r.status, IkStatus::NotConverged);
  EXPECT_GT(r.position_error_m, 1.0);
  EXPECT_THROW(nik.solve(far, Eigen::VectorXd::Zero(3)), InputError);
}

TEST(Reachability, VerdictsWithReasons) {
  const RobotModel robot = RobotModel::preset("ns12-185");
  const AnalyticIK ik(robot);
  const comau::Config W = comau::parse_cnfg("W");
  // Far away
  Transform far = comau::pos_to_transform({4000, 0, 500, 0, 90, 0, ""});
  Reachability r = check_reachability(ik, far, W);
  EXPECT_EQ(r.status, IkStatus::OutOfReach);
  EXPECT_NE(r.reason.find("out of reach"), std::string::npos);
  // A thesis pose is reachable
  Vector6 q;
  q << -29.154, 19.128, -119.231, 1.132, -48.365, -0.752;
  q *= kDeg;
  r = check_reachability(ik, robot.fk(q), W);
  EXPECT_EQ(r.status, IkStatus::Ok) << r.reason;
  // Candle: wrist singular (A5 = 0) and on the elbow stretch limit
  r = check_reachability(ik, robot.fk(Vector6::Zero()), ik.config_of(Vector6::Zero()));
  EXPECT_EQ(r.status, IkStatus::Singular) << r.reason;
  // A5 = 150 deg is beyond its 120 deg limit: the reason names joint5
  Vector6 q5 = q;
  q5[4] = 150 * kDeg;
  comau::Config c = ik.config_of(q5);
  r = check_reachability(ik, robot.fk(q5), c);
  EXPECT_EQ(r.status, IkStatus::JointLimit) << r.reason;
  EXPECT_NE(r.reason.find("joint5"), std::string::npos) << r.reason;
  // Non-finite target
  Transform bad = Transform::Identity();
  bad.translation()[0] = std::nan("");
  EXPECT_EQ(check_reachability(ik, bad, W).status, IkStatus::InvalidInput);
  Vector6 out;
  EXPECT_EQ(ik.solve(bad, W, out), IkStatus::InvalidInput);
}
