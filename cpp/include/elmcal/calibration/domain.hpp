#pragma once
//! \file domain.hpp
//! Where a learned model may be used: the volume it was trained in, and what to
//! do outside it. Learned models never extrapolate silently: outside their
//! domain they are skipped or clamped, and the caller is told.

#include <elmcal/core/types.hpp>

namespace elmcal {

//! What to do with an input outside a learned model's domain.
enum class DomainPolicy {
  Skip,   //!< leave the learned part out (the kinematic part still applies)
  Clamp,  //!< evaluate the learned part at the nearest point of its range
};

//! The volume a model was trained in, in the model's own input units:
//! per-input ranges and the distance to the nearest training sample.
struct Domain {
  Eigen::VectorXd lower, upper;  //!< per-input range (with the margin already applied)
  MatrixX samples;               //!< training inputs, one per row (may be a subsample)
  double max_distance = 0;       //!< max distance to the nearest sample; 0 disables that test
  bool empty() const noexcept { return lower.size() == 0; }
  //! True when x (size = lower.size()) lies inside. noexcept, allocation-free. Fast when the
  //! samples are sorted by their first input (sort_samples(); a Calibration keeps them so).
  bool contains(const double* x) const noexcept;
  //! The share of a learned part to apply at x, in [0, 1]: 1 inside (contains()), falling linearly
  //! to 0 beyond the edge: over kRangeFade of an input's range beyond its limits, and from
  //! max_distance to (1 + kFadeBeyond) max_distance to the nearest sample. A learned part scaled by it
  //! meets the stage it builds on without a jump (DomainPolicy::Skip). noexcept, allocation-free.
  double weight(const double* x) const noexcept;
  static constexpr double kRangeFade = 0.05;
  static constexpr double kFadeBeyond = 0.5;
  //! Sort the samples by their first input (the set is unchanged).
  void sort_samples();
  //! Build from training inputs: ranges widened by `margin` x range (at least `min_margin`, in the
  //! inputs' units), max_distance = `distance_factor` x the 95th percentile of the samples'
  //! nearest-neighbour distances.
  static Domain from_samples(const Eigen::Ref<const MatrixX>& X, double margin = 0.05,
                             double distance_factor = 2.0, double min_margin = 0.0);
};

}  // namespace elmcal
