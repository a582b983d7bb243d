// Square-root balanced truncation (Tombs & Postlethwaite 1987; Laub, Heath, Paige & Ward
// 1987), Varga's balancing-free square-root variant (1991), singular perturbation
// approximation (Liu & Anderson 1989), Glover's bound ‖G − G_r‖∞ ≤ 2·Σ_{i>r} σ_i, on the
// stable part of an ordered real Schur form (the method of SLICOT AB09AD/AB09BD/AB13AD,
// whose descriptions we follow, not their code).
//
// With P = Lc Lcᵀ, Q = Lo Loᵀ (Hammarling, lyapunov.cc) and Loᵀ Lc = W Σ Vᵀ, the Hankel
// singular values are Σ (the square roots of eig(P Q), computed without forming P Q), and
//   Tl = Σ₁^-½ W₁ᵀ Loᵀ,  Tr = Lc V₁ Σ₁^-½,  Tl Tr = I,
//   A_r = Tl A Tr, B_r = Tl B, C_r = C Tr (balanced: both Gramians of the result are Σ₁).
// For lightly damped structures the journal note's Eq. (1)-(2) approximates these σ_i by
// half the FRF peak norm (modal.h implements the test-data side).
#include "core/reduction/balanced.h"

#include <cblas.h>
#include <lapacke.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <future>
#include <limits>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/detail/check.h"
#include "core/linalg/blas_threads.h"
#include "core/reduction/modal.h"

namespace modalab::core::reduction {
namespace {

using Index = Eigen::Index;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kEps = std::numeric_limits<double>::epsilon();

// The SVD of the square product Loᵀ·Lc, values first and vectors on demand: one
// bidiagonalisation (dgebrd, A = Q B Pᵀ) serves both. All singular values by dqds (dbdsqr
// without vectors: high relative accuracy, O(n²)); the leading k pairs of vectors, once the
// order is known, by dbdsvdx on B and two back-transformations (dormbr), O(n²k), instead of
// all n pairs (dbdsdc, then dormbr on n columns: O(n³), what dgesdd does). Balanced
// truncation to r = 20 at n = 400 needs 20 of 400 pairs; many pairs (k > n/4: the
// singular-perturbation variant keeps the minimal order) take the divide-and-conquer path.
class ProductSvd {
 public:
  explicit ProductSvd(Matrix M) : a_(std::move(M)) {
    const lapack_int n = lapack_int(a_.rows());
    values_.resize(n);
    if (n == 0) return;
    std::optional<linalg::BlasThreads> single;
    if (n < linalg::kSingleThreadedLapackBelow) single.emplace(1);
    e_.resize(std::max<lapack_int>(n - 1, 1));
    tauq_.resize(n);
    taup_.resize(n);
    check(LAPACKE_dgebrd(LAPACK_COL_MAJOR, n, n, a_.data(), n, values_.data(), e_.data(),
                         tauq_.data(), taup_.data()),
          "dgebrd");
    d_ = values_;
    Eigen::VectorXd e = e_;
    check(LAPACKE_dbdsqr(LAPACK_COL_MAJOR, 'U', n, 0, 0, 0, values_.data(), e.data(), nullptr, 1,
                         nullptr, 1, nullptr, 1),
          "dbdsqr");
  }
  // Descending, non-negative.
  const Eigen::VectorXd& values() const { return values_; }

  // The leading k left (U: n×k) and right (Vt: k×n) singular vectors, 0 ≤ k ≤ n.
  void leading_vectors(Index k, Matrix& U, Matrix& Vt) const {
    const lapack_int n = lapack_int(a_.rows()), kk = lapack_int(k);
    std::optional<linalg::BlasThreads> single;
    if (n < linalg::kSingleThreadedLapackBelow) single.emplace(1);
    Matrix u(n, kk), v(n, kk);
    if (kk > 0 && 4 * kk <= n) {
      Eigen::VectorXd d = d_, e = e_, s(n);
      // dbdsvdx's Z needs NS + 1 columns ("the user must ensure that at least K = NS+1
      // columns are supplied"): with kk it wrote 2n doubles past the end (heap corruption
      // seen at n = 2500, BT to order 20).
      Matrix z(2 * n, kk + 1);
      std::vector<lapack_int> superb(12 * size_t(n));
      lapack_int found = 0;
      check(LAPACKE_dbdsvdx(LAPACK_COL_MAJOR, 'U', 'V', 'I', n, d.data(), e.data(), 0, 0, 1, kk,
                            &found, s.data(), z.data(), 2 * n, superb.data()),
            "dbdsvdx");
      if (found != kk)
        throw std::runtime_error("LAPACK dbdsvdx found " + std::to_string(found) + " of the " +
                                 std::to_string(kk) + " leading singular vectors of Loᵀ·Lc");
      u = z.topLeftCorner(n, kk);
      v = z.bottomLeftCorner(n, kk);
    } else if (kk > 0) {
      Eigen::VectorXd d = d_, e = e_;
      Matrix ub(n, n), vtb(n, n);
      check(LAPACKE_dbdsdc(LAPACK_COL_MAJOR, 'U', 'I', n, d.data(), e.data(), ub.data(), n,
                           vtb.data(), n, nullptr, nullptr),
            "dbdsdc");
      u = ub.leftCols(kk);
      v = vtb.topRows(kk).transpose();
    }
    if (kk > 0) {
      // U = Q·U_B, V = P·V_B.
      check(LAPACKE_dormbr(LAPACK_COL_MAJOR, 'Q', 'L', 'N', n, kk, n, a_.data(), n, tauq_.data(),
                           u.data(), n),
            "dormbr");
      check(LAPACKE_dormbr(LAPACK_COL_MAJOR, 'P', 'L', 'N', n, kk, n, a_.data(), n, taup_.data(),
                           v.data(), n),
            "dormbr");
    }
    U = std::move(u);
    Vt = v.transpose();
  }

 private:
  static void check(lapack_int info, const char* routine) {
    if (info != 0)
      throw std::runtime_error(std::string("LAPACK ") + routine + " failed (info " +
                               std::to_string(info) + ") in the SVD of Loᵀ·Lc");
  }
  Matrix a_;  // dgebrd's reflectors
  Eigen::VectorXd values_, d_, e_, tauq_, taup_;
};

double lyap_residual(const Matrix& T, const Matrix& L, const Matrix& F, bool transpose) {
  // transpose=false: T X + X Tᵀ + F Fᵀ, X = L Lᵀ. true: Tᵀ X + X T + Fᵀ F.
  const Matrix X = L * L.transpose();
  const Matrix FF = transpose ? Matrix(F.transpose() * F) : Matrix(F * F.transpose());
  const Matrix TX = transpose ? Matrix(T.transpose() * X) : Matrix(T * X);
  const Matrix R = TX + TX.transpose() + FF;
  const double den = 2 * T.norm() * X.norm() + FF.norm();
  return den > 0 ? R.norm() / den : R.norm();
}

// The stable/unstable split: A = U T Uᵀ ordered with Re λ < -tol first, then block
// diagonalised. Stable part (Ts, Bs, Cs), unstable part (Tu, Bu, Cu).
struct Split {
  linalg::RealSchur schur;
  Index ns = 0, nu = 0;
  Matrix Ts, Bs, Cs, Tu, Bu, Cu;
  double tol = 0, zcond = 0;
};

Split split_stable(const StateSpace& sys, double tol_option,
                   const linalg::RealSchur* given = nullptr) {
  Split sp;
  sp.tol = tol_option < 0 ? default_stability_tolerance(sys.A) : tol_option;
  const double tol = sp.tol;
  const auto stable = [tol](std::complex<double> z) { return z.real() < -tol; };
  if (given) {
    sp.schur = *given;
    linalg::select_leading(sp.schur, stable);
  } else {
    sp.schur = linalg::real_schur(sys.A, stable);
  }
  const Index n = sys.n();
  sp.ns = sp.schur.selected;
  sp.nu = n - sp.ns;
  const Matrix& T = sp.schur.T;
  const Matrix Bt = sp.schur.U.transpose() * sys.B, Ct = sys.C * sp.schur.U;
  if (sp.nu == 0) {
    sp.Ts = std::move(sp.schur.T);  // T is not needed beyond the split
    sp.Bs = Bt;
    sp.Cs = Ct;
    // An empty unstable part still has the system's m inputs and p outputs, so that its
    // blocks assign into the assembled model (Eigen checks the shapes of empty blocks too).
    sp.Tu.resize(0, 0);
    sp.Bu.resize(0, sys.B.cols());
    sp.Cu.resize(sys.C.rows(), 0);
    return sp;
  }
  sp.Ts = T.topLeftCorner(sp.ns, sp.ns);
  sp.Tu = T.bottomRightCorner(sp.nu, sp.nu);
  sp.Bu = Bt.bottomRows(sp.nu);
  sp.Cu = Ct.rightCols(sp.nu);
  if (sp.ns == 0) {
    sp.Bs = Matrix(0, sys.m());
    sp.Cs = Matrix(sys.p(), 0);
    return sp;
  }
  // [I Z; 0 I]⁻¹ T [I Z; 0 I] = diag(T11, T22) when T11 Z − Z T22 = −T12.
  Matrix Z;
  try {
    Z = linalg::solve_quasi_triangular_sylvester(sp.Ts, sp.Tu, -T.topRightCorner(sp.ns, sp.nu), -1);
  } catch (const std::runtime_error&) {
    throw std::runtime_error(
        "stable/unstable split: stable and unstable eigenvalues too close to separate; raise "
        "stability_tolerance (now " +
        detail::num(tol) + ")");
  }
  sp.zcond = Z.norm();
  sp.Bs = Bt.topRows(sp.ns) - Z * sp.Bu;
  sp.Cs = Ct.leftCols(sp.ns);
  sp.Cu = sp.Cs * Z + sp.Cu;
  return sp;
}

// op(U)·Y for an upper triangular n×n U by OpenBLAS's dtrmm (threaded; Eigen's triangular
// product here is single-threaded baseline x86-64 code, 5-10× slower at n = 2000).
Matrix upper_triangular_times(const Matrix& U, Matrix Y, bool transpose_u = false) {
  if (Y.size() > 0)
    cblas_dtrmm(CblasColMajor, CblasLeft, CblasUpper, transpose_u ? CblasTrans : CblasNoTrans,
                CblasNonUnit, int(Y.rows()), int(Y.cols()), 1.0, U.data(), int(U.rows()), Y.data(),
                int(Y.rows()));
  return Y;
}

// A Gramian factor F (Gramian = F Fᵀ) kept as F = Π·op(T): T upper triangular, op(T) = T or
// Tᵀ, Π a row permutation (Π(perm[k], k) = 1; none when perm is empty). Hammarling's
// controllability factor is T itself, its observability factor (Q = Soᵀ So) is Soᵀ; a
// Cholesky factor Gramian = Π Uᵀ U Πᵀ is Π·Uᵀ. Only thin products with F are formed.
struct GramianFactor {
  Matrix T;
  bool transposed = false;
  std::vector<lapack_int> perm;

  // F·V for an n×k V.
  Matrix times(Matrix V) const {
    Matrix Y = upper_triangular_times(T, std::move(V), transposed);
    if (perm.empty()) return Y;
    Matrix out(Y.rows(), Y.cols());
    for (Index j = 0; j < Index(perm.size()); ++j) out.row(perm[size_t(j)]) = Y.row(j);
    return out;
  }
  // F explicitly (residual checks only).
  Matrix dense() const { return times(Matrix::Identity(T.rows(), T.rows())); }
};

// Cholesky factor of a symmetric positive semidefinite Gramian X = Π Uᵀ U Πᵀ: LAPACK dpotrf
// (level 3, no pivoting: accurate for the graded Gramians of a modal model, whose scaled
// form is near the identity), or when X is numerically singular (an uncontrollable mode)
// the pivoted dpstrf, run until a pivot is no longer positive (tolerance 0), leaving zero
// rows. Its default tolerance (n·ε·max diagonal) cut too early: at n = 2600 the truncated
// realisation was then balanced only to 1.7e-8 (tolerance 0: within the test's 1e-12).
GramianFactor cholesky_factor(Matrix X) {
  const lapack_int n = lapack_int(X.rows());
  GramianFactor f;
  f.transposed = true;
  if (n > 0) {
    // dpotrf('U') reads and writes only the upper triangle: the strict lower one and the
    // saved diagonal restore X for the pivoted retry.
    const Eigen::VectorXd diagonal = X.diagonal();
    if (LAPACKE_dpotrf(LAPACK_COL_MAJOR, 'U', n, X.data(), n) == 0) {
      X.triangularView<Eigen::StrictlyLower>().setZero();
      f.T = std::move(X);
      return f;
    }
    X.triangularView<Eigen::StrictlyUpper>() = X.transpose().eval();
    X.diagonal() = diagonal;
    f.perm.resize(size_t(n));
    lapack_int rank = 0;
    const lapack_int info =
        LAPACKE_dpstrf(LAPACK_COL_MAJOR, 'U', n, X.data(), n, f.perm.data(), &rank, 0.0);
    if (info < 0)
      throw std::runtime_error("LAPACK dpstrf failed (info " + std::to_string(info) +
                               ") in the Cholesky factor of a Gramian");
    for (lapack_int& p : f.perm) --p;
    X.triangularView<Eigen::StrictlyLower>().setZero();
    X.bottomRows(n - rank).setZero();
  }
  f.T = std::move(X);
  return f;
}

// Cholesky factors of the stable part's Gramians, P = Lc Lcᵀ and Q = Lo Loᵀ, and the SVD of
// Loᵀ Lc (or of its transpose, whichever is one triangular product away).
struct SqrtFactors {
  GramianFactor Lc, Lo;
  Eigen::VectorXd hsv;
  std::optional<ProductSvd> svd;  // vectors on demand (balanced truncation)
  bool svd_of_transpose = false;  // svd is of (Loᵀ Lc)ᵀ: its left and right vectors swap
  double res_c = kNaN, res_o = kNaN;
  GramianMethod method = GramianMethod::kHammarling;

  // The leading k singular vectors of Loᵀ Lc = W Σ Vᵀ: W (n×k) and V (n×k).
  void leading_vectors(Index k, Matrix& W, Matrix& V) const {
    Matrix left, right_t;
    svd->leading_vectors(k, left, right_t);
    if (svd_of_transpose) {
      W = right_t.transpose();
      V = std::move(left);
    } else {
      W = std::move(left);
      V = right_t.transpose();
    }
  }
};

SqrtFactors sqrt_factors(const Matrix& Ts, const Matrix& Bs, const Matrix& Cs, bool residuals,
                         GramianMethod method, ReductionSeconds& sec) {
  SqrtFactors f;
  const Index n = Ts.rows();
  const bool block_diagonal = is_block_diagonal(Ts);
  if (method == GramianMethod::kModalClosedForm && !block_diagonal)
    throw std::invalid_argument(
        "Gramians in modal closed form: the Schur form of the model's stable part is not block "
        "diagonal (the model is not in modal coordinates); use the Hammarling method");
  f.method = method == GramianMethod::kHammarling || !block_diagonal
                 ? GramianMethod::kHammarling
                 : GramianMethod::kModalClosedForm;
  // The two factors are independent: computed side by side on large models, each with a
  // single-threaded BLAS (OpenBLAS's spinning threads would take the other core).
  const bool parallel = n >= 200;
  auto t0 = std::chrono::steady_clock::now();
  std::optional<linalg::BlasThreads> single;
  if (parallel) single.emplace(1);
  Matrix product;
  if (f.method == GramianMethod::kHammarling) {
    Matrix So;  // Q = Soᵀ So, upper triangular
    if (parallel) {
      auto lc = std::async(std::launch::async, [&] { return hammarling_controllability(Ts, Bs); });
      So = hammarling_observability(Ts, Cs);
      f.Lc.T = lc.get();
    } else {
      f.Lc.T = hammarling_controllability(Ts, Bs);
      So = hammarling_observability(Ts, Cs);
    }
    f.Lo.T = std::move(So);
    f.Lo.transposed = true;
    sec.gramians = detail::seconds_since(t0);
    single.reset();
    t0 = std::chrono::steady_clock::now();
    product = upper_triangular_times(f.Lo.T, f.Lc.T);  // So·Lc
  } else {
    auto controllability = [&] { return cholesky_factor(block_diagonal_gramian(Ts, Bs, false)); };
    auto observability = [&] { return cholesky_factor(block_diagonal_gramian(Ts, Cs, true)); };
    if (parallel) {
      auto lc = std::async(std::launch::async, controllability);
      f.Lo = observability();
      f.Lc = lc.get();
    } else {
      f.Lc = controllability();
      f.Lo = observability();
    }
    sec.gramians = detail::seconds_since(t0);
    single.reset();
    t0 = std::chrono::steady_clock::now();
    // Lc = Π_c U_cᵀ, Lo = Π_o U_oᵀ: (Loᵀ Lc)ᵀ = (Π_oᵀ Π_c U_cᵀ)ᵀ U_oᵀ = Z·U_oᵀ with the
    // columns of U_c permuted into Z (contiguous copies), then one dtrmm from the right.
    std::vector<lapack_int> inverse_c(static_cast<size_t>(n));
    for (Index j = 0; j < n; ++j)
      inverse_c[f.Lc.perm.empty() ? size_t(j) : size_t(f.Lc.perm[size_t(j)])] = lapack_int(j);
    Matrix Z(n, n);
    for (Index k = 0; k < n; ++k) {
      const Index row = f.Lo.perm.empty() ? k : f.Lo.perm[size_t(k)];
      Z.col(k) = f.Lc.T.col(inverse_c[size_t(row)]);
    }
    if (n > 0)
      cblas_dtrmm(CblasColMajor, CblasRight, CblasUpper, CblasTrans, CblasNonUnit, int(n), int(n),
                  1.0, f.Lo.T.data(), int(n), Z.data(), int(n));
    product = std::move(Z);
    f.svd_of_transpose = true;
  }
  sec.product = detail::seconds_since(t0);
  t0 = std::chrono::steady_clock::now();
  f.svd.emplace(std::move(product));
  f.hsv = f.svd->values();
  sec.svd = detail::seconds_since(t0);
  if (residuals) {
    f.res_c = lyap_residual(Ts, f.Lc.dense(), Bs, false);
    f.res_o = lyap_residual(Ts, f.Lo.dense(), Cs, true);
  }
  return f;
}

Index minimal_order(const Eigen::VectorXd& hsv) {
  if (hsv.size() == 0 || !(hsv(0) > 0)) return 0;
  const double cut = double(hsv.size()) * kEps * hsv(0);
  Index k = 0;
  while (k < hsv.size() && hsv(k) > cut) ++k;
  return k;
}

// Complex quasi-triangular back substitution: X = (jωI − T)⁻¹ B with B given in Xr, out
// X = Xr + i·Xi; rows above top[j] (FrequencyResponse::top_) of column j are skipped.
void shifted_solve(const Matrix& T, const std::vector<Index>& top, double omega, Matrix& Xr,
                   Matrix& Xi) {
  const Index n = T.rows();
  Xi.setZero(Xr.rows(), Xr.cols());
  using C = std::complex<double>;
  const C jw(0, omega);
  Index j = n - 1;
  while (j >= 0) {
    if (j > 0 && T(j, j - 1) != 0.0) {  // 2×2 block at (j-1, j)
      const Index i = j - 1;
      const C m00 = jw - T(i, i), m01 = -T(i, j), m10 = -T(j, i), m11 = jw - T(j, j);
      const C det = m00 * m11 - m01 * m10;
      for (Index q = 0; q < Xr.cols(); ++q) {
        const C r0(Xr(i, q), Xi(i, q)), r1(Xr(j, q), Xi(j, q));
        const C x0 = (m11 * r0 - m01 * r1) / det, x1 = (m00 * r1 - m10 * r0) / det;
        Xr(i, q) = x0.real();
        Xi(i, q) = x0.imag();
        Xr(j, q) = x1.real();
        Xi(j, q) = x1.imag();
        const Index t = std::min(top[std::size_t(i)], top[std::size_t(j)]), len = i - t;
        if (len > 0) {
          Xr.col(q).segment(t, len) +=
              T.col(i).segment(t, len) * x0.real() + T.col(j).segment(t, len) * x1.real();
          Xi.col(q).segment(t, len) +=
              T.col(i).segment(t, len) * x0.imag() + T.col(j).segment(t, len) * x1.imag();
        }
      }
      j -= 2;
    } else {
      const C d = jw - T(j, j);
      for (Index q = 0; q < Xr.cols(); ++q) {
        const C x = C(Xr(j, q), Xi(j, q)) / d;
        Xr(j, q) = x.real();
        Xi(j, q) = x.imag();
        const Index t = top[std::size_t(j)], len = j - t;
        if (len > 0) {
          Xr.col(q).segment(t, len) += T.col(j).segment(t, len) * x.real();
          Xi.col(q).segment(t, len) += T.col(j).segment(t, len) * x.imag();
        }
      }
      j -= 1;
    }
  }
}

}  // namespace

double default_stability_tolerance(const Matrix& A) {
  // A rigid-body Jordan block [0 1; 0 0] perturbed by rounding (ε‖A‖) moves its double
  // eigenvalue 0 to about ±√(ε‖A‖): ten times that separates it safely, and stays far below
  // the damping −ζω of the flexible modes of typical models (‖A‖ ≈ ω_max² in [q; q̇] form).
  const double norm1 = A.size() ? A.cwiseAbs().colwise().sum().maxCoeff() : 0.0;
  return 10 * std::sqrt(kEps * std::max(norm1, 1.0));
}

namespace {
linalg::RealSchur validated_schur(const StateSpace& sys) {
  sys.validate_continuous("frequency response");
  return linalg::real_schur(sys.A);
}
}  // namespace

FrequencyResponse::FrequencyResponse(const StateSpace& sys)
    : FrequencyResponse(validated_schur(sys), sys) {}

FrequencyResponse::FrequencyResponse(const linalg::RealSchur& s, const StateSpace& sys) {
  sys.validate_continuous("frequency response");
  linalg::check_schur_of(s, sys.n(), "frequency response");
  T_ = s.T;
  B_ = s.U.transpose() * sys.B;
  C_ = sys.C * s.U;
  D_ = sys.D;
  find_column_tops();
}

FrequencyResponse::FrequencyResponse(Matrix T, Matrix B, Matrix C, Matrix D)
    : T_(std::move(T)), B_(std::move(B)), C_(std::move(C)), D_(std::move(D)) {
  if (T_.rows() != T_.cols() || B_.rows() != T_.rows() || C_.cols() != T_.rows() ||
      D_.rows() != C_.rows() || D_.cols() != B_.cols())
    throw std::invalid_argument("frequency response: inconsistent T, B, C, D shapes");
  find_column_tops();
}

void FrequencyResponse::find_column_tops() {
  const Index n = T_.rows();
  top_.resize(std::size_t(n));
  for (Index j = 0; j < n; ++j) {
    // Column j's diagonal block starts at j − 1 when T(j, j−1) ≠ 0 (a 2×2 block's second
    // column); the substitution updates rows above the block only.
    const Index block = j > 0 && T_(j, j - 1) != 0.0 ? j - 1 : j;
    Index t = 0;
    while (t < block && T_(t, j) == 0.0) ++t;
    top_[std::size_t(j)] = t;
  }
}

Eigen::MatrixXcd FrequencyResponse::operator()(double omega) const {
  Matrix Xr = B_, Xi;
  shifted_solve(T_, top_, omega, Xr, Xi);
  Eigen::MatrixXcd G(D_.rows(), D_.cols());
  G.real() = C_ * Xr + D_;
  G.imag() = C_ * Xi;
  return G;
}

double spectral_norm(const Eigen::MatrixXcd& G) {
  if (G.size() == 0) return 0;
  if (G.rows() == 1 || G.cols() == 1) return G.norm();
  Eigen::JacobiSVD<Eigen::MatrixXcd> svd(G);
  return svd.singularValues()(0);
}

std::vector<double> frequency_grid(const Eigen::VectorXcd& ev, int points) {
  std::vector<double> w;
  double lo = std::numeric_limits<double>::infinity(), hi = 0;
  for (Index i = 0; i < ev.size(); ++i) {
    const double a = std::abs(ev(i));
    if (!(a > 0)) continue;
    lo = std::min(lo, a);
    hi = std::max(hi, a);
    if (std::abs(ev(i).imag()) > 0) w.push_back(std::abs(ev(i).imag()));
    w.push_back(a);
  }
  if (!(hi > 0)) lo = hi = 1;
  lo *= 0.1;
  hi *= 10;
  for (int k = 0; k < points; ++k)
    w.push_back(points == 1 ? lo : lo * std::pow(hi / lo, double(k) / (points - 1)));
  std::sort(w.begin(), w.end());
  std::vector<double> u;
  for (double x : w)
    if (u.empty() || x > u.back() * (1 + 1e-12)) u.push_back(x);
  return u;
}

HinfErrorEstimate hinf_error_on_grid(const FrequencyResponse& g1, const FrequencyResponse& g2,
                                     std::vector<double> omegas, bool refine) {
  HinfErrorEstimate e;
  if (omegas.empty()) return e;
  std::sort(omegas.begin(), omegas.end());
  auto f = [&](double w) {
    ++e.evaluations;
    return spectral_norm(g1(w) - g2(w));
  };
  size_t best = 0;
  std::vector<double> v(omegas.size());
  for (size_t i = 0; i < omegas.size(); ++i) {
    v[i] = f(omegas[i]);
    // NaN-propagating: the first NaN (jω on a pole) wins and is reported, unrefined.
    if (std::isnan(v[best])) continue;
    if (std::isnan(v[i]) || v[i] > v[best]) best = i;
  }
  e.value = v[best];
  e.frequency = omegas[best];
  if (!refine || omegas.size() < 3 || !std::isfinite(e.value)) return e;
  // Golden section in log ω between the neighbours of each of the largest local maxima of
  // the grid: two resonances of nearly equal height can swap places once refined.
  std::vector<size_t> peaks;
  for (size_t i = 0; i < v.size(); ++i)
    if ((i == 0 || v[i] >= v[i - 1]) && (i + 1 == v.size() || v[i] >= v[i + 1])) peaks.push_back(i);
  constexpr size_t kRefinedPeaks = 8;
  const size_t refined = std::min(kRefinedPeaks, peaks.size());
  std::partial_sort(peaks.begin(), peaks.begin() + std::ptrdiff_t(refined), peaks.end(),
                    [&](size_t x, size_t y) { return v[x] > v[y]; });
  const double g = 0.5 * (std::sqrt(5.0) - 1);
  for (size_t k = 0; k < refined; ++k) {
    const size_t i = peaks[k];
    double a = std::log(omegas[i > 0 ? i - 1 : 0]);
    double b = std::log(omegas[std::min(i + 1, omegas.size() - 1)]);
    double x1 = b - g * (b - a), x2 = a + g * (b - a);
    double f1 = f(std::exp(x1)), f2 = f(std::exp(x2));
    for (int it = 0; it < 40 && b - a > 1e-10; ++it) {
      if (f1 > f2) {
        b = x2, x2 = x1, f2 = f1;
        x1 = b - g * (b - a);
        f1 = f(std::exp(x1));
      } else {
        a = x1, x1 = x2, f1 = f2;
        x2 = a + g * (b - a);
        f2 = f(std::exp(x2));
      }
    }
    const double fm = std::max(f1, f2);
    if (fm > e.value) {
      e.value = fm;
      e.frequency = std::exp(f1 > f2 ? x1 : x2);
    }
  }
  return e;
}

void GramianOptions::validate() const {
  if (std::isnan(stability_tolerance))
    throw std::invalid_argument("Gramian options: stability_tolerance is NaN");
}

GramianFactors gramian_factors(const StateSpace& sys, const GramianOptions& options) {
  options.validate();
  sys.validate_continuous("gramian_factors");
  GramianFactors g;
  g.schur = linalg::real_schur(sys.A);
  if (sys.n() > 0) {
    const double tol = options.stability_tolerance < 0 ? default_stability_tolerance(sys.A)
                                                       : options.stability_tolerance;
    const std::complex<double> right = rightmost_eigenvalue(g.schur.eigenvalues);
    if (!(right.real() < -tol))
      throw std::invalid_argument("gramian_factors: A is not stable: eigenvalue " +
                                  eigenvalue_string(right) + " has real part >= -" +
                                  detail::num(tol) +
                                  " (unstable or rigid-body), so the Gramians do not exist");
  }
  g.Bs = g.schur.U.transpose() * sys.B;
  g.Cs = sys.C * g.schur.U;
  g.Lc = hammarling_controllability(g.schur.T, g.Bs);
  g.Lo = hammarling_observability(g.schur.T, g.Cs).transpose();
  if (options.compute_residuals) {
    g.residual_c = lyap_residual(g.schur.T, g.Lc, g.Bs, false);
    g.residual_o = lyap_residual(g.schur.T, g.Lo, g.Cs, true);
  } else {
    g.residual_c = g.residual_o = kNaN;
  }
  return g;
}

void HsvOptions::validate() const {
  if (std::isnan(stability_tolerance))
    throw std::invalid_argument("HSV options: stability_tolerance is NaN");
}

HsvResult hankel_singular_values(const StateSpace& sys, const HsvOptions& options) {
  options.validate();
  sys.validate_continuous("hankel_singular_values");
  HsvResult r;
  const auto t0 = std::chrono::steady_clock::now();
  const Split sp = split_stable(sys, options.stability_tolerance);
  r.seconds.schur = detail::seconds_since(t0);
  r.n_unstable = int(sp.nu);
  r.stability_tolerance = sp.tol;
  r.split_condition = sp.zcond;
  const SqrtFactors f = sqrt_factors(sp.Ts, sp.Bs, sp.Cs, options.compute_residuals,
                                     options.gramian_method, r.seconds);
  r.hsv = f.hsv;
  r.residual_c = f.res_c;
  r.residual_o = f.res_o;
  r.gramian_method = f.method;
  r.seconds.total = detail::seconds_since(t0);
  return r;
}

void BalancedTruncationOptions::validate() const {
  if (order < -1)
    throw std::invalid_argument("balanced truncation: order " + std::to_string(order) +
                                " (use -1 to choose by tolerance)");
  if (order < 0 && !(tolerance > 0))
    throw std::invalid_argument(
        "balanced truncation: give an order or a positive tolerance on 2·(sum of the "
        "discarded Hankel singular values)");
  if (std::isnan(tolerance) || std::isnan(stability_tolerance))
    throw std::invalid_argument("balanced truncation: tolerance is NaN");
  if (match_dc_gain && method != BalancingMethod::kSquareRoot)
    throw std::invalid_argument(
        "balanced truncation: match_dc_gain (singular perturbation) works on the balanced "
        "realisation: use BalancingMethod::kSquareRoot");
  if (frequency_points < 0)
    throw std::invalid_argument("balanced truncation: frequency_points must be >= 0");
}

namespace {
// The stable part's response at the error grid's ~n frequencies. In modal form (T block
// diagonal: O(n·m) a frequency) when its eigenvectors' condition number is at most
// `max_condition`; else (or when the eigendecomposition fails) on its Schur form, O(n²·m)
// a frequency (dense n = 2000: 2237 frequencies took 6.5 s that way, the truncation
// 4.5 s). Below kModalResponseStates the Schur form's substitution costs less than dgeev.
// `whole_model`: the caller's modal form of the whole model when that is the stable part
// (no dgeev then). `in_modal_form` says which was used.
constexpr Index kModalResponseStates = 200;
FrequencyResponse stable_part_response(const Matrix& Ts, const Matrix& Bs, const Matrix& Cs,
                                       double max_condition, const ModalForm* whole_model,
                                       bool& in_modal_form) {
  StateSpace s;
  s.A = Ts;
  s.B = Bs;
  s.C = Cs;
  s.D = Matrix::Zero(Cs.rows(), Bs.cols());
  in_modal_form = false;
  if (Ts.rows() >= kModalResponseStates && max_condition >= 1) {
    if (whole_model) {
      // The whole model is the stable part (the caller checked): its modal form serves, or
      // its condition number refuses the stable part's too (the same eigenvectors).
      if (whole_model->eigenvector_condition <= max_condition) {
        in_modal_form = true;
        const StateSpace& mf = whole_model->system;
        return FrequencyResponse(mf.A, mf.B, mf.C, std::move(s.D));
      }
    } else {
      try {
        // Its A is block diagonal (1×1 and 2×2 blocks of complex pairs): a real Schur form.
        StateSpace mf = modal_form(s, max_condition);
        in_modal_form = true;
        return FrequencyResponse(std::move(mf.A), std::move(mf.B), std::move(mf.C),
                                 std::move(mf.D));
      } catch (const std::exception&) {
        // Nearly defective, or LAPACK failed: the Schur form's substitution below.
      }
    }
  }
  return FrequencyResponse(std::move(s.A), std::move(s.B), std::move(s.C), std::move(s.D));
}
}  // namespace

BalancedTruncationResult balanced_truncation(const StateSpace& sys,
                                             const BalancedTruncationOptions& options) {
  options.validate();
  sys.validate_continuous("balanced_truncation");
  const Index n = sys.n(), m = sys.m(), p = sys.p();
  if (options.model_schur) linalg::check_schur_of(*options.model_schur, n, "balanced truncation");
  if (options.model_modal_form)
    check_modal_form_of(*options.model_modal_form, sys, "balanced truncation");
  if (options.order > n)
    throw std::invalid_argument("balanced truncation: order " + std::to_string(options.order) +
                                " exceeds the model's " + std::to_string(n) + " states");
  BalancedTruncationResult r;
  const auto t_start = std::chrono::steady_clock::now();
  const Split sp = split_stable(sys, options.stability_tolerance, options.model_schur);
  r.seconds.schur = detail::seconds_since(t_start);
  r.n_unstable = int(sp.nu);
  r.stability_tolerance = sp.tol;
  r.split_condition = sp.zcond;
  if (options.order >= 0 && options.order < sp.nu)
    throw std::invalid_argument(
        "balanced truncation: order " + std::to_string(options.order) + " is below the " +
        std::to_string(sp.nu) +
        " unstable or rigid-body states, which are kept unreduced (stability tolerance " +
        detail::num(sp.tol) + " 1/s)");

  const Index ns = sp.ns;
  const SqrtFactors f = sqrt_factors(sp.Ts, sp.Bs, sp.Cs, options.compute_residuals,
                                     options.gramian_method, r.seconds);
  r.hsv = f.hsv;
  r.residual_c = f.res_c;
  r.residual_o = f.res_o;
  r.gramian_method = f.method;
  auto t0 = std::chrono::steady_clock::now();
  const Index nmin = minimal_order(f.hsv);
  r.n_minimal = int(nmin);

  // Order of the reduced stable part.
  Index rs;
  if (options.order >= 0) {
    rs = options.order - sp.nu;
  } else {
    rs = 0;
    double tail = 2 * f.hsv.sum();
    while (rs < ns && tail > options.tolerance) tail -= 2 * f.hsv(rs++);
  }
  rs = std::min(rs, nmin);
  r.error_bound = 2 * f.hsv.tail(ns - rs).sum();
  r.split_inside_cluster = rs > 0 && rs < ns && f.hsv(rs - 1) - f.hsv(rs) <= 1e-8 * f.hsv(rs - 1);

  Matrix Ar(rs, rs), Br(rs, m), Cr(p, rs), Dr = sys.D;
  if (rs > 0) {
    // The singular vectors the realisation needs: rs pairs, or the minimal order for SPA.
    const Index k =
        options.method == BalancingMethod::kSquareRoot && options.match_dc_gain ? nmin : rs;
    Matrix W, V;
    f.leading_vectors(k, W, V);
    if (options.method == BalancingMethod::kBalancingFree) {
      // Orthonormal bases of span(Lc V₁) and span(Lo W₁) (Varga 1991).
      const Matrix LcV = f.Lc.times(V);
      const Matrix LoW = f.Lo.times(W);
      Eigen::HouseholderQR<Matrix> qx(LcV), qy(LoW);
      const Matrix X = qx.householderQ() * Matrix::Identity(ns, rs);
      const Matrix Y = qy.householderQ() * Matrix::Identity(ns, rs);
      const Eigen::PartialPivLU<Matrix> YX(Y.transpose() * X);
      Ar = YX.solve(Y.transpose() * sp.Ts * X);
      Br = YX.solve(Y.transpose() * sp.Bs);
      Cr = sp.Cs * X;
    } else {
      // Balanced realisation of order k (k = rs, or the minimal order for SPA).
      const Eigen::VectorXd is = f.hsv.head(k).cwiseSqrt().cwiseInverse();
      const Matrix Tl = is.asDiagonal() * f.Lo.times(W.leftCols(k)).transpose();  // Σ^-½ Wᵀ Loᵀ
      const Matrix Tr = f.Lc.times(V.leftCols(k)) * is.asDiagonal();              // Lc V Σ^-½
      const Matrix Ab = Tl * sp.Ts * Tr, Bb = Tl * sp.Bs, Cb = sp.Cs * Tr;
      if (options.match_dc_gain && k > rs) {
        // Singular perturbation: set ẋ₂ = 0 in the balanced coordinates.
        const Index k2 = k - rs;
        const Eigen::PartialPivLU<Matrix> A22(Ab.bottomRightCorner(k2, k2));
        const Matrix A12 = Ab.topRightCorner(rs, k2);
        const Matrix C2 = Cb.rightCols(k2);
        const Matrix X21 = A22.solve(Ab.bottomLeftCorner(k2, rs));
        const Matrix X2B = A22.solve(Bb.bottomRows(k2));
        Ar = Ab.topLeftCorner(rs, rs) - A12 * X21;
        Br = Bb.topRows(rs) - A12 * X2B;
        Cr = Cb.leftCols(rs) - C2 * X21;
        Dr = sys.D - C2 * X2B;
      } else {
        Ar = Ab.topLeftCorner(rs, rs);
        Br = Bb.topRows(rs);
        Cr = Cb.leftCols(rs);
      }
    }
  }

  // Assemble: reduced stable part, then the unstable part unchanged.
  const Index nr = rs + sp.nu;
  r.order = int(nr);
  StateSpace& red = r.reduced;
  red.A = Matrix::Zero(nr, nr);
  red.A.topLeftCorner(rs, rs) = Ar;
  red.A.bottomRightCorner(sp.nu, sp.nu) = sp.Tu;
  red.B.resize(nr, m);
  red.B.topRows(rs) = Br;
  red.B.bottomRows(sp.nu) = sp.Bu;
  red.C.resize(p, nr);
  red.C.leftCols(rs) = Cr;
  red.C.rightCols(sp.nu) = sp.Cu;
  red.D = Dr;
  red.dt = 0;
  red.inputs = sys.inputs;
  red.outputs = sys.outputs;

  r.seconds.realisation = detail::seconds_since(t0);
  t0 = std::chrono::steady_clock::now();

  // A-posteriori H∞ error on a grid: the unstable parts are identical, so G − G_r equals the
  // difference of the stable parts (no rigid-body poles on the axis to step around).
  if (options.frequency_points > 0 && ns > 0) {
    // The modal route rounds G(jω) to about κ·ε·‖G‖∞ (‖G‖∞ ≤ 2Σσ): κ is held to where
    // that stays below 1e-6 of the smallest error the truncation can have, σ_{r+1}
    // (Glover's lower bound), and to 1e6 in any case.
    const double sigma_next = rs < ns ? f.hsv(rs) : 0.0, rounding = kEps * 2 * f.hsv.sum();
    const double max_condition = rounding > 0 ? std::min(1e6, 1e-6 * sigma_next / rounding) : 0;
    const FrequencyResponse full = stable_part_response(
        sp.Ts, sp.Bs, sp.Cs, max_condition, sp.nu == 0 ? options.model_modal_form : nullptr,
        r.error_grid_in_modal_form);
    StateSpace rsys;
    rsys.A = Ar;
    rsys.B = Br;
    rsys.C = Cr;
    rsys.D = Dr - sys.D;
    // G − G_r peaks at the reduced model's resonances as well as the full model's: a
    // lightly damped pole of G_r sits between the full model's grid points (bench modal
    // n = 400: the peak at 8.7837 rad/s, a pole of G_r, 3 % above the best full-pole point).
    const linalg::RealSchur reduced_schur = linalg::real_schur(rsys.A);
    const FrequencyResponse red_fr(reduced_schur, rsys);
    Eigen::VectorXcd poles(ns + rs);
    poles << sp.schur.eigenvalues.head(ns), reduced_schur.eigenvalues;
    const HinfErrorEstimate e =
        hinf_error_on_grid(full, red_fr, frequency_grid(poles, options.frequency_points));
    r.hinf_error = e.value;
    r.hinf_frequency = e.frequency;
    r.frequencies_evaluated = e.evaluations;
  } else {
    r.hinf_error = ns > 0 ? kNaN : 0;
  }
  r.seconds.hinf = detail::seconds_since(t0);
  r.seconds.total = detail::seconds_since(t_start);
  return r;
}

}  // namespace modalab::core::reduction
