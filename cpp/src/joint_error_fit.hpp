#pragma once
// Internal to the joint-error fit, between its three rooms: the solve (joint_error_solve.cpp: the
// folds' Grams, one fold's factored system, the non-negative compliance), the term's domain and bounds
// (joint_error_domain.cpp: a series' coverage, the compliance's ranges, the physical bounds, the model
// a solution makes) and the selection (joint_errors.cpp: the CV over cells, eligibility, the choice).
// Not installed.
#include "joint_error_design.hpp"

#include <array>
#include <map>
#include <string>
#include <vector>

namespace elmcal::detail {

// One cell of the grid: which columns, with which ridge.
struct Cell {
  JointErrorParts parts = JointErrorParts::None;
  int K = -1;  // harmonics (-1: none)
  double alpha = 0, alpha_c = 0;
  bool operator==(const Cell& c) const { return parts == c.parts && K == c.K && alpha == c.alpha && alpha_c == c.alpha_c; }
};

// A solution split into what it means: per modelled joint its series, the compliance, and the
// first-stage change fitted with them (the term's: taken off with it where it does not apply).
struct Solution {
  int K = -1;
  std::vector<VectorX> series;  // per modelled joint: 1 + 2K
  VectorX compliance;           // over the design's compliance columns (zeros where unused), >= 0
  VectorX total;                // p
};

//! The empty solution (the first stage alone).
Solution nothing(const Design& d);

//! min 1/2 c'Sc - b'c subject to c >= 0 (S symmetric positive definite, small): Lawson-Hanson's active set.
VectorX nonnegative_qp(const MatrixX& S, const VectorX& b);

// One fold's training system, factored once for every cell: per harmonics alpha the Cholesky factor
// of the free columns at Kmax (the factor of any K is its leading block), the first stage's own.
// `alphas`: each harmonics alpha with the largest K its cells need (the factor's size).
class FoldSystem {
 public:
  FoldSystem(const Design& d, MatrixX G, VectorX b, const std::map<double, int>& alphas, const JointErrorOptions& o);

  //! The cell's solution. Cells of one (K, alpha) share the profiling of the free columns (the
  //! compliance alphas only change a small system): pass the same `cache` for them.
  struct Profile {
    int K = -2;
    double alpha = -1;
    VectorX f;       // A_ff^-1 b_f
    MatrixX Afc, Y;  // A_fc and A_ff^-1 A_fc over the live compliance columns
  };
  Solution solve(const Cell& c, const std::vector<bool>& live_c, Profile& cache) const;

 private:
  // A Cholesky factor whose leading blocks solve the leading systems (LDLT of the whole where it is not SPD).
  struct Factor {
    MatrixX L;
    MatrixX A;  // kept for the fallback
    bool llt = true;
    MatrixX solve(const MatrixX& B, Eigen::Index n) const;
  };
  static void factor(const MatrixX& A, Factor& f);
  const Design& d_;
  MatrixX G_;
  VectorX b_;
  double dh_ = 1, order_penalty_ = 1;
  Factor fs_;
  std::map<double, Factor> free_;
};

// The Grams of the folds. Per partition its universe (training + test rows): the test Grams, all but
// the last where the universe's Gram is already known and the tests tile it (the last is the rest),
// the universe's own where the tests do not tile it. A fold's training Gram is its universe's minus
// its test Gram. Folds of a partition must share their rows, training and test apart (InputError).
class FoldGrams {
 public:
  FoldGrams(const Design& d, const std::vector<CvFold>& folds, Eigen::Index N, int threads);
  FoldGrams(const FoldGrams&) = delete;
  FoldGrams& operator=(const FoldGrams&) = delete;
  //! The training Gram of fold fi (its test Gram freed: once per fold).
  MatrixX training(std::size_t fi);
  //! The Gram of all rows, if a universe was all of them (else empty).
  MatrixX& all() { return all_; }

 private:
  struct Part {
    std::vector<std::size_t> members;
    std::vector<Eigen::Index> u;
    bool tiles = false;
    int source = -1;  // index of the partition whose universe Gram this one shares (-1: its own)
    MatrixX Gu;
  };
  void plan(const std::vector<CvFold>& folds);
  void compute(const Design& d, const std::vector<CvFold>& folds, int threads);
  void combine(Eigen::Index N);
  std::vector<Part> parts_;
  std::vector<MatrixX> test_;
  std::vector<const MatrixX*> universe_of_;
  MatrixX all_;
};

using Intervals = std::vector<std::array<double, 2>>;

//! Coverage of a series with K harmonics: within h(K) of a sample (and its fade: another h(K)).
double coverage_half_width(int K, const JointErrorOptions& o);
//! Coverage of each modelled joint from rows (at half-width h).
std::vector<Intervals> coverage(const Design& d, const Eigen::Ref<const MatrixX>& Q, const std::vector<Eigen::Index>& rows,
                                double h);
//! Per joint (and tilt axis) with compliance: the deflections over `rows` [lo, hi] and the fade width.
std::vector<ComplianceRange> compliance_ranges(const Design& d, const VectorX& c, const std::vector<Eigen::Index>& rows,
                                               const JointErrorOptions& o);
//! Per-pose errors of a solution on the test rows of a fold (residuals Rf), with the domain rules of
//! the model fitted on the fold's training rows: the term applies with the smallest of the weights of
//! its series' coverage (and fade) and of its compliance's ranges, its first-stage change with it.
void test_errors(const Design& d, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& Rf,
                 const std::vector<Eigen::Index>& test, const Solution& s, const std::vector<Intervals>& cov, double fade,
                 const std::vector<ComplianceRange>& ranges, std::vector<double>& e);
//! The compliance's largest deflection of the measured point on the rows [m].
double compliance_on_rows(const Design& d, const VectorX& c, const std::vector<Eigen::Index>& rows);
//! The compliance's largest deflection of the measured point anywhere in the joint space (its lumped
//! masses >= 0 at their largest levers at once) [m]: a bound.
double compliance_bound(const Design& d, const VectorX& c);
//! The series' largest amplitude over its domain (its coverage and fade) [rad], from the second harmonic on.
double series_amplitude(const Solution& s, const std::vector<Intervals>& cov, double fade);
//! The model of a solution fitted on `rows`: series with their coverage and fade, the compliance with
//! its ranges, correction and bound.
JointErrorModel model_of(const Design& d, const Solution& s, const Eigen::Ref<const MatrixX>& Q,
                         const std::vector<Eigen::Index>& rows, const JointErrorOptions& o,
                         const std::vector<std::string>& names);

}  // namespace elmcal::detail
