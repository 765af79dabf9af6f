#include "test_support.hpp"

#include <elmcal/core/error.hpp>
#include <elmcal/kinematics/robot_model.hpp>

#include <gtest/gtest.h>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainjnttojacsolver.hpp>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <new>
#include <random>

// Counting replacement of the global allocation functions (whole test binary). Every form is
// replaced, so that each new is paired with its delete (under AddressSanitizer a nothrow new of
// the runtime freed by this delete is an alloc-dealloc mismatch, e.g. std::stable_sort's buffer).
static std::atomic<long> g_allocations{0};
static void* counted(std::size_t n) noexcept {
  ++g_allocations;
  return std::malloc(n ? n : 1);
}
static void* counted(std::size_t n, std::align_val_t al) noexcept {
  ++g_allocations;
  const std::size_t a = static_cast<std::size_t>(al);
  return std::aligned_alloc(a, (std::max<std::size_t>(n, 1) + a - 1) / a * a);
}
void* operator new(std::size_t n) {
  if (void* p = counted(n)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) {
  if (void* p = counted(n)) return p;
  throw std::bad_alloc();
}
void* operator new(std::size_t n, const std::nothrow_t&) noexcept { return counted(n); }
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept { return counted(n); }
void* operator new(std::size_t n, std::align_val_t al) {
  if (void* p = counted(n, al)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n, std::align_val_t al) {
  if (void* p = counted(n, al)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
long elmcal_test::allocation_count() { return g_allocations.load(); }

using namespace elmcal;

namespace {

constexpr double kDeg = M_PI / 180.0;

Vector6 random_q(std::mt19937_64& rng, const RobotModel& r) {
  Vector6 q;
  for (int i = 0; i < 6; ++i) {
    const double lo = std::max(r.joint(i).lower, -M_PI), hi = std::min(r.joint(i).upper, M_PI);
    q[i] = std::uniform_real_distribution<double>(lo, hi)(rng);
  }
  return q;
}

std::string urdf_with(const std::string& joints, const std::string& links = "") {
  return "<?xml version=\"1.0\"?><robot name=\"t\"><link name=\"a\"/><link name=\"b\"/><link name=\"c\"/>" +
         links + joints + "</robot>";
}

const std::string kGoodJoints =
    "<joint name=\"j1\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/>"
    "<origin xyz=\"0 0 0.1\"/><axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>"
    "<joint name=\"j2\" type=\"continuous\"><parent link=\"b\"/><child link=\"c\"/>"
    "<origin xyz=\"0.2 0 0\"/><axis xyz=\"0 1 0\"/></joint>";

// Fixed joint b -> c, so that test URDFs with a single joint a -> b stay one tree.
const std::string kToC = "<joint name=\"jc\" type=\"fixed\"><parent link=\"b\"/><child link=\"c\"/></joint>";

template <class E>
void expect_throw_containing(const std::function<void()>& f, const std::string& needle) {
  try {
    f();
    ADD_FAILURE() << "no exception; expected one containing '" << needle << "'";
  } catch (const E& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

}  // namespace

TEST(RobotModel, PresetNs12Summary) {
  const RobotModel r = RobotModel::preset("ns12-185");
  EXPECT_EQ(r.dof(), 6);
  EXPECT_EQ(r.base_link(), "base_link");
  EXPECT_EQ(r.tip_link(), "flange");
  EXPECT_NEAR(r.joint(1).lower, -60 * kDeg, 1e-12);
  EXPECT_NEAR(r.joint(1).upper, 155 * kDeg, 1e-12);
  EXPECT_NEAR(r.joint(3).upper, 2700 * kDeg, 1e-9);
  // Candle: flange straight above, at x = 300 - 185 mm, z = 600 + 700 + 830 + 135 mm.
  const Transform T = r.fk(Vector6::Zero());
  EXPECT_NEAR((T.translation() - Vector3(0.115, 0, 2.265)).norm(), 0.0, 1e-12);
  EXPECT_TRUE(T.linear().isApprox(Matrix3::Identity(), 1e-12));
}

TEST(RobotModel, PresetFileEqualsCompiledIn) {
  const RobotModel a = RobotModel::preset("ns12-185");
  const RobotModel b = RobotModel::from_urdf_file(std::string(ELMCAL_ROBOT_DIR) + "/ns12-185.urdf");
  EXPECT_EQ(a.urdf_digest(), b.urdf_digest());
}

TEST(RobotModel, FkEqualsKdl) {
  const RobotModel r = RobotModel::preset("ns12-185")
                           .with_tool(Transform(Eigen::Translation3d(0.01, -0.02, 0.15)))
                           .with_base(Transform(Eigen::AngleAxisd(0.3, Vector3::UnitZ())));
  KDL::Chain chain = r.kdl_chain(true);
  KDL::ChainFkSolverPos_recursive fk(chain);
  KDL::ChainJntToJacSolver jac(chain);
  std::mt19937_64 rng(7);
  Matrix6X J(6, 6);
  for (int n = 0; n < 1000; ++n) {
    const Vector6 q = random_q(rng, r);
    KDL::JntArray jq(6);
    for (int i = 0; i < 6; ++i) jq(static_cast<unsigned>(i)) = q[i];
    KDL::Frame F;
    ASSERT_GE(fk.JntToCart(jq, F), 0);
    const Transform T = r.T_world_base().inverse() * r.fk(q);
    for (int i = 0; i < 3; ++i) {
      EXPECT_NEAR(T.translation()[i], F.p[static_cast<unsigned>(i)], 1e-12);
      for (int j = 0; j < 3; ++j) EXPECT_NEAR(T.linear()(i, j), F.M(static_cast<unsigned>(i), static_cast<unsigned>(j)), 1e-12);
    }
    KDL::Jacobian JK(6);
    ASSERT_GE(jac.JntToJac(jq, JK), 0);
    r.with_base(Transform::Identity()).jacobian(q, J);
    EXPECT_LT((J - JK.data).norm(), 1e-12);
  }
}

TEST(RobotModel, JacobianMatchesFiniteDifferences) {
  const RobotModel r = RobotModel::preset("ns12-185");
  std::mt19937_64 rng(3);
  const double h = 1e-7;
  for (int n = 0; n < 50; ++n) {
    const Vector6 q = random_q(rng, r);
    const Matrix6X J = r.jacobian(q);
    const Transform T0 = r.fk(q);
    for (int i = 0; i < 6; ++i) {
      Vector6 qh = q;
      qh[i] += h;
      const Transform T1 = r.fk(qh);
      const Vector3 v = (T1.translation() - T0.translation()) / h;
      const Eigen::AngleAxisd aa(T1.linear() * T0.linear().transpose());
      const Vector3 w = aa.axis() * aa.angle() / h;
      EXPECT_LT((J.block<3, 1>(0, i) - v).norm(), 1e-5);
      EXPECT_LT((J.block<3, 1>(3, i) - w).norm(), 1e-5);
    }
  }
}

TEST(RobotModel, FkAndJacobianDoNotAllocate) {
  const RobotModel r = RobotModel::preset("ns12-185");
  Vector6 q;
  q << 0.1, 0.2, -0.3, 0.4, 0.5, -0.6;
  Matrix6X J(6, 6);
  Transform T;
  const long before = elmcal_test::allocation_count();
  for (int i = 0; i < 100; ++i) {
    T = r.fk_unchecked(q);
    r.jacobian(q, J);
  }
  EXPECT_EQ(elmcal_test::allocation_count() - before, 0);
  EXPECT_TRUE(T.matrix().allFinite());
}

TEST(RobotModel, ThesisPerturbationMovesTcpAsExpected) {
  const RobotModel nominal = RobotModel::preset("ns12-185");
  const RobotModel real = nominal.perturbed(GeometricPerturbation::thesis());
  auto delta_mm = [&](double q2_deg, double q3_deg) {
    Vector6 q = Vector6::Zero();
    q[1] = q2_deg * kDeg;
    q[2] = q3_deg * kDeg;
    return Vector3((real.fk(q).translation() - nominal.fk(q).translation()) * 1000.0);
  };
  // Candle: both links vertical -> +5 mm in z.
  EXPECT_LT((delta_mm(0, 0) - Vector3(0, 0, 5)).norm(), 1e-9);
  // Forearm horizontal (A3 = -90 about -Y tilts it forward): +2 mm z, +3 mm x.
  EXPECT_LT((delta_mm(0, -90) - Vector3(3, 0, 2)).norm(), 1e-9);
  // Upper arm forward (A2 = +90 about +Y), forearm in line: +5 mm x.
  EXPECT_LT((delta_mm(90, 0) - Vector3(5, 0, 0)).norm(), 1e-9);
}

TEST(RobotModel, PerturbationErrors) {
  const RobotModel r = RobotModel::preset("ns12-185");
  GeometricPerturbation p;
  p.joints["nope"].length_m = 0.001;
  expect_throw_containing<InputError>([&] { r.perturbed(p); }, "'nope'");
  GeometricPerturbation z;
  z.joints["joint6"].length_m = 0.001;  // origin of joint6 is zero
  expect_throw_containing<InputError>([&] { r.perturbed(z); }, "joint6");
}

TEST(RobotModel, ZeroOffsetShiftsJoint) {
  const RobotModel r = RobotModel::preset("ns12-185");
  GeometricPerturbation p;
  p.joints["joint2"].zero_offset = 0.01;
  const RobotModel real = r.perturbed(p);
  Vector6 q = Vector6::Zero(), q2 = Vector6::Zero();
  q2[1] = 0.01;
  EXPECT_TRUE(real.fk(q).isApprox(r.fk(q2), 1e-12));
}

TEST(RobotModel, FkLinkAndPrismatic) {
  const std::string joints =
      "<joint name=\"j1\" type=\"prismatic\"><parent link=\"a\"/><child link=\"b\"/>"
      "<origin xyz=\"0 0 0.1\"/><axis xyz=\"1 0 0\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>"
      "<joint name=\"j2\" type=\"fixed\"><parent link=\"b\"/><child link=\"c\"/><origin xyz=\"0 0 0.5\"/></joint>";
  const RobotModel r = RobotModel::from_urdf_string(urdf_with(joints));
  ASSERT_EQ(r.dof(), 1);
  Eigen::VectorXd q(1);
  q << 0.25;
  EXPECT_NEAR((r.fk(q).translation() - Vector3(0.25, 0, 0.6)).norm(), 0, 1e-15);
  EXPECT_NEAR((r.fk_link(q, "b").translation() - Vector3(0.25, 0, 0.1)).norm(), 0, 1e-15);
  EXPECT_THROW(r.fk_link(q, "zzz"), InputError);
}

TEST(RobotModel, ContinuousJointHasInfiniteLimits) {
  const RobotModel r = RobotModel::from_urdf_string(urdf_with(kGoodJoints));
  EXPECT_EQ(r.dof(), 2);
  EXPECT_TRUE(std::isinf(r.lower_limits()[1]) && r.lower_limits()[1] < 0);
  EXPECT_TRUE(std::isinf(r.upper_limits()[1]) && r.upper_limits()[1] > 0);
}

TEST(RobotModel, BadUrdfsNameTheProblem) {
  expect_throw_containing<UrdfError>([] { RobotModel::from_urdf_file("/nonexistent/robot.urdf"); },
                                     "/nonexistent/robot.urdf");
  expect_throw_containing<UrdfError>([] { RobotModel::from_urdf_string("<robot name='x'><link name='a'></robot>"); },
                                     "malformed XML at line 1");
  const std::string side_branch =
      "<link name=\"d\"/><joint name=\"jd\" type=\"fixed\"><parent link=\"a\"/><child link=\"d\"/></joint>";
  expect_throw_containing<UrdfError>(
      [&] { RobotModel::from_urdf_string(urdf_with(kGoodJoints, side_branch), "b", "d"); },
      "no chain from base link 'b' to tip link 'd'");
  expect_throw_containing<UrdfError>(
      [] { RobotModel::from_urdf_string(urdf_with(kGoodJoints), "a", "zz"); }, "tip link 'zz' does not exist");
  const std::string no_axis =
      "<joint name=\"j1\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/>"
      "<limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>" + kToC;
  expect_throw_containing<UrdfError>([&] { RobotModel::from_urdf_string(urdf_with(no_axis), "a", "b"); },
                                     "joint 'j1' of type revolute has no <axis>");
  const std::string floating =
      "<joint name=\"jf\" type=\"floating\"><parent link=\"a\"/><child link=\"b\"/></joint>" + kToC;
  expect_throw_containing<UrdfError>([&] { RobotModel::from_urdf_string(urdf_with(floating), "a", "b"); },
                                     "unsupported type 'floating'");
  expect_throw_containing<UrdfError>([] { RobotModel::from_urdf_string("<notarobot/>"); }, "no <robot>");
}

// A tree a -> b -> c (revolute j1, continuous j2) with a side branch a -> d (prismatic) -> e (fixed).
TEST(RobotModel, TreeLeavesAndEachTip) {
  const std::string branch =
      "<link name=\"d\"/><link name=\"e\"/>"
      "<joint name=\"jd\" type=\"prismatic\"><parent link=\"a\"/><child link=\"d\"/><axis xyz=\"0 0 1\"/>"
      "<limit lower=\"0\" upper=\"0.3\" effort=\"1\" velocity=\"1\"/></joint>"
      "<joint name=\"je\" type=\"fixed\"><parent link=\"d\"/><child link=\"e\"/></joint>";
  const std::string xml = urdf_with(kGoodJoints, branch);
  const std::vector<UrdfLeaf> leaves = RobotModel::urdf_leaves(xml);
  ASSERT_EQ(leaves.size(), 2u);
  std::vector<std::pair<std::string, int>> got;
  for (const UrdfLeaf& l : leaves) got.emplace_back(l.link, l.dof);
  std::sort(got.begin(), got.end());
  EXPECT_EQ(got, (std::vector<std::pair<std::string, int>>{{"c", 2}, {"e", 1}}));
  const std::vector<UrdfLeaf> below_b = RobotModel::urdf_leaves(xml, "b");
  ASSERT_EQ(below_b.size(), 1u);
  EXPECT_EQ(below_b[0].link, "c");
  EXPECT_EQ(below_b[0].dof, 1);
  // each tip is its own chain
  const RobotModel arm = RobotModel::from_urdf_string(xml, "", "c");
  EXPECT_EQ(arm.dof(), 2);
  EXPECT_EQ(arm.tip_link(), "c");
  const RobotModel lift = RobotModel::from_urdf_string(xml, "a", "e");
  EXPECT_EQ(lift.dof(), 1);
  EXPECT_EQ(lift.joint(0).type, JointType::Prismatic);
  EXPECT_EQ(RobotModel::from_urdf_string(xml, "b", "c").dof(), 1);
  // no tip named in a tree: the error lists the leaves; a base below the tip's branch is named
  expect_throw_containing<UrdfError>([&] { RobotModel::from_urdf_string(xml); }, "'c' (2 joints), 'e' (1 joint)");
  expect_throw_containing<UrdfError>([&] { RobotModel::from_urdf_string(xml, "", "zz"); },
                                     "tip link 'zz' does not exist; the leaves below 'a'");
  expect_throw_containing<UrdfError>([&] { RobotModel::from_urdf_string(xml, "d", "c"); },
                                     "the base is not an ancestor of the tip");
  expect_throw_containing<UrdfError>([&] { RobotModel::urdf_leaves(xml, "zz"); }, "base link 'zz' does not exist");
}

TEST(RobotModel, BadJointVectors) {
  const RobotModel r = RobotModel::preset("ns12-185");
  Eigen::VectorXd q5(5);
  q5.setZero();
  expect_throw_containing<InputError>([&] { r.fk(q5); }, "expected 6 values, got 5");
  Vector6 q = Vector6::Zero();
  q[2] = std::numeric_limits<double>::quiet_NaN();
  expect_throw_containing<InputError>([&] { r.fk(q); }, "q[2] (joint3) is not finite");
  q[2] = std::numeric_limits<double>::infinity();
  EXPECT_THROW(r.jacobian(q), InputError);
}
