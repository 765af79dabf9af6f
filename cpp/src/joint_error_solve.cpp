// The joint-error fit's solve: the folds' Grams (computed once where folds share rows, on both
// cores), one fold's training system factored once for every cell (per
// harmonics alpha one Cholesky factor of the free columns at the largest K serves every K: its leading
// blocks), the compliance's lumped masses non-negative on the Schur complement of the free columns by
// active set, for every compliance alpha at the cost of a small system.
#include "joint_error_fit.hpp"
#include "parallel.hpp"

#include <elmcal/core/error.hpp>

#include <Eigen/Cholesky>

#include <algorithm>
#include <cmath>
#include <string>

namespace elmcal::detail {

Solution nothing(const Design& d) {
  Solution s;
  s.compliance = VectorX::Zero(d.nc());
  s.total = VectorX::Zero(d.p);
  return s;
}

VectorX nonnegative_qp(const MatrixX& S, const VectorX& b) {
  const Eigen::Index n = b.size();
  VectorX c = VectorX::Zero(n);
  std::vector<bool> free(static_cast<std::size_t>(n), false);
  const double tol = 1e-12 * std::max(b.cwiseAbs().maxCoeff(), 1e-300);
  for (Eigen::Index outer = 0; outer < 3 * n + 3; ++outer) {
    const VectorX g = b - S * c;  // the descent direction's gradient
    Eigen::Index t = -1;
    double best = tol;
    for (Eigen::Index k = 0; k < n; ++k)
      if (!free[static_cast<std::size_t>(k)] && g[k] > best) best = g[k], t = k;
    if (t < 0) break;
    free[static_cast<std::size_t>(t)] = true;
    for (Eigen::Index inner = 0; inner <= n; ++inner) {
      std::vector<Eigen::Index> P;
      for (Eigen::Index k = 0; k < n; ++k)
        if (free[static_cast<std::size_t>(k)]) P.push_back(k);
      MatrixX Spp(static_cast<Eigen::Index>(P.size()), static_cast<Eigen::Index>(P.size()));
      VectorX bp(static_cast<Eigen::Index>(P.size()));
      for (std::size_t a = 0; a < P.size(); ++a) {
        bp[static_cast<Eigen::Index>(a)] = b[P[a]];
        for (std::size_t e = 0; e < P.size(); ++e) Spp(static_cast<Eigen::Index>(a), static_cast<Eigen::Index>(e)) = S(P[a], P[e]);
      }
      const VectorX z = Spp.ldlt().solve(bp);
      if ((z.array() > 0).all()) {
        c.setZero();
        for (std::size_t a = 0; a < P.size(); ++a) c[P[a]] = z[static_cast<Eigen::Index>(a)];
        break;
      }
      double step = 1.0;  // toward z until a free variable reaches 0
      for (std::size_t a = 0; a < P.size(); ++a) {
        const double za = z[static_cast<Eigen::Index>(a)], ca = c[P[a]];
        if (za <= 0 && ca - za > 0) step = std::min(step, ca / (ca - za));
      }
      for (std::size_t a = 0; a < P.size(); ++a) c[P[a]] += step * (z[static_cast<Eigen::Index>(a)] - c[P[a]]);
      for (std::size_t a = 0; a < P.size(); ++a)
        if (c[P[a]] <= 1e-300) {
          c[P[a]] = 0;
          free[static_cast<std::size_t>(P[a])] = false;
        }
    }
  }
  return c;
}


FoldSystem::FoldSystem(const Design& d, MatrixX G, VectorX b, const std::map<double, int>& alphas, const JointErrorOptions& o)
    : d_(d), G_(std::move(G)), b_(std::move(b)), order_penalty_(o.order_penalty) {
  const Eigen::Index p = d.p, nh = d.nh();
  dh_ = nh > 0 ? std::max(G_.diagonal().segment(p, nh).mean(), 1e-300) : 1.0;
  MatrixX A = G_.topLeftCorner(p, p);
  for (Eigen::Index k = 0; k < p; ++k) A(k, k) += 1e-6 * std::max(G_(k, k), 1e-300);
  factor(A, fs_);
  if (nh == 0) return;
  for (const auto& ak : alphas) {
    const double al = ak.first;
    const Eigen::Index n = d.free_cols(ak.second), nhk = n - p;
    MatrixX F = G_.topLeftCorner(n, n);
    for (Eigen::Index k = 0; k < p; ++k) F(k, k) += 1e-6 * std::max(G_(k, k), 1e-300);
    for (Eigen::Index c = 0; c < nhk; ++c) {
      const double kk = static_cast<double>(((c / d.m) + 1) / 2);  // harmonic order of basis element c / m
      F(p + c, p + c) += al * dh_ * std::pow(1.0 + kk * kk, order_penalty_);
    }
    factor(F, free_[al]);
  }
}

Solution FoldSystem::solve(const Cell& c, const std::vector<bool>& live_c, Profile& cache) const {
  const int K = has_harmonics(c.parts) ? c.K : -1;
  const Eigen::Index n = d_.free_cols(K), p = d_.p;
  const Factor& L = K < 0 ? fs_ : free_.at(c.alpha);
  const bool hit = cache.K == K && (K < 0 || cache.alpha == c.alpha);
  if (!hit) {
    cache = Profile{};
    cache.K = K;
    cache.alpha = c.alpha;
    cache.f = L.solve(b_.head(n), n);
  }
  VectorX f = cache.f;
  Solution s;
  s.K = K;
  s.compliance = VectorX::Zero(d_.nc());
  if (has_compliance(c.parts)) {
    std::vector<Eigen::Index> C;
    for (Eigen::Index k = 0; k < d_.nc(); ++k)
      if (live_c[static_cast<std::size_t>(k)]) C.push_back(k);
    const Eigen::Index nc = static_cast<Eigen::Index>(C.size());
    if (nc > 0) {
      MatrixX S(nc, nc);
      VectorX bc(nc);
      if (cache.Y.size() == 0) {
        cache.Afc.resize(n, nc);
        for (Eigen::Index a = 0; a < nc; ++a) cache.Afc.col(a) = G_.col(d_.ccol(C[static_cast<std::size_t>(a)])).head(n);
        cache.Y = L.solve(cache.Afc, n);  // A_ff^-1 A_fc: the free columns profiled out
      }
      const MatrixX& Afc = cache.Afc;
      const MatrixX& Y = cache.Y;
      for (Eigen::Index a = 0; a < nc; ++a) {
        bc[a] = b_[d_.ccol(C[static_cast<std::size_t>(a)])];
        for (Eigen::Index e = 0; e < nc; ++e) S(a, e) = G_(d_.ccol(C[static_cast<std::size_t>(a)]), d_.ccol(C[static_cast<std::size_t>(e)]));
      }
      for (Eigen::Index a = 0; a < nc; ++a) S(a, a) += c.alpha_c * std::max(S(a, a), 1e-300);
      S.noalias() -= Afc.transpose() * Y;
      const VectorX cc = nonnegative_qp(S, bc - Afc.transpose() * f);
      f.noalias() -= Y * cc;
      for (Eigen::Index a = 0; a < nc; ++a) s.compliance[C[static_cast<std::size_t>(a)]] = cc[a];
    }
  }
  s.total = f.head(p);
  if (K >= 0)
    for (int jj = 0; jj < d_.m; ++jj) {
      VectorX w(1 + 2 * K);
      for (int a = 0; a < 1 + 2 * K; ++a) w[a] = f[d_.hcol(jj, a)];
      s.series.push_back(w);
    }
  return s;
}

MatrixX FoldSystem::Factor::solve(const MatrixX& B, Eigen::Index n) const {
  if (n == 0) return MatrixX(0, B.cols());
  if (!llt) return A.topLeftCorner(n, n).ldlt().solve(B);
  MatrixX Y = B;
  const auto Ln = L.topLeftCorner(n, n);
  Ln.triangularView<Eigen::Lower>().solveInPlace(Y);
  Ln.transpose().triangularView<Eigen::Upper>().solveInPlace(Y);
  return Y;
}

void FoldSystem::factor(const MatrixX& A, Factor& f) {
  Eigen::LLT<MatrixX> llt(A);
  f.llt = llt.info() == Eigen::Success;
  if (f.llt) f.L = llt.matrixLLT();
  else f.A = A;
}

FoldGrams::FoldGrams(const Design& d, const std::vector<CvFold>& folds, Eigen::Index N, int threads) : test_(folds.size()) {
  plan(folds);
  compute(d, folds, threads);
  combine(N);
  universe_of_.resize(folds.size());
  for (const Part& pt : parts_)
    for (std::size_t fi : pt.members) universe_of_[fi] = &pt.Gu;
}

MatrixX FoldGrams::training(std::size_t fi) {
  MatrixX G = *universe_of_[fi] - test_[fi];
  test_[fi] = MatrixX();
  return G;
}

void FoldGrams::plan(const std::vector<CvFold>& folds) {
  std::map<int, std::vector<std::size_t>> parts_of;
  for (std::size_t fi = 0; fi < folds.size(); ++fi) parts_of[folds[fi].partition].push_back(fi);
  for (const auto& pm : parts_of) {
    Part pt;
    pt.members = pm.second;
    const CvFold& f0 = folds[pt.members[0]];
    pt.u = f0.train;
    pt.u.insert(pt.u.end(), f0.test.begin(), f0.test.end());
    std::sort(pt.u.begin(), pt.u.end());
    if (std::adjacent_find(pt.u.begin(), pt.u.end()) != pt.u.end())
      throw InputError("joint errors: fold '" + f0.name + "' has rows both in training and test");
    std::size_t covered = 0;
    for (std::size_t fi : pt.members) {
      if (folds[fi].train.size() + folds[fi].test.size() != pt.u.size())
        throw InputError("joint errors: the folds of partition " + std::to_string(pm.first) + " do not share their rows");
      covered += folds[fi].test.size();
    }
    pt.tiles = covered == pt.u.size();
    for (std::size_t q = 0; q < parts_.size(); ++q)
      if (parts_[q].source < 0 && parts_[q].u == pt.u) pt.source = static_cast<int>(q);
    parts_.push_back(std::move(pt));
  }
}

void FoldGrams::compute(const Design& d, const std::vector<CvFold>& folds, int threads) {
  std::vector<std::pair<std::size_t, std::size_t>> jobs;  // (partition, member index; members.size(): its universe)
  for (std::size_t q = 0; q < parts_.size(); ++q) {
    const Part& pt = parts_[q];
    const std::size_t k = pt.source >= 0 && pt.tiles ? pt.members.size() - 1 : pt.members.size();
    for (std::size_t m = 0; m < k; ++m) jobs.push_back({q, m});
    if (pt.source < 0 && !pt.tiles) jobs.push_back({q, pt.members.size()});
  }
  parallel_for(jobs.size(), threads, [&](std::size_t j) {
    Part& pt = parts_[jobs[j].first];
    if (jobs[j].second == pt.members.size()) pt.Gu = gram(d, pt.u);
    else test_[pt.members[jobs[j].second]] = gram(d, folds[pt.members[jobs[j].second]].test);
  });
}

void FoldGrams::combine(Eigen::Index N) {
  for (Part& pt : parts_) {  // in order: a shared universe's own partition comes first
    if (pt.source >= 0) pt.Gu = parts_[static_cast<std::size_t>(pt.source)].Gu;
    else if (pt.tiles) {
      pt.Gu = test_[pt.members[0]];
      for (std::size_t m = 1; m < pt.members.size(); ++m) pt.Gu += test_[pt.members[m]];
    }
    if (pt.source >= 0 && pt.tiles) {
      MatrixX& last = test_[pt.members.back()];
      last = pt.Gu;
      for (std::size_t m = 0; m + 1 < pt.members.size(); ++m) last -= test_[pt.members[m]];
    }
    if (pt.u.size() == static_cast<std::size_t>(N) && all_.size() == 0) all_ = pt.Gu;
  }
}

}  // namespace elmcal::detail
