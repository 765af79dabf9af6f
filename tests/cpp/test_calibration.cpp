// The calibration model: joint harmonics recovered on a twin, CV choosing K = 0 without them,
// file round trip bit-identical, the guard outside the fitted range, no allocation in the
// compensation step with the full model, closed loop on the twin, bad files named.
#include "test_support.hpp"

#include <elmcal/calibration/calibrate.hpp>
#include <elmcal/compensation/compensator.hpp>
#include <elmcal/core/error.hpp>

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <limits>
#include <random>

using namespace elmcal;

namespace {

// A UR10 twin: nominal chain plus known joint harmonics (3 per joint on joints 1-5, 10-50 urad),
// a small geometric error, a tracker frame, and tracker noise.
struct HarmonicTwin {
  RobotModel nominal = RobotModel::preset("ur10");
  RobotModel real = nominal;
  std::vector<JointHarmonics> truth = std::vector<JointHarmonics>(6);
  Transform T_meas_base = Transform::Identity();
  Vector3 p_tip{0.002, -0.001, 0.093};
  double noise_m;

  explicit HarmonicTwin(bool harmonics, double noise = 10e-6) : noise_m(noise) {
    std::mt19937_64 rng(11);
    std::uniform_real_distribution<double> amp(10e-6, 50e-6), sign(-1, 1);
    if (harmonics)
      for (int j = 0; j < 5; ++j) {
        JointHarmonics& h = truth[static_cast<std::size_t>(j)];
        h.harmonics = 3;
        h.sin_rad = VectorX(3);
        h.cos_rad = VectorX(3);
        for (int k = 0; k < 3; ++k) {
          h.sin_rad[k] = amp(rng) * (sign(rng) < 0 ? -1 : 1);
          h.cos_rad[k] = amp(rng) * (sign(rng) < 0 ? -1 : 1);
        }
        h.lower_rad = -10;
        h.upper_rad = 10;
      }
    GeometricPerturbation g;
    g.joints["elbow_joint"].origin_xyz_m = Vector3(0.0008, 0, -0.0004);
    g.joints["wrist_1_joint"].zero_offset = 0.0007;
    real = nominal.perturbed(g);
    T_meas_base.linear() = Eigen::AngleAxisd(0.7, Vector3(0.2, -0.3, 1).normalized()).toRotationMatrix();
    T_meas_base.translation() = Vector3(2.1, -1.3, 0.2);
  }
  JointErrorModel truth_model() const { return JointErrorModel(truth, 0.0); }
  // Noiseless measured point of joints q (tracker frame).
  Vector3 measure(const Vector6& q) const {
    double dq[6];
    truth_model().delta(q.data(), dq, DomainPolicy::Clamp);
    Vector6 qe = q;
    for (int j = 0; j < 6; ++j) qe[j] += dq[j];
    return T_meas_base * (real.fk_chain(qe) * p_tip);
  }
  void sample(int n, std::uint64_t seed, MatrixX& Q, MatrixX& P, bool noisy = true) const {
    std::mt19937_64 rng(seed), rng_noise(seed + 1000);  // the joints do not depend on `noisy`
    std::uniform_real_distribution<double> u(-1, 1);
    std::normal_distribution<double> g(0.0, noise_m);
    Q.resize(n, 6);
    P.resize(n, 3);
    for (int i = 0; i < n; ++i) {
      Vector6 q;
      q << 1.5 * u(rng), -1.6 + 0.9 * u(rng), 1.3 * u(rng), -1.5 + 1.2 * u(rng), 1.4 * u(rng), 2.0 * u(rng);
      Q.row(i) = q.transpose();
      P.row(i) = measure(q).transpose();
      if (noisy) P.row(i) += Vector3(g(rng_noise), g(rng_noise), g(rng_noise)).transpose();
    }
  }
};

// The twin's series have 3 harmonics: the default grid up to 16 shows the CV choosing K >= 3 (and not more
// than the data carry) at a fraction of the default grid's cost (K = 128: 1285 columns).
CalibrateOptions harmonic_options() {
  CalibrateOptions o;
  o.candidates = {"kinematic", "joint_harmonics"};
  o.tool_start_m = Vector3(0, 0, 0.1);
  o.joint_errors.harmonics_grid = {0, 4, 8, 16};
  return o;
}

double mean_error(const Calibration& c, const MatrixX& Q, const MatrixX& P) {
  return (P - c.predict(Q)).rowwise().norm().mean();
}

}  // namespace

TEST(JointErrors, RecoversKnownHarmonicsToTheNoise) {
  const HarmonicTwin twin(true);
  MatrixX Q, P, Qt, Pt, Pt_clean;
  twin.sample(2500, 1, Q, P);
  twin.sample(500, 2, Qt, Pt);
  twin.sample(500, 2, Qt, Pt_clean, false);
  const CalibrateResult r = calibrate(twin.nominal, Q, P, harmonic_options());
  ASSERT_EQ(r.report.chosen, "joint_harmonics") << r.report.reason;
  ASSERT_TRUE(r.report.joint_errors);
  EXPECT_GE(r.report.joint_errors->harmonics, 3);
  const double noise_mean = 1.596 * twin.noise_m;  // mean norm of 3-D Gaussian noise, sigma per axis
  const double kin = mean_error(*fit_candidate(twin.nominal, Q, P, "kinematic", harmonic_options()), Qt, Pt);
  const double harm = mean_error(*r.calibration, Qt, Pt);
  EXPECT_GT(kin, 2.0 * noise_mean) << "the twin's harmonics must be visible above the noise";
  EXPECT_LT(harm, 1.05 * noise_mean) << "held-out error at the noise level";
  // The candidates' CV says the same as the held-out poses.
  for (const auto& c : r.report.cv)
    if (c.kind == "joint_harmonics") EXPECT_LT(c.mean_m, 1.05 * noise_mean);
  // Against the noiseless truth, the model is within a fraction of the noise.
  EXPECT_LT(mean_error(*r.calibration, Qt, Pt_clean), 0.25 * noise_mean)
      << "K " << r.report.joint_errors->harmonics << " alpha " << r.report.joint_errors->alpha << " kin " << kin
      << " harm " << harm;
}

TEST(JointErrors, CvChoosesNoHarmonicsWithoutThem) {
  const HarmonicTwin twin(false);
  MatrixX Q, P;
  twin.sample(1500, 3, Q, P);
  CalibrateOptions o = harmonic_options();
  o.joint_errors.harmonics_grid = JointErrorOptions().harmonics_grid;  // the whole default grid: none may be chosen
  const CalibrateResult r = calibrate(twin.nominal, Q, P, o);
  ASSERT_TRUE(r.report.joint_errors);
  // Nothing to find: no series at all (K = -1) or the offsets alone (K = 0), and the candidate is
  // then no worse than the kinematic stage it builds on, on the random and the blocked folds.
  EXPECT_LE(r.report.joint_errors->harmonics, 0) << "the CV picked K = " << r.report.joint_errors->harmonics;
  const CandidateScore *kin = nullptr, *harm = nullptr;
  for (const auto& c : r.report.cv) {
    if (c.kind == "kinematic") kin = &c;
    if (c.kind == "joint_harmonics") harm = &c;
  }
  ASSERT_TRUE(kin && harm);
  EXPECT_LE(harm->mean_m, kin->mean_m * 1.0001);
  EXPECT_LE(harm->blocked_mean_m, kin->blocked_mean_m * 1.0001);
}

TEST(JointErrors, SeriesMatchesDirectSum) {
  std::vector<JointHarmonics> hs(2);
  hs[0].harmonics = 7;
  hs[0].offset_rad = 1e-4;
  hs[0].sin_rad = VectorX::LinSpaced(7, 1e-5, 7e-5);
  hs[0].cos_rad = VectorX::LinSpaced(7, -3e-5, 2e-5);
  hs[0].lower_rad = -3;
  hs[0].upper_rad = 3;
  const JointErrorModel m(hs, 0.01);
  for (double x : {-2.9, -0.3, 0.0, 1.7, 2.99}) {
    double q[2] = {x, 0.0}, dq[2];
    ASSERT_TRUE(m.delta(q, dq, DomainPolicy::Skip));
    double want = 1e-4;
    for (int k = 0; k < 7; ++k) want += hs[0].sin_rad[k] * std::sin((k + 1) * x) + hs[0].cos_rad[k] * std::cos((k + 1) * x);
    EXPECT_NEAR(dq[0], want, 1e-18);
    EXPECT_EQ(dq[1], 0.0);  // joint 2 has no series
    // the derivative (the compensator's Jacobian uses it) against central differences
    double d[2], qp[2] = {x + 1e-6, 0}, qm[2] = {x - 1e-6, 0}, a[2], b[2];
    m.derivative(q, d);
    m.delta(qp, a, DomainPolicy::Clamp);
    m.delta(qm, b, DomainPolicy::Clamp);
    EXPECT_NEAR(d[0], (a[0] - b[0]) / 2e-6, 1e-9);
  }
  // Outside the range + margin: Skip -> 0 and reported, Clamp -> the edge value.
  double q[2] = {3.5, 0}, dq[2], edge[2], qe[2] = {3.01, 0};
  EXPECT_FALSE(m.delta(q, dq, DomainPolicy::Skip));
  EXPECT_EQ(dq[0], 0.0);
  EXPECT_FALSE(m.delta(q, dq, DomainPolicy::Clamp));
  m.delta(qe, edge, DomainPolicy::Skip);
  EXPECT_EQ(dq[0], edge[0]);
}

TEST(Calibration, FileRoundTripIsBitIdenticalAndBadFilesAreNamed) {
  const HarmonicTwin twin(true);
  MatrixX Q, P;
  twin.sample(800, 4, Q, P);
  CalibrateOptions o = harmonic_options();
  o.candidates = {"joint_harmonics+learned"};
  o.hidden_grid = {20, 40};
  const CalibrateResult r = calibrate(twin.nominal, Q, P, o);
  const std::string path = ::testing::TempDir() + "/elmcal_cal_roundtrip.json";
  r.calibration->save(path);
  const auto back = Calibration::load(path);
  EXPECT_EQ(back->kind(), "joint_harmonics+learned");
  EXPECT_TRUE(back->residual().has_value());
  const MatrixX a = r.calibration->predict(Q), b = back->predict(Q);
  EXPECT_EQ((a - b).cwiseAbs().maxCoeff(), 0.0);  // bit-identical
  // Truncated, edited by hand, another robot's digest: named errors.
  std::ifstream in(path);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  auto expect_error = [](const std::string& t, const std::string& what) {
    try {
      Calibration::from_json(t, "'x.json'");
      ADD_FAILURE() << "accepted: " << what;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  expect_error(text.substr(0, text.size() / 2), "not valid JSON (truncated or corrupt)");
  std::string edited = text;
  edited.replace(edited.find("\"version\": 2"), 12, "\"version\": 7");
  expect_error(edited, "field 'version': 7 is not supported");
  edited = text;
  const auto d = edited.find("\"nominal_urdf_digest\": \"");
  edited[d + 24] = edited[d + 24] == '0' ? '1' : '0';
  expect_error(edited, "does not match the embedded URDF");
  edited = text;
  edited.replace(edited.find("\"harmonics\": "), 13, "\"harmonics\": \"x\", \"was\": ");
  expect_error(edited, "joint_errors.joints[0].harmonics': expected a number");
  std::remove(path.c_str());
}

TEST(Calibration, CompensationWithTheFullModelLandsAndDoesNotAllocate) {
  const HarmonicTwin twin(true, 5e-6);
  MatrixX Q, P;
  twin.sample(2500, 5, Q, P);
  CalibrateOptions o = harmonic_options();
  o.candidates = {"joint_harmonics+learned"};
  o.hidden_grid = {20, 40, 80};
  const auto cal = calibrate(twin.nominal, Q, P, o).calibration;
  const Compensator comp(cal, {});
  EXPECT_FALSE(comp.analytic_ik());  // UR wrist: joint-space Newton
  MatrixX Qt, Pt;
  twin.sample(200, 6, Qt, Pt, false);
  // targets: measured points of the twin, with the nominal TCP orientation there (tracker frame)
  std::vector<CompensatorInput> ins(static_cast<std::size_t>(Qt.rows()));
  for (Eigen::Index i = 0; i < Qt.rows(); ++i) {
    auto& in = ins[static_cast<std::size_t>(i)];
    in.q_seed = Qt.row(i).transpose();
    in.T_frame_target = cal->T_meas_base() * comp.robot().fk(in.q_seed);
    in.T_frame_target.translation() = Pt.row(i).transpose();
  }
  std::vector<CompensatorOutput> outs(ins.size());
  std::vector<CompStatus> st(ins.size());
  const long before = elmcal_test::allocation_count();
  for (std::size_t i = 0; i < ins.size(); ++i) st[i] = comp.update(ins[i], outs[i]);
  EXPECT_EQ(elmcal_test::allocation_count() - before, 0);
  int ok = 0;
  double worst = 0;
  for (std::size_t i = 0; i < ins.size(); ++i) {
    ok += st[i] == CompStatus::Ok;
    if (st[i] != CompStatus::Ok) continue;  // near-singular poses (elbow almost straight) may not solve
    // re-measure the commanded joints on the twin
    worst = std::max(worst, (twin.measure(outs[i].q_command) - Pt.row(static_cast<Eigen::Index>(i)).transpose()).norm());
  }
  EXPECT_GE(ok, 198);
  EXPECT_LT(worst, 2 * 3.4 * twin.noise_m) << "commands land within twice the twin's noise (its 99.9 % radius)";
}

TEST(Calibration, JointsOutsideTheFittedRangeAreReportedNotExtrapolated) {
  const HarmonicTwin twin(true);
  MatrixX Q, P;
  twin.sample(1500, 7, Q, P);
  const auto cal = calibrate(twin.nominal, Q, P, harmonic_options()).calibration;
  ASSERT_FALSE(cal->joint_errors().empty());
  Vector6 q = Q.row(0).transpose();
  PredictionFlags f;
  cal->predict_base(q.data(), DomainPolicy::Skip, &f);
  EXPECT_TRUE(f.ok());
  q[0] = 2.5;  // joint 1 was sampled within +-1.5 rad
  const Vector3 skip = cal->predict_base(q.data(), DomainPolicy::Skip, &f);
  EXPECT_FALSE(f.joints_in_range);
  const Vector3 clamp = cal->predict_base(q.data(), DomainPolicy::Clamp, &f);
  EXPECT_FALSE(f.joints_in_range);
  EXPECT_GT((skip - clamp).norm(), 0.0);
  // The compensator says so in its status.
  const Compensator comp(cal, {});
  CompensatorInput in;
  in.T_frame_target = cal->T_meas_base() * comp.robot().fk(q);
  in.q_seed = q;
  CompensatorOutput out;
  EXPECT_EQ(comp.update(in, out), CompStatus::OutsideDomain);
  EXPECT_FALSE(out.in_domain());
}

// A series that owns a change of the registration (base.*) takes it off where it does not apply:
// there the calibration predicts what the same calibration without the series, with the
// registration T_meas_base E^-1, predicts; inside its coverage the series and its correction apply.
TEST(Calibration, ASeriesOwningARegistrationChangeTakesItOffOutsideItsCoverage) {
  const RobotModel ur10 = RobotModel::preset("ur10");
  Calibration::Parts parts;
  parts.kind = "joint_harmonics";
  parts.nominal_urdf = ur10.urdf();
  parts.T_meas_base.translation() = Vector3(1.5, -0.4, 0.2);
  parts.T_meas_base.linear() = Eigen::AngleAxisd(0.3, Vector3::UnitZ()).toRotationMatrix();
  std::vector<JointHarmonics> hs(6);
  hs[0].harmonics = 1;
  hs[0].offset_rad = 2e-4;
  hs[0].sin_rad = VectorX::Constant(1, 1e-4);
  hs[0].cos_rad = VectorX::Constant(1, -5e-5);
  hs[0].lower_rad = -0.5;
  hs[0].upper_rad = 0.5;
  hs[0].coverage_rad = {{-0.5, 0.5}};
  hs[0].correction = {{"base.x", 3e-4}, {"base.rz", -2e-4}, {"base.ry", 1e-4}, {"tool.z", 1e-4}};
  parts.T_tip_tool.translation() = Vector3(0, 0, 0.1);
  parts.joint_errors = JointErrorModel(hs, 0.0);
  const auto cal = Calibration::create(parts);
  // the same calibration without the series: registration T E^-1, tool.z taken off
  Calibration::Parts bare = parts;
  std::vector<JointHarmonics> none(6);
  bare.joint_errors = JointErrorModel(none, 0.0);
  Transform E = Transform::Identity();
  const Vector3 dr(0, 1e-4, -2e-4);
  E.linear() = Eigen::AngleAxisd(dr.norm(), dr.normalized()).toRotationMatrix();
  E.translation() = Vector3(3e-4, 0, 0);
  bare.T_meas_base = parts.T_meas_base * E.inverse();
  bare.T_tip_tool.translation().z() -= 1e-4;
  const auto without = Calibration::create(bare);
  MatrixX Q(2, 6);
  Q << 1.2, -1.1, 1.3, -1.6, -1.5, 0.3,  // joint 1 outside [-0.5, 0.5]
      0.2, -1.1, 1.3, -1.6, -1.5, 0.3;   // inside
  const MatrixX a = cal->predict(Q), b = without->predict(Q);
  EXPECT_LT((a.row(0) - b.row(0)).norm(), 1e-12) << "outside: the calibration without the series";
  // inside: the full correction (a base shift of 0.3 mm is there, and the series' dq)
  EXPECT_GT((a.row(1) - b.row(1)).norm(), 1e-4);
  // a correction must name a registration axis that exists, and be finite
  Calibration::Parts bad = parts;
  std::vector<JointHarmonics> hb = hs;
  hb[0].correction = {{"base.q", 1e-4}};
  bad.joint_errors = JointErrorModel(hb, 0.0);
  try {
    Calibration::create(bad);
    ADD_FAILURE() << "accepted a correction of base.q";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("'base.q', which is no identified joint parameter, tool.x|y|z or base.x|y|z|rx|ry|rz"),
              std::string::npos) << e.what();
  }
  hb[0].correction = {{"base.x", std::numeric_limits<double>::quiet_NaN()}};
  EXPECT_THROW(JointErrorModel(hb, 0.0), InputError);
}
