// The ELM's inner loops, in GCC/Clang vector extensions (see elm_kernels.hpp): one concept, the
// kernels, each compiled at every SIMD level.
//
// Every level computes the same arithmetic in the same order; levels differ only in vector width
// and in whether a*b+c is fused (FMA), so results agree to rounding, not bit for bit.
// exp() is our own (Cody-Waite reduction to |r| <= ln2/2, degree-13 Taylor polynomial, 2^n by
// exponent bits), clamped to [-708, 709]; it agrees with std::exp to 5e-16 relative (tested) and
// vectorises, which std::exp does not. Sine and tanh use the standard library lane by lane.
#include "elm_kernels.hpp"

#include <elmcal/core/error.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>

namespace elmcal::detail {

namespace {

#define ELMCAL_INLINE inline __attribute__((always_inline))

// GCC ignores vector_size with a dependent size, hence one specialisation per width.
template <int Width>
struct Vec;
#define ELMCAL_VEC(WIDTH)                                                  \
  template <>                                                              \
  struct Vec<WIDTH> {                                                      \
    typedef double d __attribute__((vector_size(8 * WIDTH)));              \
    typedef std::int64_t i __attribute__((vector_size(8 * WIDTH)));        \
  };
ELMCAL_VEC(2)
ELMCAL_VEC(4)
ELMCAL_VEC(8)

template <int Width>
struct Impl {
  static constexpr std::size_t W = Width;
  using vec = typename Vec<Width>::d;
  using ivec = typename Vec<Width>::i;

  static ELMCAL_INLINE vec load(const double* p) noexcept {
    vec v;
    std::memcpy(&v, p, sizeof v);
    return v;
  }
  static ELMCAL_INLINE void store(double* p, vec v) noexcept { std::memcpy(p, &v, sizeof v); }
  static ELMCAL_INLINE vec splat(double a) noexcept { return vec{} + a; }
  static ELMCAL_INLINE double hsum(vec v) noexcept {
    double s = 0.0;
    for (std::size_t l = 0; l < W; ++l) s += v[l];
    return s;
  }

  static ELMCAL_INLINE vec exp(vec x) noexcept {
    x = x < -708.0 ? splat(-708.0) : x;  // e^-708 is still a normal double
    x = x > 709.0 ? splat(709.0) : x;
    const double shift = 6755399441055744.0;  // 1.5 * 2^52: adding it rounds to an integer
    const vec t = x * 1.4426950408889634 + shift;
    const vec k = t - shift;                                        // round(x / ln 2)
    const vec r = (x - k * 0.693145751953125) - k * 1.42860682030941723212e-6;  // ln 2 in two parts
    vec p = splat(1.0 / 6227020800.0);
    p = p * r + 1.0 / 479001600.0;
    p = p * r + 1.0 / 39916800.0;
    p = p * r + 1.0 / 3628800.0;
    p = p * r + 1.0 / 362880.0;
    p = p * r + 1.0 / 40320.0;
    p = p * r + 1.0 / 5040.0;
    p = p * r + 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    p = p * r + 1.0;
    p = p * r + 1.0;
    ivec bits;
    std::memcpy(&bits, &t, sizeof bits);  // the low bits of t hold k
    const ivec e = (bits + 1023) << 52;   // 2^k
    vec s;
    std::memcpy(&s, &e, sizeof s);
    return p * s;
  }

  template <Activation A>
  static ELMCAL_INLINE vec activate(vec z) noexcept {
    if constexpr (A == Activation::Sigmoid) {
      return 1.0 / (1.0 + exp(-z));
    } else if constexpr (A == Activation::Gaussian) {
      return exp(-(z * z));
    } else if constexpr (A == Activation::HardLimit) {
      return z >= 0.0 ? splat(1.0) : splat(0.0);
    } else if constexpr (A == Activation::Sine) {
      for (std::size_t l = 0; l < W; ++l) z[l] = std::sin(z[l]);
      return z;
    } else {
      for (std::size_t l = 0; l < W; ++l) z[l] = std::tanh(z[l]);
      return z;
    }
  }

  // z[0..m) = act(z[0..m)); a short tail goes through a padded vector so that every element is
  // computed the same way wherever it sits.
  template <Activation A>
  static ELMCAL_INLINE void activate_n(double* z, std::size_t m) noexcept {
    std::size_t i = 0;
    for (; i + W <= m; i += W) store(z + i, activate<A>(load(z + i)));
    if (i < m) {
      double pad[W] = {};
      std::memcpy(pad, z + i, (m - i) * sizeof(double));
      store(pad, activate<A>(load(pad)));
      std::memcpy(z + i, pad, (m - i) * sizeof(double));
    }
  }

  // The activation chosen once per call, not per vector.
  static ELMCAL_INLINE void activate_n(Activation a, double* z, std::size_t m) noexcept {
    switch (a) {
      case Activation::Sigmoid: activate_n<Activation::Sigmoid>(z, m); break;
      case Activation::Sine: activate_n<Activation::Sine>(z, m); break;
      case Activation::HardLimit: activate_n<Activation::HardLimit>(z, m); break;
      case Activation::Tanh: activate_n<Activation::Tanh>(z, m); break;
      case Activation::Gaussian: activate_n<Activation::Gaussian>(z, m); break;
    }
  }

  // H(r0 + i, j) for i < m: b_j + sum_k W(j, k) Xs(r0 + i, k), then the activation.
  static ELMCAL_INLINE void hidden_rows(const HiddenLayer& hl, const double* Xs, std::size_t ldx,
                                        std::size_t r0, std::size_t m, double* H, std::size_t ldh) noexcept {
    for (std::size_t j = 0; j < hl.L; ++j) {
      double* h = H + j * ldh + r0;
      const double bj = hl.b[j];
      std::size_t i = 0;
      for (; i + W <= m; i += W) {
        vec z = splat(bj);
        for (std::size_t k = 0; k < hl.n; ++k) z += hl.W[j + k * hl.L] * load(Xs + k * ldx + r0 + i);
        store(h + i, z);
      }
      for (; i < m; ++i) {
        double z = bj;
        for (std::size_t k = 0; k < hl.n; ++k) z += hl.W[j + k * hl.L] * Xs[k * ldx + r0 + i];
        h[i] = z;
      }
      activate_n(hl.act, h, m);
    }
  }

  // out(r, s) += sum_i A(i, r) C(i, s) for an R x S tile whose columns start at a and c. With
  // diagonal set (a Gram tile on the diagonal) only r >= s is written.
  template <int R, int S>
  static ELMCAL_INLINE void tile(const double* a, std::size_t lda, const double* c, std::size_t ldc,
                                 std::size_t m, double* out, std::size_t ldo, bool diagonal) noexcept {
    vec acc[R][S] = {};
    std::size_t i = 0;
    for (; i + W <= m; i += W) {
      vec av[R], cv[S];
      for (int r = 0; r < R; ++r) av[r] = load(a + r * lda + i);
      for (int s = 0; s < S; ++s) cv[s] = load(c + s * ldc + i);
      for (int r = 0; r < R; ++r)
        for (int s = 0; s < S; ++s) acc[r][s] += av[r] * cv[s];
    }
    for (int r = 0; r < R; ++r)
      for (int s = 0; s < S; ++s) {
        if (diagonal && r < s) continue;
        double t = hsum(acc[r][s]);
        for (std::size_t q = i; q < m; ++q) t += a[r * lda + q] * c[s * ldc + q];
        out[r + s * ldo] += t;
      }
  }

  template <int R>
  static ELMCAL_INLINE void tile_s(std::size_t S, const double* a, std::size_t lda, const double* c,
                                   std::size_t ldc, std::size_t m, double* out, std::size_t ldo, bool diag) noexcept {
    switch (S) {
      case 4: tile<R, 4>(a, lda, c, ldc, m, out, ldo, diag); break;
      case 3: tile<R, 3>(a, lda, c, ldc, m, out, ldo, diag); break;
      case 2: tile<R, 2>(a, lda, c, ldc, m, out, ldo, diag); break;
      default: tile<R, 1>(a, lda, c, ldc, m, out, ldo, diag); break;
    }
  }

  // out (p x q, leading dim ldo) += A^T C over m rows; A: m x p, C: m x q. lower_only skips the
  // tiles above the diagonal (for the Gram matrix, where A == C).
  static ELMCAL_INLINE void at_c(const double* A, std::size_t lda, std::size_t p, const double* C,
                                 std::size_t ldc, std::size_t q, std::size_t m, double* out, std::size_t ldo,
                                 bool lower_only) noexcept {
    for (std::size_t k = 0; k < q; k += 4) {
      const std::size_t S = std::min<std::size_t>(4, q - k);
      for (std::size_t j = lower_only ? k : 0; j < p; j += 4) {
        const std::size_t R = std::min<std::size_t>(4, p - j);
        const double* a = A + j * lda;
        const double* c = C + k * ldc;
        double* o = out + j + k * ldo;
        const bool diag = lower_only && j == k;
        switch (R) {
          case 4: tile_s<4>(S, a, lda, c, ldc, m, o, ldo, diag); break;
          case 3: tile_s<3>(S, a, lda, c, ldc, m, o, ldo, diag); break;
          case 2: tile_s<2>(S, a, lda, c, ldc, m, o, ldo, diag); break;
          default: tile_s<1>(S, a, lda, c, ldc, m, o, ldo, diag); break;
        }
      }
    }
  }

  static ELMCAL_INLINE std::size_t block_rows(std::size_t L) noexcept {
    // A block of H (rows x L) of about 32 KB: big enough that the per-tile sums are rare, small
    // enough to stay in L1/L2 for the Gram tiles (4096 was the fastest of 1024..8192 at L = 20).
    const std::size_t rows = (4096 / std::max<std::size_t>(L, 1)) / W * W;
    return std::max<std::size_t>(rows, W);
  }

  static ELMCAL_INLINE void hidden(const HiddenLayer& hl, const double* Xs, std::size_t ldx, std::size_t N,
                                   double* H, std::size_t ldh) noexcept {
    hidden_rows(hl, Xs, ldx, 0, N, H, ldh);
  }

  static ELMCAL_INLINE void normal_equations(const HiddenLayer& hl, const double* Xs, std::size_t ldx,
                                             std::size_t N, const double* Y, std::size_t ldy, std::size_t K,
                                             double* H, double* G, double* B) noexcept {
    const std::size_t rows = block_rows(hl.L);
    for (std::size_t r0 = 0; r0 < N; r0 += rows) {
      const std::size_t m = std::min(rows, N - r0);
      hidden_rows(hl, Xs, ldx, r0, m, H, N);
      at_c(H + r0, N, hl.L, H + r0, N, hl.L, m, G, hl.L, true);
      at_c(H + r0, N, hl.L, Y + r0, ldy, K, m, B, hl.L, false);
    }
  }

  // Up to four outputs per pass over H, so that H is read once for the usual K <= 4.
  template <int C>
  static ELMCAL_INLINE void output_cols(const double* H, std::size_t ldh, std::size_t N, std::size_t L,
                                        const double* beta, double* Yhat, std::size_t ldy) noexcept {
    std::size_t i = 0;
    for (; i + W <= N; i += W) {
      vec s[C] = {};
      for (std::size_t j = 0; j < L; ++j) {
        const vec h = load(H + j * ldh + i);
        for (int c = 0; c < C; ++c) s[c] += beta[j + c * L] * h;
      }
      for (int c = 0; c < C; ++c) store(Yhat + c * ldy + i, s[c]);
    }
    for (; i < N; ++i)
      for (int c = 0; c < C; ++c) {
        double t = 0.0;
        for (std::size_t j = 0; j < L; ++j) t += beta[j + c * L] * H[j * ldh + i];
        Yhat[c * ldy + i] = t;
      }
  }

  static ELMCAL_INLINE void output(const double* H, std::size_t ldh, std::size_t N, std::size_t L,
                                   const double* beta, std::size_t K, double* Yhat, std::size_t ldy) noexcept {
    for (std::size_t k = 0; k < K; k += 4) {
      const double* b = beta + k * L;
      double* y = Yhat + k * ldy;
      switch (std::min<std::size_t>(4, K - k)) {
        case 4: output_cols<4>(H, ldh, N, L, b, y, ldy); break;
        case 3: output_cols<3>(H, ldh, N, L, b, y, ldy); break;
        case 2: output_cols<2>(H, ldh, N, L, b, y, ldy); break;
        default: output_cols<1>(H, ldh, N, L, b, y, ldy); break;
      }
    }
  }

  static ELMCAL_INLINE double dot(const double* a, const double* b, std::size_t m) noexcept {
    vec s0{}, s1{};
    std::size_t i = 0;
    for (; i + 2 * W <= m; i += 2 * W) {
      s0 += load(a + i) * load(b + i);
      s1 += load(a + i + W) * load(b + i + W);
    }
    for (; i + W <= m; i += W) s0 += load(a + i) * load(b + i);
    double t = hsum(s0 + s1);
    for (; i < m; ++i) t += a[i] * b[i];
    return t;
  }

  // For C columns, each given from row j on (m rows): c -= tau * v (v^T c), where v = (1, v_tail).
  // The columns share the loads of v.
  template <int C>
  static ELMCAL_INLINE void reflect(const double* v_tail, double tau, double* const* cols, std::size_t m) noexcept {
    double* y[C];  // local copies: the stores below cannot then alias the pointers
    for (int c = 0; c < C; ++c) y[c] = cols[c];
    vec acc[C] = {};
    std::size_t i = 0;
    for (; i + W <= m - 1; i += W) {
      const vec v = load(v_tail + i);
      for (int c = 0; c < C; ++c) acc[c] += v * load(y[c] + 1 + i);
    }
    double w[C];
    for (int c = 0; c < C; ++c) {
      double t = hsum(acc[c]);
      for (std::size_t q = i; q < m - 1; ++q) t += v_tail[q] * y[c][1 + q];
      w[c] = tau * (y[c][0] + t);
      y[c][0] -= w[c];
    }
    i = 0;
    for (; i + W <= m - 1; i += W) {
      const vec v = load(v_tail + i);
      for (int c = 0; c < C; ++c) store(y[c] + 1 + i, load(y[c] + 1 + i) - w[c] * v);
    }
    for (; i < m - 1; ++i)
      for (int c = 0; c < C; ++c) y[c][1 + i] -= w[c] * v_tail[i];
  }

  // Apply reflector j to the columns listed in cols (each already offset to row j), four at a time.
  static ELMCAL_INLINE void reflect_all(const double* v_tail, double tau, double* const* cols, std::size_t ncols,
                                        std::size_t m) noexcept {
    std::size_t c = 0;
    for (; c + 4 <= ncols; c += 4) reflect<4>(v_tail, tau, cols + c, m);
    switch (ncols - c) {
      case 3: reflect<3>(v_tail, tau, cols + c, m); break;
      case 2: reflect<2>(v_tail, tau, cols + c, m); break;
      case 1: reflect<1>(v_tail, tau, cols + c, m); break;
      default: break;
    }
  }

  // The reflector of column j (rows j..N-1) in place, LAPACK dlarfg: x[0] = beta, x[1..] = v_tail.
  static ELMCAL_INLINE double make_reflector(double* x, std::size_t m) noexcept {
    const double tail2 = dot(x + 1, x + 1, m - 1);
    if (tail2 == 0.0) return 0.0;  // already upper triangular here: H = I
    const double x0 = x[0];
    const double norm = std::sqrt(x0 * x0 + tail2);
    const double beta = x0 >= 0.0 ? -norm : norm;
    const double scale = 1.0 / (x0 - beta);
    std::size_t i = 1;
    for (; i + W <= m; i += W) store(x + i, load(x + i) * scale);
    for (; i < m; ++i) x[i] *= scale;
    x[0] = beta;
    return (beta - x0) / beta;
  }

  // C (m x q, leading dim ldc) -= V Wm, V: m x NB (leading dim m), Wm: NB x q (leading dim NB);
  // two columns of C at a time share the loads of V.
  template <std::size_t NB>
  static ELMCAL_INLINE void rank_update(const double* V, std::size_t m, const double* Wm, double* C, std::size_t ldc,
                                        std::size_t q) noexcept {
    std::size_t c = 0;
    for (; c + 2 <= q; c += 2) {
      double* y0 = C + c * ldc;
      double* y1 = y0 + ldc;
      const double* w0 = Wm + c * NB;
      const double* w1 = w0 + NB;
      std::size_t i = 0;
      for (; i + W <= m; i += W) {
        vec a0 = load(y0 + i), a1 = load(y1 + i);
        for (std::size_t p = 0; p < NB; ++p) {
          const vec v = load(V + p * m + i);
          a0 -= w0[p] * v;
          a1 -= w1[p] * v;
        }
        store(y0 + i, a0);
        store(y1 + i, a1);
      }
      for (; i < m; ++i)
        for (std::size_t p = 0; p < NB; ++p) {
          y0[i] -= w0[p] * V[p * m + i];
          y1[i] -= w1[p] * V[p * m + i];
        }
    }
    for (; c < q; ++c) {
      double* y = C + c * ldc;
      const double* w = Wm + c * NB;
      std::size_t i = 0;
      for (; i + W <= m; i += W) {
        vec acc = load(y + i);
        for (std::size_t p = 0; p < NB; ++p) acc -= w[p] * load(V + p * m + i);
        store(y + i, acc);
      }
      for (; i < m; ++i)
        for (std::size_t p = 0; p < NB; ++p) y[i] -= w[p] * V[p * m + i];
    }
  }

  static ELMCAL_INLINE void rank_update(const double* V, std::size_t m, std::size_t nb, const double* Wm, double* C,
                                        std::size_t ldc, std::size_t q) noexcept {
    switch (nb) {
      case 4: rank_update<4>(V, m, Wm, C, ldc, q); break;
      case 3: rank_update<3>(V, m, Wm, C, ldc, q); break;
      case 2: rank_update<2>(V, m, Wm, C, ldc, q); break;
      default: rank_update<1>(V, m, Wm, C, ldc, q); break;
    }
  }

  // Blocked Householder QR (LAPACK dgeqrf: panels of 4 columns, compact WY form I - V T V^T) of
  // the first L columns of A (N x (L + K), leading dim N), applied to all L + K columns. The
  // trailing update becomes two tile products instead of a pass over the matrix per column.
  static ELMCAL_INLINE void householder_qr(double* A, std::size_t N, std::size_t L, std::size_t K, double* tau,
                                           double* work) noexcept {
    constexpr std::size_t NB = 4;
    const std::size_t ncol = L + K;
    for (std::size_t j0 = 0; j0 < L; j0 += NB) {
      const std::size_t nb = std::min(NB, L - j0), m = N - j0;
      // The panel, column by column, each reflector applied to the rest of the panel only.
      for (std::size_t j = j0; j < j0 + nb; ++j) {
        double* x = A + j * N + j;
        tau[j] = make_reflector(x, N - j);
        if (tau[j] == 0.0) continue;
        double* cols[NB];
        std::size_t n = 0;
        for (std::size_t k = j + 1; k < j0 + nb; ++k) cols[n++] = A + k * N + j;
        reflect_all(x + 1, tau[j], cols, n, N - j);
      }
      const std::size_t q = ncol - (j0 + nb);
      if (q == 0) continue;
      // V (m x nb) with its unit diagonal and zeros above, T (nb x nb, upper), Wm = V^T C.
      double* V = work;
      double* Wm = work + m * NB;
      for (std::size_t p = 0; p < nb; ++p) {
        double* v = V + p * m;
        std::fill(v, v + p, 0.0);
        v[p] = 1.0;
        std::memcpy(v + p + 1, A + (j0 + p) * N + j0 + p + 1, (m - p - 1) * sizeof(double));
      }
      double T[NB][NB] = {};
      for (std::size_t i = 0; i < nb; ++i) {
        T[i][i] = tau[j0 + i];
        double sv[NB];
        for (std::size_t p = 0; p < i; ++p) sv[p] = dot(V + p * m + i, V + i * m + i, m - i);
        for (std::size_t p = 0; p < i; ++p) {
          double t = 0.0;
          for (std::size_t r = p; r < i; ++r) t += T[p][r] * sv[r];
          T[p][i] = -tau[j0 + i] * t;
        }
      }
      double* C = A + (j0 + nb) * N + j0;
      std::fill(Wm, Wm + nb * q, 0.0);
      at_c(V, m, nb, C, N, q, m, Wm, nb, false);
      for (std::size_t c = 0; c < q; ++c) {  // Wm := T^T Wm
        double* w = Wm + c * nb;
        for (std::size_t i = nb; i-- > 0;) {
          double t = 0.0;
          for (std::size_t p = 0; p <= i; ++p) t += T[p][i] * w[p];
          w[i] = t;
        }
      }
      rank_update(V, m, nb, Wm, C, N, q);
    }
  }

  static ELMCAL_INLINE double sum(const double* x, std::size_t n) noexcept {
    vec s0{}, s1{};
    std::size_t i = 0;
    for (; i + 2 * W <= n; i += 2 * W) {
      s0 += load(x + i);
      s1 += load(x + i + W);
    }
    for (; i + W <= n; i += W) s0 += load(x + i);
    double t = hsum(s0 + s1);
    for (; i < n; ++i) t += x[i];
    return t;
  }

  static ELMCAL_INLINE bool all_finite(const double* x, std::size_t n) noexcept {
    vec acc{};  // x - x is 0 for a finite x and NaN for NaN or +-inf
    std::size_t i = 0;
    for (; i + W <= n; i += W) {
      const vec v = load(x + i);
      acc += v - v;
    }
    double t = hsum(acc);
    for (; i < n; ++i) t += x[i] - x[i];
    return t == 0.0;
  }

  static ELMCAL_INLINE void moments(const double* x, std::size_t n, double* mean, double* sd) noexcept {
    const double mu = sum(x, n) / static_cast<double>(n);
    vec acc{};
    std::size_t i = 0;
    for (; i + W <= n; i += W) {
      const vec d = load(x + i) - mu;
      acc += d * d;
    }
    double t = hsum(acc);
    for (; i < n; ++i) t += (x[i] - mu) * (x[i] - mu);
    *mean = mu;
    *sd = std::sqrt(t / static_cast<double>(n));
  }

  static ELMCAL_INLINE void one(const HiddenLayer& hl, const double* xs, const double* beta, std::size_t K,
                                double* h, double* y) noexcept {
    const std::size_t L = hl.L;
    std::size_t j = 0;
    for (; j + W <= L; j += W) {
      vec z = load(hl.b + j);
      for (std::size_t k = 0; k < hl.n; ++k) z += xs[k] * load(hl.W + k * L + j);
      store(h + j, z);
    }
    for (; j < L; ++j) {
      double z = hl.b[j];
      for (std::size_t k = 0; k < hl.n; ++k) z += xs[k] * hl.W[k * L + j];
      h[j] = z;
    }
    activate_n(hl.act, h, L);
    for (std::size_t k = 0; k < K; ++k) {
      const double* bk = beta + k * L;
      vec s{};
      std::size_t i = 0;
      for (; i + W <= L; i += W) s += load(bk + i) * load(h + i);
      double t = hsum(s);
      for (; i < L; ++i) t += bk[i] * h[i];
      y[k] = t;
    }
  }
};

// One set of entry points per level; the target attribute compiles the inlined Impl for that ISA.
#define ELMCAL_LEVEL(NAME, WIDTH, ATTR)                                                                   \
  ATTR void NAME##_hidden(const HiddenLayer& hl, const double* Xs, std::size_t ldx, std::size_t N,      \
                          double* H, std::size_t ldh) noexcept {                                         \
    Impl<WIDTH>::hidden(hl, Xs, ldx, N, H, ldh);                                                         \
  }                                                                                                      \
  ATTR void NAME##_normal(const HiddenLayer& hl, const double* Xs, std::size_t ldx, std::size_t N,      \
                          const double* Y, std::size_t ldy, std::size_t K, double* H, double* G,         \
                          double* B) noexcept {                                                          \
    Impl<WIDTH>::normal_equations(hl, Xs, ldx, N, Y, ldy, K, H, G, B);                                  \
  }                                                                                                      \
  ATTR void NAME##_output(const double* H, std::size_t ldh, std::size_t N, std::size_t L,                \
                          const double* beta, std::size_t K, double* Yhat, std::size_t ldy) noexcept {   \
    Impl<WIDTH>::output(H, ldh, N, L, beta, K, Yhat, ldy);                                               \
  }                                                                                                      \
  ATTR void NAME##_qr(double* A, std::size_t N, std::size_t L, std::size_t K, double* tau,                \
                      double* work) noexcept {                                                           \
    Impl<WIDTH>::householder_qr(A, N, L, K, tau, work);                                                  \
  }                                                                                                      \
  ATTR bool NAME##_finite(const double* x, std::size_t n) noexcept { return Impl<WIDTH>::all_finite(x, n); } \
  ATTR void NAME##_moments(const double* x, std::size_t n, double* mean, double* sd) noexcept {             \
    Impl<WIDTH>::moments(x, n, mean, sd);                                                                  \
  }                                                                                                        \
  ATTR void NAME##_one(const HiddenLayer& hl, const double* xs, const double* beta, std::size_t K,      \
                       double* h, double* y) noexcept {                                                  \
    Impl<WIDTH>::one(hl, xs, beta, K, h, y);                                                             \
  }

ELMCAL_LEVEL(baseline, 2, )
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define ELMCAL_HAVE_X86_LEVELS 1
ELMCAL_LEVEL(v3, 4, __attribute__((target("arch=x86-64-v3"))))
ELMCAL_LEVEL(v4, 8, __attribute__((target("arch=x86-64-v4"))))
#endif

const Kernels kBaseline{"baseline", baseline_hidden, baseline_normal, baseline_output, baseline_qr, baseline_finite, baseline_moments, baseline_one};
#ifdef ELMCAL_HAVE_X86_LEVELS
const Kernels kV3{"x86-64-v3", v3_hidden, v3_normal, v3_output, v3_qr, v3_finite, v3_moments, v3_one};
const Kernels kV4{"x86-64-v4", v4_hidden, v4_normal, v4_output, v4_qr, v4_finite, v4_moments, v4_one};
#endif

bool cpu_runs(const Kernels& k) noexcept {
#ifdef ELMCAL_HAVE_X86_LEVELS
  __builtin_cpu_init();
  if (&k == &kV4) return __builtin_cpu_supports("x86-64-v4");
  if (&k == &kV3) return __builtin_cpu_supports("x86-64-v3");
#endif
  return &k == &kBaseline;
}

const Kernels* all_levels[] = {
#ifdef ELMCAL_HAVE_X86_LEVELS
    &kV4, &kV3,
#endif
    &kBaseline};

const Kernels& choose() {
  const char* env = std::getenv("ELMCAL_SIMD");
  const Kernels* cap = nullptr;
  if (env && *env) {
    for (const Kernels* k : all_levels)
      if (std::strcmp(k->name, env) == 0) cap = k;
    if (!cap) throw InputError(std::string("ELMCAL_SIMD='") + env + "' names no level (expected baseline" +
#ifdef ELMCAL_HAVE_X86_LEVELS
                               ", x86-64-v3 or x86-64-v4" +
#endif
                               std::string(")"));
  }
  bool below_cap = cap == nullptr;
  for (const Kernels* k : all_levels) {  // widest first
    below_cap = below_cap || k == cap;
    if (below_cap && cpu_runs(*k)) return *k;
  }
  return kBaseline;
}

}  // namespace

const Kernels& kernels() {
  static const Kernels& k = choose();
  return k;
}

const Kernels* kernels_named(const char* name) noexcept {
  for (const Kernels* k : all_levels)
    if (std::strcmp(k->name, name) == 0) return cpu_runs(*k) ? k : nullptr;
  return nullptr;
}

}  // namespace elmcal::detail
