// plan_poses(): one concept, the measurement planner -- the identification Jacobian of the pool
// screened by the identification's rule, the coverage cells of the joint-error series, the greedy
// design and its exchange passes under the criterion, the smallest plan reaching a target error, and
// what the plan predicts (standard errors, observability, coverage, travel order).
#include <elmcal/calibration/joint_errors.hpp>
#include <elmcal/calibration/planning.hpp>
#include <elmcal/core/error.hpp>

#include "parameter_jacobian.hpp"

#include <Eigen/Cholesky>
#include <Eigen/SVD>

#include <algorithm>
#include <functional>
#include <chrono>
#include <cmath>
#include <limits>
#include <sstream>

namespace elmcal {

namespace {

constexpr double kDelta = 1e-6;  // prior information per scaled parameter (one pose brings ~1)

double logdet_plus_identity(const Eigen::Matrix3d& G) {
  const double d = (Eigen::Matrix3d::Identity() + G).determinant();
  return d > 0 ? std::log(d) : -std::numeric_limits<double>::infinity();
}

// Sequential design on the scaled Jacobian Js (3M x r). Kept for every candidate i, from the inverse
// information Minv of the chosen rows: G_i = Js_i Minv Js_i^T and K_i = Js_i Minv W Minv Js_i^T
// (W = the pool's mean information). Adding i raises log det of the information by
// log det(I + G_i) (D-optimal) and lowers the pool's mean prediction variance tr(Minv W) by
// tr((I + G_i)^-1 K_i) (I-optimal). Rank-3 updates on adding and removing a pose: two 3M x r x 3
// products; recompute() refreshes everything from scratch.
class Design {
 public:
  Design(const MatrixX& Js, PlanCriterion criterion)
      : Js_(Js), M_(Js.rows() / 3), r_(Js.cols()), criterion_(criterion), G_(static_cast<std::size_t>(M_)),
        K_(static_cast<std::size_t>(M_)) {
    W_ = MatrixX::Zero(r_, r_);
    for (Eigen::Index i = 0; i < M_; ++i) W_.noalias() += Js_.middleRows(3 * i, 3).transpose() * Js_.middleRows(3 * i, 3);
    W_ /= static_cast<double>(M_);
  }

  Eigen::Index pool() const { return M_; }
  double gain(Eigen::Index i) const {
    const Eigen::Matrix3d A = Eigen::Matrix3d::Identity() + G_[static_cast<std::size_t>(i)];
    if (criterion_ == PlanCriterion::DOptimal) return logdet_plus_identity(G_[static_cast<std::size_t>(i)]);
    return A.inverse().cwiseProduct(K_[static_cast<std::size_t>(i)]).sum();  // tr(A^-1 K), both symmetric
  }
  //! The pool's mean prediction variance in scaled units: tr(Minv W) = mean_i tr(G_i).
  double mean_trace() const { return Minv_.cwiseProduct(W_).sum(); }
  const MatrixX& inverse() const { return Minv_; }

  void recompute(const std::vector<Eigen::Index>& chosen) {
    MatrixX info = kDelta * MatrixX::Identity(r_, r_);
    for (Eigen::Index i : chosen) info.noalias() += Js_.middleRows(3 * i, 3).transpose() * Js_.middleRows(3 * i, 3);
    Minv_ = info.ldlt().solve(MatrixX::Identity(r_, r_));
    const MatrixX JM = Js_ * Minv_;
    const MatrixX JH = JM * W_ * Minv_;
    for (Eigen::Index i = 0; i < M_; ++i) {
      G_[static_cast<std::size_t>(i)] = JM.middleRows(3 * i, 3) * Js_.middleRows(3 * i, 3).transpose();
      K_[static_cast<std::size_t>(i)] = JH.middleRows(3 * i, 3) * Js_.middleRows(3 * i, 3).transpose();
    }
    refreshed_at_ = mean_trace();
  }
  void add(Eigen::Index s) { update(s, +1); }
  void remove(Eigen::Index s) { update(s, -1); }
  //! True when the prediction variance fell far since the last recompute (the rank-3 updates then
  //! subtract large numbers: refresh).
  bool stale() const { return mean_trace() < 1e-3 * refreshed_at_; }

 private:
  // sign +1: Minv <- (M + Js_s^T Js_s)^-1, -1: (M - Js_s^T Js_s)^-1 (Woodbury, rank 3).
  void update(Eigen::Index s, int sign) {
    const MatrixX U = Minv_ * Js_.middleRows(3 * s, 3).transpose();  // r x 3
    const Eigen::Matrix3d A = Eigen::Matrix3d::Identity() + sign * G_[static_cast<std::size_t>(s)];
    const Eigen::Matrix3d Ainv = A.inverse();
    const MatrixX WU = W_ * U;
    const Eigen::Matrix3d S = U.transpose() * WU;
    const MatrixX B = Js_ * U;              // Js_i U
    const MatrixX C = Js_ * (Minv_ * WU);   // Js_i Minv W U
    for (Eigen::Index i = 0; i < M_; ++i) {
      const Eigen::Matrix3d Bi = B.middleRows<3>(3 * i), Ci = C.middleRows<3>(3 * i);
      const Eigen::Matrix3d BA = Bi * Ainv;
      G_[static_cast<std::size_t>(i)].noalias() -= sign * (BA * Bi.transpose());
      const Eigen::Matrix3d X = BA * Ci.transpose();
      K_[static_cast<std::size_t>(i)] += -sign * (X + X.transpose()) + BA * S * BA.transpose();
    }
    Minv_.noalias() -= sign * (U * Ainv * U.transpose());
  }

  const MatrixX& Js_;
  Eigen::Index M_, r_;
  PlanCriterion criterion_;
  MatrixX W_, Minv_;
  std::vector<Eigen::Matrix3d> G_, K_;
  double refreshed_at_ = 0;
};

// Joint-range cells of the pool: cell[j][i] for each covered joint j, -1 where not covered.
struct Cells {
  std::vector<int> joints;              // joint indices with cells
  std::vector<std::vector<int>> cell;   // [joint slot][pool row]
  std::vector<std::vector<int>> count;  // [joint slot][cell]: chosen poses in it
  std::vector<std::vector<char>> reachable;  // [joint slot][cell]: the pool has a pose there
  std::vector<double> lo, hi;

  int new_cells(Eigen::Index i) const {
    int n = 0;
    for (std::size_t s = 0; s < joints.size(); ++s) n += count[s][static_cast<std::size_t>(cell[s][static_cast<std::size_t>(i)])] == 0;
    return n;
  }
  bool removable(Eigen::Index i) const {  // every cell of i keeps another chosen pose
    for (std::size_t s = 0; s < joints.size(); ++s)
      if (count[s][static_cast<std::size_t>(cell[s][static_cast<std::size_t>(i)])] < 2) return false;
    return true;
  }
  void change(Eigen::Index i, int d) {
    for (std::size_t s = 0; s < joints.size(); ++s) count[s][static_cast<std::size_t>(cell[s][static_cast<std::size_t>(i)])] += d;
  }
  int uncovered() const {
    int n = 0;
    for (std::size_t s = 0; s < joints.size(); ++s)
      for (std::size_t c = 0; c < count[s].size(); ++c) n += reachable[s][c] && count[s][c] == 0;
    return n;
  }
};

Cells make_cells(const RobotModel& robot, const Eigen::Ref<const MatrixX>& Q, int harmonics) {
  Cells c;
  if (harmonics <= 0) return c;
  const double width = JointErrorOptions{}.coverage_periods * 2.0 * M_PI / harmonics;
  for (int j = 0; j < robot.dof(); ++j) {
    if (robot.joint(j).type == JointType::Prismatic) continue;
    const double lo = Q.col(j).minCoeff(), hi = Q.col(j).maxCoeff();
    if (hi - lo < 1e-9) continue;
    const int n = static_cast<int>(std::floor((hi - lo) / width)) + 1;
    std::vector<int> cell(static_cast<std::size_t>(Q.rows()));
    std::vector<char> reach(static_cast<std::size_t>(n), 0);
    for (Eigen::Index i = 0; i < Q.rows(); ++i) {
      const int k = std::min(n - 1, static_cast<int>(std::floor((Q(i, j) - lo) / width)));
      cell[static_cast<std::size_t>(i)] = k;
      reach[static_cast<std::size_t>(k)] = 1;
    }
    c.joints.push_back(j);
    c.cell.push_back(std::move(cell));
    c.count.emplace_back(static_cast<std::size_t>(n), 0);
    c.reachable.push_back(std::move(reach));
    c.lo.push_back(lo);
    c.hi.push_back(hi);
  }
  return c;
}

// Greedy selection of n poses: coverage first (at most `coverage_budget` poses, the most new cells,
// ties by information), then information. `by_n` (optional) gets the mean trace after each pose;
// the selection stops early once it is at most `stop_trace` with at least `min_n` poses.
using Progress = std::function<void(const std::string&, double)>;

std::vector<Eigen::Index> greedy(Design& design, Cells& cells, int n, int coverage_budget, std::vector<double>* by_n,
                                 double stop_trace = -1, int min_n = 0, const Progress* progress = nullptr) {
  const Eigen::Index M = design.pool();
  std::vector<char> taken(static_cast<std::size_t>(M), 0);
  std::vector<Eigen::Index> chosen;
  design.recompute(chosen);
  for (int k = 0; k < n; ++k) {
    if (progress && *progress) (*progress)("choosing poses", static_cast<double>(k) / n);
    const bool cover = k < coverage_budget && cells.uncovered() > 0;
    Eigen::Index best = -1;
    int best_cells = -1;
    double best_gain = -std::numeric_limits<double>::infinity();
    for (Eigen::Index i = 0; i < M; ++i) {
      if (taken[static_cast<std::size_t>(i)]) continue;
      const int nc = cover ? cells.new_cells(i) : 0;
      const double g = design.gain(i);
      if (nc > best_cells || (nc == best_cells && g > best_gain)) best = i, best_cells = nc, best_gain = g;
    }
    taken[static_cast<std::size_t>(best)] = 1;
    chosen.push_back(best);
    cells.change(best, +1);
    design.add(best);
    if ((k + 1) % 25 == 0 || design.stale()) design.recompute(chosen);
    if (by_n) {
      by_n->push_back(design.mean_trace());
      if (k + 1 >= min_n && by_n->back() <= stop_trace) break;
    }
  }
  design.recompute(chosen);
  return chosen;
}

// Exchange refinement: a chosen pose whose cells stay covered without it is replaced by the
// candidate that adds the most information in its place, when that beats it.
void exchange(Design& design, Cells& cells, std::vector<Eigen::Index>& chosen, int passes, const Progress* progress = nullptr) {
  const Eigen::Index M = design.pool();
  std::vector<char> taken(static_cast<std::size_t>(M), 0);
  for (Eigen::Index i : chosen) taken[static_cast<std::size_t>(i)] = 1;
  for (int pass = 0; pass < passes; ++pass) {
    int swaps = 0;
    std::size_t done = 0;
    for (auto& s : chosen) {
      if (progress && *progress) (*progress)("exchange", static_cast<double>(done++) / static_cast<double>(chosen.size()));
      if (!cells.removable(s)) continue;
      design.remove(s);
      cells.change(s, -1);
      const double keep = design.gain(s);
      Eigen::Index best = s;
      double best_gain = keep * (1 + 1e-9) + 1e-12;
      for (Eigen::Index i = 0; i < M; ++i)
        if (!taken[static_cast<std::size_t>(i)] && design.gain(i) > best_gain) best = i, best_gain = design.gain(i);
      if (best != s) {
        taken[static_cast<std::size_t>(s)] = 0;
        taken[static_cast<std::size_t>(best)] = 1;
        s = best;
        ++swaps;
      }
      design.add(s);
      cells.change(s, +1);
      if (design.stale()) design.recompute(chosen);
    }
    design.recompute(chosen);
    if (swaps == 0) break;
  }
}

// Travel between two configurations: the largest joint move (joints move together), over the joints
// of `mask` (all when empty); the visiting order compares moves with a prismatic joint's metre counted
// as a revolute joint's radian (as at 1 m/s against 1 rad/s).
double travel(const Eigen::Ref<const MatrixX>& Q, Eigen::Index a, Eigen::Index b, const std::vector<bool>& mask = {}) {
  double m = 0;
  for (Eigen::Index j = 0; j < Q.cols(); ++j)
    if (mask.empty() || mask[static_cast<std::size_t>(j)]) m = std::max(m, std::abs(Q(a, j) - Q(b, j)));
  return m;
}

// Visiting order: nearest neighbour from the chosen pose nearest the pool's first row, then 2-opt.
// `prismatic` (per joint) splits the travel of the order into the revolute joints' [rad] and the
// prismatic ones' [m].
std::vector<Eigen::Index> order_for_travel(const Eigen::Ref<const MatrixX>& Q, std::vector<Eigen::Index> chosen,
                                           const std::vector<bool>& prismatic, double& total_rad, double& total_m) {
  const std::size_t n = chosen.size();
  MatrixX D(static_cast<Eigen::Index>(n), static_cast<Eigen::Index>(n));
  for (std::size_t a = 0; a < n; ++a)
    for (std::size_t b = 0; b < n; ++b)
      D(static_cast<Eigen::Index>(a), static_cast<Eigen::Index>(b)) = travel(Q, chosen[a], chosen[b]);
  std::vector<std::size_t> tour;
  std::vector<char> used(n, 0);
  std::size_t cur = 0;
  for (std::size_t a = 1; a < n; ++a)
    if (travel(Q, chosen[a], 0) < travel(Q, chosen[cur], 0)) cur = a;
  for (std::size_t k = 0; k < n; ++k) {
    tour.push_back(cur);
    used[cur] = 1;
    std::size_t next = n;
    for (std::size_t b = 0; b < n; ++b)
      if (!used[b] && (next == n || D(static_cast<Eigen::Index>(cur), static_cast<Eigen::Index>(b)) <
                                        D(static_cast<Eigen::Index>(cur), static_cast<Eigen::Index>(next))))
        next = b;
    cur = next;
  }
  auto d = [&](std::size_t a, std::size_t b) { return D(static_cast<Eigen::Index>(tour[a]), static_cast<Eigen::Index>(tour[b])); };
  for (int pass = 0; pass < 50; ++pass) {  // 2-opt on the open path
    bool better = false;
    for (std::size_t i = 0; i + 2 < n; ++i)
      for (std::size_t j = i + 2; j < n; ++j) {
        const double before = d(i, i + 1) + (j + 1 < n ? d(j, j + 1) : 0.0);
        const double after = d(i, j) + (j + 1 < n ? d(i + 1, j + 1) : 0.0);
        if (after < before - 1e-12) {
          std::reverse(tour.begin() + static_cast<std::ptrdiff_t>(i + 1), tour.begin() + static_cast<std::ptrdiff_t>(j + 1));
          better = true;
        }
      }
    if (!better) break;
  }
  std::vector<bool> revolute(prismatic.size());
  for (std::size_t j = 0; j < prismatic.size(); ++j) revolute[j] = !prismatic[j];
  total_rad = total_m = 0;
  for (std::size_t k = 1; k < n; ++k) {
    const Eigen::Index a = chosen[tour[k - 1]], b = chosen[tour[k]];
    if (std::find(revolute.begin(), revolute.end(), true) != revolute.end()) total_rad += travel(Q, a, b, revolute);
    if (std::find(prismatic.begin(), prismatic.end(), true) != prismatic.end()) total_m += travel(Q, a, b, prismatic);
  }
  std::vector<Eigen::Index> out;
  for (std::size_t k : tour) out.push_back(chosen[k]);
  return out;
}

// The identified columns of ij.J scaled to RMS 1 per pose over the pool (one pose brings about 1 of
// information per parameter); `scale` gets the factors.
MatrixX scaled_columns(const IdentificationJacobian& ij, Eigen::VectorXd& scale) {
  const Eigen::Index M = ij.J.rows() / 3, r = static_cast<Eigen::Index>(ij.identified.size());
  scale.resize(r);
  MatrixX Js(ij.J.rows(), r);
  for (Eigen::Index c = 0; c < r; ++c) {
    const auto col = ij.J.col(ij.identified[static_cast<std::size_t>(c)]);
    scale[c] = std::max(col.norm(), 1e-300) / std::sqrt(static_cast<double>(M));
    Js.col(c) = col / scale[c];
  }
  return Js;
}

// The planner's typical deviation of a parameter of `unit` (m, rad, ratio), and a value as messages show it.
double prior(const IdentificationOptions& io, const std::string& unit) {
  return unit == "rad" ? io.prior_angle_rad : unit == "ratio" ? io.prior_scale : io.prior_length_m;
}
std::string shown(double v, const std::string& unit) {
  std::ostringstream os;
  os.precision(3);
  os << detail::shown_value(v, unit) << detail::shown_unit(unit);
  return os.str();
}

// identify()'s rule before measuring: a parameter is kept when it would lower the predicted error, its
// t-ratio above min_t_ratio, with a typical deviation (prior_length_m, prior_angle_rad) for its value
// and the standard error predicted from n poses like the pool's; one whose correlation with another
// exceeds max_abs_correlation is left out too (named, with the reason), the worst first.
void screen_by_bounds(IdentificationJacobian& ij, const PlanOptions& o, int n) {
  const IdentificationOptions& io = o.identification;
  const Eigen::Index M = ij.J.rows() / 3;
  for (int round = 0; round < 64 && !ij.identified.empty(); ++round) {
    Eigen::VectorXd scale;
    const MatrixX Js = scaled_columns(ij, scale);
    const Eigen::Index r = Js.cols();
    MatrixX W = Js.transpose() * Js / static_cast<double>(M);
    W.diagonal().array() += kDelta;
    const MatrixX Winv = W.ldlt().solve(MatrixX::Identity(r, r));
    auto ratio = [&](Eigen::Index c, double& std_si) {
      const ParamEstimate& pe = ij.params[static_cast<std::size_t>(ij.identified[static_cast<std::size_t>(c)])];
      std_si = o.noise_m * std::sqrt(std::max(0.0, Winv(c, c)) / n) / scale[c];
      return std_si * io.min_t_ratio / prior(io, pe.unit);
    };
    Eigen::Index worst = -1;
    double worst_ratio = 1.0, std_si = 0;
    std::ostringstream why;
    why.precision(3);
    for (Eigen::Index c = 0; c < r; ++c) {
      double sd = 0;
      const double q = ratio(c, sd);
      if (q > worst_ratio) worst = c, worst_ratio = q, std_si = sd;
    }
    if (worst >= 0) {
      const std::string& unit = ij.params[static_cast<std::size_t>(ij.identified[static_cast<std::size_t>(worst)])].unit;
      why << "would not lower the predicted error from " << n << " such poses: predicted standard error "
          << shown(std_si, unit) << " against a typical deviation of " << shown(prior(io, unit), unit)
          << " (t = " << io.min_t_ratio / worst_ratio << " < " << io.min_t_ratio << ")";
    } else {
      double top = io.max_abs_correlation;
      for (Eigen::Index a = 0; a < r; ++a)
        for (Eigen::Index b = a + 1; b < r; ++b) {
          const double c = Winv(a, b) / std::sqrt(Winv(a, a) * Winv(b, b));
          if (std::abs(c) > top) {
            double sa = 0, sb = 0;
            top = std::abs(c);
            const bool drop_a = ratio(a, sa) >= ratio(b, sb);
            worst = drop_a ? a : b;
            why.str("");
            why << "not identifiable from these poses: correlated " << c << " with "
                << ij.params[static_cast<std::size_t>(ij.identified[static_cast<std::size_t>(drop_a ? b : a)])].name;
          }
        }
    }
    if (worst < 0) break;
    ParamEstimate& pe = ij.params[static_cast<std::size_t>(ij.identified[static_cast<std::size_t>(worst)])];
    pe.identified = false;
    pe.reason = why.str();
    ij.identified.erase(ij.identified.begin() + worst);
  }
  ij.rank = static_cast<int>(ij.identified.size());
}

void check_options(const PlanOptions& o, Eigen::Index pool) {
  auto bad = [](const std::string& what) { throw InputError("plan: " + what); };
  if (o.poses < 0) bad("poses must be >= 0, got " + std::to_string(o.poses));
  if (o.poses > pool)
    bad(std::to_string(o.poses) + " poses asked for, but the pool holds only " + std::to_string(pool));
  if (o.poses == 0 && !(o.target_m > 0 && std::isfinite(o.target_m)))
    bad("give a number of poses or a target error > 0");
  if (!(o.noise_m > 0 && std::isfinite(o.noise_m))) bad("the measurement noise must be finite and > 0");
  if (o.harmonics < 0 || o.harmonics > 1024) bad("harmonics must be within 0..1024, got " + std::to_string(o.harmonics));
  if (!(o.coverage_share >= 0 && o.coverage_share <= 1)) bad("coverage_share must be within 0..1");
  if (o.exchange_passes < 0) bad("exchange_passes must be >= 0");
  if (o.reregister_poses != 0 && (o.reregister_poses < 3 || o.reregister_poses > 1000000)) bad("reregister_poses must be 0 or in 3..1000000");
  if (o.max_poses < 0) bad("max_poses must be >= 0");
}

void check_pool(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q) {
  if (Q.rows() == 0) throw InputError("plan: the pool of candidate poses is empty");
  if (Q.cols() != nominal.dof())
    throw InputError("plan: expected " + std::to_string(nominal.dof()) + " joint columns, got " + std::to_string(Q.cols()));
  if (!Q.allFinite()) throw InputError("plan: the pool has non-finite joints");
  for (Eigen::Index i = 0; i < Q.rows(); ++i)
    if (!nominal.within_limits(Q.row(i).transpose(), 1e-9))
      throw InputError("plan: pool pose " + std::to_string(i + 1) + " lies outside the joint limits of '" +
                       nominal.name() + "'");
}

// The observability of the chosen set, scaled by its own columns (as identify() reports it).
void observability(const IdentificationJacobian& ij, const std::vector<Eigen::Index>& chosen, PlanResult& res) {
  const Eigen::Index r = static_cast<Eigen::Index>(ij.identified.size());
  MatrixX Jc(3 * static_cast<Eigen::Index>(chosen.size()), r);
  for (std::size_t k = 0; k < chosen.size(); ++k)
    for (Eigen::Index c = 0; c < r; ++c)
      Jc.block<3, 1>(3 * static_cast<Eigen::Index>(k), c) = ij.J.block<3, 1>(3 * chosen[k], ij.identified[static_cast<std::size_t>(c)]);
  for (Eigen::Index c = 0; c < r; ++c) Jc.col(c) /= std::max(Jc.col(c).norm(), 1e-300);
  const Eigen::VectorXd sv = Eigen::JacobiSVD<MatrixX>(Jc).singularValues();
  res.observability_index = std::exp(sv.array().max(1e-300).log().mean()) / std::sqrt(static_cast<double>(chosen.size()));
  res.condition_number = sv[0] / std::max(sv[sv.size() - 1], 1e-300);
}

// Per joint with cells: the cells reachable and covered, and the widest stretch between neighbouring
// chosen angles (or the range's ends) less the pool's own widest hole inside it: a gap where the pool
// has poses to offer.
std::vector<PlanCoverage> coverage_of(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q, const Cells& cells,
                                      const std::vector<Eigen::Index>& chosen) {
  const Eigen::Index M = Q.rows();
  std::vector<PlanCoverage> out;
  for (std::size_t s = 0; s < cells.joints.size(); ++s) {
    PlanCoverage pc;
    pc.joint = nominal.joint(cells.joints[s]).joint_name;
    for (std::size_t c = 0; c < cells.count[s].size(); ++c) {
      pc.cells += cells.reachable[s][c];
      pc.covered += cells.reachable[s][c] && cells.count[s][c] > 0;
    }
    // the widest stretch between neighbouring chosen angles (or the range's ends) less the pool's own
    // widest hole inside it: a gap where the pool has poses to offer
    std::vector<double> v{cells.lo[s]}, pool_angles(static_cast<std::size_t>(M));
    for (Eigen::Index i : chosen) v.push_back(Q(i, cells.joints[s]));
    v.push_back(cells.hi[s]);
    for (Eigen::Index i = 0; i < M; ++i) pool_angles[static_cast<std::size_t>(i)] = Q(i, cells.joints[s]);
    std::sort(v.begin(), v.end());
    std::sort(pool_angles.begin(), pool_angles.end());
    for (std::size_t k = 1; k < v.size(); ++k) {
      auto a = std::lower_bound(pool_angles.begin(), pool_angles.end(), v[k - 1]);
      const auto b = std::upper_bound(a, pool_angles.end(), v[k]);
      double hole = 0;
      for (auto it = a; it != b && std::next(it) != b; ++it) hole = std::max(hole, *std::next(it) - *it);
      pc.max_gap_rad = std::max(pc.max_gap_rad, v[k] - v[k - 1] - hole);
    }
    out.push_back(pc);
  }
  return out;
}

std::string mm(double m) {
  std::ostringstream os;
  os.precision(3);
  os << m * 1e3 << " mm";
  return os.str();
}

// The smallest N whose plan reaches the target (reaches(N)): a bracket from the greedy sequence
// (coverage unbounded, stopped at the target), then bisection on whole plans (each plan's own
// prediction). r: the parameters (fewer poses are no plan); rms_of: the RMS of a mean trace.
int smallest_plan(const MatrixX& Js, Cells cells, const PlanOptions& o, int r, int max_n,
                  const std::function<double(double)>& rms_of, const std::function<bool(int)>& reaches) {
  Design probe(Js, o.criterion);
  std::vector<double> seq;
  const double s2 = o.noise_m * o.noise_m;
  greedy(probe, cells, max_n, max_n, &seq, o.target_m * o.target_m / s2, r, &o.progress);
  int hi = static_cast<int>(seq.size());
  while (!reaches(hi)) {
    if (hi >= max_n)
      throw InputError("plan: no plan of up to " + std::to_string(max_n) + " poses reaches " + mm(o.target_m) +
                       " (predicted " + mm(rms_of(seq.back())) + " with " + std::to_string(seq.size()) +
                       "); measure with less noise, allow more poses or aim higher");
    hi = std::min(max_n, hi + std::max(1, hi / 4));
  }
  int lo = r - 1;
  while (hi - lo > 1) {
    const int mid = lo + (hi - lo) / 2;
    (reaches(mid) ? hi : lo) = mid;
  }
  return hi;
}

}  // namespace

PlanResult plan_poses(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q, const Transform& T_meas_base,
                      const Vector3& p_tip, const PlanOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  check_pool(nominal, Q);
  check_options(o, Q.rows());

  IdentificationJacobian ij = identification_jacobian(nominal, Q, T_meas_base, p_tip, o.identification);
  const Eigen::Index M = Q.rows();
  screen_by_bounds(ij, o, o.poses > 0 ? o.poses : static_cast<int>(2 * ij.identified.size()));
  const Eigen::Index r = static_cast<Eigen::Index>(ij.identified.size());
  if (r == 0) throw InputError("plan: the pool identifies no parameter");
  Eigen::VectorXd scale;
  const MatrixX Js = scaled_columns(ij, scale);
  const double s2 = o.noise_m * o.noise_m;
  auto rms_of = [&](double mean_trace) {
    return mean_trace > 1e3 * static_cast<double>(r) ? std::numeric_limits<double>::infinity() : std::sqrt(s2 * mean_trace);
  };
  const int max_n = static_cast<int>(o.max_poses > 0 ? std::min<Eigen::Index>(o.max_poses, M) : std::min<Eigen::Index>(M, 2000));

  // One plan of n poses: coverage first (at most coverage_share x n), the criterion, exchange.
  struct Run {
    std::vector<Eigen::Index> chosen;
    std::vector<double> by_n;
    Cells cells;
    double mean_trace = 0;
  };
  auto run = [&](int n, Design& design) {
    Run out;
    out.cells = make_cells(nominal, Q, o.harmonics);
    out.chosen = greedy(design, out.cells, n, static_cast<int>(std::floor(o.coverage_share * n)), &out.by_n, -1, 0,
                        &o.progress);
    exchange(design, out.cells, out.chosen, o.exchange_passes, &o.progress);
    out.mean_trace = design.mean_trace();
    return out;
  };
  const int n = o.poses > 0 ? o.poses
                            : smallest_plan(Js, Cells(make_cells(nominal, Q, o.harmonics)), o, static_cast<int>(r), max_n,
                                            rms_of, [&](int k) {
                                              Design d(Js, o.criterion);
                                              return rms_of(run(k, d).mean_trace) <= o.target_m;
                                            });
  if (n < r)
    throw InputError("plan: " + std::to_string(n) + " poses are fewer than the " + std::to_string(r) +
                     " parameters the pool identifies; plan at least " + std::to_string(r));

  PlanResult res;
  Design design(Js, o.criterion);
  Run best = run(n, design);
  std::vector<Eigen::Index>& chosen = best.chosen;
  Cells& cells = best.cells;
  for (double t : best.by_n) res.predicted_rms_by_n_m.push_back(rms_of(t));

  // Prediction: Cov = noise^2 (Js_S^T Js_S)^-1 in scaled units.
  res.params = ij.params;
  res.rank = static_cast<int>(r);
  const MatrixX& Minv = design.inverse();
  for (Eigen::Index c = 0; c < r; ++c) {
    ParamEstimate& pe = res.params[static_cast<std::size_t>(ij.identified[static_cast<std::size_t>(c)])];
    pe.std = o.noise_m * std::sqrt(std::max(0.0, Minv(c, c))) / scale[c];
  }
  res.predicted_rms_m = rms_of(design.mean_trace());
  res.predicted_measured_rms_m = std::sqrt(res.predicted_rms_m * res.predicted_rms_m + 3 * s2);
  if (o.reregister_poses > 0)
    res.predicted_reregistered_rms_m = std::sqrt(res.predicted_measured_rms_m * res.predicted_measured_rms_m +
                                                 6.0 * s2 / static_cast<double>(o.reregister_poses));
  observability(ij, chosen, res);
  res.coverage = coverage_of(nominal, Q, cells, chosen);
  std::vector<bool> prismatic(static_cast<std::size_t>(nominal.dof()));
  for (int j = 0; j < nominal.dof(); ++j) prismatic[static_cast<std::size_t>(j)] = nominal.joint(j).type == JointType::Prismatic;
  res.selected = order_for_travel(Q, chosen, prismatic, res.travel_rad, res.travel_m);
  res.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

}  // namespace elmcal
