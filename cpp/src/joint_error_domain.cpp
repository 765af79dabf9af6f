// The joint-error term's domain and bounds: a series' coverage of its joint (within h(K) of a
// sample, fading over another h(K)), the compliance's ranges of deflection it saw, the errors of a
// fold's solution under those rules, the physical bounds (the compliance's largest deflection anywhere
// in the joint space, the series' amplitude), and the model a solution makes.
#include "joint_error_fit.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace elmcal::detail {

// Coverage of a series with K harmonics: within h(K) of a sample (and its fade: another h(K)).
double coverage_half_width(int K, const JointErrorOptions& o) {
  const double margin = o.margin_deg * M_PI / 180.0;
  if (K <= 0) return 2.0 * M_PI;  // an offset applies at every angle
  return std::max(margin, o.coverage_periods * 2.0 * M_PI / K);
}

namespace {

// Merged intervals [v - h, v + h] of the sorted values v.
Intervals intervals(const std::vector<double>& sorted, double h) {
  Intervals out;
  for (double v : sorted) {
    if (!out.empty() && v - h <= out.back()[1]) out.back()[1] = std::max(out.back()[1], v + h);
    else out.push_back({v - h, v + h});
  }
  return out;
}

// Distance from x to the nearest interval (0 inside one).
double distance_to(const Intervals& iv, double x) {
  auto it = std::upper_bound(iv.begin(), iv.end(), x, [](double v, const std::array<double, 2>& c) { return v < c[0]; });
  double d = std::numeric_limits<double>::infinity();
  if (it != iv.begin()) d = std::max(0.0, x - (it - 1)->at(1));
  if (it != iv.end()) d = std::min(d, (*it)[0] - x);
  return d;
}

}  // namespace

// Coverage of each modelled joint from rows (at half-width h).
std::vector<Intervals> coverage(const Design& d, const Eigen::Ref<const MatrixX>& Q, const std::vector<Eigen::Index>& rows,
                                double h) {
  std::vector<Intervals> out;
  for (int j : d.joints) {
    std::vector<double> v;
    v.reserve(rows.size());
    for (Eigen::Index i : rows) v.push_back(Q(i, j));
    std::sort(v.begin(), v.end());
    out.push_back(intervals(v, h));
  }
  return out;
}

namespace {

// The compliance's deflection of every joint (and tilt axis) at pose i: u (dof + 2 entries).
void compliance_at(const Design& d, const VectorX& c, Eigen::Index i, double* u) {
  for (int j = 0; j < d.dof + 2; ++j) u[j] = 0;
  for (Eigen::Index k = 0; k < d.nc(); ++k)
    if (c[k] != 0) u[d.ccols[static_cast<std::size_t>(k)].joint] += d.Fc(i, k) * c[k];
}

}  // namespace

// Per joint (and tilt axis) with compliance: the deflections over `rows` [lo, hi] and the fade width.
std::vector<ComplianceRange> compliance_ranges(const Design& d, const VectorX& c, const std::vector<Eigen::Index>& rows,
                                               const JointErrorOptions& o) {
  std::vector<ComplianceRange> out;
  if (c.size() == 0 || !(c.array() != 0).any()) return out;
  std::vector<bool> has(static_cast<std::size_t>(d.dof + 2), false);
  for (Eigen::Index k = 0; k < d.nc(); ++k)
    if (c[k] != 0) has[static_cast<std::size_t>(d.ccols[static_cast<std::size_t>(k)].joint)] = true;
  std::vector<double> lo(static_cast<std::size_t>(d.dof + 2), std::numeric_limits<double>::infinity()),
      hi(static_cast<std::size_t>(d.dof + 2), -std::numeric_limits<double>::infinity());
  std::vector<double> u(static_cast<std::size_t>(d.dof + 2));
  for (Eigen::Index i : rows) {
    compliance_at(d, c, i, u.data());
    for (int j = 0; j < d.dof + 2; ++j) {
      lo[static_cast<std::size_t>(j)] = std::min(lo[static_cast<std::size_t>(j)], u[static_cast<std::size_t>(j)]);
      hi[static_cast<std::size_t>(j)] = std::max(hi[static_cast<std::size_t>(j)], u[static_cast<std::size_t>(j)]);
    }
  }
  for (int j = 0; j < d.dof + 2; ++j)
    if (has[static_cast<std::size_t>(j)] && !rows.empty()) {
      const double a = lo[static_cast<std::size_t>(j)], b = hi[static_cast<std::size_t>(j)];
      out.push_back({j, a, b, std::max(o.compliance_fade * (b - a), 1e-12)});
    }
  return out;
}

// Per-pose errors of a solution on the test rows of a fold (residuals Rf), with the domain rules of
// the model fitted on the fold's training rows: the term applies with the smallest of the weights of
// its series' coverage (and fade) and of its compliance's ranges, its first-stage change with it.
void test_errors(const Design& d, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& Rf,
                 const std::vector<Eigen::Index>& test, const Solution& s, const std::vector<Intervals>& cov, double fade,
                 const std::vector<ComplianceRange>& ranges, std::vector<double>& e) {
  e.resize(test.size());
  const int n = 1 + 2 * std::max(s.K, 0);
  std::vector<double> u(static_cast<std::size_t>(d.dof + 2));
  const bool comp = s.compliance.size() && (s.compliance.array() != 0).any();
  for (std::size_t t = 0; t < test.size(); ++t) {
    const Eigen::Index i = test[t];
    Vector3 pred = Vector3::Zero();
    const auto& J = d.Jt[static_cast<std::size_t>(i)];
    double w = 1.0;
    for (std::size_t jj = 0; jj < s.series.size() && w > 0; ++jj) {
      const int j = d.joints[jj];
      w = std::min(w, fade_weight(distance_to(cov[jj], Q(i, j)), fade));
      pred += J.col(j) * d.Phi[jj].row(i).head(n).dot(s.series[jj]);
    }
    if (comp && w > 0) {
      compliance_at(d, s.compliance, i, u.data());
      for (const ComplianceRange& r : ranges) {
        const double x = u[static_cast<std::size_t>(r.joint)];
        w = std::min(w, fade_weight(x < r.lower_rad ? r.lower_rad - x : x - r.upper_rad, r.fade_rad));
      }
      for (int j = 0; j < d.dof + 2; ++j) pred += J.col(j) * u[static_cast<std::size_t>(j)];
    }
    if (d.p && w > 0) pred += d.X->middleRows(3 * i, 3) * s.total;
    e[t] = (Rf.row(i).transpose() - w * pred).norm();
  }
}

// The physical bounds of a solution: the compliance's largest deflection of the point anywhere (its
// lumped masses >= 0 at their largest levers at once) and the series' largest amplitude over a turn.
// The compliance's largest deflection of the measured point on the rows [m].
double compliance_on_rows(const Design& d, const VectorX& c, const std::vector<Eigen::Index>& rows) {
  double top = 0;
  std::vector<double> u(static_cast<std::size_t>(d.dof + 2));
  for (Eigen::Index i : rows) {
    compliance_at(d, c, i, u.data());
    Vector3 p = Vector3::Zero();
    for (int j = 0; j < d.dof + 2; ++j) p += d.Jt[static_cast<std::size_t>(i)].col(j) * u[static_cast<std::size_t>(j)];
    top = std::max(top, p.norm());
  }
  return top;
}

double compliance_bound(const Design& d, const VectorX& c) {
  std::vector<double> dq(static_cast<std::size_t>(d.dof + 2), 0.0);
  for (Eigen::Index k = 0; k < d.nc() && c.size(); ++k)
    dq[static_cast<std::size_t>(d.ccols[static_cast<std::size_t>(k)].joint)] += std::abs(c[k]) * d.clever[k];
  double b = 0;
  for (int j = 0; j < d.dof + 2; ++j) b += dq[static_cast<std::size_t>(j)] * d.jlever[j];
  return b;
}

// The series' largest amplitude over its domain (its coverage and fade) [rad], from the second harmonic
// on: the offset and the first harmonic trade with the kinematic stage (a zero offset, a tilted axis)
// and are bounded with it; what is left is the gears' own error.
double series_amplitude(const Solution& s, const std::vector<Intervals>& cov, double fade) {
  double top = 0;
  for (std::size_t jj = 0; jj < s.series.size(); ++jj) {
    const VectorX& w = s.series[jj];
    const int K = static_cast<int>((w.size() - 1) / 2);
    if (K <= 1) continue;
    const double step = 2.0 * M_PI / (16.0 * K + 64);  // several samples per period of the highest harmonic
    for (const auto& iv : cov[jj])
      for (double x = iv[0] - fade; x <= iv[1] + fade; x += step) {
        double v = 0;
        for (int k = 2; k <= K; ++k) v += w[2 * k - 1] * std::sin(k * x) + w[2 * k] * std::cos(k * x);
        top = std::max(top, std::abs(v));
      }
  }
  return top;
}

// The model of a solution: series with their coverage and fade, the compliance
// (lumped point masses; the one at the measured point as the last body's mass and first moment) with
// its ranges, correction and bound.
JointErrorModel model_of(const Design& d, const Solution& s, const Eigen::Ref<const MatrixX>& Q,
                         const std::vector<Eigen::Index>& rows, const JointErrorOptions& o,
                         const std::vector<std::string>& names) {
  const double margin = o.margin_deg * M_PI / 180.0;
  const int K = s.K;
  std::vector<JointHarmonics> hs(static_cast<std::size_t>(d.dof));
  if (!s.series.empty()) {
    const double h = coverage_half_width(K, o);
    const auto cov = coverage(d, Q, rows, h);
    for (int jj = 0; jj < d.m; ++jj) {
      const int j = d.joints[static_cast<std::size_t>(jj)];
      JointHarmonics& jh = hs[static_cast<std::size_t>(j)];
      const VectorX& w = s.series[static_cast<std::size_t>(jj)];
      jh.harmonics = K;
      jh.offset_rad = w[0];
      jh.sin_rad.resize(K);
      jh.cos_rad.resize(K);
      for (int k = 0; k < K; ++k) {
        jh.sin_rad[k] = w[1 + 2 * k];
        jh.cos_rad[k] = w[2 + 2 * k];
      }
      double lo = std::numeric_limits<double>::infinity(), hi = -lo;
      for (Eigen::Index i : rows) {
        lo = std::min(lo, Q(i, j));
        hi = std::max(hi, Q(i, j));
      }
      jh.lower_rad = lo;
      jh.upper_rad = hi;
      jh.coverage_rad = cov[static_cast<std::size_t>(jj)];
      jh.fade_rad = K > 0 ? h : 0.0;
    }
  }
  GravityCompliance gc;
  gc.gravity_base = o.gravity_base.normalized();
  std::map<std::pair<int, int>, ComplianceTerm> terms;  // by (joint, body), in that order
  for (std::size_t k = 0; k < d.ccols.size(); ++k) {
    const double v = s.compliance.size() ? s.compliance[static_cast<Eigen::Index>(k)] : 0.0;
    if (v == 0.0) continue;
    const detail::ComplianceColumn& cc = d.ccols[k];
    ComplianceTerm& t = terms[{cc.joint, cc.body}];
    t.joint = cc.joint;
    t.body = cc.body;
    t.mass_rad_per_m += v;
    if (cc.tool) t.moment_rad += v * d.p_last;  // a point mass at the measured point: mass and first moment
  }
  for (const auto& kv : terms) gc.terms.push_back(kv.second);
  if (!gc.terms.empty()) {
    gc.ranges = compliance_ranges(d, s.compliance, rows, o);
    gc.bound_m = compliance_bound(d, s.compliance);
  }
  std::vector<ParamDelta> correction;
  if (!s.series.empty() || !gc.terms.empty())
    for (Eigen::Index k = 0; k < s.total.size(); ++k)
      if (s.total[k] != 0.0) correction.push_back({names[static_cast<std::size_t>(k)], s.total[k]});
  return JointErrorModel(std::move(hs), margin, std::move(gc), std::move(correction));
}

}  // namespace elmcal::detail
