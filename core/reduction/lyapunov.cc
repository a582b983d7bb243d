// Lyapunov solvers on the real Schur form.
//
// Bartels-Stewart: A = U T Uᵀ turns A X + X Aᵀ + Q = 0 into T X̃ + X̃ Tᵀ = -Uᵀ Q U with
// X = U X̃ Uᵀ, a quasi-triangular Sylvester equation that LAPACK's dtrsyl solves.
//
// Hammarling (S. J. Hammarling, "Numerical solution of the stable, non-negative definite
// Lyapunov equation", IMA J. Numer. Anal. 2, 1982; the method of SLICOT SB03OT, whose
// description we follow, not its code). The kernel solves
//     Tᵀ Y + Y T + Bᵀ B = 0,  Y = Rᵀ R,  T upper quasi-triangular, R upper triangular,
// one diagonal block (k = 1, or k = 2 for a complex pair) at a time. With
//     T = [T11 T12; 0 T22], B = [B11 B12; 0 B22] (upper triangular), R = [R11 R12; 0 R22]
// the three block equations are
//   (1,1)  T11ᵀ R11ᵀR11 + R11ᵀR11 T11 + B11ᵀB11 = 0          (k×k Lyapunov)
//   (1,2)  Sᵀ R12 + R12 T22 = -R11 T12 - Mᵀ B12               (k×(n-k) Sylvester)
//   (2,2)  T22ᵀ Y22 + Y22 T22 + B22ᵀB22 + ŶᵀŶ = 0,  Ŷ = B12 - M R12,  Y22 = R22ᵀR22
// where S = R11 T11 R11⁻¹ and M = B11 R11⁻¹ satisfy S + Sᵀ + MᵀM = 0 (from (1,1)); the
// derivation of (2,2) uses only that identity and (1,2), so S and M stay well defined when
// B11 → 0 (R11 → 0): they depend on the direction of B11, not its size. For k = 1,
// R11 = |β|/√(-2λ), M = sign(β)√(-2λ), S = λ. Step (2,2) is the same problem of order n-k
// with the factor [B22; Ŷ], re-triangularised by k+1-long Householder reflections. Total
// O(n³) and never forms Y, so small Gramian eigenvalues keep their relative accuracy.
//
// The controllability form T X + X Tᵀ + F Fᵀ = 0 is mapped onto the kernel with the
// reversal permutation P: T̃ = P Tᵀ P is upper quasi-triangular, Y = P X P solves
// T̃ᵀ Y + Y T̃ + (FᵀP)ᵀ(FᵀP) = 0, and X = (P Rᵀ P)(P Rᵀ P)ᵀ with P Rᵀ P upper triangular.
#include "core/reduction/lyapunov.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "core/detail/format.h"

namespace modalab::core::reduction {
namespace {

using Index = Eigen::Index;
using Small = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 2, 2>;

}  // namespace

std::string eigenvalue_string(std::complex<double> z) {
  std::ostringstream s;
  s.precision(6);
  s << z.real() << (z.imag() < 0 ? " - " : " + ") << std::abs(z.imag()) << "i";
  return s.str();
}

namespace {
void check_square_finite(const Matrix& A, const char* who) {
  if (A.rows() != A.cols())
    throw std::invalid_argument(std::string(who) + ": A is " + std::to_string(A.rows()) + "x" +
                                std::to_string(A.cols()) + ", must be square");
  if (!A.allFinite()) throw std::invalid_argument(std::string(who) + ": A has NaN or Inf entries");
}

double relative_residual(const Matrix& A, const Matrix& X, const Matrix& Q) {
  const Matrix R = A * X + X * A.transpose() + Q;
  const double den = 2 * A.norm() * X.norm() + Q.norm();
  return den > 0 ? R.norm() / den : R.norm();
}

// The (1,1) block for k = 2: R11 (upper, non-negative diagonal), M, S with
// M R11 = B11, S R11 = R11 T11, S + Sᵀ + MᵀM = 0. B11 is 2×2 upper triangular.
void block_2x2(const Small& A11, const Small& B11, Small& R11, Small& M, Small& S) {
  const double bn = B11.norm();
  Small Bn(2, 2);
  if (bn > 0) {
    Bn = B11 / bn;
  } else {
    Bn << 1, 0, 0, 0;  // any direction: R11 = 0 then, and (S, M) only need the identity
  }
  const Eigen::Matrix2d W = Bn.transpose() * Bn;
  const double a = A11(0, 0), b = A11(0, 1), c = A11(1, 0), d = A11(1, 1);
  // A11ᵀ Y + Y A11 = -W for Y = [x y; y z]: three equations in (x, y, z).
  Eigen::Matrix3d K;
  K << 2 * a, 2 * c, 0, b, a + d, c, 0, 2 * b, 2 * d;
  const Eigen::Vector3d y = K.fullPivLu().solve(Eigen::Vector3d(-W(0, 0), -W(0, 1), -W(1, 1)));
  const double eps = std::numeric_limits<double>::epsilon();
  if (!(y(0) > 0) || !std::isfinite(y(0)) || !std::isfinite(y(2)))
    throw std::invalid_argument(
        "Hammarling: a complex pair is too close to the imaginary axis (real part " +
        std::to_string(0.5 * (a + d)) + "): the Gramian does not exist numerically");
  const double r1 = std::sqrt(y(0));
  const double r2 = y(1) / r1;
  // det(Y)/x avoids some of the cancellation in z - r2².
  double r3sq = (y(0) * y(2) - y(1) * y(1)) / y(0);
  double r3 = std::sqrt(std::max(r3sq, 0.0));
  r3 = std::max(r3, eps * r1);  // Y is positive definite for a complex pair and B11 ≠ 0
  Small Rn(2, 2), Rinv(2, 2);
  Rn << r1, r2, 0, r3;
  Rinv << 1 / r1, -r2 / (r1 * r3), 0, 1 / r3;
  M = Bn * Rinv;
  S = Rn * A11 * Rinv;
  R11 = bn * Rn;
}

}  // namespace

std::complex<double> rightmost_eigenvalue(const Eigen::VectorXcd& ev) {
  std::complex<double> best(-std::numeric_limits<double>::infinity(), 0);
  for (Index i = 0; i < ev.size(); ++i)
    if (ev(i).real() > best.real()) best = ev(i);
  return best;
}

Matrix hammarling_observability(const Matrix& T, const Matrix& G) {
  const Index n = T.rows();
  if (T.cols() != n || G.cols() != n)
    throw std::invalid_argument("Hammarling: T is " + std::to_string(T.rows()) + "x" +
                                std::to_string(T.cols()) + ", factor has " +
                                std::to_string(G.cols()) + " columns");
  Matrix R = Matrix::Zero(n, n);
  if (n == 0) return R;
  // Bt = Bᵀ (lower triangular) where B is the n×n upper triangular factor with BᵀB = GᵀG.
  // Storing the transpose makes the rows of B, which every step sweeps, contiguous.
  Matrix Bt = Matrix::Zero(n, n);
  const Index m = G.rows(), k0 = std::min(m, n);
  if (k0 > 0) {
    Eigen::HouseholderQR<Matrix> qr(G);
    Bt.leftCols(k0) = Matrix(qr.matrixQR().topRows(k0).triangularView<Eigen::Upper>()).transpose();
  }
  // top[c]: the first row of column c of T above its diagonal block that is not zero. The
  // (1,2) step's products with columns of T22 start there: for a modal T (block diagonal)
  // they vanish, which takes that step from O(n²) to O(n) per block.
  std::vector<Index> top(static_cast<size_t>(n));
  for (Index c = 0; c < n; ++c) {
    Index i = 0;
    while (i < c && T(i, c) == 0.0) ++i;
    top[size_t(c)] = i;
  }
  Index j = 0;
  while (j < n) {
    const Index k = (j + 1 < n && T(j + 1, j) != 0.0) ? 2 : 1;
    const Index N = n - j - k;
    const Small A11 = T.block(j, j, k, k);
    const Small B11 = Bt.block(j, j, k, k).transpose();
    Small R11(k, k), M(k, k), S(k, k);
    if (k == 1) {
      const double lambda = A11(0, 0);
      if (!(lambda < 0))
        throw std::invalid_argument("Hammarling: eigenvalue " + detail::number(lambda) +
                                    " is not in the open left half-plane");
      const double s = std::sqrt(-2 * lambda), beta = B11(0, 0);
      R11(0, 0) = std::abs(beta) / s;
      M(0, 0) = beta >= 0 ? s : -s;
      S(0, 0) = lambda;
    } else {
      const double re = 0.5 * (A11(0, 0) + A11(1, 1));
      if (!(re < 0))
        throw std::invalid_argument("Hammarling: complex pair with real part " +
                                    detail::number(re) + " is not in the open left half-plane");
      block_2x2(A11, B11, R11, M, S);
    }
    R.block(j, j, k, k) = R11;
    if (N == 0) break;

    // (1,2): Sᵀ R12 + R12 T22 = F, F = -R11 T12 - Mᵀ B12, solved for Wt = R12ᵀ one
    // diagonal block of T22 at a time (T22 upper quasi-triangular: forward in columns).
    const Index j2 = j + k;
    const Matrix Ft = -T.block(j, j2, k, N).transpose() * R11.transpose() -
                      Bt.block(j2, j, N, k) * M;  // (N×k) = Fᵀ
    Matrix Wt(N, k);
    for (Index c = 0; c < N;) {
      const Index col = j2 + c;
      const Index s = (c + 1 < N && T(col + 1, col) != 0.0) ? 2 : 1;
      // rhs (k×s) = F(:, c:c+s) - R12(:, 0:c) T22(0:c, c:c+s)
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 2, 2> rhs(k, s);
      for (Index q = 0; q < s; ++q) {
        const Index from = std::max(j2, top[size_t(col + q)]);  // rows of T22 above col + q
        const Index len = col - from;
        for (Index p = 0; p < k; ++p)
          rhs(p, q) =
              Ft(c + q, p) -
              (len > 0 ? T.col(col + q).segment(from, len).dot(Wt.col(p).segment(from - j2, len))
                       : 0.0);
      }
      // Sᵀ X + X Tcc = rhs  ⇔  (I_s ⊗ Sᵀ + Tccᵀ ⊗ I_k) vec(X) = vec(rhs)
      const Index ks = k * s;
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 4, 4> K =
          Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 4, 4>::Zero(ks, ks);
      for (Index q = 0; q < s; ++q) {
        K.block(q * k, q * k, k, k) = S.transpose();
        for (Index qq = 0; qq < s; ++qq)
          K.block(q * k, qq * k, k, k).diagonal().array() += T(j2 + c + qq, col + q);
      }
      Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 4, 1> v(ks);
      for (Index q = 0; q < s; ++q) v.segment(q * k, k) = rhs.col(q);
      const Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 4, 1> x = K.fullPivLu().solve(v);
      for (Index q = 0; q < s; ++q) Wt.row(c + q) = x.segment(q * k, k).transpose();
      c += s;
    }
    R.block(j, j2, k, N) = Wt.transpose();

    // (2,2): new factor [B22; Ŷ] with Ŷᵀ = B12ᵀ - Wt Mᵀ, triangularised column by column.
    Matrix Yt = Bt.block(j2, j, N, k) - Wt * M.transpose();
    auto B22t = Bt.block(j2, j2, N, N);
    for (Index l = 0; l < N; ++l) {
      const double alpha = B22t(l, l);
      const double sigma = Yt.row(l).squaredNorm();
      if (sigma == 0) continue;
      const double norm = std::sqrt(alpha * alpha + sigma);
      const double beta = alpha <= 0 ? norm : -norm;
      const double tau = (beta - alpha) / beta;
      double v[2] = {0, 0};
      for (Index i = 0; i < k; ++i) v[i] = Yt(l, i) / (alpha - beta);
      B22t(l, l) = beta;
      Yt.row(l).setZero();
      const Index rest = N - l - 1;
      if (rest == 0) continue;
      // Apply the reflector to the rest of column l of B22ᵀ and of Ŷᵀ in one pass: this
      // sweep over B22 is the O(n³) part of the method, and it is memory-bound.
      double* g = &B22t(l + 1, l);
      double* y0 = &Yt(l + 1, 0);
      const double tv0 = tau * v[0];
      if (k == 1) {
        for (Index i = 0; i < rest; ++i) {
          const double wi = g[i] + v[0] * y0[i];
          g[i] -= tau * wi;
          y0[i] -= tv0 * wi;
        }
      } else {
        double* y1 = &Yt(l + 1, 1);
        const double tv1 = tau * v[1];
        for (Index i = 0; i < rest; ++i) {
          const double wi = g[i] + v[0] * y0[i] + v[1] * y1[i];
          g[i] -= tau * wi;
          y0[i] -= tv0 * wi;
          y1[i] -= tv1 * wi;
        }
      }
    }
    j += k;
  }
  return R;
}

Matrix hammarling_controllability(const Matrix& T, const Matrix& F) {
  if (T.rows() != T.cols() || F.rows() != T.rows())
    throw std::invalid_argument("Hammarling: T is " + std::to_string(T.rows()) + "x" +
                                std::to_string(T.cols()) + ", factor has " +
                                std::to_string(F.rows()) + " rows");
  const Matrix Tf = T.transpose().reverse();           // P Tᵀ P
  const Matrix G = F.transpose().rowwise().reverse();  // Fᵀ P
  const Matrix R = hammarling_observability(Tf, G);
  return R.transpose().reverse();  // P Rᵀ P
}

namespace {
// LAPACK's solver of op(TL)·X + isgn·X·op(TR) = scale·B for 1×1 and 2×2 TL, TR.
extern "C" void dlasy2_(const int* ltranl, const int* ltranr, const int* isgn, const int* n1,
                        const int* n2, const double* tl, const int* ldtl, const double* tr,
                        const int* ldtr, const double* b, const int* ldb, double* scale, double* x,
                        const int* ldx, double* xnorm, int* info);

// The diagonal blocks of a quasi-triangular T: (first row, size 1 or 2).
std::vector<std::pair<Index, int>> diagonal_blocks(const Matrix& T) {
  std::vector<std::pair<Index, int>> blocks;
  const Index n = T.rows();
  for (Index j = 0; j < n;) {
    const int size = j + 1 < n && T(j + 1, j) != 0.0 ? 2 : 1;
    blocks.emplace_back(j, size);
    j += size;
  }
  return blocks;
}
}  // namespace

bool is_block_diagonal(const Matrix& T) {
  if (T.rows() != T.cols()) return false;
  const Index n = T.rows();
  for (const auto& [first, size] : diagonal_blocks(T))
    for (Index j = first; j < first + size; ++j) {
      for (Index i = 0; i < first; ++i)
        if (T(i, j) != 0.0) return false;
      for (Index i = first + size; i < n; ++i)
        if (T(i, j) != 0.0) return false;
    }
  return true;
}

Matrix block_diagonal_gramian(const Matrix& T, const Matrix& F, bool observability) {
  const Index n = T.rows();
  if (T.cols() != n || (observability ? F.cols() : F.rows()) != n)
    throw std::invalid_argument("block-diagonal Gramian: T is " + std::to_string(T.rows()) + "x" +
                                std::to_string(T.cols()) + ", factor is " +
                                std::to_string(F.rows()) + "x" + std::to_string(F.cols()));
  if (!is_block_diagonal(T))
    throw std::invalid_argument(
        "block-diagonal Gramian: T has entries outside its diagonal blocks (use Hammarling)");
  const auto blocks = diagonal_blocks(T);
  for (const auto& [j, size] : blocks) {
    // A 1×1 or 2×2 block is stable iff its trace is negative and (2×2) its determinant
    // positive.
    const double tr = size == 1 ? T(j, j) : T(j, j) + T(j + 1, j + 1);
    const double det = size == 1 ? 1.0 : T(j, j) * T(j + 1, j + 1) - T(j, j + 1) * T(j + 1, j);
    if (!(tr < 0 && det > 0)) {
      const std::complex<double> disc = std::sqrt(std::complex<double>(tr * tr / 4 - det));
      throw std::invalid_argument(
          "block-diagonal Gramian: A is not stable: eigenvalue " +
          eigenvalue_string(size == 1 ? std::complex<double>(tr) : tr / 2 + disc) +
          " has real part >= 0, so the Gramian does not exist");
    }
  }
  // Columns of Ft are the states' rows of F (controllability) or columns (observability),
  // so that both equations read T_i X_ij + X_ij T_jᵀ = -f_i f_jᵀ up to the transposes.
  const Matrix Ft = observability ? F : Matrix(F.transpose());
  const Index m = Ft.rows();
  const int ltranl = observability ? 1 : 0, ltranr = observability ? 0 : 1, isgn = 1;
  const int ld = int(n), two = 2;
  Matrix X(n, n);
  for (size_t bj = 0; bj < blocks.size(); ++bj) {
    const auto [sj, nj] = blocks[bj];
    for (size_t bi = 0; bi <= bj; ++bi) {
      const auto [si, ni] = blocks[bi];
      double rhs[4], x[4], scale = 1, xnorm = 0;
      for (int b = 0; b < nj; ++b)
        for (int a = 0; a < ni; ++a) {
          double sum = 0;
          for (Index k = 0; k < m; ++k) sum += Ft(k, si + a) * Ft(k, sj + b);
          rhs[a + 2 * b] = -sum;
        }
      int info = 0;
      dlasy2_(&ltranl, &ltranr, &isgn, &ni, &nj, &T(si, si), &ld, &T(sj, sj), &ld, rhs, &two,
              &scale, x, &two, &xnorm, &info);
      if (info != 0 || scale != 1.0)
        throw std::runtime_error(
            "block-diagonal Gramian: LAPACK dlasy2 had to perturb or scale the equation of "
            "blocks " +
            std::to_string(si) + " and " + std::to_string(sj) +
            " (eigenvalues too close to the imaginary axis)");
      for (int b = 0; b < nj; ++b)
        for (int a = 0; a < ni; ++a) {
          X(si + a, sj + b) = x[a + 2 * b];
          X(sj + b, si + a) = x[a + 2 * b];
        }
    }
  }
  return X;
}

LyapunovResult solve_continuous_lyapunov(const Matrix& A, const Matrix& Q,
                                         const LyapunovOptions& options) {
  options.validate();
  check_square_finite(A, "solve_continuous_lyapunov");
  const Index n = A.rows();
  if (Q.rows() != n || Q.cols() != n)
    throw std::invalid_argument("solve_continuous_lyapunov: Q is " + std::to_string(Q.rows()) +
                                "x" + std::to_string(Q.cols()) + ", expected " + std::to_string(n) +
                                "x" + std::to_string(n));
  if (!Q.allFinite())
    throw std::invalid_argument("solve_continuous_lyapunov: Q has NaN or Inf entries");
  LyapunovResult r;
  if (n == 0) return r;
  const Matrix Qs = 0.5 * (Q + Q.transpose());
  const linalg::RealSchur s = linalg::real_schur(A);
  const Matrix Qt = s.U.transpose() * Qs * s.U;
  Matrix Xt;
  try {
    Xt = linalg::solve_quasi_triangular_sylvester(s.T, s.T, -Qt, +1, false, true, &r.scale);
  } catch (const std::runtime_error&) {
    throw std::invalid_argument(
        "solve_continuous_lyapunov: the equation is singular: A has eigenvalues λ, μ with "
        "λ + μ ≈ 0 (rightmost eigenvalue " +
        eigenvalue_string(rightmost_eigenvalue(s.eigenvalues)) + ")");
  }
  r.X = s.U * Xt * s.U.transpose();
  r.X = 0.5 * (r.X + r.X.transpose()).eval();
  r.relative_residual = options.compute_residual ? relative_residual(A, r.X, r.scale * Qs)
                                                 : std::numeric_limits<double>::quiet_NaN();
  return r;
}

CholeskyFactorResult lyapunov_cholesky_factor(const Matrix& A, const Matrix& B,
                                              const CholeskyFactorOptions& options) {
  options.validate();
  check_square_finite(A, "lyapunov_cholesky_factor");
  const Index n = A.rows();
  if (B.rows() != n)
    throw std::invalid_argument("lyapunov_cholesky_factor: B has " + std::to_string(B.rows()) +
                                " rows, A is " + std::to_string(n) + "x" + std::to_string(n));
  if (!B.allFinite())
    throw std::invalid_argument("lyapunov_cholesky_factor: B has NaN or Inf entries");
  CholeskyFactorResult r;
  r.L = Matrix::Zero(n, n);
  if (n == 0) return r;
  const linalg::RealSchur s = linalg::real_schur(A);
  const std::complex<double> right = rightmost_eigenvalue(s.eigenvalues);
  r.spectral_abscissa = right.real();
  if (!(right.real() < 0))
    throw std::invalid_argument("lyapunov_cholesky_factor: A is not stable: eigenvalue " +
                                eigenvalue_string(right) +
                                " has real part >= 0, so the Gramian does not exist");
  const Matrix Rc = hammarling_controllability(s.T, s.U.transpose() * B);
  const Matrix Lany = s.U * Rc.triangularView<Eigen::Upper>();
  auto lower_of = [](const Matrix& F) {  // lower triangular L with L Lᵀ = F Fᵀ
    Eigen::HouseholderQR<Matrix> qr(F.transpose());
    Matrix L = Matrix(qr.matrixQR().triangularView<Eigen::Upper>()).transpose();
    for (Index i = 0; i < L.cols(); ++i)
      if (L(i, i) < 0) L.col(i) = -L.col(i);
    return L;
  };
  switch (options.shape) {
    case FactorShape::kAny:
      r.L = Lany;
      break;
    case FactorShape::kLower:
      r.L = lower_of(Lany);
      break;
    case FactorShape::kUpper:  // X = P (P X P) P and P·lower·P is upper
      r.L = lower_of(Lany.colwise().reverse()).reverse();
      break;
  }
  if (options.compute_residual)
    r.relative_residual = relative_residual(A, r.L * r.L.transpose(), B * B.transpose());
  else
    r.relative_residual = std::numeric_limits<double>::quiet_NaN();
  return r;
}

}  // namespace modalab::core::reduction
