// Continuous-time Lyapunov equations: the dense solution by Bartels-Stewart and the
// Cholesky factor of the solution by Hammarling's method, both on the real Schur form of
// A (core/linalg/schur.h). These are the Gramians of balanced truncation (balanced.h).
#pragma once

#include <Eigen/Dense>
#include <complex>
#include <string>

#include "core/linalg/schur.h"

namespace modalab::core::reduction {

using Matrix = Eigen::MatrixXd;

struct LyapunovOptions {
  // Compute the relative residual (two extra n×n products, O(n³)). When false the
  // result's residual is NaN.
  bool compute_residual = true;
  void validate() const {}
};

struct LyapunovResult {
  Matrix X;  // symmetric solution of A X + X Aᵀ + Q = 0 (units of Q times s)
  // ‖A X + X Aᵀ + Q‖_F / (2‖A‖_F‖X‖_F + ‖Q‖_F); NaN when not computed.
  double relative_residual = 0;
  double scale = 1;  // dtrsyl's overflow guard: X solves the equation for scale·Q (normally 1)
};

// Solves A X + X Aᵀ + Q = 0 (Bartels-Stewart: real Schur form of A, then LAPACK dtrsyl on
// the quasi-triangular equation), symmetrised. Q must be symmetric (its symmetric part is
// used). A need not be stable; the equation must be non-singular (λi + λj ≠ 0).
// Throws std::invalid_argument for a non-square or non-finite A, a Q of the wrong shape or
// with NaN/Inf, or a singular equation (A has eigenvalues λ and -λ̄, e.g. on the imaginary
// axis); std::runtime_error when the Schur decomposition fails.
LyapunovResult solve_continuous_lyapunov(const Matrix& A, const Matrix& Q,
                                         const LyapunovOptions& options = {});

// Shape of the factor lyapunov_cholesky_factor returns.
enum class FactorShape {
  kLower,  // lower triangular L, L Lᵀ = X (the Cholesky factor, non-negative diagonal)
  kUpper,  // upper triangular U, U Uᵀ = X (SLICOT SB03OD's form)
  kAny,    // U_schur·R (not triangular): saves the final n×n QR when any factor will do
};

struct CholeskyFactorOptions {
  FactorShape shape = FactorShape::kLower;
  bool compute_residual = true;  // as LyapunovOptions
  void validate() const {}
};

struct CholeskyFactorResult {
  Matrix L;                      // n×n, L Lᵀ = X
  double relative_residual = 0;  // ‖A X + X Aᵀ + B Bᵀ‖_F/(2‖A‖_F‖X‖_F + ‖BBᵀ‖_F), X = L Lᵀ
  double spectral_abscissa = 0;  // max Re λ(A) (< 0), 1/s
};

// Cholesky factor of the solution X of A X + X Aᵀ + B Bᵀ = 0 (the controllability Gramian
// of (A, B)) by Hammarling's method, without forming X: accurate also when X is
// ill-conditioned (small Hankel singular values). For the observability Gramian
// (Aᵀ X + X A + Cᵀ C = 0) call it with (Aᵀ, Cᵀ). A is n×n, B is n×m (any m ≥ 0).
// Throws std::invalid_argument for a non-square or non-finite A, a B with the wrong row
// count or NaN/Inf, or an A that is not stable (naming the eigenvalue with Re λ ≥ 0:
// the Gramian does not exist).
CholeskyFactorResult lyapunov_cholesky_factor(const Matrix& A, const Matrix& B,
                                              const CholeskyFactorOptions& options = {});

// The kernel, for callers that already hold a real Schur form (one factorisation serves
// both Gramians, see balanced.h). T is upper quasi-triangular in LAPACK's standard form
// with all eigenvalues in the open left half-plane; G is m×n. Returns the upper
// triangular R with non-negative diagonal such that Y = Rᵀ R solves
//   Tᵀ Y + Y T + Gᵀ G = 0.
// Throws std::invalid_argument for mismatched shapes or an unstable diagonal block.
Matrix hammarling_observability(const Matrix& T, const Matrix& G);

// Same kernel for the controllability form: returns the upper triangular R with
// non-negative diagonal such that X = R Rᵀ solves T X + X Tᵀ + F Fᵀ = 0 (F is n×m).
Matrix hammarling_controllability(const Matrix& T, const Matrix& F);

// True when the upper quasi-triangular T (LAPACK's standard form) has nothing outside its
// 1×1 and 2×2 diagonal blocks: the Schur form of a model in modal coordinates. Its Lyapunov
// equations then decouple into one small Sylvester equation per pair of blocks.
bool is_block_diagonal(const Matrix& T);

// The Gramian of a block-diagonal, stable T in closed form, block pair by block pair
// (LAPACK dlasy2 on each 1×1/2×2 pair, O(n²·m) in all instead of Hammarling's O(n³)):
//   controllability (observability = false): X with T X + X Tᵀ + F Fᵀ = 0, F is n×m;
//   observability  (observability = true):  X with Tᵀ X + X T + Fᵀ F = 0, F is m×n.
// Every entry comes from its own small equation, so it keeps its relative accuracy (no
// cancellation across modes). Returns the symmetric n×n X (units of F² times s).
// Throws std::invalid_argument for a T that is not block diagonal, an unstable diagonal
// block (naming the eigenvalue), or an F of the wrong shape.
Matrix block_diagonal_gramian(const Matrix& T, const Matrix& F, bool observability);

// Largest real part of the eigenvalues stored in a Schur form, and the eigenvalue.
std::complex<double> rightmost_eigenvalue(const Eigen::VectorXcd& eigenvalues);

// An eigenvalue for error messages: "re + imi", 6 significant digits.
std::string eigenvalue_string(std::complex<double> z);

}  // namespace modalab::core::reduction
