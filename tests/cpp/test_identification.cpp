#include <elmcal/core/error.hpp>
#include <elmcal/calibration/calibrate.hpp>
#include <elmcal/calibration/identification.hpp>
#include "parameter_jacobian.hpp"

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

// Three points of one rigid body per pose: the registration finds every point's offset on the tip
// link without a start for the others (linear given point 1's), and the identification with all of
// them fits to the rounding; mismatched starts and standard deviations are named.
TEST(Identification, SeveralPointsOfABodyFromOneStart) {
  const Synthetic s(120);
  const std::vector<Vector3> tips{s.p, Vector3(0.08, 0.0, 0.12), Vector3(0.0, -0.07, 0.11)};
  MatrixX P(s.Q.rows(), 9);
  for (Eigen::Index i = 0; i < s.Q.rows(); ++i)
    for (std::size_t k = 0; k < tips.size(); ++k)
      P.block<1, 3>(i, 3 * static_cast<Eigen::Index>(k)) = (s.T * (s.real.fk_chain(s.Q.row(i).transpose()) * tips[k])).transpose();
  const IdentificationResult reg = register_frame(s.nominal, s.Q, P, Vector3::Zero(), 0.0, VectorX());
  ASSERT_EQ(reg.other_points.size(), 2u);
  for (std::size_t k = 1; k < tips.size(); ++k) EXPECT_LT((reg.other_points[k - 1] - tips[k]).norm(), 5e-3);  // nominal chain
  std::vector<Vector3> starts{reg.p_tip};
  starts.insert(starts.end(), reg.other_points.begin(), reg.other_points.end());
  const IdentificationResult r = identify(s.nominal, s.Q, P, reg.T_meas_base, starts, VectorX(), IdentificationOptions());
  EXPECT_LT(r.rms_final_m, 1e-8);
  for (std::size_t k = 1; k < tips.size(); ++k) EXPECT_LT((r.other_points[k - 1] - tips[k]).norm(), 1e-6);
  EXPECT_LT((r.predict(s.Q) - P.leftCols<3>()).cwiseAbs().maxCoeff(), 1e-7);
  int named = 0;
  for (const ParamEstimate& p : r.params) named += p.name == "tool2.x" || p.name == "tool3.z";
  EXPECT_EQ(named, 2);
  EXPECT_THROW(identify(s.nominal, s.Q, P, reg.T_meas_base, {s.p}, VectorX(), IdentificationOptions()), InputError);
  EXPECT_THROW(identify(s.nominal, s.Q, P, reg.T_meas_base, starts, VectorX::Ones(7), IdentificationOptions()), InputError);
  EXPECT_THROW(identify(s.nominal, s.Q, P, reg.T_meas_base, starts, VectorX::Zero(s.Q.rows()), IdentificationOptions()),
               InputError);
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

// The analytic parameter Jacobian against central differences of the chain rebuilt with each
// parameter moved, at a point away from the nominal (origin rotations, a registration turned by a
// rotation vector): every kind of column, every preset, a prismatic joint too.
TEST(ParamJacobian, MatchesCentralDifferencesAwayFromNominal) {
  using namespace elmcal::detail;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  const std::string prismatic_urdf = R"(<robot name="track"><link name="base"/><link name="carriage"/><link name="arm"/>
    <link name="tip"/>
    <joint name="track" type="prismatic"><parent link="base"/><child link="carriage"/><origin xyz="0.1 0 0.2" rpy="0 0.1 0"/>
      <axis xyz="1 0 0"/><limit lower="0" upper="2" effort="1" velocity="1"/></joint>
    <joint name="shoulder" type="revolute"><parent link="carriage"/><child link="arm"/><origin xyz="0 0.2 0.3" rpy="0.2 0 0"/>
      <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
    <joint name="wrist" type="revolute"><parent link="arm"/><child link="tip"/><origin xyz="0.5 0 0" rpy="0 0 0.3"/>
      <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint></robot>)";
  std::vector<RobotModel> robots;
  for (const auto& name : RobotModel::preset_names()) robots.push_back(RobotModel::preset(name));
  robots.push_back(RobotModel::from_urdf_string(prismatic_urdf));
  for (const RobotModel& nominal : robots) {
    // the current point: every joint's origin moved and turned, its zero offset, a turned registration
    GeometricPerturbation g;
    for (int j = 0; j < nominal.dof(); ++j) {
      auto& jp = g.joints[nominal.joint(j).joint_name];
      jp.origin_xyz_m = Vector3(u(rng), u(rng), u(rng)) * 1e-3;
      jp.origin_rpy_rad = Vector3(u(rng), u(rng), u(rng)) * 0.05;
      jp.zero_offset = u(rng) * 0.01;
    }
    const Vector3 p_tip(0.03, -0.02, 0.12), br(0.3, -0.2, 0.5), bt(0.1, 0.2, -0.3);
    Transform T0 = Transform::Identity();
    T0.linear() = rpy_to_matrix(0.1, 0.2, -1.0);
    T0.translation() = Vector3(2, -1, 0.5);
    const RobotModel chain = nominal.perturbed(g);
    ParamJacobian pj(chain, T0 * registration_change(br, bt), T0.linear(), br);
    std::vector<std::string> names;
    for (int j = 0; j < nominal.dof(); ++j)
      for (const char* k : {"origin_x", "origin_y", "origin_z", "origin_rx", "origin_ry", "origin_rz", "zero"})
        names.push_back(nominal.joint(j).joint_name + "." + k);
    for (const char* k : {"base.x", "base.y", "base.z", "base.rx", "base.ry", "base.rz", "tool.x", "tool.y", "tool.z"})
      names.push_back(k);
    for (const auto& n : names) {
      ParamKind kind;
      int seg;
      ASSERT_TRUE(parse_param(chain, n, kind, seg)) << n;
      ParamColumn c{kind, seg, Vector3::Zero()};
      if (seg >= 0) c.rpy = g.joints[chain.segments()[static_cast<std::size_t>(seg)].joint_name].origin_rpy_rad;
      pj.columns.push_back(c);
    }
    // the point with parameter `n` moved by h, built the way identification builds it
    auto point = [&](const VectorX& q, std::size_t col, double h) {
      GeometricPerturbation gh = g;
      Vector3 brh = br, bth = bt, ph = p_tip;
      const ParamColumn& c = pj.columns[col];
      const int k = static_cast<int>(c.kind);
      if (is_joint_kind(c.kind)) {
        auto& jp = gh.joints[chain.segments()[static_cast<std::size_t>(c.segment)].joint_name];
        if (c.kind <= ParamKind::OZ) jp.origin_xyz_m[k] += h;
        else if (c.kind <= ParamKind::ORZ) jp.origin_rpy_rad[k - 3] += h;
        else jp.zero_offset += h;
      } else if (c.kind <= ParamKind::BZ) {
        bth[k - static_cast<int>(ParamKind::BX)] += h;
      } else if (c.kind <= ParamKind::BRZ) {
        brh[k - static_cast<int>(ParamKind::BRX)] += h;
      } else {
        ph[k - static_cast<int>(ParamKind::TX)] += h;
      }
      return Vector3(T0 * registration_change(brh, bth) * (nominal.perturbed(gh).fk_chain(q) * ph));
    };
    Eigen::Matrix<double, 3, Eigen::Dynamic> J(3, static_cast<Eigen::Index>(pj.columns.size()));
    for (int trial = 0; trial < 5; ++trial) {
      VectorX q(nominal.dof());
      for (int j = 0; j < nominal.dof(); ++j) q[j] = nominal.joint(j).type == JointType::Prismatic ? 1 + u(rng) : 2 * u(rng);
      Vector3 p;
      pj.pose(q.data(), p_tip, p, J);
      EXPECT_LT((p - point(q, 0, 0.0)).norm(), 1e-12) << nominal.name();
      const double h = 1e-6;
      for (std::size_t c = 0; c < pj.columns.size(); ++c) {
        const Vector3 fd = (point(q, c, h) - point(q, c, -h)) / (2 * h);
        EXPECT_LT((J.col(static_cast<Eigen::Index>(c)) - fd).norm(), 1e-7) << nominal.name() << " " << names[c];
      }
    }
  }
}
