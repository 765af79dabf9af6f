#include <elmcal/compensator.hpp>
#include <elmcal/error.hpp>
#include <elmcal/model_file.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <vector>
#include <chrono>
#include <cmath>

namespace elmcal {

const char* to_string(CompStatus s) noexcept {
  switch (s) {
    case CompStatus::Ok: return "ok";
    case CompStatus::Clamped: return "clamped";
    case CompStatus::OutsideDomain: return "outside_domain";
    case CompStatus::NotConverged: return "not_converged";
    case CompStatus::Unreachable: return "unreachable";
    case CompStatus::InvalidInput: return "invalid_input";
  }
  return "unknown";
}

Domain Domain::from_samples(const Eigen::Ref<const MatrixX>& X, double margin, double distance_factor) {
  if (X.rows() < 2 || X.cols() < 1) throw InputError("domain: need at least 2 training samples");
  if (!X.allFinite()) throw InputError("domain: training inputs have non-finite values");
  Domain d;
  const Eigen::VectorXd lo = X.colwise().minCoeff().transpose(), hi = X.colwise().maxCoeff().transpose();
  const Eigen::VectorXd r = hi - lo;
  d.lower = lo - margin * r;
  d.upper = hi + margin * r;
  // At most 2000 samples kept (evenly spaced rows): bounds the per-step search.
  const Eigen::Index n = std::min<Eigen::Index>(X.rows(), 2000);
  d.samples.resize(n, X.cols());
  for (Eigen::Index i = 0; i < n; ++i) d.samples.row(i) = X.row(i * X.rows() / n);
  // Typical spacing: the 95th percentile of the nearest-neighbour distances (the
  // maximum would let one isolated pose open the domain to everything around it).
  std::vector<double> nn(static_cast<std::size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) {
    double best = std::numeric_limits<double>::infinity();
    for (Eigen::Index j = 0; j < n; ++j)
      if (j != i) best = std::min(best, (d.samples.row(i) - d.samples.row(j)).squaredNorm());
    nn[static_cast<std::size_t>(i)] = std::sqrt(best);
  }
  const auto k95 = static_cast<std::size_t>(0.95 * static_cast<double>(n - 1));
  std::nth_element(nn.begin(), nn.begin() + static_cast<std::ptrdiff_t>(k95), nn.end());
  d.max_distance = distance_factor * nn[k95];
  return d;
}

Compensator::Compensator(Elm model, ModelInputs inputs, double input_to_model, double model_to_m, Domain domain,
                         CompensatorOptions options, std::shared_ptr<const RobotModel> robot,
                         const Transform& T_world_frame, const comau::Config& cfg)
    : model_(std::move(model)), inputs_(inputs), in_scale_(input_to_model), out_scale_(model_to_m),
      domain_(std::move(domain)), opt_(options), robot_(std::move(robot)), T_world_frame_(T_world_frame), cfg_(cfg) {
  if (!model_.is_fitted()) throw InputError("compensator: the error model is not fitted");
  if (model_.n_outputs() != 3)
    throw InputError("compensator: the error model must predict 3 outputs (dx, dy, dz), it has " +
                     std::to_string(model_.n_outputs()));
  if (inputs_ == ModelInputs::Xyz && model_.n_inputs() != 3)
    throw InputError("compensator: an XYZ model must take 3 inputs, it takes " + std::to_string(model_.n_inputs()));
  if (inputs_ == ModelInputs::Joints) {
    if (!robot_) throw InputError("compensator: a joint-space model needs a robot");
    if (model_.n_inputs() != robot_->dof())
      throw InputError("compensator: the model takes " + std::to_string(model_.n_inputs()) + " joints, the robot has " +
                       std::to_string(robot_->dof()));
  }
  if (!(opt_.tolerance_m > 0) || opt_.max_iterations < 1 || !(opt_.max_correction_m > 0))
    throw InputError("compensator: tolerance, max_iterations and max_correction_m must be positive");
  if (!domain_.empty() && (domain_.lower.size() != model_.n_inputs() || domain_.upper.size() != model_.n_inputs() ||
                           (domain_.samples.size() && domain_.samples.cols() != model_.n_inputs())))
    throw InputError("compensator: the domain has another number of inputs than the model");
  if (robot_) {
    if (robot_->dof() != 6)
      throw InputError("compensator: the robot must have 6 joints, '" + robot_->name() + "' has " +
                       std::to_string(robot_->dof()));
    try {
      ik_ = std::make_unique<AnalyticIK>(*robot_);
    } catch (const KinematicsError&) {
      nik_ = std::make_unique<NumericIK>(*robot_);  // not ortho-parallel: KDL, not real-time
    }
  }
  x_buf_.resize(model_.n_inputs());
}

namespace {
double unit_factor(const std::string& name, bool input, const std::string& src) {
  auto ends = [&](const char* s) {
    const std::string e(s);
    return name.size() > e.size() && name.compare(name.size() - e.size(), e.size(), e) == 0;
  };
  if (ends("_mm")) return input ? 1000.0 : 1e-3;
  if (ends("_m") || ends("_rad")) return 1.0;
  if (ends("_deg")) return input ? 180.0 / M_PI : M_PI / 180.0;
  throw InputError("model file " + src + ": cannot tell the unit of '" + name + "' (expected _m, _mm, _rad or _deg)");
}
}  // namespace

Compensator Compensator::from_model_file(const std::string& path, CompensatorOptions options,
                                         std::shared_ptr<const RobotModel> robot, const Transform& T_world_frame,
                                         const comau::Config& cfg) {
  ModelMeta meta;
  Elm elm = load_model(path, &meta);
  const std::string src = "'" + path + "'";
  if (robot && !meta.robot_urdf_digest.empty() && meta.robot_urdf_digest != robot->urdf_digest())
    throw InputError("model file " + src + " belongs to robot '" + meta.robot_name + "' (URDF digest " +
                     meta.robot_urdf_digest + "), not to '" + robot->name() + "' (digest " + robot->urdf_digest() + ")");
  if (meta.inputs.empty()) throw InputError("model file " + src + ": no inputs named");
  const std::string& first = meta.inputs.front();
  const bool joints = first.size() > 1 && first[0] == 'j' && std::isdigit(static_cast<unsigned char>(first[1]));
  const double in_f = unit_factor(first, true, src);
  for (const auto& n : meta.inputs)
    if (unit_factor(n, true, src) != in_f) throw InputError("model file " + src + ": inputs mix units");
  const double out_f = unit_factor(meta.outputs.at(0), false, src);
  for (const auto& n : meta.outputs)
    if (unit_factor(n, false, src) != out_f) throw InputError("model file " + src + ": outputs mix units");
  Domain dom;
  const nlohmann::json extra = nlohmann::json::parse(meta.extra_json);
  if (extra.contains("domain")) {
    const auto& d = extra["domain"];
    try {
      const auto lo = d.at("lower").get<std::vector<double>>(), hi = d.at("upper").get<std::vector<double>>();
      dom.lower = Eigen::Map<const Eigen::VectorXd>(lo.data(), static_cast<Eigen::Index>(lo.size()));
      dom.upper = Eigen::Map<const Eigen::VectorXd>(hi.data(), static_cast<Eigen::Index>(hi.size()));
      const auto rows = d.at("samples").get<std::vector<std::vector<double>>>();
      dom.samples.resize(static_cast<Eigen::Index>(rows.size()), dom.lower.size());
      for (std::size_t i = 0; i < rows.size(); ++i) {
        if (static_cast<Eigen::Index>(rows[i].size()) != dom.lower.size())
          throw InputError("model file " + src + ": extra.domain.samples row " + std::to_string(i) + " has the wrong length");
        for (std::size_t j = 0; j < rows[i].size(); ++j)
          dom.samples(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) = rows[i][j];
      }
      dom.max_distance = d.at("max_distance").get<double>();
    } catch (const nlohmann::json::exception& e) {
      throw InputError("model file " + src + ": malformed extra.domain: " + e.what());
    }
  }
  return Compensator(std::move(elm), joints ? ModelInputs::Joints : ModelInputs::Xyz, in_f, out_f, std::move(dom),
                     options, std::move(robot), T_world_frame, cfg);
}

bool Compensator::solve_ik(const Transform& T, const Vector6& seed, Vector6& q) const noexcept {
  if (ik_) return ik_->solve_nearest(T, seed, q) == IkStatus::Ok;
  try {
    const NumericIkResult r = nik_->solve(T, seed);
    if (r.status != IkStatus::Ok) return false;
    q = r.q;
    return true;
  } catch (...) {  // allocation failure: report as unreachable rather than throw
    return false;
  }
}

bool Compensator::inside(const double* x) const noexcept {
  if (domain_.empty()) return true;
  const Eigen::Index n = domain_.lower.size();
  for (Eigen::Index i = 0; i < n; ++i)
    if (!(x[i] >= domain_.lower[i] && x[i] <= domain_.upper[i])) return false;
  if (domain_.max_distance <= 0 || domain_.samples.rows() == 0) return true;
  const double r2 = domain_.max_distance * domain_.max_distance;
  const Eigen::Map<const Eigen::RowVectorXd> xv(x, n);
  for (Eigen::Index s = 0; s < domain_.samples.rows(); ++s)
    if ((domain_.samples.row(s) - xv).squaredNorm() <= r2) return true;  // early exit
  return false;
}

bool Compensator::evaluate(const double* input_si, int n, Vector3& e_m) const noexcept {
  for (int i = 0; i < n; ++i) x_buf_[i] = input_si[i] * in_scale_;
  bool ok = inside(x_buf_.data());
  if (!ok) {
    if (opt_.policy == DomainPolicy::Skip) return false;
    for (int i = 0; i < n; ++i) x_buf_[i] = std::min(std::max(x_buf_[i], domain_.lower[i]), domain_.upper[i]);
  }
  model_.predict_one(x_buf_.data(), y_buf_);
  e_m << y_buf_[0] * out_scale_, y_buf_[1] * out_scale_, y_buf_[2] * out_scale_;
  return ok;
}

Vector3 Compensator::predict_error(const Eigen::Ref<const Eigen::VectorXd>& input_si) const {
  if (input_si.size() != model_.n_inputs())
    throw InputError("predict_error: expected " + std::to_string(model_.n_inputs()) + " inputs, got " +
                     std::to_string(input_si.size()));
  Vector3 e;
  const Eigen::VectorXd x = input_si;
  for (int i = 0; i < model_.n_inputs(); ++i) x_buf_[i] = x[i] * in_scale_;
  model_.predict_one(x_buf_.data(), y_buf_);
  e << y_buf_[0] * out_scale_, y_buf_[1] * out_scale_, y_buf_[2] * out_scale_;
  return e;
}

CompStatus Compensator::update(const CompensatorInput& in, CompensatorOutput& out) const noexcept {
  const auto t0 = std::chrono::steady_clock::now();
  auto finish = [&](CompStatus s) {
    out.calculation_duration_us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
    return s;
  };
  out.iterations = 0;
  out.in_domain = true;
  out.predicted_error_m.setZero();
  if (!in.T_frame_target.matrix().allFinite() || !in.q_seed.allFinite()) return finish(CompStatus::InvalidInput);
  const Vector3 p_t = in.T_frame_target.translation();
  Transform T = in.T_frame_target;
  Vector3 c = p_t;
  Vector6 q = in.q_seed;
  bool clamped = false, converged = false, unreachable = false;
  for (int k = 0; k < opt_.max_iterations; ++k) {
    out.iterations = k + 1;
    Vector3 e;
    bool ok;
    if (inputs_ == ModelInputs::Xyz) {
      ok = evaluate(c.data(), 3, e);
    } else {
      T.translation() = c;
      Vector6 qn;
      if (!solve_ik(T_world_frame_ * T, q, qn)) {
        unreachable = true;
        break;
      }
      q = qn;
      ok = evaluate(q.data(), 6, e);
    }
    if (!ok) {
      out.in_domain = false;
      if (opt_.policy == DomainPolicy::Skip) {
        c = p_t;
        e.setZero();
        converged = true;
        out.predicted_error_m = e;
        break;
      }
    }
    out.predicted_error_m = e;
    Vector3 c_new = p_t - e;
    const double corr = (c_new - p_t).norm();
    if (corr > opt_.max_correction_m) {
      c_new = p_t + (c_new - p_t) * (opt_.max_correction_m / corr);
      clamped = true;
    }
    const double step = (c_new - c).norm();
    c = c_new;
    if (step < opt_.tolerance_m) {
      converged = true;
      break;
    }
  }
  T.translation() = c;
  out.T_frame_command = T;
  if (robot_ && !unreachable && !solve_ik(T_world_frame_ * T, in.q_seed, out.q_command)) unreachable = true;
  if (unreachable) return finish(CompStatus::Unreachable);
  if (!out.in_domain) return finish(CompStatus::OutsideDomain);
  if (!converged) return finish(CompStatus::NotConverged);
  return finish(clamped ? CompStatus::Clamped : CompStatus::Ok);
}

}  // namespace elmcal
