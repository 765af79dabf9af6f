#include <elmcal/calibration/domain.hpp>
#include <elmcal/core/error.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace elmcal {

namespace {

// The squared distance from x to the nearest sample within `reach` (infinity: none), searched outward
// from x's place in the samples' first-input order (sort_samples()) and only within the current best
// distance along that input; it stops at the first sample within sqrt(enough2).
double nearest2(const MatrixX& samples, const double* x, double reach, double enough2) noexcept {
  const Eigen::Index n = samples.cols(), m = samples.rows();
  const Eigen::Map<const Eigen::RowVectorXd> xv(x, n);
  const double* c0 = samples.data();  // column 0 (column-major)
  double best2 = reach * reach;
  bool hit = false;
  Eigen::Index hi = std::lower_bound(c0, c0 + m, x[0]) - c0, lo = hi - 1;
  while ((lo >= 0 || hi < m) && !(hit && best2 <= enough2)) {
    const double r = std::sqrt(best2);
    if (hi < m) {
      if (c0[hi] - x[0] > r) {
        hi = m;
      } else {
        const double d2 = (samples.row(hi) - xv).squaredNorm();
        if (d2 <= best2) best2 = d2, hit = true;
        ++hi;
      }
    }
    if (lo >= 0) {
      if (x[0] - c0[lo] > r) {
        lo = -1;
      } else {
        const double d2 = (samples.row(lo) - xv).squaredNorm();
        if (d2 <= best2) best2 = d2, hit = true;
        --lo;
      }
    }
  }
  return hit ? best2 : std::numeric_limits<double>::infinity();
}

}  // namespace

bool Domain::contains(const double* x) const noexcept {
  if (empty()) return true;
  const Eigen::Index n = lower.size();
  for (Eigen::Index i = 0; i < n; ++i)
    if (!(x[i] >= lower[i] && x[i] <= upper[i])) return false;
  if (max_distance <= 0 || samples.rows() == 0) return true;
  const double r2 = max_distance * max_distance;
  return nearest2(samples, x, max_distance, r2) <= r2;
}

double Domain::weight(const double* x) const noexcept {
  if (empty()) return 1.0;
  const Eigen::Index n = lower.size();
  double w = 1.0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const double beyond = std::max(lower[i] - x[i], x[i] - upper[i]);
    if (!(beyond <= 0.0)) {  // beyond a limit (NaN too): fading over kRangeFade of the range
      const double band = kRangeFade * (upper[i] - lower[i]);
      if (!(band > 0.0 && beyond < band)) return 0.0;
      w = std::min(w, 1.0 - beyond / band);
    }
  }
  if (max_distance <= 0 || samples.rows() == 0) return w;
  // to the fade's end; one sample within max_distance is contains()'s own test: no fade from it
  const double end = (1.0 + kFadeBeyond) * max_distance, r2 = max_distance * max_distance;
  const double d2 = nearest2(samples, x, end, r2);
  if (d2 <= r2) return w;
  if (!(d2 < end * end)) return 0.0;
  return std::min(w, (end - std::sqrt(d2)) / (end - max_distance));
}

Domain Domain::from_samples(const Eigen::Ref<const MatrixX>& X, double margin, double distance_factor,
                            double min_margin) {
  if (X.rows() < 2 || X.cols() < 1) throw InputError("domain: need at least 2 training samples");
  if (!X.allFinite()) throw InputError("domain: training inputs have non-finite values");
  Domain d;
  const Eigen::VectorXd lo = X.colwise().minCoeff().transpose(), hi = X.colwise().maxCoeff().transpose();
  if (!(margin >= 0) || !(min_margin >= 0) || !(distance_factor >= 0))
    throw InputError("domain: margin, min_margin and distance_factor must be >= 0");
  // margin x range, at least min_margin; a column that does not move (a joint held still) keeps at
  // least a rounding-sized margin, so that the same value computed again (e.g. by IK) is inside.
  const Eigen::VectorXd r = hi - lo;
  const Eigen::VectorXd m =
      (margin * r).cwiseMax(min_margin).cwiseMax(1e-9 * lo.cwiseAbs().cwiseMax(hi.cwiseAbs()).cwiseMax(1.0));
  d.lower = lo - m;
  d.upper = hi + m;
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
  d.sort_samples();
  return d;
}

void Domain::sort_samples() {
  if (samples.rows() < 2) return;
  std::vector<Eigen::Index> idx(static_cast<std::size_t>(samples.rows()));
  for (std::size_t i = 0; i < idx.size(); ++i) idx[i] = static_cast<Eigen::Index>(i);
  std::stable_sort(idx.begin(), idx.end(), [&](Eigen::Index a, Eigen::Index b) { return samples(a, 0) < samples(b, 0); });
  MatrixX S(samples.rows(), samples.cols());
  for (std::size_t i = 0; i < idx.size(); ++i) S.row(static_cast<Eigen::Index>(i)) = samples.row(idx[i]);
  samples = std::move(S);
}

}  // namespace elmcal
