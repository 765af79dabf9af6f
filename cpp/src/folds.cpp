// CV folds: random k-fold partitions (interpolation) and blocked ones (extrapolation: a joint's range
// half, a gravity load's half, a workspace half or cluster, a joint-space cluster).
#include <elmcal/calibration/folds.hpp>
#include <elmcal/core/error.hpp>

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <limits>
#include <numeric>
#include <random>

namespace elmcal {

namespace {

// k-means of the rows `rows` of X: farthest-point start (deterministic), 20 Lloyd iterations.
std::vector<int> kmeans(const MatrixX& X, const std::vector<Eigen::Index>& rows, int clusters) {
  const std::size_t n = rows.size();
  std::vector<VectorX> c{VectorX(X.row(rows[0]).transpose())};
  while (static_cast<int>(c.size()) < clusters) {
    double best = -1;
    VectorX far = c[0];
    for (Eigen::Index i : rows) {
      double dmin = std::numeric_limits<double>::infinity();
      for (const auto& x : c) dmin = std::min(dmin, (VectorX(X.row(i).transpose()) - x).squaredNorm());
      if (dmin > best) {
        best = dmin;
        far = X.row(i).transpose();
      }
    }
    c.push_back(far);
  }
  std::vector<int> lab(n, 0);
  for (int it = 0; it < 20; ++it) {
    for (std::size_t k = 0; k < n; ++k) {
      double best = std::numeric_limits<double>::infinity();
      for (int q = 0; q < clusters; ++q) {
        const double dd = (VectorX(X.row(rows[k]).transpose()) - c[static_cast<std::size_t>(q)]).squaredNorm();
        if (dd < best) {
          best = dd;
          lab[k] = q;
        }
      }
    }
    std::vector<VectorX> s(static_cast<std::size_t>(clusters), VectorX::Zero(X.cols()));
    std::vector<int> cnt(static_cast<std::size_t>(clusters), 0);
    for (std::size_t k = 0; k < n; ++k) {
      s[static_cast<std::size_t>(lab[k])] += X.row(rows[k]).transpose();
      ++cnt[static_cast<std::size_t>(lab[k])];
    }
    for (int q = 0; q < clusters; ++q)
      if (cnt[static_cast<std::size_t>(q)]) c[static_cast<std::size_t>(q)] = s[static_cast<std::size_t>(q)] / cnt[static_cast<std::size_t>(q)];
  }
  return lab;
}

}  // namespace

std::vector<CvFold> random_folds(Eigen::Index N, int k, std::uint64_t seed) {
  if (k < 2 || N < k) throw InputError("random folds: need 2 <= k <= N, got k = " + std::to_string(k) + ", N = " + std::to_string(N));
  std::vector<Eigen::Index> perm(static_cast<std::size_t>(N));
  std::iota(perm.begin(), perm.end(), 0);
  std::mt19937_64 rng(seed);
  std::shuffle(perm.begin(), perm.end(), rng);
  std::vector<int> fold(static_cast<std::size_t>(N));
  for (Eigen::Index r = 0; r < N; ++r) fold[static_cast<std::size_t>(perm[static_cast<std::size_t>(r)])] = static_cast<int>(r * k / N);
  std::vector<CvFold> out(static_cast<std::size_t>(k));
  for (int f = 0; f < k; ++f) out[static_cast<std::size_t>(f)].name = "random " + std::to_string(f + 1) + "/" + std::to_string(k);
  for (Eigen::Index i = 0; i < N; ++i)
    for (int f = 0; f < k; ++f) (fold[static_cast<std::size_t>(i)] == f ? out[static_cast<std::size_t>(f)].test : out[static_cast<std::size_t>(f)].train).push_back(i);
  return out;
}

namespace {

// The two sides of the median of v (one value per row): "<what> lower half" and "upper half", one
// partition, when each side has min_block rows.
void add_halves(const std::vector<Eigen::Index>& rows, const std::vector<double>& v, std::size_t min_block,
                const std::string& what, int& part, std::vector<CvFold>& out) {
  const std::size_t n = rows.size();
  std::vector<double> s = v;
  std::nth_element(s.begin(), s.begin() + static_cast<std::ptrdiff_t>(n / 2), s.end());
  const double med = s[n / 2];
  CvFold lo, hi;
  for (std::size_t k = 0; k < n; ++k) {
    (v[k] < med ? lo.test : hi.test).push_back(rows[k]);
    (v[k] < med ? hi.train : lo.train).push_back(rows[k]);
  }
  if (lo.test.size() < min_block || hi.test.size() < min_block) return;
  lo.name = what + " lower half";
  hi.name = what + " upper half";
  for (CvFold* f : {&lo, &hi}) {
    f->partition = part;
    f->blocked = true;
    out.push_back(std::move(*f));
  }
  ++part;
}

// Leave one cluster out (k-means of X's rows): one partition, the clusters of min_block rows.
void add_clusters(const MatrixX& X, const std::vector<Eigen::Index>& rows, int clusters, std::size_t min_block,
                  const std::string& what, int& part, std::vector<CvFold>& out) {
  const std::vector<int> lab = kmeans(X, rows, clusters);
  std::vector<CvFold> cf(static_cast<std::size_t>(clusters));
  for (std::size_t k = 0; k < rows.size(); ++k)
    for (int q = 0; q < clusters; ++q) (lab[k] == q ? cf[static_cast<std::size_t>(q)].test : cf[static_cast<std::size_t>(q)].train).push_back(rows[k]);
  bool any = false;
  for (int q = 0; q < clusters; ++q) {
    CvFold& f = cf[static_cast<std::size_t>(q)];
    if (f.test.size() < min_block || f.train.size() < min_block) continue;
    f.name = what + " cluster " + std::to_string(q + 1) + "/" + std::to_string(clusters);
    f.partition = part;
    f.blocked = true;
    out.push_back(std::move(f));
    any = true;
  }
  if (any) ++part;
}

}  // namespace

std::vector<CvFold> blocked_folds(const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P,
                                  double min_range_rad, int clusters, int max_rows, int first_partition,
                                  const PoseLoads* loads) {
  const Eigen::Index N = Q.rows();
  if (P.rows() != N || P.cols() != 3) throw InputError("blocked folds: points must be N x 3");
  if (loads && (loads->values.rows() != N || loads->names.size() != static_cast<std::size_t>(loads->values.cols())))
    throw InputError("blocked folds: the gravity loads must have one row per pose and one name per column");
  std::vector<Eigen::Index> rows(static_cast<std::size_t>(N));
  std::iota(rows.begin(), rows.end(), 0);
  if (max_rows > 1 && N > max_rows) {
    std::vector<Eigen::Index> s;
    for (int k = 0; k < max_rows; ++k) s.push_back(static_cast<Eigen::Index>(static_cast<double>(k) * static_cast<double>(N - 1) / (max_rows - 1)));
    rows = s;
  }
  const std::size_t n = rows.size();
  std::vector<CvFold> out;
  int part = first_partition;
  const std::size_t min_block = std::max<std::size_t>(12, n / 10);
  auto column = [&](const auto& M, Eigen::Index c) {
    std::vector<double> v;
    for (Eigen::Index i : rows) v.push_back(M(i, c));
    return v;
  };
  // Joint halves: each joint that moves by min_range_rad, the two sides of its median.
  for (Eigen::Index j = 0; j < Q.cols(); ++j) {
    const std::vector<double> v = column(Q, j);
    const auto mm = std::minmax_element(v.begin(), v.end());
    if (*mm.second - *mm.first >= min_range_rad) add_halves(rows, v, min_block, "joint " + std::to_string(j + 1), part, out);
  }
  // Gravity-load halves: each column of `loads` (a joint's gravity torque lever over the poses), the
  // two sides of its median: the loads a compliance was fitted on, and the others.
  if (loads)
    for (Eigen::Index c = 0; c < loads->values.cols(); ++c)
      add_halves(rows, column(loads->values, c), min_block, "gravity load on " + loads->names[static_cast<std::size_t>(c)], part, out);
  // Workspace halves: along each principal axis of the points, the two sides of the median.
  MatrixX X(static_cast<Eigen::Index>(n), 3);
  for (std::size_t k = 0; k < n; ++k) X.row(static_cast<Eigen::Index>(k)) = P.row(rows[k]);
  const MatrixX Xc = X.rowwise() - X.colwise().mean();
  Eigen::SelfAdjointEigenSolver<Matrix3> es(Matrix3(Xc.transpose() * Xc));
  for (int a = 2; a >= 0; --a) {  // the largest spread first
    const VectorX v = Xc * es.eigenvectors().col(a);
    add_halves(rows, std::vector<double>(v.data(), v.data() + v.size()), min_block, "workspace axis " + std::to_string(3 - a), part, out);
  }
  // Clusters of the workspace (the points) and of joint space (the joint vectors): leave one out.
  if (clusters >= 2 && n >= static_cast<std::size_t>(clusters) * min_block) {
    add_clusters(MatrixX(P), rows, clusters, min_block, "workspace", part, out);
    add_clusters(MatrixX(Q), rows, clusters, min_block, "joint-space", part, out);
  }
  return out;
}

}  // namespace elmcal
