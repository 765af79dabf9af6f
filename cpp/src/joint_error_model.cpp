// JointErrorModel: evaluating the per-joint series and their derivatives (real-time path).
#include <elmcal/core/error.hpp>
#include <elmcal/calibration/joint_errors.hpp>

#include <algorithm>
#include <cmath>
#include <limits>

namespace elmcal {

namespace {
// The largest first-stage change [m or rad] and compliance coefficient [rad/m or rad] a file may hold:
// beyond it the prediction is meaningless (and a sum of such terms overflows).
constexpr double kMaxCorrection = 10.0;
}  // namespace

namespace {

// Joint j's series: harmonics, finite coefficients within +-pi, its range, coverage intervals in
// order, fade, correction; a series without coverage gets its range and the margin.
void check_series(JointHarmonics& h, std::size_t j, double margin_rad_) {
  const std::string w = "joint errors: joint " + std::to_string(j + 1) + ": ";
  if (h.harmonics < -1) throw InputError(w + "harmonics must be >= -1, got " + std::to_string(h.harmonics));
  if (h.harmonics < 0) return;
  if (h.sin_rad.size() != h.harmonics || h.cos_rad.size() != h.harmonics)
    throw InputError(w + std::to_string(h.harmonics) + " harmonics but " + std::to_string(h.sin_rad.size()) +
                     " sine and " + std::to_string(h.cos_rad.size()) + " cosine coefficients");
  if (!std::isfinite(h.offset_rad) || !h.sin_rad.allFinite() || !h.cos_rad.allFinite())
    throw InputError(w + "non-finite coefficient");
  // a transmission error of more than half a turn is no error of a joint (a damaged or edited file)
  if (std::abs(h.offset_rad) > M_PI || (h.harmonics > 0 && (h.sin_rad.cwiseAbs().maxCoeff() > M_PI ||
                                                             h.cos_rad.cwiseAbs().maxCoeff() > M_PI)))
    throw InputError(w + "a coefficient beyond +-pi rad");
  if (!(h.lower_rad <= h.upper_rad) || !std::isfinite(h.lower_rad) || !std::isfinite(h.upper_rad))
    throw InputError(w + "fitted range must be finite with lower <= upper");
  if (h.coverage_rad.empty()) h.coverage_rad.push_back({h.lower_rad - margin_rad_, h.upper_rad + margin_rad_});
  for (std::size_t k = 0; k < h.coverage_rad.size(); ++k) {
    const auto& c = h.coverage_rad[k];
    if (!std::isfinite(c[0]) || !std::isfinite(c[1]) || !(c[0] <= c[1]) ||
        (k > 0 && !(h.coverage_rad[k - 1][1] < c[0])))
      throw InputError(w + "coverage interval " + std::to_string(k + 1) +
                       " must be finite, lower <= upper, and after the one before it");
  }
  if (!(h.fade_rad >= 0) || !std::isfinite(h.fade_rad) || h.fade_rad > 2 * M_PI)
    throw InputError(w + "fade width must be within 0..2 pi rad");
  for (const auto& d : h.correction) {
    if (!std::isfinite(d.value)) throw InputError(w + "correction of '" + d.name + "' is not finite");
    if (std::abs(d.value) > kMaxCorrection)
      throw InputError(w + "correction of '" + d.name + "' is " + std::to_string(d.value) + ": beyond +-" +
                       std::to_string(static_cast<int>(kMaxCorrection)) + " (m or rad; no first-stage change is that large)");
  }
}

// The compliance: a unit gravity, terms of joints and bodies that exist with bounded coefficients,
// ranges of joints that exist.
void check_compliance(const GravityCompliance& compliance_, int n) {
  const double g = compliance_.gravity_base.norm();
  if (!compliance_.empty() && !(std::abs(g - 1.0) < 1e-6))
    throw InputError("joint errors: the gravity direction must be a unit vector");
  if (!compliance_.empty() && n > kMaxJoints)
    throw InputError("joint errors: gravity compliance for " + std::to_string(n) + " joints (at most " +
                     std::to_string(kMaxJoints) + ")");
  for (const auto& t : compliance_.terms) {
    if (t.joint < 0 || t.joint > n + 1 || t.body < 0 || t.body >= n || (t.joint < n && t.body < t.joint))
      throw InputError("joint errors: compliance term of joint " + std::to_string(t.joint + 1) + " and body " +
                       std::to_string(t.body + 1) + ": need 0 <= joint <= body < " + std::to_string(n) +
                       " (or joint " + std::to_string(n + 1) + ".." + std::to_string(n + 2) + ": the base tilt)");
    if (!std::isfinite(t.mass_rad_per_m) || !t.moment_rad.allFinite())
      throw InputError("joint errors: non-finite compliance coefficient");
    if (std::abs(t.mass_rad_per_m) > kMaxCorrection || t.moment_rad.cwiseAbs().maxCoeff() > kMaxCorrection)
      throw InputError("joint errors: compliance term of joint " + std::to_string(t.joint + 1) + " and body " +
                       std::to_string(t.body + 1) + ": a coefficient beyond +-" +
                       std::to_string(static_cast<int>(kMaxCorrection)) + " (rad/m or rad)");
  }
  for (const auto& r : compliance_.ranges) {
    if (r.joint < 0 || r.joint > n + 1)
      throw InputError("joint errors: a compliance range names joint " + std::to_string(r.joint + 1) + " of " + std::to_string(n));
    if (!std::isfinite(r.lower_rad) || !std::isfinite(r.upper_rad) || !(r.lower_rad <= r.upper_rad) ||
        !(r.fade_rad >= 0) || !std::isfinite(r.fade_rad) || std::abs(r.lower_rad) > kMaxCorrection ||
        std::abs(r.upper_rad) > kMaxCorrection || r.fade_rad > kMaxCorrection)
      throw InputError("joint errors: the compliance range of joint " + std::to_string(r.joint + 1) +
                       " must be finite, lower <= upper, within +-" + std::to_string(static_cast<int>(kMaxCorrection)) +
                       " rad, with a fade >= 0");
  }
}

}  // namespace

JointErrorModel::JointErrorModel(std::vector<JointHarmonics> joints, double margin_rad, GravityCompliance compliance,
                                 std::vector<ParamDelta> correction)
    : joints_(std::move(joints)), margin_rad_(margin_rad), compliance_(std::move(compliance)), correction_(std::move(correction)) {
  if (!(margin_rad_ >= 0) || !std::isfinite(margin_rad_))
    throw InputError("joint errors: the margin must be finite and >= 0, got " + std::to_string(margin_rad_));
  for (std::size_t j = 0; j < joints_.size(); ++j) check_series(joints_[j], j, margin_rad_);
  check_compliance(compliance_, dof());
  for (const auto& d : correction_)
    if (!std::isfinite(d.value) || std::abs(d.value) > kMaxCorrection)
      throw InputError("joint errors: the correction of '" + d.name + "' must be finite and within +-" +
                       std::to_string(static_cast<int>(kMaxCorrection)) + " (m or rad)");
  if (!(compliance_.bound_m >= 0) || !std::isfinite(compliance_.bound_m))
    throw InputError("joint errors: the compliance's bound must be finite and >= 0");
}

bool JointErrorModel::empty() const noexcept { return !has_series() && compliance_.empty(); }

bool JointErrorModel::has_series() const noexcept {
  return std::any_of(joints_.begin(), joints_.end(), [](const JointHarmonics& h) { return h.harmonics >= 0; });
}

bool JointErrorModel::covers(int j, double x) const noexcept {
  const JointHarmonics& h = joints_[static_cast<std::size_t>(j)];
  if (h.harmonics < 0) return false;
  for (const auto& c : h.coverage_rad)
    if (x >= c[0] && x <= c[1]) return true;
  return false;
}

namespace {

// sum_k a_k sin(k x) + b_k cos(k x), k = 1..K. Four interleaved angle-sum recurrences
// (k = m, m+1, m+2, m+3 advanced by 4x each step): independent chains, so the CPU overlaps
// them (one chain is latency-bound: ~2.5 us for 5 joints x 128 harmonics, four: ~0.6 us).
// With Derivative, d/dx of it: sum_k k (a_k cos(k x) - b_k sin(k x)), by the same recurrences.
// The four chains are the four lanes of one AVX2 vector: the clone for x86-64-v3 runs them as
// such (GCC target_clones, picked at load time; plain C++ with raw pointers inside, so no inline
// template of another library is compiled for AVX2 -- see the ODR note in DEVELOPERS.md).
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
#define ELMCAL_CLONES __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define ELMCAL_CLONES
#endif

typedef double v4d __attribute__((vector_size(32)));  // four chains, one lane each

template <bool Derivative>
inline __attribute__((always_inline)) double sum_series_raw(const double* a, const double* b, int K, double x) noexcept {
  double sk[4], ck[4];
  sk[0] = std::sin(x);
  ck[0] = std::cos(x);
  for (int i = 1; i < 4; ++i) {  // sin/cos of 2x, 3x, 4x
    sk[i] = sk[i - 1] * ck[0] + ck[i - 1] * sk[0];
    ck[i] = ck[i - 1] * ck[0] - sk[i - 1] * sk[0];
  }
  const double s4 = sk[3], c4 = ck[3];
  v4d S = {sk[0], sk[1], sk[2], sk[3]}, C = {ck[0], ck[1], ck[2], ck[3]}, acc = {0, 0, 0, 0};
  v4d kk = {1, 2, 3, 4};
  const v4d four = {4, 4, 4, 4};
  int k = 0;
  for (; k + 4 <= K; k += 4) {  // harmonics k+1..k+4 from lanes 0..3
    v4d A, B;
    __builtin_memcpy(&A, a + k, sizeof A);
    __builtin_memcpy(&B, b + k, sizeof B);
    if (Derivative) {
      acc += kk * (A * C - B * S);
      kk += four;
    } else {
      acc += A * S + B * C;
    }
    const v4d Sn = S * c4 + C * s4;
    C = C * c4 - S * s4;
    S = Sn;
  }
  double r = (acc[0] + acc[1]) + (acc[2] + acc[3]);
  for (int i = 0; k < K; ++k, ++i)
    r += Derivative ? (k + 1) * (a[k] * C[i] - b[k] * S[i]) : a[k] * S[i] + b[k] * C[i];
  return r;
}

ELMCAL_CLONES double series_value(const double* a, const double* b, int K, double x) noexcept {
  return sum_series_raw<false>(a, b, K, x);
}
ELMCAL_CLONES double series_slope(const double* a, const double* b, int K, double x) noexcept {
  return sum_series_raw<true>(a, b, K, x);
}

template <bool Derivative>
double sum_series(const JointHarmonics& h, double x) noexcept {
  return Derivative ? series_slope(h.sin_rad.data(), h.cos_rad.data(), h.harmonics, x)
                    : series_value(h.sin_rad.data(), h.cos_rad.data(), h.harmonics, x);
}

}  // namespace

namespace {
// The covered angle nearest x (x itself when covered).
double nearest_covered(const JointHarmonics& h, double x) noexcept {
  double best = x, dist = std::numeric_limits<double>::infinity();
  for (const auto& c : h.coverage_rad) {
    const double y = std::min(std::max(x, c[0]), c[1]);
    if (std::abs(y - x) < dist) {
      dist = std::abs(y - x);
      best = y;
    }
  }
  return best;
}
}  // namespace

void JointErrorModel::derivative(const double* q, double* d) const noexcept {
  for (std::size_t j = 0; j < joints_.size(); ++j) {
    const JointHarmonics& h = joints_[j];
    d[j] = (h.harmonics > 0 && covers(static_cast<int>(j), q[j])) ? sum_series<true>(h, q[j]) : 0.0;
  }
}

bool JointErrorModel::delta(const double* q, double* dq, DomainPolicy policy, std::uint32_t* uncovered) const noexcept {
  bool inside = true;
  std::uint32_t out = 0;
  for (std::size_t j = 0; j < joints_.size(); ++j) {
    const JointHarmonics& h = joints_[j];
    dq[j] = 0.0;
    if (h.harmonics < 0) continue;
    double x = q[j], w = 1.0;
    if (!covers(static_cast<int>(j), x)) {
      inside = false;
      if (policy == DomainPolicy::Skip || !std::isfinite(x)) {
        out |= 1u << j;
        w = std::isfinite(x) ? fade_weight(std::abs(nearest_covered(h, x) - x), h.fade_rad) : 0.0;
        if (w == 0.0) continue;
      } else {
        x = nearest_covered(h, x);
      }
    }
    dq[j] = w * (h.offset_rad + sum_series<false>(h, x));
  }
  if (uncovered) *uncovered = out;
  return inside;
}

void JointErrorModel::series_at(const double* q, double* dq, double& weight, std::uint32_t* uncovered) const noexcept {
  std::uint32_t out = 0;
  weight = 1.0;
  for (std::size_t j = 0; j < joints_.size(); ++j) {
    const JointHarmonics& h = joints_[j];
    dq[j] = 0.0;
    if (h.harmonics < 0) continue;
    const double x = q[j];
    if (!std::isfinite(x)) {
      out |= 1u << j;
      weight = 0.0;
      continue;
    }
    if (!covers(static_cast<int>(j), x)) {
      out |= 1u << j;
      weight = std::min(weight, fade_weight(std::abs(nearest_covered(h, x) - x), h.fade_rad));
    }
    dq[j] = h.offset_rad + sum_series<false>(h, x);
  }
  if (uncovered) *uncovered = out;
}

void compliance_features(const Transform* F, const Vector3* axes, int /*dof*/, const Vector3& g, int j, int i,
                         double out[4]) noexcept {
  const Vector3 gz = g.cross(axes[j]);  // z . (v x g) = v . (g x z)
  out[0] = (F[i].translation() - F[j].translation()).dot(gz);
  for (int c = 0; c < 3; ++c) out[1 + c] = F[i].linear().col(c).dot(gz);
}

void base_tilt_axes(const Vector3& g, Vector3& a1, Vector3& a2) noexcept {
  const Vector3 u = std::abs(g.x()) < 0.9 ? Vector3::UnitX() : Vector3::UnitY();
  a1 = (u - u.dot(g) * g).normalized();
  a2 = g.cross(a1).normalized();
}

void with_base_tilt(Transform* F, Vector3* axes, int dof, const Vector3& g) noexcept {
  F[dof] = F[dof + 1] = Transform::Identity();
  base_tilt_axes(g, axes[dof], axes[dof + 1]);
}

Vector3 JointErrorModel::add_compliance(const Transform* F, const Vector3* axes, double* dq, double* weight,
                                        DomainPolicy policy) const noexcept {
  const int n = dof();
  double u[kMaxJoints + 2] = {0};  // each joint's (and tilt axis') deflection
  for (const ComplianceTerm& t : compliance_.terms) {
    double f[4];
    compliance_features(F, axes, n, compliance_.gravity_base, t.joint, t.body, f);
    u[t.joint] += t.mass_rad_per_m * f[0] + t.moment_rad[0] * f[1] + t.moment_rad[1] * f[2] + t.moment_rad[2] * f[3];
  }
  double w = 1.0;
  for (const ComplianceRange& r : compliance_.ranges) {
    const double x = u[r.joint], d = x < r.lower_rad ? r.lower_rad - x : x > r.upper_rad ? x - r.upper_rad : 0.0;
    if (d <= 0) continue;
    if (policy == DomainPolicy::Clamp) u[r.joint] = std::min(std::max(x, r.lower_rad), r.upper_rad);
    else w = std::min(w, fade_weight(d, r.fade_rad));
  }
  if (weight) *weight = w;
  for (int j = 0; j < n; ++j) dq[j] += u[j];
  return axes[n] * u[n] + axes[n + 1] * u[n + 1];
}

}  // namespace elmcal
