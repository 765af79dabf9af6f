#include "test_support.hpp"

#include <elmcal/compensation/compensator.hpp>
#include <elmcal/core/error.hpp>
#include <elmcal/elm/model_file.hpp>

#include <gtest/gtest.h>

#include <random>

using namespace elmcal;

namespace {

// A known error field e(p) [m] of a few mm with gradients up to ~0.03 (so that a
// one-shot correction is off by tens of um), learned by an XYZ model in mm units.
Vector3 field(const Vector3& p) {
  return 1e-3 * Vector3(2.0 + 3.0 * std::sin(6 * p.y()) - 0.8 * p.z(), -1.0 + 2.5 * std::cos(5 * p.x()) * p.z(),
                        0.5 + 0.9 * p.x() - 2.0 * std::sin(4 * p.z()));
}

struct Fixture {
  std::shared_ptr<const RobotModel> robot = std::make_shared<const RobotModel>(RobotModel::preset("ns12-185"));
  Transform uf = comau::pos_to_transform({0, 0, 0, 0, 0, 30, ""});
  MatrixX X_mm;
  Elm elm;
  Fixture() {
    std::mt19937_64 rng(4);
    std::uniform_real_distribution<double> ux(0.8, 1.4), uy(-0.6, 0.4), uz(0.3, 1.3);
    const int n = 800;
    X_mm.resize(n, 3);
    MatrixX E_mm(n, 3);
    for (int i = 0; i < n; ++i) {
      const Vector3 p(ux(rng), uy(rng), uz(rng));
      X_mm.row(i) = 1000.0 * p.transpose();
      E_mm.row(i) = 1000.0 * field(p).transpose();
    }
    ElmOptions o;
    o.hidden = 60;
    o.init = Init::Standardized;
    o.solver = Solver::Ridge;
    o.alpha = 1e-8;
    elm = Elm(o);
    elm.fit(X_mm, E_mm);
  }
  // The ELM as a calibration's learned residual on the point in the user frame (what `elmcal fit` makes).
  std::shared_ptr<const Calibration> calibration() const {
    CalibrationCell cell;
    cell.targets_in_measurement_frame = false;
    cell.T_base_uframe = uf;
    cell.cnfg = "W";
    return Calibration::from_error_model(elm, ResidualInputs::Point, Domain::from_samples(X_mm), *robot, cell);
  }
  Compensator make(CompensatorOptions opt = {}) const { return Compensator(calibration(), opt); }
  //! The model's error [m] at a point [m] of the user frame.
  Vector3 e_hat(const Vector3& p) const {
    const MatrixX y = elm.predict((p * 1000.0).transpose());
    return y.row(0).transpose() * 1e-3;
  }
  Transform target(double x, double y, double z) const {
    return comau::pos_to_transform({x, y, z, 0, 90, 0, ""});
  }
};

}  // namespace

TEST(Compensator, FixedPointLandsOnTarget) {
  const Fixture f;
  const Compensator c = f.make();
  for (const Vector3 p : {Vector3(1000, -100, 800), Vector3(1300, 300, 500), Vector3(900, -500, 1200)}) {
    CompensatorInput in;
    in.T_frame_target = f.target(p.x(), p.y(), p.z());
    CompensatorOutput out;
    ASSERT_EQ(c.update(in, out), CompStatus::Ok);
    // The command is the model's fixed point: command + e_hat(command) = target.
    const Vector3 cmd = out.T_frame_command.translation();
    EXPECT_LT((cmd + f.e_hat(cmd) - p / 1000.0).norm(), 1e-6) << "iterations " << out.iterations;
    EXPECT_GT(out.iterations, 1);
    // Take the model as the real robot's error: the fixed point lands on the target
    // (checked above, <= 1 um), a one-shot correction target - e_hat(target) does not.
    const Vector3 one = p / 1000.0 - f.e_hat(p / 1000.0);
    EXPECT_GT((one + f.e_hat(one) - p / 1000.0).norm(), 10e-6);
    // The joints reach the command pose.
    EXPECT_LT(((f.uf.inverse() * f.robot->fk(out.q_command)).translation() - cmd).norm(), 1e-9);
    EXPECT_GT(out.calculation_duration_us, 0.0);
  }
}

TEST(Compensator, UpdateDoesNotAllocate) {
  const Fixture f;
  const Compensator c = f.make();
  CompensatorInput in;
  in.T_frame_target = f.target(1100, 0, 900);
  CompensatorOutput out;
  int ok = 0;
  const long before = elmcal_test::allocation_count();
  for (int i = 0; i < 200; ++i) {
    in.T_frame_target.translation().x() = 1.0 + 0.001 * i;
    ok += c.update(in, out) == CompStatus::Ok;
    in.q_seed = out.q_command;
  }
  EXPECT_EQ(elmcal_test::allocation_count() - before, 0);
  EXPECT_EQ(ok, 200);
}

TEST(Compensator, GuardAndBounds) {
  const Fixture f;
  CompensatorOutput out;
  CompensatorInput in;
  // Far outside the training box: Skip leaves the learned part out, so for a purely learned
  // calibration the command is the target (to the IK round trip).
  in.T_frame_target = f.target(300, 900, 1700);
  const Compensator skip = f.make();
  EXPECT_EQ(skip.update(in, out), CompStatus::OutsideDomain);
  EXPECT_FALSE(out.in_domain());
  EXPECT_EQ(outside_parts(out.domain), "residual");  // the part that fell back, named
  EXPECT_LT((out.T_frame_command.translation() - in.T_frame_target.translation()).norm(), 1e-9);
  // Clamp evaluates at the box edge; the correction stays bounded.
  CompensatorOptions o;
  o.policy = DomainPolicy::Clamp;
  o.max_correction_m = 0.001;
  const Compensator clamp = f.make(o);
  EXPECT_EQ(clamp.update(in, out), CompStatus::OutsideDomain);
  EXPECT_LE((out.T_frame_command.translation() - in.T_frame_target.translation()).norm(), 0.001 + 1e-12);
  // Inside, but the bound is below the error: Clamped.
  in.T_frame_target = f.target(1000, -100, 800);
  EXPECT_EQ(clamp.update(in, out), CompStatus::Clamped);
  EXPECT_NEAR((out.T_frame_command.translation() - in.T_frame_target.translation()).norm(), 0.001, 1e-12);
  // Non-finite input
  in.T_frame_target.translation().x() = std::nan("");
  EXPECT_EQ(skip.update(in, out), CompStatus::InvalidInput);
}

// Beyond its domain the learned part fades to nothing without a jump (Skip): whole where the domain
// contains the input, a share falling linearly to 0 over the fade band, 0 beyond; a walk out of the
// training box along x (the range test) and along a diagonal (the nearest-sample test).
TEST(Compensator, TheLearnedPartFadesBeyondItsDomainWithoutAJump) {
  const Fixture f;
  const Domain d = Domain::from_samples(f.X_mm);
  const auto cal = Calibration::robot_free_error_model(f.elm, ResidualInputs::Point, d);
  for (const Vector3 dir : {Vector3(1, 0, 0), Vector3(1, 1, 1).normalized()}) {
    const Vector3 start(1100, -100, 800);  // mm, well inside
    double prev_w = 1, prev_e = -1, largest_step = 0;
    int faded = 0;
    bool reached_zero = false;
    for (int k = 0; k <= 4000; ++k) {
      const Vector3 x = start + dir * (0.25 * k);  // 0.25 mm steps, out to 1 m
      const double w = d.weight(x.data());
      EXPECT_EQ(w == 1.0, d.contains(x.data())) << x.transpose();
      EXPECT_LE(w, prev_w + 1e-12) << "the share only falls on the way out";
      std::vector<bool> in;
      const MatrixX e = cal->predict_error(x.transpose(), &in, DomainPolicy::Skip);
      const MatrixX whole = cal->predict_error(x.transpose(), nullptr, DomainPolicy::Clamp);
      if (w > 0 && w < 1) {
        ++faded;
        EXPECT_FALSE(in[0]);
        EXPECT_NEAR(e.row(0).norm(), w * f.e_hat(x / 1000.0).norm(), 1e-12);
      }
      const double en = e.row(0).norm();
      if (prev_e >= 0) largest_step = std::max(largest_step, std::abs(en - prev_e));
      prev_e = en;
      prev_w = w;
      if (w == 0) {
        EXPECT_EQ(en, 0.0);
        reached_zero = true;
      }
    }
    EXPECT_TRUE(reached_zero);
    EXPECT_GT(faded, 10) << "a band, not a step";
    EXPECT_LT(largest_step, 0.05e-3) << "no jump: a 0.25 mm step changes the correction by little";
  }
}

TEST(Compensator, SetUpErrors) {
  const Fixture f;
  ElmOptions o;
  o.hidden = 5;
  Elm one_output(o);
  one_output.fit(f.X_mm, f.X_mm.col(0));
  Calibration::Parts parts;
  parts.nominal_urdf = f.robot->urdf();
  LearnedResidual lr;
  lr.elm = one_output;
  lr.inputs = ResidualInputs::Point;
  parts.residual = lr;
  EXPECT_THROW(Calibration::create(parts), InputError);  // a residual must predict (dx, dy, dz)
  CompensatorOptions bad;
  bad.max_iterations = 0;
  EXPECT_THROW(Compensator(f.calibration(), bad), InputError);
  // A model file of another robot is refused.
  ModelMeta meta;
  meta.inputs = {"x_mm", "y_mm", "z_mm"};
  meta.outputs = {"dx_mm", "dy_mm", "dz_mm"};
  meta.robot_name = "other";
  meta.robot_urdf_digest = "0123456789abcdef";
  const std::string path = ::testing::TempDir() + "/elmcal_comp_model.json";
  save_model(path, f.elm, meta);
  try {
    Compensator::from_model_file(path, {}, f.robot, f.uf);
    ADD_FAILURE() << "accepted a model of another robot";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("belongs to robot 'other'"), std::string::npos) << e.what();
  }
  // An error model without the robot it belongs to: named, not guessed.
  try {
    Compensator::from_model_file(path, {});
    ADD_FAILURE() << "accepted an error model without a robot";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("give the robot"), std::string::npos) << e.what();
  }
  std::remove(path.c_str());
}

TEST(Compensator, NewtonIkForOtherChains) {
  const Fixture f;
  const RobotModel ur10 = RobotModel::from_urdf_file(std::string(ELMCAL_ROBOT_DIR) + "/ur10.urdf");
  // A UR10 calibration with a joint error of 1 mrad on joint 2 (offset): the UR wrist is not spherical.
  Calibration::Parts parts;
  parts.nominal_urdf = ur10.urdf();
  std::vector<JointHarmonics> hs(6);
  hs[1].harmonics = 0;
  hs[1].offset_rad = 1e-3;
  hs[1].lower_rad = -3.2;
  hs[1].upper_rad = 3.2;
  parts.joint_errors = JointErrorModel(hs, 0.0);
  parts.cell.targets_in_measurement_frame = false;
  const Compensator c(Calibration::create(parts), {});
  EXPECT_FALSE(c.analytic_ik());
  CompensatorInput in;
  in.T_frame_target = comau::pos_to_transform({600, -300, 500, 0, 180, 0, ""});
  in.q_seed.resize(6);
  in.q_seed << 0.0, -1.2, 1.5, -1.9, -1.57, 0.0;
  CompensatorOutput out;
  ASSERT_EQ(c.update(in, out), CompStatus::Ok);
  // The command's joints reach the command pose, and their predicted real point is the target.
  EXPECT_LT((c.robot().fk(out.q_command).translation() - out.T_frame_command.translation()).norm(), 1e-9);
  const Vector3 real = c.calibration().predict_base(out.q_command.data());
  EXPECT_LT((real - in.T_frame_target.translation()).norm(), 1e-6);
  EXPECT_GT((out.T_frame_command.translation() - in.T_frame_target.translation()).norm(), 1e-4);  // ~1 mrad x ~1 m
  // Seeded by the last command, the step allocates nothing (Newton IK, fixed-size).
  in.q_seed = out.q_command;
  const long before = elmcal_test::allocation_count();
  for (int k = 0; k < 50; ++k) {
    in.T_frame_target.translation().x() += 1e-4;
    c.update(in, out);
    in.q_seed = out.q_command;
  }
  EXPECT_EQ(elmcal_test::allocation_count() - before, 0);
}

// Newton's domain at the command: taken from its last evaluation when that was at the command's
// joints (a target at its answer: one evaluation), evaluated anew otherwise; either way the status
// is the one a fresh prediction at the command's joints gives, inside and outside the coverage.
TEST(Compensator, NewtonDomainAtTheCommandIsTheFreshPredictions) {
  const RobotModel ur10 = RobotModel::preset("ur10");
  Calibration::Parts parts;
  parts.nominal_urdf = ur10.urdf();
  std::vector<JointHarmonics> hs(6);
  for (int j = 0; j < 6; ++j) {
    JointHarmonics& h = hs[static_cast<std::size_t>(j)];
    h.harmonics = 2;
    h.offset_rad = 3e-4;
    h.sin_rad = VectorX::Constant(2, 2e-4);
    h.cos_rad = VectorX::Constant(2, -1e-4);
    h.lower_rad = -0.5;
    h.upper_rad = 0.5;
    h.coverage_rad = {{-0.5, 0.5}};
    h.fade_rad = 0.2;
  }
  hs[1].coverage_rad = {{-2.0, -0.5}};  // shoulder lift: the arm above the table
  hs[1].lower_rad = -2.0;
  hs[2].coverage_rad = {{0.5, 2.0}};
  hs[2].upper_rad = 2.0;
  hs[4].coverage_rad = {{0.3, 1.3}};  // wrist 2 away from its singularity
  hs[4].upper_rad = 1.3;
  parts.joint_errors = JointErrorModel(hs, 0.0);
  parts.cell.targets_in_measurement_frame = false;
  const Compensator c(Calibration::create(parts), {});
  ASSERT_FALSE(c.analytic_ik());
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-0.4, 0.4);
  int inside = 0, outside = 0;
  for (int i = 0; i < 200; ++i) {
    JointVector q(6);
    q << u(rng), -1.2 + u(rng), 1.2 + u(rng), u(rng), 0.8 + u(rng), u(rng);
    if (i % 2) q[0] = 0.6 + std::abs(u(rng));  // joint 1 beyond its coverage (and fade, for some)
    CompensatorInput in;
    in.T_frame_target = c.robot().fk(q);
    in.T_frame_target.translation() = c.calibration().predict_base(q.data());  // at its answer: joints q
    in.q_seed = q;
    CompensatorOutput out;
    const CompStatus st = c.update(in, out);
    ASSERT_TRUE(st == CompStatus::Ok || st == CompStatus::OutsideDomain) << to_string(st);
    ASSERT_EQ(out.q_command.size(), 6);
    PredictionFlags fresh;
    c.calibration().predict_base(out.q_command.data(), DomainPolicy::Skip, &fresh);
    EXPECT_EQ(out.in_domain(), fresh.ok()) << i;
    // joint 1 beyond its coverage names joint 1's series, nothing else; inside, nothing
    EXPECT_EQ(outside_parts(out.domain), fresh.ok() ? "" : "series_j1") << i;
    EXPECT_EQ(st == CompStatus::Ok, fresh.ok()) << i;
    if (i % 2 == 0) EXPECT_EQ(out.iterations, 1) << i;  // at its answer inside the coverage: one evaluation
    (fresh.ok() ? inside : outside) += 1;
  }
  EXPECT_GT(inside, 50);
  EXPECT_GT(outside, 50);
}

// A 7-joint arm (wam7) with joint errors: Newton in joint space with minimum-norm steps lands the
// predicted real point on the target, keeps the seed's redundancy, allocates nothing per step; the
// stream seeds targets without joints from the calibration's references; hard targets are answered.
TEST(Compensator, SevenJointsRedundantArm) {
  const RobotModel nominal = RobotModel::preset("wam7");
  ASSERT_EQ(nominal.dof(), 7);
  Calibration::Parts parts;
  parts.nominal_urdf = nominal.urdf();
  parts.T_tip_tool.translation() = Vector3(0.1, 0.0, 0.08);
  std::vector<JointHarmonics> hs(7);
  for (int j = 0; j < 7; ++j) {
    hs[static_cast<std::size_t>(j)].harmonics = 1;
    hs[static_cast<std::size_t>(j)].offset_rad = 2e-4 * (j + 1);
    hs[static_cast<std::size_t>(j)].sin_rad = VectorX::Constant(1, 1e-4);
    hs[static_cast<std::size_t>(j)].cos_rad = VectorX::Constant(1, -5e-5);
    hs[static_cast<std::size_t>(j)].lower_rad = -5;
    hs[static_cast<std::size_t>(j)].upper_rad = 5;
  }
  parts.joint_errors = JointErrorModel(hs, 0.0);
  parts.cell.targets_in_measurement_frame = false;
  MatrixX refs(3, 7);
  refs << 0.1, 0.6, 0.0, 1.4, 0.0, 0.8, 0.0, -0.5, 0.4, 0.3, 1.8, -0.2, 0.6, 0.3, 0.6, 0.9, -0.2, 1.2, 0.1, 0.5, -0.4;
  parts.reference_joints = refs;
  const Compensator c(Calibration::create(parts), {});
  EXPECT_FALSE(c.analytic_ik());
  EXPECT_EQ(c.dof(), 7);
  JointVector q(7);
  q << 0.2, 0.5, 0.1, 1.5, 0.1, 0.7, -0.1;
  CompensatorInput in;
  in.T_frame_target = c.robot().fk(q);
  in.q_seed = q;
  in.q_seed[2] += 0.05;  // a seed with another elbow angle: the redundancy the step keeps
  CompensatorOutput out;
  ASSERT_EQ(c.update(in, out), CompStatus::Ok);
  ASSERT_EQ(out.q_command.size(), 7);
  const Vector3 real = c.calibration().predict_base(out.q_command.data());
  EXPECT_LT((real - in.T_frame_target.translation()).norm(), 1e-6);
  // minimum-norm steps: no farther from the seed than the configuration the target was made from
  EXPECT_LE((out.q_command - in.q_seed).norm(), (q - in.q_seed).norm());
  // Seeded by the last command, a step allocates nothing.
  in.q_seed = out.q_command;
  const long before = elmcal_test::allocation_count();
  for (int k = 0; k < 50; ++k) {
    in.T_frame_target.translation().x() += 1e-4;
    c.update(in, out);
    in.q_seed = out.q_command;
  }
  EXPECT_EQ(elmcal_test::allocation_count() - before, 0);
  // The stream: no seed -> the nearest reference; a far target -> unreachable at once, no joints.
  CompensationStream s(c);
  StreamTarget t;
  t.T_frame_target = c.robot().fk(refs.row(1).transpose());
  ASSERT_EQ(s.next(t, out), CompStatus::Ok);
  t.T_frame_target.translation() = Vector3(50, 0, 0);
  EXPECT_EQ(s.next(t, out), CompStatus::Unreachable);
  EXPECT_EQ(out.q_command.size(), 0);
  EXPECT_LT(out.calculation_duration_us, 50.0);  // the reach check, not an iteration
  EXPECT_EQ(s.counts()[static_cast<int>(CompStatus::Ok)], 1);
  EXPECT_EQ(s.counts()[static_cast<int>(CompStatus::Unreachable)], 1);
}
