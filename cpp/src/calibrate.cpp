// calibrate(): one concept, the pipeline that makes a calibration from measurements -- the
// candidates and what each is made of, stage 1 (registration or identification) and stage 2 (the
// joint-error fit) on all the data and per fold, every candidate scored fold by fold, eligibility
// and the choice, the final fit. Its rooms: registration.cpp (the frame and the measured point),
// identification.cpp, joint_errors.cpp (and its rooms), folds.cpp, calibration_stages.cpp.
#include "calibration_stages.hpp"
#include "joint_error_design.hpp"
#include "parallel.hpp"

#include <elmcal/calibration/calibrate.hpp>
#include <elmcal/kinematics/comau.hpp>
#include <elmcal/core/error.hpp>

#include <Eigen/SVD>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <limits>
#include <cmath>
#include <map>
#include <mutex>
#include <numeric>
#include <random>
#include <optional>
#include <sstream>

namespace elmcal {

const std::vector<std::string>& calibration_candidates() {
  static const std::vector<std::string> k = {"nominal",         "kinematic",  "compliance", "joint_harmonics",
                                             "joint_harmonics+compliance", "learned", "hybrid", "hybrid_xyz",
                                             "joint_harmonics+learned"};
  return k;
}

namespace {

using namespace detail;  // calibration_stages.hpp: Stage, FirstStage, points_base, ...; parallel_for

// What each candidate is made of.
struct Recipe {
  bool kinematic = false;                         // stage 1: identification (else registration only)
  JointErrorParts joint_errors = JointErrorParts::None;
  bool learned = false;
  ResidualInputs inputs = ResidualInputs::Joints;
  std::string base;                               // the stage it builds on
};

Recipe recipe(const std::string& k) {
  if (k == "nominal") return {false, JointErrorParts::None, false, ResidualInputs::Joints, ""};
  if (k == "kinematic") return {true, JointErrorParts::None, false, ResidualInputs::Joints, "nominal"};
  if (k == "compliance") return {true, JointErrorParts::Compliance, false, ResidualInputs::Joints, "kinematic"};
  if (k == "joint_harmonics") return {true, JointErrorParts::Harmonics, false, ResidualInputs::Joints, "kinematic"};
  if (k == "joint_harmonics+compliance") return {true, JointErrorParts::Both, false, ResidualInputs::Joints, "joint_harmonics"};
  if (k == "learned") return {false, JointErrorParts::None, true, ResidualInputs::Joints, "nominal"};
  if (k == "hybrid") return {true, JointErrorParts::None, true, ResidualInputs::Joints, "kinematic"};
  if (k == "hybrid_xyz") return {true, JointErrorParts::None, true, ResidualInputs::Point, "kinematic"};
  return {true, JointErrorParts::Harmonics, true, ResidualInputs::Joints, "joint_harmonics"};  // joint_harmonics+learned
}

struct Pipeline {
  Pipeline(const RobotModel& nominal, const CalibrateOptions& o) : nominal(nominal), o(o) {}
  const RobotModel& nominal;
  const CalibrateOptions& o;
  Stage start;  // the registration on all the data: its measured points start each fold's

  // The stated standard deviations of the poses `idx` (empty when none were stated).
  VectorX std_of(const std::vector<Eigen::Index>& idx) const { return stated_rows(o.pose_std_m, idx); }
  // Registration (Q, P: all the measured points of the poses, S their standard deviations) from the
  // points the registration on all the data found.
  Stage registered(const MatrixX& Q, const MatrixX& P, const VectorX& S) const {
    return stage_of(register_from(nominal, Q, P, start.tips(), S, o.huber_m), true);
  }
  std::pair<Stage, IdentificationResult> identified(const MatrixX& Q, const MatrixX& P, const VectorX& S, const Stage& reg) const {
    IdentificationOptions io = o.identification;
    io.huber_m = o.huber_m;
    IdentificationResult r = identify(nominal, Q, P, reg.T_meas_base, reg.tips(), S, io);
    return {stage_of(r), std::move(r)};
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
    p.other_points = s.other_points;
    p.cell.targets_in_measurement_frame = true;
    p.cell.orientation_zyz_deg = Vector3(0, 0, 0);
    return p;
  }
  // A learned residual's size [m]: its largest correction within its domain and its fade, and the largest
  // residual it was fitted on.
  struct ResidualSize {
    double peak = 0, fitted = 0;
  };
  // One candidate fitted on `rows` of (Q, P), from its stage-1 fit (corrected when joint errors
  // are used) and its joint-error model; with `size`, a learned residual's size.
  std::shared_ptr<const Calibration> fit(const std::string& k, const Eigen::Ref<const MatrixX>& Q,
                                         const Eigen::Ref<const MatrixX>& P, const std::vector<Eigen::Index>& rows,
                                         const Stage& stage, const JointErrorModel* joint_errors,
                                         ResidualSize* size = nullptr) const {
    const Recipe r = recipe(k);
    Calibration::Parts p = parts(k, stage);
    if (r.joint_errors != JointErrorParts::None && joint_errors) p.joint_errors = *joint_errors;
    auto cal = Calibration::create(p);
    if (r.learned) {
      p.residual = learned(*cal, Q, P, rows, r.inputs);
      auto with = Calibration::create(std::move(p));
      if (size) *size = residual_size(*cal, *with, Q, P, rows);
      cal = std::move(with);
    }
    return cal;
  }
  // The residual's peak over its training inputs and 4 points scattered around each (a random
  // direction, out to where the domain's fade ends, Domain::kFadeBeyond beyond its nearest-sample
  // distance; the prediction scales what it applies there by Domain::weight):
  // the correction `with` adds to `parent` there. Deterministic (the options' seed).
  ResidualSize residual_size(const Calibration& parent, const Calibration& with, const Eigen::Ref<const MatrixX>& Q,
                             const Eigen::Ref<const MatrixX>& P, const std::vector<Eigen::Index>& rows) const {
    const std::vector<Eigen::Index> idx = evenly(rows, 500);
    const MatrixX Qs = rows_of(Q, idx);
    ResidualSize out;
    const MatrixX R = P(idx, Eigen::all) - parent.predict(Qs);
    out.fitted = R.rowwise().norm().maxCoeff();
    const double reach = (1.0 + Domain::kFadeBeyond) * with.residual()->domain.max_distance * M_PI / 180.0;  // over joints [deg]
    std::mt19937_64 rng(o.seed + 7);
    std::normal_distribution<double> g;
    std::uniform_real_distribution<double> u(0.0, 1.0);
    const int k = 5;
    MatrixX S(Qs.rows() * k, Qs.cols());
    for (Eigen::Index i = 0; i < Qs.rows(); ++i)
      for (int c = 0; c < k; ++c) {
        VectorX d = VectorX::NullaryExpr(Qs.cols(), [&]() { return g(rng); });
        const double r = c == 0 || reach <= 0 ? 0.0 : reach * u(rng);
        S.row(i * k + c) = Qs.row(i) + (r * d.normalized()).transpose();
      }
    out.peak = (with.predict_base(S) - parent.predict_base(S)).rowwise().norm().maxCoeff();  // Skip: 0 outside
    return out;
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

void check_pose_std(const VectorX& s, Eigen::Index n) {
  if (s.size() != 0 && s.size() != n)
    throw InputError("calibrate: " + std::to_string(s.size()) + " standard deviations for " + std::to_string(n) + " poses");
  if (s.size() && (!s.allFinite() || (s.array() <= 0).any()))
    throw InputError("calibrate: a pose's standard deviation must be finite and > 0");
}

void check(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P,
           const CalibrateOptions& o) {
  if (Q.cols() != nominal.dof())
    throw InputError("calibrate: " + std::to_string(Q.cols()) + " joint columns, robot '" + nominal.name() + "' has " +
                     std::to_string(nominal.dof()) + " joints");
  if (P.cols() < 3 || P.cols() % 3 != 0 || P.rows() != Q.rows())
    throw InputError("calibrate: measured points must be N x 3 (or N x 3K: K points per pose) with N = " +
                     std::to_string(Q.rows()) + ", got " + std::to_string(P.rows()) + " x " + std::to_string(P.cols()));
  check_pose_std(o.pose_std_m, Q.rows());
  if (Q.rows() < 12)
    throw InputError("calibrate: " + std::to_string(Q.rows()) + " poses are too few (need at least 12)");
  if (!Q.allFinite() || !P.allFinite()) throw InputError("calibrate: non-finite joints or measured points");
  if (!o.tool_start_m.allFinite() || o.tool_start_m.norm() > 10.0)
    throw InputError("calibrate: the measured point's start must be finite and within 10 m of the flange");
  if (o.folds < 2 || o.folds > Q.rows() / 3)
    throw InputError("calibrate: folds must be in 2.." + std::to_string(Q.rows() / 3) + ", got " + std::to_string(o.folds));
  if (o.candidates.empty()) throw InputError("calibrate: no candidate");
  for (const auto& k : o.candidates)
    if (std::find(calibration_candidates().begin(), calibration_candidates().end(), k) == calibration_candidates().end()) {
      std::string known;
      for (const auto& c : calibration_candidates()) known += (known.empty() ? "" : ", ") + c;
      throw InputError("calibrate: unknown candidate '" + k + "' (known: " + known + ")");
    }
  if (o.max_identification_poses < 12 || o.max_residual_poses < 12 || o.max_blocked_identification_poses < 12)
    throw InputError("calibrate: max_identification_poses, max_blocked_identification_poses and max_residual_poses "
                     "must be at least 12");
  if (o.hidden_grid.empty() || o.alpha_grid.empty()) throw InputError("calibrate: empty hidden or alpha grid");
  if (!(o.residual_max_extrapolation > 0) || !std::isfinite(o.residual_max_extrapolation))
    throw InputError("calibrate: residual_max_extrapolation must be finite and > 0");
}

struct Errors {
  double mean = 0, rms = 0, p95 = 0, max = 0;
};

Errors stats(const std::vector<double>& d) {
  Errors s;
  if (d.empty()) return s;
  const double n = static_cast<double>(d.size());
  s.mean = std::accumulate(d.begin(), d.end(), 0.0) / n;
  s.rms = std::sqrt(std::inner_product(d.begin(), d.end(), d.begin(), 0.0) / n);
  s.max = *std::max_element(d.begin(), d.end());
  std::vector<double> v = d;
  const auto k = static_cast<std::size_t>(0.95 * (n - 1));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  s.p95 = v[k];
  return s;
}

bool uses(const std::vector<std::string>& ks, const std::string& k) { return std::find(ks.begin(), ks.end(), k) != ks.end(); }

std::vector<Eigen::Index> all_rows(Eigen::Index N) {
  std::vector<Eigen::Index> r(static_cast<std::size_t>(N));
  std::iota(r.begin(), r.end(), 0);
  return r;
}

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

// The candidates a list needs (each one's base, recursively), in calibration_candidates() order.
std::vector<std::string> with_bases(const std::vector<std::string>& ks) {
  std::vector<std::string> need = ks;
  for (std::size_t i = 0; i < need.size(); ++i) {
    const std::string b = recipe(need[i]).base;
    if (!b.empty() && !uses(need, b)) need.push_back(b);
  }
  std::vector<std::string> out;
  for (const auto& k : calibration_candidates())
    if (uses(need, k)) out.push_back(k);
  return out;
}

// The stage-1 fits on all the data and per fold, and the joint-error fits per variant.
struct Stages {
  Stage reg_all, kin_all;
  std::vector<Stage> reg_f, kin_f;
  std::map<JointErrorParts, JointErrorFit> je;               // per variant, on all the data
  std::map<JointErrorParts, Stage> je_all;                   // corrected stage 1, all the data
  std::map<JointErrorParts, std::vector<Stage>> je_f;        // ... per fold
  const Stage& of(const std::string& k, int f) const {  // f < 0: all the data
    const Recipe r = recipe(k);
    if (r.joint_errors != JointErrorParts::None) {
      return f < 0 ? je_all.at(r.joint_errors) : je_f.at(r.joint_errors)[static_cast<std::size_t>(f)];
    }
    if (f < 0) return r.kinematic ? kin_all : reg_all;
    return r.kinematic ? kin_f[static_cast<std::size_t>(f)] : reg_f[static_cast<std::size_t>(f)];
  }
  const JointErrorModel* model_of(const std::string& k, int f) const {
    const Recipe r = recipe(k);
    if (r.joint_errors == JointErrorParts::None) return nullptr;
    const JointErrorFit& fit = je.at(r.joint_errors);
    return f < 0 ? &fit.model : &fit.fold_models[static_cast<std::size_t>(f)];
  }
};

// Stage 1 (registration, identification) on all the data and on each fold's training rows.
Stages stage1(Pipeline& pl, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P,
              const std::vector<CvFold>& folds, bool need_kin, CalibrateReport& rep,
              const std::function<void(const std::string&, double)>& progress, double& t_reg, double& t_kin) {
  const CalibrateOptions& o = pl.o;
  Stages st;
  progress("registration", 0.0);
  const MatrixX Qm = Q, Pm = P;
  const IdentificationResult reg = register_frame(pl.nominal, Qm, Pm, o.tool_start_m, o.huber_m, o.pose_std_m);
  st.reg_all = pl.start = stage_of(reg, true);
  rep.registration_rms_m = st.reg_all.rms_m;
  rep.tool_point_m = reg.p_tip;
  for (const ParamEstimate& pe : reg.params)
    if (pe.name.rfind("tool.", 0) == 0) rep.tool_point_std_m[pe.name.back() - 'x'] = pe.std;
  st.kin_all = st.reg_all;
  if (need_kin) {
    progress("identification", 0.0);
    auto r = pl.identified(Qm, Pm, o.pose_std_m, st.reg_all);
    st.kin_all = r.first;
    rep.identification = std::move(r.second);
  }
  st.reg_f.resize(folds.size());
  st.kin_f.resize(folds.size());
  std::vector<double> tr(folds.size()), tk(folds.size());
  std::atomic<std::size_t> done{0};
  parallel_for(folds.size(), o.joint_errors.threads, [&](std::size_t f) {
    progress("fold " + std::to_string(f + 1) + "/" + std::to_string(folds.size()) + " (" + folds[f].name +
                 "): identification", static_cast<double>(done++) / static_cast<double>(folds.size()));
    const auto sub = evenly(folds[f].train, folds[f].blocked ? o.max_blocked_identification_poses : o.max_identification_poses);
    const MatrixX Qs = rows_of(Q, sub), Ps = rows_of(P, sub);
    const VectorX Ss = pl.std_of(sub);
    auto t = std::chrono::steady_clock::now();
    st.reg_f[f] = pl.registered(Qs, Ps, Ss);
    tr[f] = seconds_since(t);
    t = std::chrono::steady_clock::now();
    st.kin_f[f] = need_kin ? pl.identified(Qs, Ps, Ss, st.reg_f[f]).first : st.reg_f[f];
    tk[f] = seconds_since(t);
  });
  for (std::size_t f = 0; f < folds.size(); ++f) t_reg += tr[f], t_kin += tk[f];
  return st;
}

// Stage 2: joint errors (every variant the candidates use), K and alphas by CV on the same folds,
// fitted together with a correction of stage 1 (which absorbed part of the joint errors).
void stage2(const Pipeline& pl, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P,
            const std::vector<CvFold>& folds, const std::vector<JointErrorParts>& variants, Stages& st) {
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
  std::vector<std::string> names;
  for (std::size_t k : fs.params) names.push_back(st.kin_all.params[k].name);
  auto fits = fit_joint_errors_variants(chain, Qm, residuals(st.kin_all), folds, variants, pl.o.joint_errors, &R_fold,
                                        &fs.X, &names, &nominal);
  for (std::size_t v = 0; v < variants.size(); ++v) {
    JointErrorFit& fit = fits[v];
    st.je_all[variants[v]] = corrected(st.kin_all, fs, fit.first_stage_correction);
    auto& per = st.je_f[variants[v]];
    for (std::size_t f = 0; f < st.kin_f.size(); ++f) per.push_back(corrected(st.kin_f[f], fs, fit.fold_first_stage_corrections[f]));
    st.je[variants[v]] = std::move(fit);
  }
}

// Eligibility (no worse than the base on random and blocked folds and on each blocked fold within its
// noise, base eligible) and the choice:
// the smallest geometric mean of the random- and blocked-fold means (a 10 % gain in interpolation
// counts as much as one in extrapolation, whatever their sizes: blocked errors are several times the
// random ones and would otherwise decide alone); near-ties (0.5 %) to the simpler.
// Per candidate, per fold, the error of each test pose [m].
using PoseErrors = std::vector<std::vector<std::vector<double>>>;

// The blocked fold on which candidate c is worst against its base b: the excess of its mean error (paired
// per pose) in standard errors of the difference, the excess [m] and the fold; fold = -1 when none is worse.
// Only excesses beyond the fold's noise count (JointErrorOptions::fold_noise_sigmas, fold_noise_share).
int worst_blocked_fold(const PoseErrors& e, std::size_t c, std::size_t b, const std::vector<CvFold>& folds,
                       const JointErrorOptions& o, double& z, double& excess) {
  int at = -1;
  z = -std::numeric_limits<double>::infinity();
  for (std::size_t f = 0; f < folds.size(); ++f) {
    if (!folds[f].blocked || e[c][f].empty()) continue;
    const double n = static_cast<double>(e[c][f].size());
    double s = 0, s2 = 0, base = 0;
    for (std::size_t i = 0; i < e[c][f].size(); ++i) {
      const double d = e[c][f][i] - e[b][f][i];
      s += d;
      s2 += d * d;
      base += e[b][f][i];
    }
    const double mean = s / n, var = n > 1 ? std::max(0.0, (s2 - s * s / n) / (n - 1)) : 0.0;
    const double zf = mean / std::max(std::sqrt(var / n), 1e-15);
    if (zf > o.fold_noise_sigmas && mean > o.fold_noise_share * base / n && zf > z) z = zf, excess = mean, at = static_cast<int>(f);
  }
  return at;
}

std::size_t choose(CalibrateReport& rep, const std::vector<std::string>& ks, const std::vector<std::string>& asked,
                   bool blocked, const PoseErrors& errors, const std::vector<CvFold>& folds, const JointErrorOptions& jo,
                   double ro) {
  std::map<std::string, std::size_t> at;
  for (std::size_t c = 0; c < ks.size(); ++c) at[ks[c]] = c;
  for (std::size_t c = 0; c < ks.size(); ++c) {  // in order: a base comes before what builds on it
    CandidateScore& s = rep.cv[c];
    s.base = recipe(ks[c]).base;
    if (s.base.empty()) continue;
    const CandidateScore& b = rep.cv[at.at(s.base)];
    std::ostringstream why;
    why.precision(4);
    if (s.residual_peak_m > ro * s.residual_fitted_m && s.residual_fitted_m > 0)
      why << "not physics: its learned residual corrects by up to " << s.residual_peak_m * 1e3
          << " mm within its domain and the fade beyond it, " << s.residual_peak_m / s.residual_fitted_m << " times the largest residual ("
          << s.residual_fitted_m * 1e3 << " mm) it was fitted on (at most " << ro << " times)";
    else if (!b.eligible) why << "builds on '" << s.base << "', which is not eligible";
    else if (s.mean_m > b.mean_m) why << "worse than '" << s.base << "' on the random folds (" << s.mean_m * 1e3 << " > " << b.mean_m * 1e3 << " mm)";
    else if (blocked && s.blocked_mean_m > b.blocked_mean_m)
      why << "worse than '" << s.base << "' on the blocked folds (" << s.blocked_mean_m * 1e3 << " > " << b.blocked_mean_m * 1e3 << " mm)";
    else if (blocked && ks[c] != "kinematic") {  // the kinematic stage is the reference the others must not fall below
      double z = 0, excess = 0;
      const int f = worst_blocked_fold(errors, c, at.at(s.base), folds, jo, z, excess);
      if (f >= 0)
        why << "worse than '" << s.base << "' on '" << folds[static_cast<std::size_t>(f)].name << "' by " << excess * 1e3
            << " mm (" << z << " standard errors)";
    }
    s.note = why.str();
    s.eligible = s.note.empty();
  }
  auto score = [&](const CandidateScore& s) { return blocked ? std::sqrt(s.mean_m * s.blocked_mean_m) : s.mean_m; };
  std::size_t best = at.at("nominal");
  for (std::size_t c = 0; c < ks.size(); ++c)
    if (rep.cv[c].eligible && uses(asked, ks[c]) && (!uses(asked, ks[best]) || score(rep.cv[c]) < score(rep.cv[best]) * 0.995))
      best = c;
  if (!uses(asked, ks[best]))  // nominal was not asked for and nothing asked is eligible: the simplest asked
    for (std::size_t c = 0; c < ks.size(); ++c)
      if (uses(asked, ks[c])) {
        best = c;
        break;
      }
  return best;
}

std::string reason_of(const CalibrateReport& rep, std::size_t best, bool blocked) {
  std::ostringstream os;
  os.precision(4);
  const CandidateScore& b = rep.cv[best];
  if (blocked)
    os << "smallest geometric mean of the random-fold (" << b.mean_m * 1e3 << " mm) and blocked-fold (" << b.blocked_mean_m * 1e3
       << " mm) mean errors among the candidates no worse than the stage they build on";
  else
    os << "smallest mean out-of-fold error (" << b.mean_m * 1e3 << " mm) among the candidates no worse than the stage "
          "they build on";
  for (const auto& s : rep.cv)
    if (!s.eligible) os << "; '" << s.kind << "' not eligible: " << s.note;
  if (rep.joint_errors && recipe(b.kind).joint_errors != JointErrorParts::None) {
    os << "; joint errors: " << to_string(rep.joint_errors->parts);
    if (rep.joint_errors->harmonics >= 0) os << ", K = " << rep.joint_errors->harmonics << ", alpha = " << rep.joint_errors->alpha;
    if (has_compliance(rep.joint_errors->parts)) os << ", compliance alpha = " << rep.joint_errors->compliance_alpha;
  }
  return os.str();
}

}  // namespace

namespace {

// The CV folds; a fold whose training rows cannot identify the kinematic stage (3 equations per pose
// for the parameters and 3 spare, e.g. a small workspace cluster's complement of a small data set) is left out.
std::vector<CvFold> make_folds(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                               const Eigen::Ref<const MatrixX>& P, const CalibrateOptions& o) {
  std::vector<CvFold> folds = random_folds(Q.rows(), o.folds, o.seed);
  if (o.blocked_cv) {
    // the gravity loads the poses carry (halves of each large joint torque): a compliance carries only
    // inside the loads it saw, and these folds score it beyond them
    const PoseLoads loads =
        gravity_loads(nominal, Q, o.joint_errors.gravity_base, o.joint_errors.compliance_min_lever_ratio);
    const auto b = blocked_folds(Q, P, o.blocked_min_range_deg * M_PI / 180.0, o.workspace_clusters, o.max_blocked_rows, 1,
                                 &loads);
    folds.insert(folds.end(), b.begin(), b.end());
  }
  const IdentificationOptions& io = o.identification;
  long prismatic = 0;
  for (int j = 0; j < nominal.dof(); ++j) prismatic += nominal.joint(j).type == JointType::Prismatic;
  const long n_par = static_cast<long>(Q.cols()) * (6 * io.joint_origins + io.zero_offsets) + prismatic * io.zero_offsets +
                     6 * io.base + 3 * io.tool_point;
  const std::size_t min_train = static_cast<std::size_t>(std::max<long>(12, (n_par + 3 + 2) / 3));
  folds.erase(std::remove_if(folds.begin(), folds.end(), [&](const CvFold& f) { return f.train.size() < min_train; }),
              folds.end());
  if (std::none_of(folds.begin(), folds.end(), [](const CvFold& f) { return !f.blocked; }))
    throw InputError("calibrate: " + std::to_string(Q.rows()) + " poses are too few for a " + std::to_string(o.folds) +
                     "-fold cross-validation: each fold must train on at least " + std::to_string(min_train) +
                     " poses to identify " + std::to_string(n_par) + " parameters; measure more poses");
  return folds;
}

// The calibration with (at most 500, evenly spaced) measured configurations as its references,
// where a compensator without a seed starts; its cell orientation that of the median configuration.
std::shared_ptr<const Calibration> with_references(const std::shared_ptr<const Calibration>& cal,
                                                   const Eigen::Ref<const MatrixX>& Q) {
  Calibration::Parts p = cal->parts();
  p.reference_joints = rows_of(Q, evenly(all_rows(Q.rows()), 500));
  // targets that give no orientation (and no joints) get the TCP orientation of the median configuration
  VectorX med(Q.cols());
  for (Eigen::Index j = 0; j < Q.cols(); ++j) {
    std::vector<double> v(Q.col(j).data(), Q.col(j).data() + Q.rows());
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
    med[j] = v[v.size() / 2];
  }
  Eigen::Index near = 0;
  (Q.rowwise() - med.transpose()).rowwise().squaredNorm().minCoeff(&near);
  const Transform F = cal->nominal().fk_chain(Q.row(near).transpose()) * p.T_tip_tool;  // base frame
  const Transform T_targets_base = p.cell.targets_in_measurement_frame ? p.T_meas_base : p.cell.T_base_uframe.inverse();
  p.cell.orientation_zyz_deg = comau::matrix_to_zyz((T_targets_base * F).linear()) * (180.0 / M_PI);
  return Calibration::create(std::move(p));
}

std::vector<JointErrorParts> variants_of(const std::vector<std::string>& ks) {
  std::vector<JointErrorParts> v;
  for (const auto& k : ks) {
    const JointErrorParts p = recipe(k).joint_errors;
    if (p != JointErrorParts::None && std::find(v.begin(), v.end(), p) == v.end()) v.push_back(p);
  }
  return v;
}

}  // namespace

namespace {

// Every candidate, fold by fold (folds in parallel): fit on the fold's training rows, score on its
// test rows; rep.cv gets each candidate's scores (time_of: its time so far, the folds' added).
PoseErrors score_candidates(const Pipeline& pl, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P,
                            const std::vector<CvFold>& folds, const std::vector<std::string>& ks, const Stages& st,
                            const CalibrateOptions& o, const std::function<void(const std::string&, double)>& progress,
                            const std::vector<double>& time_of, CalibrateReport& rep) {
  std::vector<std::vector<double>> d_random(ks.size()), d_blocked(ks.size());
  PoseErrors per_pose(ks.size(), std::vector<std::vector<double>>(folds.size()));
  std::vector<std::vector<double>> fold_means(ks.size(), std::vector<double>(folds.size(), 0.0));
  std::vector<std::vector<double>> fold_time(ks.size(), std::vector<double>(folds.size(), 0.0));
  std::vector<std::vector<Pipeline::ResidualSize>> sizes(ks.size(), std::vector<Pipeline::ResidualSize>(folds.size()));
  std::atomic<std::size_t> done{0};
  parallel_for(folds.size(), o.joint_errors.threads, [&](std::size_t f) {
    progress("fold " + std::to_string(f + 1) + "/" + std::to_string(folds.size()) + " (" + folds[f].name + "): candidates",
             static_cast<double>(done++) / static_cast<double>(folds.size()));
    const MatrixX Qt = rows_of(Q, folds[f].test), Pt = rows_of(P, folds[f].test);
    for (std::size_t c = 0; c < ks.size(); ++c) {
      const auto t = std::chrono::steady_clock::now();
      const int fi = static_cast<int>(f);
      Pipeline::ResidualSize size;
      const auto cal = pl.fit(ks[c], Q, P, folds[f].train, st.of(ks[c], fi), st.model_of(ks[c], fi), &size);
      sizes[c][f] = size;
      const MatrixX pred = cal->predict(Qt);
      double sum = 0;
      for (Eigen::Index r = 0; r < Qt.rows(); ++r) {
        const double e = (Pt.row(r) - pred.row(r)).norm();
        per_pose[c][f].push_back(e);
        sum += e;
      }
      fold_means[c][f] = sum / static_cast<double>(Qt.rows());
      fold_time[c][f] = seconds_since(t);
    }
  });
  for (std::size_t f = 0; f < folds.size(); ++f)
    for (std::size_t c = 0; c < ks.size(); ++c) {
      auto& d = folds[f].blocked ? d_blocked[c] : d_random[c];
      d.insert(d.end(), per_pose[c][f].begin(), per_pose[c][f].end());
    }
  for (std::size_t c = 0; c < ks.size(); ++c) {
    const Errors e = stats(d_random[c]);
    CandidateScore s;
    s.kind = ks[c];
    s.mean_m = e.mean;
    s.rms_m = e.rms;
    s.p95_m = e.p95;
    s.max_m = e.max;
    s.blocked_mean_m = stats(d_blocked[c]).mean;
    s.fold_mean_m = fold_means[c];
    s.time_s = time_of[c];
    for (double t : fold_time[c]) s.time_s += t;
    for (const auto& z : sizes[c])  // the fold whose residual reaches farthest beyond what it was fitted on
      if (z.fitted > 0 && z.peak * s.residual_fitted_m >= s.residual_peak_m * z.fitted)
        s.residual_peak_m = z.peak, s.residual_fitted_m = z.fitted;
    rep.cv.push_back(std::move(s));
  }
  return per_pose;
}

// P: every measured point of the poses (stage 1 uses them all); what follows predicts and scores point 1.
CalibrateResult calibrate_rows(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                               const Eigen::Ref<const MatrixX>& P_all, const CalibrateOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  check(nominal, Q, P_all, o);
  const MatrixX P = P_all.leftCols<3>();
  std::mutex progress_lock;  // the folds report from their threads, one at a time
  const std::function<void(const std::string&, double)> progress = [&](const std::string& stage, double f) {
    std::lock_guard<std::mutex> g(progress_lock);
    if (o.progress) o.progress(stage, f);
  };
  const std::vector<std::string> ks = with_bases(o.candidates);  // what was asked for and what it builds on
  const std::vector<JointErrorParts> variants = variants_of(ks);
  bool need_kin = false;
  for (const auto& k : ks) need_kin = need_kin || recipe(k).kinematic;
  const Eigen::Index N = Q.rows();
  Pipeline pl{nominal, o};
  const std::vector<CvFold> folds = make_folds(nominal, Q, P, o);
  bool blocked = false;
  CalibrateResult out;
  CalibrateReport& rep = out.report;
  rep.n = static_cast<int>(N);
  rep.folds = o.folds;
  for (const auto& f : folds) {
    rep.fold_names.push_back(f.name);
    rep.fold_blocked.push_back(f.blocked);
    blocked = blocked || f.blocked;
  }
  double t_reg = 0, t_kin = 0;
  std::vector<double> time_of(ks.size(), 0.0);
  Stages st = stage1(pl, Q, P_all, folds, need_kin, rep, progress, t_reg, t_kin);
  auto charge = [&](const std::string& k, double t) {
    const auto it = std::find(ks.begin(), ks.end(), k);
    if (it != ks.end()) time_of[static_cast<std::size_t>(it - ks.begin())] += t;
  };
  charge("nominal", t_reg);
  charge("kinematic", t_kin);
  if (!variants.empty()) {
    progress("joint errors", 0.0);
    const auto t = std::chrono::steady_clock::now();
    stage2(pl, Q, P, folds, variants, st);
    const double dt = seconds_since(t) / static_cast<double>(variants.size());
    for (const auto& k : ks)
      if (recipe(k).joint_errors != JointErrorParts::None && !recipe(k).learned) charge(k, dt);
  }
  const PoseErrors per_pose = score_candidates(pl, Q, P, folds, ks, st, o, progress, time_of, rep);
  for (const auto& [parts, fit] : st.je)
    for (const auto& k : ks)
      if (recipe(k).joint_errors == parts && !recipe(k).learned) rep.joint_error_fits.push_back({k, fit});
  const std::size_t best = choose(rep, ks, o.candidates, blocked, per_pose, folds, o.joint_errors, o.residual_max_extrapolation);
  rep.chosen = ks[best];
  const JointErrorParts chosen_parts = recipe(rep.chosen).joint_errors;
  if (chosen_parts != JointErrorParts::None) rep.joint_errors = st.je.at(chosen_parts);
  else if (st.je.count(JointErrorParts::Harmonics)) rep.joint_errors = st.je.at(JointErrorParts::Harmonics);
  rep.reason = reason_of(rep, best, blocked);
  progress("final fit: " + rep.chosen, 0.0);  // the chosen candidate on all the data
  out.calibration = with_references(pl.fit(rep.chosen, Q, P, all_rows(N), st.of(rep.chosen, -1), st.model_of(rep.chosen, -1)), Q);
  rep.time_s = seconds_since(t0);
  return out;
}

// What the report says of the data: where they came from, what the measured points are.
void describe_data(CalibrateReport& rep, const CalibrateOptions& o, const Eigen::Ref<const MatrixX>& P) {
  rep.data_name = o.data_name;
  rep.measurements_note = o.measurements_note;
  rep.points_per_pose = static_cast<int>(P.cols() / 3);
  rep.pose_std = o.pose_std_m.size() > 0;
}

HoldoutScore holdout_score(const std::string& kind, const Calibration& c, const MatrixX& Q, const MatrixX& P) {
  const MatrixX pred = c.predict(Q);
  std::vector<double> d(static_cast<std::size_t>(Q.rows()));
  for (Eigen::Index i = 0; i < Q.rows(); ++i) d[static_cast<std::size_t>(i)] = (P.row(i) - pred.row(i)).norm();
  const Errors e = stats(d);
  return {kind, e.mean, e.rms, e.p95, e.max};
}

}  // namespace

CalibrateResult calibrate(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                          const Eigen::Ref<const MatrixX>& P, const CalibrateOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  if (o.holdout_every < 0 || o.holdout_every == 1)
    throw InputError("calibrate: holdout_every must be 0 (none) or at least 2, got " + std::to_string(o.holdout_every));
  check(nominal, Q, P, o);
  std::vector<Eigen::Index> train, test;
  for (Eigen::Index i = 0; i < Q.rows(); ++i)
    (o.holdout_every >= 2 && i % o.holdout_every == o.holdout_every - 1 ? test : train).push_back(i);
  if (train.size() == static_cast<std::size_t>(Q.rows()) || P.rows() != Q.rows()) {
    CalibrateResult r = calibrate_rows(nominal, Q, P, o);
    if (uses(with_bases(o.candidates), "kinematic") && r.report.chosen != "kinematic")
      r.kinematic = fit_candidate(nominal, Q, P, "kinematic", o);
    describe_data(r.report, o, P);
    r.report.time_s = seconds_since(t0);
    Calibration::Parts parts = r.calibration->parts();
    parts.report_json = r.report.to_json();
    r.calibration = Calibration::create(std::move(parts));
    if (!r.kinematic && r.report.chosen == "kinematic") r.kinematic = r.calibration;
    if (o.progress) o.progress("done", 1.0);
    return r;
  }
  const MatrixX Qtr = rows_of(Q, train), Ptr = rows_of(P, train), Qte = rows_of(Q, test), Pte = rows_of(P, test).leftCols<3>();
  CalibrateOptions o_train = o;  // the training poses' standard deviations
  o_train.pose_std_m = stated_rows(o.pose_std_m, train);
  CalibrateResult r = calibrate_rows(nominal, Qtr, Ptr, o_train);
  CalibrateReport& rep = r.report;
  if (o.progress) o.progress("held-out poses", 0.99);
  for (const std::string k : {"nominal", "kinematic"})
    if (uses(with_bases(o.candidates), k) && k != rep.chosen) {
      const auto c = fit_candidate(nominal, Qtr, Ptr, k, o_train);
      rep.holdout.push_back(holdout_score(k, *c, Qte, Pte));
      if (k == "kinematic") r.kinematic = c;
    }
  rep.holdout.push_back(holdout_score(rep.chosen, *r.calibration, Qte, Pte));
  rep.n_holdout = static_cast<int>(test.size());
  rep.holdout_every = o.holdout_every;
  describe_data(rep, o, P);
  rep.time_s = seconds_since(t0);
  Calibration::Parts parts = r.calibration->parts();
  parts.report_json = rep.to_json();
  r.calibration = Calibration::create(std::move(parts));
  if (!r.kinematic && rep.chosen == "kinematic") r.kinematic = r.calibration;
  if (o.progress) o.progress("done", 1.0);
  return r;
}

std::shared_ptr<const Calibration> fit_candidate(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                                                 const Eigen::Ref<const MatrixX>& P_all, const std::string& kind,
                                                 const CalibrateOptions& o) {
  CalibrateOptions one = o;
  one.candidates = {kind};
  check(nominal, Q, P_all, one);
  Pipeline pl{nominal, o};
  const MatrixX Qm = Q, Pm = P_all, P = P_all.leftCols<3>();
  const Recipe r = recipe(kind);
  Stages st;
  const IdentificationResult reg = register_frame(nominal, Qm, Pm, o.tool_start_m, o.huber_m, o.pose_std_m);
  st.reg_all = pl.start = stage_of(reg, true);
  st.kin_all = r.kinematic ? pl.identified(Qm, Pm, o.pose_std_m, st.reg_all).first : st.reg_all;
  if (r.joint_errors != JointErrorParts::None) {
    const std::vector<CvFold> folds = make_folds(nominal, Q, P, o);
    for (const auto& f : folds) {  // stage 1 per fold: the joint errors' CV refits both stages
      const auto sub = evenly(f.train, f.blocked ? o.max_blocked_identification_poses : o.max_identification_poses);
      const MatrixX Qs = rows_of(Q, sub), Ps = rows_of(Pm, sub);
      const VectorX Ss = pl.std_of(sub);
      st.reg_f.push_back(pl.registered(Qs, Ps, Ss));
      st.kin_f.push_back(pl.identified(Qs, Ps, Ss, st.reg_f.back()).first);
    }
    stage2(pl, Q, P, folds, {r.joint_errors}, st);
  }
  return with_references(pl.fit(kind, Q, P, all_rows(Q.rows()), st.of(kind, -1), st.model_of(kind, -1)), Q);
}

}  // namespace elmcal
