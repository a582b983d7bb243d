// Real Schur forms and triangular Sylvester solves from LAPACK (DESIGN.md: "LAPACK(E) for
// what Eigen lacks"): ordered real Schur (dgees + dtrsen), and the quasi-triangular
// Sylvester solver dtrsyl. The reduction and control code share them.
#pragma once

#include <Eigen/Dense>
#include <complex>
#include <functional>
#include <string>
#include <vector>

namespace modalab::core::linalg {

using Matrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor>;

// A = U T Uᵀ with U orthogonal and T upper quasi-triangular (1x1 and 2x2 blocks).
struct RealSchur {
  Matrix T, U;
  Eigen::VectorXcd eigenvalues;  // in the order of T's diagonal blocks
  int selected = 0;              // leading eigenvalues that satisfied the selection
};

// Real Schur form of a square, finite A. When `select` is given, the eigenvalues for
// which it returns true are moved to the leading block (dgees' sort, refined by dtrsen
// where dgees reports rounding trouble). Throws std::invalid_argument for a non-square or
// non-finite A, std::runtime_error naming the LAPACK routine and its info when the QR
// algorithm fails to converge.
RealSchur real_schur(const Matrix& A, const std::function<bool(std::complex<double>)>& select = {});

// Reorders an existing real Schur form so that the eigenvalues flagged in `select`
// (one flag per diagonal position, as LAPACK's dtrsen takes them) lead. Updates T, U,
// eigenvalues and selected. Throws std::runtime_error when the reordering is refused
// (eigenvalues too close to swap stably).
void reorder_schur(RealSchur& s, const std::vector<int>& select);

// Throws std::invalid_argument ("<who>: the Schur form has k states, the model n") unless
// s is the Schur form of an n×n matrix (T and U n×n, n eigenvalues): the check of every
// function that takes a caller's Schur form of its model.
void check_schur_of(const RealSchur& s, Eigen::Index n, const std::string& who);

// Moves the eigenvalues of an existing real Schur form for which `select` returns true to
// its leading block (reorder_schur; nothing moves when they lead already) and sets
// `selected`. A complex pair counts as selected when either eigenvalue is (as dgees).
// Throws std::runtime_error as reorder_schur.
void select_leading(RealSchur& s, const std::function<bool(std::complex<double>)>& select);

// The right eigenvectors of A = U T Uᵀ from its Schur form (dtrevc3, back-transformed by
// U), in the order of s.eigenvalues: a real eigenvalue's in its column; a complex pair
// a ± ib (b > 0 first, as dgees and dtrsen order them) as u ± iv, u and v in its two
// columns, so that A [u v] = [u v] [a b; −b a]. Each vector of unit 2-norm, as dgeev's.
// O(n³) but no QR algorithm: 0.35 s at n = 2000 on the lab machine, where dgeev's whole
// decomposition takes 3.1 s. Throws std::runtime_error when LAPACK reports an error.
Matrix eigenvectors(const RealSchur& s);

// Solves op(A) X ± X op(B) = scale·C for quasi-triangular A (m×m) and B (n×n) in real
// Schur form (dtrsyl). `sign` is +1 or -1; transA/transB choose Aᵀ/Bᵀ. Returns X; the
// scale LAPACK applied to avoid overflow (normally 1) is written to *scale when given.
// Throws std::runtime_error when A and -sign·B have (nearly) common eigenvalues
// (dtrsyl info = 1: the solution was computed with perturbed values).
Matrix solve_quasi_triangular_sylvester(const Matrix& A, const Matrix& B, const Matrix& C,
                                        int sign = 1, bool transA = false, bool transB = false,
                                        double* scale = nullptr);

}  // namespace modalab::core::linalg
