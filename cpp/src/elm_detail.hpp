#pragma once
// Internal to the ELM's translation units (elm.cpp, elm_selection.cpp): the QR of the output
// solve and the shared input checks. Not installed.
#include "elm_kernels.hpp"

#include <elmcal/elm/elm.hpp>

#include <cmath>

namespace elmcal::detail {

//! [R | Q^T Y], the top L rows of the QR of [H | Y] (N x (L + K), N >= L), by tall-skinny QR with
//! k.householder_qr; R's strictly lower part is zero. (In elm.cpp: it allocates.)
MatrixX tsqr_top(const Kernels& k, const MatrixX& HY, Eigen::Index L);

//! Input checks shared by the ELM translation units (InputError naming the row and column).
void check_finite(const Eigen::Ref<const MatrixX>& M, const char* what);
void check_xy(const Eigen::Ref<const MatrixX>& X, Eigen::Index y_rows, int hidden);
inline double rmse_of(const MatrixX& E) {
  return E.size() ? std::sqrt(E.squaredNorm() / static_cast<double>(E.size())) : 0.0;
}

}  // namespace elmcal::detail
