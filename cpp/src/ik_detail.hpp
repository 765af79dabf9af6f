// Internal to the IK translation units: the joint-limit tolerance and whole-turn folding both
// IK solvers share.
#pragma once

#include <algorithm>
#include <cmath>

namespace elmcal::detail {

constexpr double kPi = M_PI;
constexpr double kTwoPi = 2.0 * M_PI;
constexpr double kLimitTol = 1e-9;  // [rad] or [m]: a joint this far outside its limit is inside

// Moves a revolute angle by whole turns into [lo, hi] (with kLimitTol), at the
// turn nearest `ref`. Returns false (v unchanged) when no turn fits.
inline bool turns_into_limits(double& v, double lo, double hi, double ref) noexcept {
  const double kmin = std::ceil((lo - kLimitTol - v) / kTwoPi);
  const double kmax = std::floor((hi + kLimitTol - v) / kTwoPi);
  if (kmin > kmax) return false;
  v += std::max(kmin, std::min(kmax, std::round((ref - v) / kTwoPi))) * kTwoPi;
  return true;
}

}  // namespace elmcal::detail
