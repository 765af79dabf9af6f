// Calibration: one concept, the calibration model -- its parts checked together (create), the
// chains with and without the joint-error term, the prediction (term, fade, residual, domain
// flags), the re-registration on another set-up. The file is calibration_file_*.cpp.
#include <elmcal/calibration/calibration.hpp>
#include <elmcal/calibration/calibrate.hpp>
#include <elmcal/calibration/identification.hpp>
#include <elmcal/core/error.hpp>

#include "parameter_jacobian.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace elmcal {


const char* residual_inputs_name(ResidualInputs i) noexcept { return i == ResidualInputs::Joints ? "joints_deg" : "point_mm"; }

RobotModel calibrated_chain(const RobotModel& nominal, const std::vector<ParamEstimate>& params) {
  GeometricPerturbation g;
  for (const auto& p : params) {
    if (!p.identified || p.value == 0.0) continue;
    const auto dot = p.name.rfind('.');
    const std::string head = dot == std::string::npos ? "" : p.name.substr(0, dot);
    if (head == "base" || detail::measured_point_of(p.name) >= 0) continue;  // the registration, the measured points
    detail::ParamKind kind;
    int segment = -1;
    if (!detail::parse_param(nominal, p.name, kind, segment))
      throw InputError("kinematic parameter '" + p.name + "' names no joint of '" + nominal.name() +
                       "' (expected <joint>.origin_x|y|z|rx|ry|rz, <joint>.zero or a prismatic <joint>.scale)");
    detail::add_joint_param(g.joints[head], kind, p.value);
  }
  return nominal.perturbed(g);
}

Calibration::Calibration(Parts p) : p_(std::move(p)) {}

namespace {

// The parameters with `delta` taken off (joint parameters), the measured point's change (tool.*)
// taken off p_tip, and the registration's (base.*) taken off as a base-frame shift: the
// calibration without it would have T_meas_base E_total E_delta^-1, so its point in this
// calibration's base frame is E_delta^-1 p (E: registration_change, as the fit applied it).
std::vector<ParamEstimate> without(std::vector<ParamEstimate> params, const std::vector<ParamDelta>& delta, Vector3& p_tip,
                                   Transform& shift) {
  Vector3 dt = Vector3::Zero(), dr = Vector3::Zero();
  for (const ParamDelta& d : delta) {
    if (d.name.rfind("tool.", 0) == 0) {
      p_tip[d.name.back() - 'x'] -= d.value;
      continue;
    }
    if (d.name.rfind("base.r", 0) == 0) {
      dr[d.name.back() - 'x'] += d.value;
      continue;
    }
    if (d.name.rfind("base.", 0) == 0) {
      dt[d.name.back() - 'x'] += d.value;
      continue;
    }
    for (auto& p : params)
      if (p.name == d.name) p.value -= d.value;
  }
  if (dr.norm() > 0 || dt.norm() > 0) shift = registration_change(dr, dt).inverse() * shift;
  return params;
}

bool is_registration_name(const std::string& n) {
  static const char* const names[] = {"base.x", "base.y", "base.z", "base.rx", "base.ry", "base.rz"};
  return std::any_of(std::begin(names), std::end(names), [&](const char* m) { return n == m; });
}

// A robot-free error model: a fitted ELM with 3 outputs (3 inputs on points), its domain over its
// own inputs, and nothing else.
void check_robot_free(const Calibration::Parts& parts) {
  if (!parts.residual) throw InputError("calibration: a file without a robot must hold an error model (residual)");
  if (!parts.parameters.empty() || !parts.joint_errors.empty())
    throw InputError("calibration: an error model without a robot has no kinematic parameters or joint errors");
  const LearnedResidual& r = *parts.residual;
  if (!r.elm.is_fitted() || r.elm.n_outputs() != 3 || (r.inputs == ResidualInputs::Point && r.elm.n_inputs() != 3))
    throw InputError("calibration: an error model must be a fitted ELM with 3 outputs (and 3 inputs on points)");
  if (r.domain_inputs != r.inputs || !r.input_joints.empty())
    throw InputError("calibration: a robot-free error model's domain must be over its own inputs");
  if (!r.domain.empty() && (r.domain.lower.size() != r.elm.n_inputs() ||
                            (r.domain.samples.rows() && r.domain.samples.cols() != r.elm.n_inputs())))
    throw InputError("calibration: the error model's domain must have " + std::to_string(r.elm.n_inputs()) + " inputs");
  if (r.inputs == ResidualInputs::Joints && r.elm.n_inputs() > kMaxJoints)
    throw InputError("calibration: at most " + std::to_string(kMaxJoints) + " joint inputs");
}

// The joint-error term's correction (with those of files of elmcal 0.4 and before, per series): joint
// parameters the file has (identified), the measured point, the registration.
std::vector<ParamDelta> term_correction_of(const Calibration::Parts& parts) {
  std::vector<ParamDelta> term_correction = parts.joint_errors.correction();
  for (const JointHarmonics& h : parts.joint_errors.joints())
    if (h.harmonics >= 0) term_correction.insert(term_correction.end(), h.correction.begin(), h.correction.end());
  for (const ParamDelta& d : term_correction) {
    const bool tool = d.name == "tool.x" || d.name == "tool.y" || d.name == "tool.z";
    const bool known = std::any_of(parts.parameters.begin(), parts.parameters.end(),
                                   [&](const ParamEstimate& p) { return p.name == d.name && p.identified; });
    if (!tool && !is_registration_name(d.name) && (!known || d.name.rfind("base.", 0) == 0))
      throw InputError("calibration: the joint errors' correction names '" + d.name +
                       "', which is no identified joint parameter, tool.x|y|z or base.x|y|z|rx|ry|rz");
  }
  return term_correction;
}

// The learned residual of a robot with dof joints: its inputs, outputs and domain.
void check_residual(const LearnedResidual& r, int dof) {
  for (int j : r.input_joints)
    if (j < 0 || j >= dof)
      throw InputError("calibration: the learned residual's input joint " + std::to_string(j + 1) + " is not a joint");
  const int n_in = r.inputs == ResidualInputs::Joints
                       ? (r.input_joints.empty() ? dof : static_cast<int>(r.input_joints.size()))
                       : 3;
  if (!r.elm.is_fitted() || r.elm.n_outputs() != 3 || r.elm.n_inputs() != n_in)
    throw InputError("calibration: the learned residual must be a fitted ELM with " + std::to_string(n_in) +
                     " inputs and 3 outputs");
  const Eigen::Index n_dom = r.domain_inputs == ResidualInputs::Joints ? dof : 3;
  if (!r.domain.empty() && (r.domain.lower.size() != n_dom || r.domain.upper.size() != n_dom ||
                            (r.domain.samples.rows() && r.domain.samples.cols() != n_dom)))
    throw InputError("calibration: the residual's domain must have " + std::to_string(n_dom) + " inputs (" +
                     residual_inputs_name(r.domain_inputs) + ")");
}

}  // namespace

std::shared_ptr<const Calibration> Calibration::create(Parts parts) {
  if (parts.nominal_urdf.empty()) {  // a robot-free error model: a learned residual and nothing else
    check_robot_free(parts);
    parts.residual->domain.sort_samples();
    parts.T_meas_base = parts.T_tip_tool = Transform::Identity();
    parts.residual->T_base_frame = Transform::Identity();
    parts.cell.targets_in_measurement_frame = false;
    parts.cell.T_base_uframe = Transform::Identity();
    Calibration c(std::move(parts));
    c.dof_ = c.p_.residual->inputs == ResidualInputs::Joints ? c.p_.residual->elm.n_inputs() : 0;
    c.point_only_ = c.p_.residual->inputs == ResidualInputs::Point;
    return std::shared_ptr<const Calibration>(new Calibration(std::move(c)));
  }
  auto nominal = std::make_shared<const RobotModel>(
      RobotModel::from_urdf_string(parts.nominal_urdf, parts.base_link, parts.tip_link, "calibration: nominal URDF"));
  if (nominal->dof() > kMaxJoints)
    throw InputError("calibration: " + std::to_string(nominal->dof()) + " joints, at most " + std::to_string(kMaxJoints));
  auto chain = std::make_shared<const RobotModel>(calibrated_chain(*nominal, parts.parameters));
  if (!parts.joint_errors.joints().empty() && parts.joint_errors.dof() != nominal->dof())
    throw InputError("calibration: joint errors for " + std::to_string(parts.joint_errors.dof()) + " joints, robot has " +
                     std::to_string(nominal->dof()));
  if (!parts.joint_errors.compliance().empty() && parts.joint_errors.dof() != nominal->dof())
    throw InputError("calibration: gravity compliance needs the joint errors of all " + std::to_string(nominal->dof()) + " joints");
  const std::vector<ParamDelta> term_correction = term_correction_of(parts);
  if (parts.residual) check_residual(*parts.residual, nominal->dof());
  if (!parts.T_meas_base.matrix().allFinite() || !parts.T_tip_tool.matrix().allFinite())
    throw InputError("calibration: non-finite registration or tool");
  if (parts.residual) parts.residual->domain.sort_samples();  // contains() searches them in this order
  Calibration c(std::move(parts));
  c.nominal_ = std::move(nominal);
  c.dof_ = c.nominal_->dof();
  c.chain_ = std::move(chain);
  c.digest_ = c.nominal_->urdf_digest();
  {  // the chain without the joint-error term: its correction taken off (where the term does not apply)
    Vector3 tip = c.p_.T_tip_tool.translation();
    Transform shift = Transform::Identity();
    const std::vector<ParamEstimate> params = without(c.p_.parameters, term_correction, tip, shift);
    c.bare_ = {term_correction.empty() ? c.chain_ : std::make_shared<const RobotModel>(calibrated_chain(*c.nominal_, params)),
               tip, shift};
    c.full_ = {c.chain_, c.p_.T_tip_tool.translation(), Transform::Identity()};
  }
  const MatrixX& R = c.p_.reference_joints;
  if (R.size() && (R.cols() != c.dof_ || !R.allFinite()))
    throw InputError("calibration: reference configurations must be finite with " + std::to_string(c.dof_) + " joints");
  c.reference_points_.resize(R.rows(), 3);
  c.reference_axes_.resize(R.rows(), 3);
  for (Eigen::Index i = 0; i < R.rows(); ++i) {
    const Transform T = c.nominal_->fk_chain(R.row(i).transpose());
    c.reference_points_.row(i) = (T * c.p_.T_tip_tool.translation()).transpose();
    c.reference_axes_.row(i) = T.linear().col(2).transpose();
  }
  bool chain_nominal = true;
  for (const auto& pe : c.p_.parameters)
    if (pe.identified && pe.value != 0.0 && pe.name.rfind("base.", 0) != 0 && detail::measured_point_of(pe.name) < 0)
      chain_nominal = false;
  c.point_only_ = chain_nominal && c.p_.joint_errors.empty() && c.p_.residual &&
                  c.p_.residual->inputs == ResidualInputs::Point && c.p_.residual->domain_inputs == ResidualInputs::Point;
  return std::shared_ptr<const Calibration>(new Calibration(std::move(c)));
}

std::shared_ptr<const Calibration> Calibration::robot_free_error_model(Elm elm, ResidualInputs inputs, Domain domain) {
  Parts p;
  p.kind = "error_model";
  LearnedResidual lr;
  lr.elm = std::move(elm);
  lr.inputs = lr.domain_inputs = inputs;
  lr.domain = std::move(domain);
  p.residual = std::move(lr);
  return create(std::move(p));
}

void Calibration::require_robot(const char* what) const {
  if (!nominal_)
    throw InputError(std::string(what) + ": this is an error model fitted without a robot (elmcal fit without --robot): "
                     "it predicts errors at a file's nominal points, not the robot's motion. Give the robot "
                     "('elmcal fit DATA --robot ROBOT') for a calibration that can do this");
}

const RobotModel& Calibration::nominal() const {
  require_robot("the nominal robot");
  return *nominal_;
}

const RobotModel& Calibration::chain() const {
  require_robot("the calibrated chain");
  return *chain_;
}

MatrixX Calibration::predict_error(const Eigen::Ref<const MatrixX>& X, std::vector<bool>* inside, DomainPolicy policy) const {
  if (!p_.residual) throw InputError("predict_error: the calibration has no learned error model");
  const LearnedResidual& r = *p_.residual;
  if (!robot_free()) throw InputError("predict_error: only an error model without a robot predicts errors from its inputs");
  if (X.cols() != r.elm.n_inputs())
    throw InputError("predict_error: expected " + std::to_string(r.elm.n_inputs()) + " input columns, got " + std::to_string(X.cols()));
  MatrixX out(X.rows(), 3);
  if (inside) inside->assign(static_cast<std::size_t>(X.rows()), true);
  double x[kMaxJoints], y[3];
  for (Eigen::Index i = 0; i < X.rows(); ++i) {
    for (Eigen::Index k = 0; k < X.cols(); ++k) x[k] = X(i, k);
    const double w = r.domain.weight(x);  // as residual_at: fading to nothing beyond the domain's edge (Skip)
    const bool in = w >= 1.0;             // 1 exactly where the domain contains x
    if (inside) (*inside)[static_cast<std::size_t>(i)] = in;
    if (w <= 0.0 && policy == DomainPolicy::Skip) {
      out.row(i).setZero();
      continue;
    }
    if (!in && policy == DomainPolicy::Clamp)
      for (Eigen::Index k = 0; k < X.cols(); ++k) x[k] = std::min(std::max(x[k], r.domain.lower[k]), r.domain.upper[k]);
    const double share = policy == DomainPolicy::Clamp ? 1.0 : w;
    r.elm.predict_one(x, y);
    out.row(i) = Eigen::RowVector3d(y[0], y[1], y[2]) * (1e-3 * share);
  }
  return out;
}

bool Calibration::nearest_reference(const Transform& T, JointVector& q) const noexcept {
  const Eigen::Index m = reference_points_.rows();
  if (m == 0) return false;
  Eigen::Index best = 0;
  double bd = std::numeric_limits<double>::infinity();
  const Vector3 p = T.translation(), a = T.linear().col(2);
  constexpr double kAxisWeight = 0.25 * 0.25;  // an opposite approach direction counts like 0.5 m
  for (Eigen::Index i = 0; i < m; ++i) {
    // the position, and the approach axis (the tip's z): a seed of another approach leaves the IK a
    // long way (or a branch it cannot reach within its budget); the turn about the axis is left out
    // (a target's tool frame may be turned about it by convention)
    const double d = (reference_points_.row(i).transpose() - p).squaredNorm() +
                     kAxisWeight * (reference_axes_.row(i).transpose() - a).squaredNorm();
    if (d < bd) {
      bd = d;
      best = i;
    }
  }
  q = p_.reference_joints.row(best).transpose();
  return true;
}

const RobotModel& Calibration::chain_without(std::uint32_t uncovered, Vector3* p_tip, Transform* shift) const noexcept {
  const Variant& v = uncovered ? bare_ : full_;
  if (p_tip) *p_tip = v.p_tip;
  if (shift) *shift = v.shift;
  return *v.chain;
}

std::shared_ptr<const Calibration> Calibration::with_registration(const Transform& T) const {
  require_robot("a registration");
  Parts p = p_;
  p.T_meas_base = T;
  return create(std::move(p));
}

std::shared_ptr<const Calibration> Calibration::reregistered(const Eigen::Ref<const MatrixX>& Q,
                                                            const Eigen::Ref<const MatrixX>& P) const {
  require_robot("a registration");
  if (Q.cols() != dof() || P.cols() != 3 || P.rows() != Q.rows())
    throw InputError("reregistered: expected joints N x " + std::to_string(dof()) + " and points N x 3 with the same N");
  if (Q.rows() < 3) throw InputError("reregistered: " + std::to_string(Q.rows()) + " poses, need at least 3");
  if (!Q.allFinite() || !P.allFinite()) throw InputError("reregistered: non-finite joints or points");
  const int n = dof();
  // per pose: where the term applies, the full model's point (base frame); else the bare chain's own
  std::vector<Eigen::Index> full, bare;
  MatrixX Pf(Q.rows(), 3), Pb(Q.rows(), 3);
  for (Eigen::Index i = 0; i < Q.rows(); ++i) {
    JointVector q = Q.row(i).transpose(), qe = q;
    double dq[kMaxJoints] = {0}, w = 1.0;
    Vector3 tilt = Vector3::Zero();
    PredictionFlags fl;
    if (!p_.joint_errors.empty()) w = term_at(q.data(), dq, DomainPolicy::Skip, fl, &tilt);
    for (int j = 0; j < n; ++j) qe[j] += dq[j];
    Vector3 pf = full_.shift * (full_.chain->fk_chain(qe) * full_.p_tip);
    pf += tilt.cross(pf);
    Pf.row(i) = pf.transpose();
    Pb.row(i) = (bare_.chain->fk_chain(q) * bare_.p_tip).transpose();  // in the bare chain's own frame
    (w >= 0.5 ? full : bare).push_back(i);
  }
  auto fit = [&](const MatrixX& X, const std::vector<Eigen::Index>& rows) {
    MatrixX A(static_cast<Eigen::Index>(rows.size()), 3), B(static_cast<Eigen::Index>(rows.size()), 3);
    for (std::size_t k = 0; k < rows.size(); ++k) {
      A.row(static_cast<Eigen::Index>(k)) = X.row(rows[k]);
      B.row(static_cast<Eigen::Index>(k)) = P.row(rows[k]);
    }
    return kabsch(A, B);
  };
  constexpr std::size_t kMinPoses = 6;
  const bool has_term = !p_.joint_errors.empty();
  if (!has_term || (full.size() < kMinPoses && bare.size() < kMinPoses)) {  // one fit on what each pose predicts
    MatrixX X(Q.rows(), 3);
    for (Eigen::Index i = 0; i < Q.rows(); ++i) X.row(i) = predict_base(Q.row(i).transpose().eval().data()).transpose();
    std::vector<Eigen::Index> all(static_cast<std::size_t>(Q.rows()));
    for (Eigen::Index i = 0; i < Q.rows(); ++i) all[static_cast<std::size_t>(i)] = i;
    return with_registration(fit(X, all));
  }
  // T_bare = T_full * shift: the measured point of the bare chain's point p is T_full (shift p)
  Transform T_full, T_bare;
  if (full.size() >= kMinPoses) T_full = fit(Pf, full);
  if (bare.size() >= kMinPoses) T_bare = fit(Pb, bare);
  if (full.size() < kMinPoses) T_full = T_bare * bare_.shift.inverse();
  if (bare.size() < kMinPoses) T_bare = T_full * bare_.shift;
  // the term's registration change E (bare shift = E^-1): E = T_bare^-1 T_full
  const Transform E = T_bare.inverse() * T_full;
  const Eigen::AngleAxisd aa(E.linear());
  const Vector3 rv = aa.angle() * aa.axis(), t = E.translation();
  Parts p = p_;
  std::vector<ParamDelta> corr;
  for (const ParamDelta& d : p.joint_errors.correction())
    if (d.name.rfind("base.", 0) != 0) corr.push_back(d);
  const char* axes[3] = {"x", "y", "z"};
  for (int a = 0; a < 3; ++a) {
    corr.push_back({std::string("base.") + axes[a], t[a]});
    corr.push_back({std::string("base.r") + axes[a], rv[a]});
  }
  std::vector<JointHarmonics> hs = p.joint_errors.joints();
  for (JointHarmonics& h : hs) {  // files of elmcal 0.4: per series; their registration part is now the term's
    std::vector<ParamDelta> keep;
    for (const ParamDelta& d : h.correction)
      if (d.name.rfind("base.", 0) != 0) keep.push_back(d);
    h.correction = keep;
  }
  p.joint_errors = JointErrorModel(hs, p.joint_errors.margin_rad(), p.joint_errors.compliance(), corr);
  p.T_meas_base = T_full;
  return create(std::move(p));
}

std::shared_ptr<const Calibration> Calibration::with_cell(const CalibrationCell& cell) const {
  Parts p = p_;
  p.cell = cell;
  return create(std::move(p));
}

Transform Calibration::T_base_targets() const noexcept {
  return p_.cell.targets_in_measurement_frame ? p_.T_meas_base.inverse() : p_.cell.T_base_uframe;
}

Vector3 Calibration::predict_base(const double* q, DomainPolicy policy, PredictionFlags* flags) const noexcept {
  return predict_impl(q, policy, flags, nullptr);
}

Vector3 Calibration::predict_base_known(const double* q, DomainPolicy policy, const PredictionFlags& known,
                                        PredictionFlags* flags) const noexcept {
  return predict_impl(q, policy, flags, &known);
}

Vector3 Calibration::predict_impl(const double* q, DomainPolicy policy, PredictionFlags* flags,
                                  const PredictionFlags* known) const noexcept {
  if (!nominal_) {
    if (flags) *flags = PredictionFlags{};
    return Vector3::Constant(std::numeric_limits<double>::quiet_NaN());
  }
  const int n = dof();
  JointVector qe(n);
  PredictionFlags fl;
  for (int j = 0; j < n; ++j) qe[j] = q[j];
  Vector3 tilt = Vector3::Zero();
  double w = 1.0;  // the share of the joint-error term that applies
  if (!p_.joint_errors.empty()) {
    double dq[kMaxJoints] = {0};
    w = term_at(q, dq, policy, fl, &tilt);
    for (int j = 0; j < n; ++j) qe[j] += dq[j];
  }
  Vector3 p = Vector3::Zero();
  if (w > 0) {
    p = full_.shift * (full_.chain->fk_chain(qe) * full_.p_tip);
    p += tilt.cross(p);  // the mount's tilt about the base origin (first order: micro-radians)
  }
  if (w < 1) {  // fading: the calibration without the term, continuously
    JointVector q0(n);
    for (int j = 0; j < n; ++j) q0[j] = q[j];
    p = w * p + (1.0 - w) * (bare_.shift * (bare_.chain->fk_chain(q0) * bare_.p_tip));
  }
  if (p_.residual) {
    double qd[kMaxJoints];
    for (int j = 0; j < n; ++j) qd[j] = q[j] * (180.0 / M_PI);
    p += residual_at(p, qd, policy, fl, known);
  }
  if (flags) *flags = fl;
  return p;
}

// The learned residual [m, base frame] at the kinematic point p [m] and joints qd [deg] (may be null
// when the residual and its domain are over the point).
Vector3 Calibration::residual_at(const Vector3& p, const double* qd, DomainPolicy policy, PredictionFlags& fl,
                                 const PredictionFlags* known) const noexcept {
  const LearnedResidual& r = *p_.residual;
  double qdd[kMaxJoints], pf[3], y[3];
  const int n = dof();
  for (int j = 0; j < n && qd; ++j) qdd[j] = qd[j];
  const Vector3 pv = r.T_base_frame.inverse() * p * 1000.0;
  for (int i = 0; i < 3; ++i) pf[i] = pv[i];
  double* d = r.domain_inputs == ResidualInputs::Joints ? qdd : pf;
  // Skip: beyond its domain's edge the residual fades to the stage it builds on (Domain::weight, no
  // jump); Clamp: held at the nearest point of its ranges, whole
  const double w = known ? known->residual_weight : r.domain.weight(d);
  double share = 1.0;
  if (w < 1.0) {  // 1 exactly where the domain contains d
    fl.residual_in_domain = false;
    fl.residual_weight = w;
    if (policy == DomainPolicy::Skip) {
      if (w <= 0.0) return Vector3::Zero();
      share = w;
    } else {
      for (Eigen::Index j = 0; j < r.domain.lower.size(); ++j) d[j] = std::min(std::max(d[j], r.domain.lower[j]), r.domain.upper[j]);
    }
  }
  double xs[kMaxJoints];
  const double* x = r.inputs == ResidualInputs::Joints ? qdd : pf;
  if (r.inputs == ResidualInputs::Joints && !r.input_joints.empty()) {
    for (std::size_t k = 0; k < r.input_joints.size(); ++k) xs[k] = qdd[r.input_joints[k]];
    x = xs;
  }
  r.elm.predict_one(x, y);
  return r.T_base_frame.linear() * (Vector3(y[0], y[1], y[2]) * (1e-3 * share));
}

bool Calibration::joint_errors_at(const double* q, double* dq, DomainPolicy policy, std::uint32_t* uncovered,
                                  Vector3* base_tilt) const noexcept {
  PredictionFlags fl;
  for (int j = 0; j < dof_; ++j) dq[j] = 0.0;
  if (base_tilt) base_tilt->setZero();
  if (!p_.joint_errors.empty() && nominal_) term_at(q, dq, policy, fl, base_tilt);
  if (uncovered) *uncovered = fl.uncovered;
  return fl.joints_in_range;
}

double Calibration::term_at(const double* q, double* dq, DomainPolicy policy, PredictionFlags& fl,
                            Vector3* base_tilt) const noexcept {
  const JointErrorModel& je = p_.joint_errors;
  double w = 1.0;
  if (policy == DomainPolicy::Clamp) {
    fl.joints_in_range = je.delta(q, dq, policy, &fl.uncovered);
  } else {
    je.series_at(q, dq, w, &fl.uncovered);
    fl.joints_in_range = fl.uncovered == 0;
  }
  if (!je.compliance().empty()) {
    Transform F[kMaxJoints + 2];
    Vector3 ax[kMaxJoints + 2];
    nominal_->body_frames(q, F, ax);  // the designed axes: what the fit used
    with_base_tilt(F, ax, dof_, je.compliance().gravity_base);
    double wc = 1.0;
    const Vector3 tilt = je.add_compliance(F, ax, dq, &wc, policy);
    if (base_tilt) *base_tilt = tilt;
    fl.compliance_in_domain = wc == 1.0;
    w = std::min(w, wc);
  }
  return w;
}

Vector3 Calibration::predict_from_point(const Vector3& p_nominal, DomainPolicy policy, PredictionFlags* flags,
                                        const PredictionFlags* known) const noexcept {
  PredictionFlags fl;
  Vector3 p = p_nominal;
  if (p_.residual) p += residual_at(p_nominal, nullptr, policy, fl, known);
  if (flags) *flags = fl;
  return p;
}

Vector3 Calibration::predict(const double* q, DomainPolicy policy, PredictionFlags* flags) const noexcept {
  return p_.T_meas_base * predict_base(q, policy, flags);
}

MatrixX Calibration::predict_base(const Eigen::Ref<const MatrixX>& Q, DomainPolicy policy) const {
  require_robot("predict");
  if (Q.cols() != dof())
    throw InputError("calibration predict: expected " + std::to_string(dof()) + " joint columns, got " + std::to_string(Q.cols()));
  MatrixX out(Q.rows(), 3);
  JointVector q(dof());
  for (Eigen::Index i = 0; i < Q.rows(); ++i) {
    q = Q.row(i).transpose();
    out.row(i) = predict_base(q.data(), policy).transpose();
  }
  return out;
}

MatrixX Calibration::predict(const Eigen::Ref<const MatrixX>& Q, DomainPolicy policy) const {
  MatrixX P = predict_base(Q, policy);
  for (Eigen::Index i = 0; i < P.rows(); ++i) P.row(i) = (p_.T_meas_base * Vector3(P.row(i).transpose())).transpose();
  return P;
}

std::string outside_parts(const PredictionFlags& f) {
  std::string s;
  auto add = [&s](const std::string& w) { s += (s.empty() ? "" : "+") + w; };
  for (int j = 0; j < 32; ++j)
    if (f.uncovered & (std::uint32_t{1} << j)) add("series_j" + std::to_string(j + 1));
  if (!f.joints_in_range && f.uncovered == 0) add("series");
  if (!f.compliance_in_domain) add("compliance");
  if (!f.residual_in_domain) add("residual");
  return s;
}

std::vector<bool> Calibration::in_domain(const Eigen::Ref<const MatrixX>& Q) const {
  require_robot("in_domain from joints (use predict_error's domain test)");
  if (Q.cols() != dof())
    throw InputError("calibration in_domain: expected " + std::to_string(dof()) + " joint columns, got " + std::to_string(Q.cols()));
  std::vector<bool> ok(static_cast<std::size_t>(Q.rows()));
  JointVector q(dof());
  for (Eigen::Index i = 0; i < Q.rows(); ++i) {
    q = Q.row(i).transpose();
    PredictionFlags f;
    predict_base(q.data(), DomainPolicy::Skip, &f);
    ok[static_cast<std::size_t>(i)] = f.ok();
  }
  return ok;
}

std::shared_ptr<const Calibration> Calibration::from_error_model(Elm elm, ResidualInputs inputs, Domain domain,
                                                                 const RobotModel& nominal, const CalibrationCell& cell,
                                                                 const Transform& T_flange_tcp) {
  Parts p;
  p.kind = "learned";
  p.nominal_urdf = nominal.urdf();
  p.base_link = nominal.base_link();
  p.tip_link = nominal.tip_link();
  p.T_tip_tool = T_flange_tcp;
  p.cell = cell;
  // The model's errors live in the user frame: measurements were taken there.
  p.T_meas_base = cell.T_base_uframe.inverse();
  p.cell.targets_in_measurement_frame = false;
  LearnedResidual lr;
  lr.inputs = inputs;
  lr.T_base_frame = cell.T_base_uframe;
  lr.elm = std::move(elm);
  lr.domain_inputs = lr.inputs;
  lr.domain = std::move(domain);
  p.residual = std::move(lr);
  return create(std::move(p));
}

}  // namespace elmcal
