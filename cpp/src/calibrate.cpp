#include "calibration_stages.hpp"

#include <elmcal/calibrate.hpp>
#include <elmcal/error.hpp>

#include <Eigen/SVD>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>
#include <random>
#include <sstream>

namespace elmcal {

const std::vector<std::string>& calibration_candidates() {
  static const std::vector<std::string> k = {"nominal",    "kinematic",       "learned",
                                             "hybrid",     "hybrid_xyz",      "joint_harmonics",
                                             "joint_harmonics+learned"};
  return k;
}

Transform kabsch(const Eigen::Ref<const MatrixX>& A, const Eigen::Ref<const MatrixX>& B) {
  if (A.cols() != 3 || B.cols() != 3 || A.rows() != B.rows() || A.rows() < 3)
    throw InputError("kabsch: need two N x 3 point sets with N >= 3");
  const Vector3 a = A.colwise().mean().transpose(), b = B.colwise().mean().transpose();
  const Matrix3 H = (A.rowwise() - a.transpose()).transpose() * (B.rowwise() - b.transpose());
  Eigen::JacobiSVD<Matrix3> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Matrix3 D = Matrix3::Identity();
  D(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1.0 : 1.0;
  Transform T = Transform::Identity();
  T.linear() = svd.matrixV() * D * svd.matrixU().transpose();
  T.translation() = b - T.linear() * a;
  return T;
}

namespace {

using namespace detail;  // calibration_stages.hpp: Stage, FirstStage, points_base, ...

struct Pipeline {
  const RobotModel& nominal;
  const CalibrateOptions& o;

  Stage registered(const MatrixX& Q, const MatrixX& P) const {
    const IdentificationResult r = register_frame(nominal, Q, P, o.tool_start_m, o.huber_m);
    return {{}, r.T_meas_base, r.p_tip, r.rms_final_m};
  }
  std::pair<Stage, IdentificationResult> identified(const MatrixX& Q, const MatrixX& P, const Stage& reg) const {
    IdentificationOptions io = o.identification;
    io.huber_m = o.huber_m;
    IdentificationResult r = identify(nominal, Q, P, reg.T_meas_base, reg.p_tip, io);
    Stage s{r.params, r.T_meas_base, r.p_tip, r.rms_final_m};
    return {s, std::move(r)};
  }
  Calibration::Parts parts(const std::string& kind, const Stage& s) const {
    Calibration::Parts p;
    p.kind = kind;
    p.nominal_urdf = nominal.urdf();
    p.base_link = nominal.base_link();
    p.tip_link = nominal.tip_link();
    p.parameters = s.params;
    p.T_meas_base = s.T_meas_base;
    p.T_tip_tool = Transform::Identity();
    p.T_tip_tool.translation() = s.p_tip;
    p.cell.targets_in_measurement_frame = true;
    p.cell.orientation_zyz_deg = Vector3(0, 0, 0);
    return p;
  }
  // One candidate fitted on `rows` of (Q, P), from its stage-1 fit (registration for nominal and
  // learned, else the kinematic one, corrected when harmonics are used) and the harmonic model.
  std::shared_ptr<const Calibration> fit(const std::string& k, const Eigen::Ref<const MatrixX>& Q,
                                         const Eigen::Ref<const MatrixX>& P, const std::vector<Eigen::Index>& rows,
                                         const Stage& stage, const JointErrorModel* harmonics) const {
    Calibration::Parts p = parts(k, stage);
    if ((k == "joint_harmonics" || k == "joint_harmonics+learned") && harmonics) p.joint_errors = *harmonics;
    auto cal = Calibration::create(p);
    if (k == "learned" || k == "hybrid" || k == "hybrid_xyz" || k == "joint_harmonics+learned") {
      p.residual = learned(*cal, Q, P, rows, k == "hybrid_xyz" ? ResidualInputs::Point : ResidualInputs::Joints);
      cal = Calibration::create(std::move(p));
    }
    return cal;
  }
  // A learned residual on the rows `idx` of the calibration `c`'s base-frame residuals.
  LearnedResidual learned(const Calibration& c, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P,
                          std::vector<Eigen::Index> idx, ResidualInputs inputs) const {
    idx = evenly(idx, o.max_residual_poses);
    const MatrixX Qs = rows_of(Q, idx), Ps = rows_of(P, idx);
    const MatrixX R = (to_base(c.T_meas_base(), Ps) - c.predict_base(Qs)) * 1000.0;  // mm
    MatrixX X;
    std::vector<int> used;
    if (inputs == ResidualInputs::Joints) {
      // joints that do not move in the data carry no information (and cannot be standardised)
      for (int j = 0; j < Qs.cols(); ++j)
        if (Qs.col(j).maxCoeff() - Qs.col(j).minCoeff() > 1e-9) used.push_back(j);
      if (used.empty()) throw InputError("calibrate: no joint moves in the data: a joint-space residual cannot be learned");
      X.resize(Qs.rows(), static_cast<Eigen::Index>(used.size()));
      for (std::size_t k = 0; k < used.size(); ++k) X.col(static_cast<Eigen::Index>(k)) = Qs.col(used[k]) * (180.0 / M_PI);
      if (static_cast<int>(used.size()) == Qs.cols()) used.clear();
    } else {
      X = c.predict_base(Qs) * 1000.0;
    }
    std::vector<int> grid;
    for (int h : o.hidden_grid)
      if (h <= std::max<Eigen::Index>(10, Qs.rows() / 2)) grid.push_back(h);
    ElmOptions eo;
    eo.init = Init::Standardized;
    eo.solver = Solver::Ridge;
    eo.seed = o.seed + 1;
    eo.hidden = grid.front();
    const Selection sel = select_by_loo(X, R, grid, o.alpha_grid, eo);
    eo.hidden = sel.hidden;
    eo.alpha = sel.alpha;
    LearnedResidual lr;
    lr.elm = Elm(eo);
    lr.elm.fit(X, R);
    lr.inputs = inputs;
    lr.input_joints = used;
    lr.domain_inputs = ResidualInputs::Joints;
    lr.domain = Domain::from_samples(Qs * (180.0 / M_PI), o.domain_margin, o.domain_distance_factor,
                                     o.joint_errors.margin_deg);  // the same least margin as the harmonics' ranges
    return lr;
  }
};

void check(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P,
           const CalibrateOptions& o) {
  if (Q.cols() != nominal.dof())
    throw InputError("calibrate: " + std::to_string(Q.cols()) + " joint columns, robot '" + nominal.name() + "' has " +
                     std::to_string(nominal.dof()) + " joints");
  if (P.cols() != 3 || P.rows() != Q.rows())
    throw InputError("calibrate: measured points must be N x 3 with N = " + std::to_string(Q.rows()));
  if (Q.rows() < 12)
    throw InputError("calibrate: " + std::to_string(Q.rows()) + " poses are too few (need at least 12)");
  if (!Q.allFinite() || !P.allFinite()) throw InputError("calibrate: non-finite joints or measured points");
  if (o.folds < 2 || o.folds > Q.rows() / 3)
    throw InputError("calibrate: folds must be in 2.." + std::to_string(Q.rows() / 3) + ", got " + std::to_string(o.folds));
  if (o.candidates.empty()) throw InputError("calibrate: no candidate");
  for (const auto& k : o.candidates)
    if (std::find(calibration_candidates().begin(), calibration_candidates().end(), k) == calibration_candidates().end()) {
      std::string known;
      for (const auto& c : calibration_candidates()) known += (known.empty() ? "" : ", ") + c;
      throw InputError("calibrate: unknown candidate '" + k + "' (known: " + known + ")");
    }
  if (o.max_identification_poses < 12 || o.max_residual_poses < 12)
    throw InputError("calibrate: max_identification_poses and max_residual_poses must be at least 12");
  if (o.hidden_grid.empty() || o.alpha_grid.empty()) throw InputError("calibrate: empty hidden or alpha grid");
}

CandidateScore score(const std::string& kind, const Eigen::Ref<const MatrixX>& E) {
  std::vector<double> d(static_cast<std::size_t>(E.rows()));
  for (Eigen::Index i = 0; i < E.rows(); ++i) d[static_cast<std::size_t>(i)] = E.row(i).norm();
  CandidateScore s;
  s.kind = kind;
  const double n = static_cast<double>(d.size());
  s.mean_m = std::accumulate(d.begin(), d.end(), 0.0) / n;
  s.rms_m = std::sqrt(std::inner_product(d.begin(), d.end(), d.begin(), 0.0) / n);
  s.max_m = *std::max_element(d.begin(), d.end());
  std::vector<double> v = d;
  const auto k = static_cast<std::size_t>(0.95 * (n - 1));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  s.p95_m = v[k];
  return s;
}

bool uses(const std::vector<std::string>& ks, const std::string& k) { return std::find(ks.begin(), ks.end(), k) != ks.end(); }
bool on_nominal(const std::string& k) { return k == "nominal" || k == "learned"; }
bool with_harmonics(const std::string& k) { return k == "joint_harmonics" || k == "joint_harmonics+learned"; }

std::vector<Eigen::Index> all_rows(Eigen::Index N) {
  std::vector<Eigen::Index> r(static_cast<std::size_t>(N));
  std::iota(r.begin(), r.end(), 0);
  return r;
}

// Folds: a seeded permutation split in k nearly equal parts; fold[i] of row i.
std::vector<int> make_folds(Eigen::Index N, int k, std::uint64_t seed) {
  std::vector<Eigen::Index> perm = all_rows(N);
  std::mt19937_64 rng(seed);
  std::shuffle(perm.begin(), perm.end(), rng);
  std::vector<int> fold(static_cast<std::size_t>(N));
  for (Eigen::Index r = 0; r < N; ++r) fold[static_cast<std::size_t>(perm[static_cast<std::size_t>(r)])] = static_cast<int>(r * k / N);
  return fold;
}

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

// The stage-1 fits on all the data and per fold, the stage-2 corrections, and the folds' rows.
struct Stages {
  Stage reg_all, kin_all, harm_all;
  std::vector<Stage> reg_f, kin_f, harm_f;
  std::vector<std::vector<Eigen::Index>> train, test;
  const Stage& of(const std::string& k, int f) const {  // f < 0: all the data
    if (f < 0) return on_nominal(k) ? reg_all : with_harmonics(k) ? harm_all : kin_all;
    const auto fs = static_cast<std::size_t>(f);
    return on_nominal(k) ? reg_f[fs] : with_harmonics(k) ? harm_f[fs] : kin_f[fs];
  }
};

std::string reason_of(const CalibrateReport& rep, std::size_t best, int folds) {
  std::ostringstream os;
  os.precision(4);
  os << "smallest mean out-of-fold error (" << rep.cv[best].mean_m * 1000 << " mm over " << folds << " folds)";
  for (const auto& s : rep.cv)
    if (s.kind != rep.chosen && s.mean_m < rep.cv[best].mean_m * 1.02)
      os << "; '" << s.kind << "' is within 2 % (" << s.mean_m * 1000 << " mm)";
  if (rep.joint_errors && with_harmonics(rep.chosen))
    os << "; joint harmonics K = " << rep.joint_errors->harmonics << ", alpha = " << rep.joint_errors->alpha;
  return os.str();
}

}  // namespace

IdentificationResult register_frame(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                                    const Eigen::Ref<const MatrixX>& P, const Vector3& tool_start_m, double huber_m) {
  if (Q.rows() < 12) throw InputError("registration: " + std::to_string(Q.rows()) + " poses are too few (need at least 12)");
  const Transform T0 = kabsch(points_base(nominal, Q, tool_start_m), P);
  IdentificationOptions io;
  io.joint_origins = io.zero_offsets = false;
  io.base = io.tool_point = true;
  io.huber_m = huber_m;
  return identify(nominal, Q, P, T0, tool_start_m, io);
}

namespace {

// Stage 1 (registration, identification) on all the data and on each fold's training rows.
Stages stage1(const Pipeline& pl, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P,
              const std::vector<int>& fold, bool need_kin, CalibrateReport& rep,
              const std::function<void(const std::string&, double)>& progress, std::vector<double>& t_reg,
              std::vector<double>& t_kin) {
  const CalibrateOptions& o = pl.o;
  Stages st;
  progress("registration", 0.0);
  const MatrixX Qm = Q, Pm = P;
  st.reg_all = pl.registered(Qm, Pm);
  rep.registration_rms_m = st.reg_all.rms_m;
  st.kin_all = st.reg_all;
  if (need_kin) {
    progress("identification", 0.0);
    auto r = pl.identified(Qm, Pm, st.reg_all);
    st.kin_all = r.first;
    rep.identification = std::move(r.second);
  }
  const auto nf = static_cast<std::size_t>(o.folds);
  st.reg_f.resize(nf);
  st.kin_f.resize(nf);
  st.train.resize(nf);
  st.test.resize(nf);
  for (int f = 0; f < o.folds; ++f) {
    const auto fs = static_cast<std::size_t>(f);
    for (Eigen::Index i = 0; i < Q.rows(); ++i) (fold[static_cast<std::size_t>(i)] == f ? st.test : st.train)[fs].push_back(i);
    progress("fold " + std::to_string(f + 1) + "/" + std::to_string(o.folds) + ": identification",
             static_cast<double>(f) / o.folds);
    const auto sub = evenly(st.train[fs], o.max_identification_poses);
    const MatrixX Qs = rows_of(Q, sub), Ps = rows_of(P, sub);
    auto t = std::chrono::steady_clock::now();
    st.reg_f[fs] = pl.registered(Qs, Ps);
    t_reg.push_back(seconds_since(t));
    t = std::chrono::steady_clock::now();
    st.kin_f[fs] = need_kin ? pl.identified(Qs, Ps, st.reg_f[fs]).first : st.reg_f[fs];
    t_kin.push_back(seconds_since(t));
  }
  st.harm_all = st.kin_all;
  st.harm_f = st.kin_f;
  return st;
}

// Stage 2: joint harmonics, K and alpha by CV on the same folds, fitted together with a
// correction of stage 1 (which absorbed part of the joint errors).
void stage2_harmonics(const Pipeline& pl, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P,
                      const std::vector<int>& fold, Stages& st, CalibrateReport& rep) {
  const RobotModel& nominal = pl.nominal;
  const MatrixX Qm = Q, Pm = P;
  auto residuals = [&](const Stage& s) {
    return MatrixX(to_base(s.T_meas_base, Pm) - points_base(calibrated_chain(nominal, s.params), Qm, s.p_tip));
  };
  Transform tool = Transform::Identity();
  tool.translation() = st.kin_all.p_tip;
  const RobotModel chain = calibrated_chain(nominal, st.kin_all.params).with_tool(tool);
  std::vector<MatrixX> R_fold;
  for (const Stage& s : st.kin_f) R_fold.push_back(residuals(s));
  const FirstStage fs = first_stage_columns(nominal, Qm, to_base(st.kin_all.T_meas_base, Pm), st.kin_all);
  rep.joint_errors = fit_joint_errors(chain, Qm, residuals(st.kin_all), fold, pl.o.joint_errors, &R_fold, &fs.X);
  st.harm_all = corrected(st.kin_all, fs, rep.joint_errors->first_stage_correction);
  for (std::size_t f = 0; f < st.kin_f.size(); ++f)
    st.harm_f[f] = corrected(st.kin_f[f], fs, rep.joint_errors->fold_first_stage_corrections[f]);
}

}  // namespace

CalibrateResult calibrate(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                          const Eigen::Ref<const MatrixX>& P, const CalibrateOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  check(nominal, Q, P, o);
  const std::function<void(const std::string&, double)> progress = [&](const std::string& stage, double f) {
    if (o.progress) o.progress(stage, f);
  };
  const auto& ks = o.candidates;
  const bool need_harm = uses(ks, "joint_harmonics") || uses(ks, "joint_harmonics+learned");
  const bool need_kin = need_harm || uses(ks, "kinematic") || uses(ks, "hybrid") || uses(ks, "hybrid_xyz");
  const Eigen::Index N = Q.rows();
  const Pipeline pl{nominal, o};
  const std::vector<int> fold = make_folds(N, o.folds, o.seed);
  CalibrateResult out;
  CalibrateReport& rep = out.report;
  rep.n = static_cast<int>(N);
  rep.folds = o.folds;
  std::vector<double> t_reg, t_kin, time_of(ks.size(), 0.0);
  Stages st = stage1(pl, Q, P, fold, need_kin, rep, progress, t_reg, t_kin);
  auto charge = [&](const std::string& k, double t) {  // fit time of a candidate
    const auto it = std::find(ks.begin(), ks.end(), k);
    if (it != ks.end()) time_of[static_cast<std::size_t>(it - ks.begin())] += t;
  };
  charge("nominal", std::accumulate(t_reg.begin(), t_reg.end(), 0.0));
  charge("kinematic", std::accumulate(t_kin.begin(), t_kin.end(), 0.0));
  if (need_harm) {
    progress("joint harmonics", 0.0);
    const auto t = std::chrono::steady_clock::now();
    stage2_harmonics(pl, Q, P, fold, st, rep);
    charge("joint_harmonics", seconds_since(t));
  }
  // Every candidate, fold by fold: fit on the other folds, score on this one.
  std::vector<MatrixX> E(ks.size(), MatrixX(N, 3));
  for (int f = 0; f < o.folds; ++f) {
    const auto fs = static_cast<std::size_t>(f);
    progress("fold " + std::to_string(f + 1) + "/" + std::to_string(o.folds) + ": candidates",
             static_cast<double>(f) / o.folds);
    const MatrixX Qt = rows_of(Q, st.test[fs]), Pt = rows_of(P, st.test[fs]);
    for (std::size_t c = 0; c < ks.size(); ++c) {
      const auto t = std::chrono::steady_clock::now();
      const auto cal = pl.fit(ks[c], Q, P, st.train[fs], st.of(ks[c], f),
                              rep.joint_errors ? &rep.joint_errors->fold_models[fs] : nullptr);
      const MatrixX pred = cal->predict(Qt);
      for (std::size_t r = 0; r < st.test[fs].size(); ++r)
        E[c].row(st.test[fs][r]) = Pt.row(static_cast<Eigen::Index>(r)) - pred.row(static_cast<Eigen::Index>(r));
      time_of[c] += seconds_since(t);
    }
  }
  std::size_t best = 0;
  for (std::size_t c = 0; c < ks.size(); ++c) {
    rep.cv.push_back(score(ks[c], E[c]));
    rep.cv.back().time_s = time_of[c];
    if (rep.cv[c].mean_m < rep.cv[best].mean_m) best = c;
  }
  rep.chosen = ks[best];
  rep.reason = reason_of(rep, best, o.folds);
  progress("final fit: " + rep.chosen, 0.0);  // the chosen candidate on all the data
  out.calibration = pl.fit(rep.chosen, Q, P, all_rows(N), st.of(rep.chosen, -1),
                           rep.joint_errors ? &rep.joint_errors->model : nullptr);
  rep.time_s = seconds_since(t0);
  progress("done", 1.0);
  return out;
}

}  // namespace elmcal

namespace elmcal {

std::shared_ptr<const Calibration> fit_candidate(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                                                 const Eigen::Ref<const MatrixX>& P, const std::string& kind,
                                                 const CalibrateOptions& o) {
  CalibrateOptions one = o;
  one.candidates = {kind};
  check(nominal, Q, P, one);
  const Pipeline pl{nominal, o};
  const MatrixX Qm = Q, Pm = P;
  const Stage reg = pl.registered(Qm, Pm);
  Stage kin = reg;
  if (kind != "nominal" && kind != "learned") kin = pl.identified(Qm, Pm, reg).first;
  std::optional<JointErrorFit> h;
  if (kind == "joint_harmonics" || kind == "joint_harmonics+learned") {
    const std::vector<int> fold = make_folds(Q.rows(), o.folds, o.seed);
    Transform tool = Transform::Identity();
    tool.translation() = kin.p_tip;
    const RobotModel chain = calibrated_chain(nominal, kin.params);
    const MatrixX R = to_base(kin.T_meas_base, Pm) - points_base(chain, Qm, kin.p_tip);
    const FirstStage fs = first_stage_columns(nominal, Qm, to_base(kin.T_meas_base, Pm), kin);
    h = fit_joint_errors(chain.with_tool(tool), Qm, R, fold, o.joint_errors, nullptr, &fs.X);
    kin = corrected(kin, fs, h->first_stage_correction);
  }
  return pl.fit(kind, Q, P, all_rows(Q.rows()), on_nominal(kind) ? reg : kin, h ? &h->model : nullptr);
}

}  // namespace elmcal
