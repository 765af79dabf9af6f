// Internal: the ELM's inner loops (hidden layer, normal equations, output layer), written with
// GCC/Clang vector extensions and compiled three times -- baseline x86-64 (SSE2), x86-64-v3
// (AVX2 + FMA) and x86-64-v4 (AVX-512) -- with the widest one the CPU supports picked at run time.
// Not installed; the public face is Elm and elmcal::simd_level().
#pragma once

#include <elmcal/core/types.hpp>
#include <elmcal/elm/activation.hpp>

#include <cmath>
#include <cstddef>

namespace elmcal::detail {

//! The random hidden layer h = act(W xs + b), as views into Elm's storage (column-major).
struct HiddenLayer {
  const double* W;   //!< L x n, column-major (leading dimension L)
  const double* b;   //!< L
  std::size_t L;
  std::size_t n;
  Activation act;
};

struct Kernels {
  const char* name;  //!< "baseline", "x86-64-v3" or "x86-64-v4"
  //! H(i, j) = act(b_j + sum_k W(j, k) Xs(i, k)) for i < N. Xs: N x n (leading dim ldx), H: leading dim ldh.
  void (*hidden)(const HiddenLayer& hl, const double* Xs, std::size_t ldx, std::size_t N, double* H,
                 std::size_t ldh) noexcept;
  //! One pass over the rows: fills H (leading dim N) as hidden() does and accumulates the lower
  //! triangle of G += H^T H (L x L) and B += H^T Y (L x K; Y leading dim ldy).
  void (*normal_equations)(const HiddenLayer& hl, const double* Xs, std::size_t ldx, std::size_t N,
                           const double* Y, std::size_t ldy, std::size_t K, double* H, double* G,
                           double* B) noexcept;
  //! Yhat (N x K, leading dim ldy) = H beta, H: N x L (leading dim ldh), beta: L x K (leading dim L).
  void (*output)(const double* H, std::size_t ldh, std::size_t N, std::size_t L, const double* beta,
                 std::size_t K, double* Yhat, std::size_t ldy) noexcept;
  //! Householder QR in place (LAPACK dgeqrf layout) of the first L columns of A: N x (L + K)
  //! (leading dim N), N >= L, its reflectors applied to all L + K columns: R in the upper triangle
  //! of the first L columns, Q^T (extra columns) in the last K, the reflectors v (v_0 = 1 implied)
  //! below the diagonal, their factors in tau (L). work: at least 4 (N + L + K) doubles.
  void (*householder_qr)(double* A, std::size_t N, std::size_t L, std::size_t K, double* tau,
                         double* work) noexcept;
  //! True if x[0..n) holds no NaN or infinity.
  bool (*all_finite)(const double* x, std::size_t n) noexcept;
  //! Mean and population standard deviation of x[0..n), n >= 1 (two passes).
  void (*moments)(const double* x, std::size_t n, double* mean, double* sd) noexcept;
  //! One sample: h = act(W xs + b) (h: L scratch), y = beta^T h. Allocates nothing.
  void (*one)(const HiddenLayer& hl, const double* xs, const double* beta, std::size_t K, double* h,
              double* y) noexcept;
};

//! The kernels in use: the widest level this CPU runs, or the one named by the environment variable
//! ELMCAL_SIMD (baseline, x86-64-v3, x86-64-v4; capped at what the CPU supports). The first call
//! throws InputError if ELMCAL_SIMD names no level.
const Kernels& kernels();

//! A level by name, or nullptr if it is unknown or this CPU cannot run it (for tests and benchmarks).
const Kernels* kernels_named(const char* name) noexcept;

}  // namespace elmcal::detail
