#pragma once
//! \file folds.hpp
//! Cross-validation folds: random k-fold partitions (they score interpolation) and blocked ones
//! (they score extrapolation: a joint's range half, a gravity load's half, a workspace half or
//! cluster, a joint-space cluster). Every candidate and every cell of a grid is scored on the same folds.

#include <elmcal/core/types.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace elmcal {

//! One CV fold: rows to fit on and rows to score; blocked folds test extrapolation (a joint's
//! range half, a workspace cluster), random folds interpolation.
struct CvFold {
  std::vector<Eigen::Index> train, test;
  int partition = 0;     //!< folds of one partition have disjoint test sets
  bool blocked = false;
  std::string name;      //!< e.g. "random 2/5", "joint 1 upper half", "workspace cluster 3/4"
};

//! The gravity loads of the poses, for blocked folds by load: one column per joint whose gravity
//! torque varies (its lever: the torque of unit masses on the bodies beyond it [m]), named.
struct PoseLoads {
  MatrixX values;                  //!< N x k
  std::vector<std::string> names;  //!< k, e.g. "joint 2"
};

//! Random k-fold partition of N rows (seeded) as CvFolds of partition 0.
std::vector<CvFold> random_folds(Eigen::Index N, int k, std::uint64_t seed);
//! Blocked folds: for each joint with a range of at least `min_range_rad`, its lower and upper
//! half (at the median); for each column of `loads`, its lower and upper half (the gravity loads a
//! compliance saw and those it did not); the workspace's halves along each principal axis of the points P (N x 3);
//! `clusters` workspace clusters (k-means of the points) and as many
//! joint-space clusters (k-means of the joints: configurations never measured together).
//! Rows limited to `max_rows` evenly spaced ones. Partitions numbered from `first_partition`.
std::vector<CvFold> blocked_folds(const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P,
                                  double min_range_rad, int clusters, int max_rows, int first_partition = 1,
                                  const PoseLoads* loads = nullptr);

}  // namespace elmcal
