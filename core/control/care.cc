// CARE by Newton-Kleinman through the inputs' n·m unknowns on a structure in modal
// coordinates (solve_by_modal_newton says how), else by structure-preserving doubling (E. K.-W.
// Chu, H.-Y. Fan, W.-W. Lin, "A structure-preserving doubling algorithm for continuous-time
// algebraic Riccati equations", Linear Algebra Appl. 396, 2005), whose description we follow: with
// A_γ = A − γI and K = A_γᵀ + Q A_γ⁻¹ G, start from
//   E₀ = I + 2γ K⁻ᵀ,  G₀ = 2γ A_γ⁻¹ G K⁻¹,  H₀ = 2γ K⁻¹ Q A_γ⁻¹,
// and double: with W = I + G_k H_k,
//   E_{k+1} = E_k W⁻¹ E_k,  G_{k+1} = G_k + E_k W⁻¹ G_k E_kᵀ,  H_{k+1} = H_k + E_kᵀ H_k W⁻¹ E_k;
// H_k → X quadratically, at the rate max |(μ+γ)/(μ−γ)|^(2^k) over the closed-loop
// eigenvalues μ. Or by Laub's Schur method (A. J. Laub, "A Schur method for solving
// algebraic Riccati equations", IEEE TAC 24, 1979): the stable invariant subspace
// [U11; U21] of the Hamiltonian H = [A −G; −Q −Aᵀ] gives X = U21 U11⁻¹. Refined by Newton's method
// (D. L. Kleinman, IEEE TAC 13, 1968) in correction form: with A_k = A − G X_k and the
// residual R(X_k), solve A_kᵀ Δ + Δ A_k = −R(X_k), X_{k+1} = X_k + Δ (one Lyapunov
// equation per step). Normalised residual as in Higham's / Sun's backward-error bound
// denominators. Used for the servo design of journal note 2 (weights R_x, R_u).
#include "core/control/care.h"

#include <cblas.h>
#include <lapacke.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/QR>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <future>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/detail/check.h"
#include "core/linalg/diagonal_blocks.h"
#include "core/linalg/schur.h"

namespace modalab::core::control {
namespace {

constexpr double kEps = std::numeric_limits<double>::epsilon();
// kModalNewton's reach. Its ~19 steps cost one LU of n·m unknowns each, (2/3)(n·m)³, against
// the doubling's ~17 steps of ~17 n³: less for m ≤ 2 only (modal n = 2000: m = 2 11.8 s
// against 25.5 s; m = 3 would take ~34 s). It keeps a 4×4 inverse per pair of blocks,
// 128 bytes each (1500 blocks: 0.29 GB), and the n·m × n·m system (n·m = 6000: 0.29 GB).
constexpr Eigen::Index kModalNewtonMaxInputs = 2, kModalNewtonMaxBlocks = 1500;
// The normalised residual above which its X is not taken (the doubling solves instead).
constexpr double kModalNewtonResidual = 1e-12;

std::string format_eigenvalues(const Eigen::VectorXcd& v) {
  std::ostringstream s;
  s.precision(6);
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    if (v(i).imag() < 0) continue;  // conjugates once
    if (s.tellp() > 0) s << ", ";
    s << v(i).real();
    if (v(i).imag() != 0) s << " ± j" << v(i).imag();
  }
  return s.str();
}

// Eigenvalues only, by LAPACK dgeev (blocked Hessenberg QR; faster than Eigen's for
// large n).
Eigen::VectorXcd eigenvalues(Eigen::MatrixXd M) {
  const lapack_int n = lapack_int(M.rows());
  Eigen::VectorXd wr(n), wi(n);
  if (n == 0) return {};
  lapack_int info = LAPACKE_dgeev(LAPACK_COL_MAJOR, 'N', 'N', n, M.data(), n, wr.data(), wi.data(),
                                  nullptr, 1, nullptr, 1);
  if (info != 0) throw std::runtime_error("LAPACK dgeev failed, info " + std::to_string(info));
  Eigen::VectorXcd e(n);
  for (lapack_int i = 0; i < n; ++i) e(i) = {wr(i), wi(i)};
  return e;
}

// The Newton correction A_kᵀ Δ + Δ A_k = C (C symmetric) with the closed-loop matrix of the
// Schur solution factored as A_k = W T W⁻¹ (W = U11, T = T11 of the ordered Hamiltonian
// Schur form, see solve_care): with Y = Wᵀ Δ W it becomes Tᵀ Y + Y T = Wᵀ C W, one
// quasi-triangular Sylvester solve (dtrsyl3), and Δ = W⁻ᵀ Y W⁻¹ by the LU of Wᵀ that gave
// X. No Schur form of A_k is computed: the factorization of the Schur step is reused.
// For later steps A_k has moved by −GΔ (rounding size), so those steps are a Newton
// iteration with the operator frozen at the first step; they converge linearly at a rate
// of about ‖GΔ‖/sep(T), i.e. at once here, and are kept only while the residual falls.
class FrozenNewtonOperator {
 public:
  FrozenNewtonOperator(const linalg::Matrix& T11, const Eigen::MatrixXd& W,
                       const Eigen::PartialPivLU<Eigen::MatrixXd>& lu_wt)
      : T_(T11), W_(W), lu_wt_(lu_wt) {}
  Eigen::MatrixXd solve(const Eigen::MatrixXd& C) const {
    const linalg::Matrix Ct = W_.transpose() * C * W_;
    double scale = 1;
    const linalg::Matrix Y = linalg::solve_quasi_triangular_sylvester(
        T_, T_, Ct, +1, /*transA=*/true, /*transB=*/false, &scale);
    const Eigen::MatrixXd Z = lu_wt_.solve(Y / scale);            // W⁻ᵀ Y
    Eigen::MatrixXd D = lu_wt_.solve(Z.transpose()).transpose();  // W⁻ᵀ Y W⁻¹
    return (0.5 * (D + D.transpose())).eval();
  }

 private:
  const linalg::Matrix& T_;
  const Eigen::MatrixXd& W_;
  const Eigen::PartialPivLU<Eigen::MatrixXd>& lu_wt_;
};

// Dense n×n products and LU solves of the doubling steps through OpenBLAS (threaded,
// run-time dispatched kernels; Eigen's own products here are single-threaded and built for
// baseline x86-64).
// c = alpha·op(a)·op(b) + beta·c.
void gemm(bool ta, bool tb, double alpha, const Eigen::MatrixXd& a, const Eigen::MatrixXd& b,
          double beta, Eigen::MatrixXd& c) {
  const Eigen::Index m = ta ? a.cols() : a.rows(), k = ta ? a.rows() : a.cols();
  const Eigen::Index n = tb ? b.rows() : b.cols();
  if (beta == 0) c.resize(m, n);
  if (m == 0 || n == 0) return;
  cblas_dgemm(CblasColMajor, ta ? CblasTrans : CblasNoTrans, tb ? CblasTrans : CblasNoTrans, int(m),
              int(n), int(k), alpha, a.data(), int(a.rows()), b.data(), int(b.rows()), beta,
              c.data(), int(c.rows()));
}

// LU with partial pivoting (dgetrf) and its reciprocal 1-norm condition estimate (dgecon).
class DenseLu {
 public:
  explicit DenseLu(Eigen::MatrixXd a) : lu_(std::move(a)), piv_(size_t(lu_.rows())) {
    const lapack_int n = lapack_int(lu_.rows());
    const double anorm = lu_.cwiseAbs().colwise().sum().maxCoeff();
    const lapack_int info = LAPACKE_dgetrf(LAPACK_COL_MAJOR, n, n, lu_.data(), n, piv_.data());
    if (info < 0) throw std::runtime_error("LAPACK dgetrf: invalid argument");
    if (info > 0 || !std::isfinite(anorm)) return;  // exactly singular: rcond_ stays 0
    if (LAPACKE_dgecon(LAPACK_COL_MAJOR, '1', n, lu_.data(), n, anorm, &rcond_) != 0) rcond_ = 0;
  }
  double rcond() const { return rcond_; }
  // op(A)⁻¹·b.
  Eigen::MatrixXd solve(Eigen::MatrixXd b, bool transpose = false) const {
    const lapack_int n = lapack_int(lu_.rows());
    if (LAPACKE_dgetrs(LAPACK_COL_MAJOR, transpose ? 'T' : 'N', n, lapack_int(b.cols()), lu_.data(),
                       n, piv_.data(), b.data(), n) != 0)
      throw std::runtime_error("LAPACK dgetrs: invalid argument");
    return b;
  }

 private:
  Eigen::MatrixXd lu_;
  std::vector<lapack_int> piv_;
  double rcond_ = 0;
};

// The doubling iteration (header comment) for AᵀX + XA − XGX + Q = 0 with shift γ > 0.
// Returns X, or an empty matrix with `failure` set when a factorisation is singular to
// working precision, a value is not finite, or it has not converged in max_steps.
Eigen::MatrixXd structured_doubling(const Eigen::MatrixXd& A, const Eigen::MatrixXd& G,
                                    const Eigen::MatrixXd& Q, double gamma, int max_steps,
                                    double tol, int& steps, std::string& failure) {
  const Eigen::Index n = A.rows();
  const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(n, n);
  auto singular = [&](const DenseLu& lu, const char* name) {
    if (lu.rcond() > kEps) return false;
    std::ostringstream m;
    m.precision(3);
    m << name << " is singular to working precision (rcond " << lu.rcond() << ", shift " << gamma
      << ")";
    failure = m.str();
    return true;
  };
  const DenseLu lu_a(A - gamma * I);
  if (singular(lu_a, "A - shift*I")) return {};
  const Eigen::MatrixXd AiG = lu_a.solve(G);  // A_γ⁻¹ G
  Eigen::MatrixXd K = A.transpose() - gamma * I;
  gemm(false, false, 1.0, Q, AiG, 1.0, K);  // A_γᵀ + Q A_γ⁻¹ G
  const DenseLu lu_k(K);
  if (singular(lu_k, "the Cayley transform's K")) return {};
  Eigen::MatrixXd E = I + 2 * gamma * lu_k.solve(I, true);  // I + 2γ K⁻ᵀ
  Eigen::MatrixXd Gk = 2 * gamma * lu_k.solve(AiG.transpose(), true).transpose();  // 2γ A_γ⁻¹G K⁻¹
  Eigen::MatrixXd Hk = 2 * gamma * lu_k.solve(lu_a.solve(Q, true).transpose());  // 2γ K⁻¹ Q A_γ⁻¹
  Eigen::MatrixXd W, Y1, Y2, T, En;
  for (steps = 1; steps <= max_steps; ++steps) {
    W = I;
    gemm(false, false, 1.0, Gk, Hk, 1.0, W);  // I + G_k H_k
    const DenseLu lu_w(W);
    if (singular(lu_w, "I + G_k H_k")) return {};
    Y1 = lu_w.solve(E);                       // W⁻¹ E_k
    Y2 = lu_w.solve(Gk);                      // W⁻¹ G_k
    gemm(false, false, 1.0, E, Y1, 0.0, En);  // E_k W⁻¹ E_k
    gemm(false, true, 1.0, Y2, E, 0.0, T);
    gemm(false, false, 1.0, E, T, 1.0, Gk);  // G_k + E_k W⁻¹ G_k E_kᵀ
    gemm(false, false, 1.0, Hk, Y1, 0.0, T);
    gemm(true, false, 1.0, E, T, 0.0, Y2);  // the change of H: E_kᵀ H_k W⁻¹ E_k
    Hk += Y2;
    Gk = (0.5 * (Gk + Gk.transpose())).eval();
    Hk = (0.5 * (Hk + Hk.transpose())).eval();
    E.swap(En);
    const double change = Y2.norm(), size = Hk.norm();
    if (!std::isfinite(change) || !std::isfinite(size)) {
      failure = "a doubling step produced Inf or NaN";
      return {};
    }
    if (change <= tol * size) return Hk;
  }
  steps = max_steps;
  std::ostringstream m;
  m.precision(3);
  m << "no convergence in " << max_steps << " doubling steps (shift " << gamma
    << "): closed-loop eigenvalues near the imaginary axis";
  failure = m.str();
  return {};
}

// γ for the Cayley transform: the geometric mean of the ends of the closed loop's expected
// spectrum, so that both map equally far inside the unit circle. Its ends are estimated by
// the smallest and largest |λ| of A, the largest raised to weight_scale = √(‖G‖₂‖Q‖₂) (1/s)
// when the weights dominate (the closed loop's poles move out to about that radius: dense
// n = 400 needs 9 doubling steps with it, 11 without). 1 when both are 0; nudged off an
// eigenvalue of A.
double doubling_shift(const Eigen::VectorXcd& eigenvalues, double weight_scale) {
  double hi = 0;
  for (Eigen::Index i = 0; i < eigenvalues.size(); ++i)
    if (std::isfinite(std::abs(eigenvalues(i)))) hi = std::max(hi, std::abs(eigenvalues(i)));
  // Eigenvalues below 1e-8·max are rigid-body modes at rounding distance from 0: the closed
  // loop moves them to the scale of the weights, not to 1e-9.
  double lo = std::numeric_limits<double>::infinity();
  for (Eigen::Index i = 0; i < eigenvalues.size(); ++i) {
    const double a = std::abs(eigenvalues(i));
    if (a > 1e-8 * hi && std::isfinite(a)) lo = std::min(lo, a);
  }
  if (std::isfinite(weight_scale)) hi = std::max(hi, weight_scale);
  if (!std::isfinite(lo)) lo = hi;
  double gamma = hi > 0 ? std::sqrt(lo * hi) : 1.0;
  for (Eigen::Index i = 0; i < eigenvalues.size(); ++i)
    if (std::abs(eigenvalues(i) - gamma) < 1e-6 * gamma) gamma *= 1.1;
  return gamma;
}

// The Newton correction A_kᵀ Δ + Δ A_k = C with A_k = U T Uᵀ (real Schur form, orthogonal U):
// Tᵀ Y + Y T = Uᵀ C U, Δ = U Y Uᵀ.
Eigen::MatrixXd newton_correction(const linalg::RealSchur& closed_loop, const Eigen::MatrixXd& C) {
  const linalg::Matrix& U = closed_loop.U;
  Eigen::MatrixXd CU, Ct, UY, D;
  gemm(false, false, 1.0, C, U, 0.0, CU);
  gemm(true, false, 1.0, U, CU, 0.0, Ct);  // Uᵀ C U
  double scale = 1;
  const linalg::Matrix Y = linalg::solve_quasi_triangular_sylvester(
      closed_loop.T, closed_loop.T, Ct, +1, /*transA=*/true, /*transB=*/false, &scale);
  gemm(false, false, 1.0 / scale, U, Y, 0.0, UY);
  gemm(false, true, 1.0, UY, U, 0.0, D);  // U Y Uᵀ
  return (0.5 * (D + D.transpose())).eval();
}

struct Prepared {
  Eigen::MatrixXd M;  // L⁻¹ Bᵀ with R = L Lᵀ: G = Mᵀ M
  Eigen::MatrixXd G;  // B R⁻¹ Bᵀ
  Eigen::LLT<Eigen::MatrixXd> llt;
  // ‖G‖₂ = λmax(M Mᵀ), from the m×m Gram matrix.
  double norm2_G() const {
    if (M.size() == 0) return 0;
    const Eigen::MatrixXd gram = M * M.transpose();
    return Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(gram, Eigen::EigenvaluesOnly)
        .eigenvalues()
        .cwiseAbs()
        .maxCoeff();
  }
};

void check_shapes(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::MatrixXd& Q,
                  const Eigen::MatrixXd& R, const CareNames& nm) {
  const char* what = nm.equation.c_str();
  auto shape = [&](const Eigen::MatrixXd& M, const char* name, Eigen::Index r, Eigen::Index c) {
    if (M.rows() != r || M.cols() != c) {
      std::ostringstream s;
      s << what << ": " << name << " is " << M.rows() << "x" << M.cols() << ", expected " << r
        << "x" << c;
      throw std::invalid_argument(s.str());
    }
    if (!M.allFinite())
      throw std::invalid_argument(std::string(what) + ": " + name + " has NaN or Inf entries");
  };
  const Eigen::Index n = A.rows(), m = B.cols();
  shape(A, "A", n, n);
  shape(B, "B", n, m);
  shape(Q, nm.Q.c_str(), n, n);
  shape(R, nm.R.c_str(), m, m);
  if (m == 0) throw std::invalid_argument(std::string(what) + ": B has no columns (no inputs)");
}

Prepared prepare(const Eigen::MatrixXd& B, const Eigen::MatrixXd& R, const CareNames& nm) {
  const std::string what = nm.equation + ": " + nm.R;
  const double nr = R.norm();
  if ((R - R.transpose()).norm() > 1e-12 * nr) {
    std::ostringstream m;
    m.precision(3);
    m << what << " is not symmetric (‖R − Rᵀ‖/‖R‖ = " << (R - R.transpose()).norm() / nr << ")";
    throw std::invalid_argument(m.str());
  }
  const Eigen::MatrixXd Rs = 0.5 * (R + R.transpose());
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(Rs, Eigen::EigenvaluesOnly);
  const double lmin = es.eigenvalues().size() ? es.eigenvalues()(0) : 0;
  const double lmax = es.eigenvalues().size() ? es.eigenvalues().cwiseAbs().maxCoeff() : 0;
  if (!(lmin > double(R.rows()) * kEps * lmax) || !(lmax > 0)) {
    std::ostringstream s;
    s << what << " is not positive definite (smallest eigenvalue " << lmin << ", largest " << lmax
      << ")";
    throw std::invalid_argument(s.str());
  }
  Prepared p;
  p.llt.compute(Rs);
  if (p.llt.info() != Eigen::Success)
    throw std::invalid_argument(what + " is not positive definite (Cholesky failed)");
  p.M = p.llt.matrixL().solve(B.transpose());
  p.G = p.M.transpose() * p.M;
  return p;
}

// The state weight's checks (symmetric, positive semidefinite) and, on demand, Q^{1/2} as a
// full-row-rank factor C with CᵀC = Q (eigenvalues below 100·n·ε·λmax dropped), which only
// the detectability check of unstable modes needs. A diagonal Q (the usual state weights)
// costs O(n²); any other Q LAPACK's dsyevd, eigenvalues only until the factor is asked for.
class StateWeight {
 public:
  StateWeight(const Eigen::MatrixXd& Q, const CareNames& nm)
      : Q_(Q), what_(nm.equation + ": " + nm.Q) {
    const double nq = Q.norm();
    const double asym = (Q - Q.transpose()).norm();
    if (asym > 1e-12 * std::max(nq, 1e-300)) {
      std::ostringstream m;
      m.precision(3);
      m << what_ << " is not symmetric (‖Q − Qᵀ‖/‖Q‖ = " << asym / nq << ")";
      throw std::invalid_argument(m.str());
    }
    const Eigen::Index n = Q.rows();
    diagonal_ = true;
    for (Eigen::Index j = 0; j < n && diagonal_; ++j)
      for (Eigen::Index i = 0; i < n; ++i)
        if (i != j && Q(i, j) != 0.0) {
          diagonal_ = false;
          break;
        }
    eigenvalues_ = diagonal_ ? Eigen::VectorXd(Q.diagonal()) : symmetric_eigen(false, nullptr);
    const double lmax = n ? eigenvalues_.cwiseAbs().maxCoeff() : 0;
    floor_ = 100 * double(n) * kEps * lmax;
    const double lmin = n ? eigenvalues_.minCoeff() : 0;
    if (lmin < -floor_) {
      std::ostringstream m;
      m << what_ << " is not positive semidefinite (smallest eigenvalue " << lmin << ")";
      throw std::invalid_argument(m.str());
    }
  }

  // ‖Q‖₂ (Q is symmetric: its largest |eigenvalue|).
  double norm2() const { return eigenvalues_.size() ? eigenvalues_.cwiseAbs().maxCoeff() : 0; }

  Eigen::MatrixXd factor() const {
    const Eigen::Index n = Q_.rows();
    Eigen::MatrixXd vectors;
    const Eigen::VectorXd l = diagonal_ ? eigenvalues_ : symmetric_eigen(true, &vectors);
    std::vector<Eigen::Index> keep;
    for (Eigen::Index i = 0; i < l.size(); ++i)
      if (l(i) > floor_) keep.push_back(i);
    Eigen::MatrixXd C = Eigen::MatrixXd::Zero(Eigen::Index(keep.size()), n);
    for (size_t k = 0; k < keep.size(); ++k) {
      const Eigen::Index i = keep[k];
      if (diagonal_)
        C(Eigen::Index(k), i) = std::sqrt(l(i));
      else
        C.row(Eigen::Index(k)) = std::sqrt(l(i)) * vectors.col(i).transpose();
    }
    return C;
  }

 private:
  // Eigenvalues (ascending) of the symmetric part of Q, and its eigenvectors when asked.
  Eigen::VectorXd symmetric_eigen(bool with_vectors, Eigen::MatrixXd* vectors) const {
    Eigen::MatrixXd S = 0.5 * (Q_ + Q_.transpose());
    const lapack_int n = lapack_int(S.rows());
    Eigen::VectorXd w(n);
    if (n > 0 && LAPACKE_dsyevd(LAPACK_COL_MAJOR, with_vectors ? 'V' : 'N', 'U', n, S.data(), n,
                                w.data()) != 0)
      throw std::runtime_error(what_ + ": LAPACK dsyevd failed on the state weight");
    if (vectors) *vectors = std::move(S);
    return w;
  }

  const Eigen::MatrixXd& Q_;
  std::string what_;
  bool diagonal_ = true;
  Eigen::VectorXd eigenvalues_;
  double floor_ = 0;
};

// A k×p block with p > k replaced by the k×k triangular factor of its QR on the right
// (M = Rᵀ Qᵀ, so M Mᵀ = Rᵀ R): same column space, so the same controllability, and the
// staircase and PBH work on k columns instead of p (Q = I gives p = n columns).
Eigen::MatrixXd compress_columns(const Eigen::MatrixXd& M) {
  if (M.cols() <= M.rows()) return M;
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(M.transpose());  // Mᵀ = Q R, M = Rᵀ Qᵀ
  return qr.matrixQR().topRows(M.rows()).triangularView<Eigen::Upper>().transpose();
}

// The unstable / imaginary-axis modes of A must be controllable by B (stabilisability) and
// observable through C = Q^{1/2} (detectability). One real Schur form of A serves both.
// With the stable eigenvalues leading, A = U [Ts *; 0 Tu] Uᵀ: the left eigenvectors of Tu's
// eigenvalues are [0 w] in these coordinates, so (A, B) is stabilisable iff (Tu, U2ᵀB) is
// controllable. Reordered with the unstable ones leading, A = V [Tu' *; 0 Ts'] Vᵀ: their
// right eigenvectors lie in span V1, so (A, C) is detectable iff (Tu', C V1) is observable.
// Each decision by the staircase, cross-checked by PBH.
// s is that Schur form of A with the eigenvalues of Re λ < −delta leading.
void check_stabilisable_and_detectable(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                                       const StateWeight& weight, double delta,
                                       const StructureOptions& so, const CareNames& nm,
                                       linalg::RealSchur s) {
  const std::string& what = nm.equation;
  const Eigen::Index n = A.rows();
  const Eigen::Index nu = n - s.selected;
  if (nu == 0) return;
  auto refuse = [&](const StructureResult& r, const std::string& pair, const std::string& property,
                    const std::string& mode_word) {
    bool pbh_fail = false;
    for (const PbhMargin& pm : r.pbh) pbh_fail = pbh_fail || !pm.controllable;
    if (r.complete() && !pbh_fail) return;
    std::ostringstream m;
    m << what << ": " << pair << " is not " << property << ": ";
    if (!r.complete()) {
      m << nu - r.dimension << " of the " << nu << " unstable or imaginary-axis modes are "
        << mode_word << " (eigenvalue(s) " << format_eigenvalues(r.uncontrollable_eigenvalues)
        << ")";
    } else {
      m << "PBH finds unstable mode(s) " << mode_word << ":";
      for (const PbhMargin& pm : r.pbh)
        if (!pm.controllable)
          m << " " << pm.eigenvalue.real() << "±j" << pm.eigenvalue.imag() << " (margin "
            << pm.margin << ")";
    }
    throw std::invalid_argument(m.str());
  };
  // Rank decisions relative to the full A, B and C, not to their projections (a projected
  // B of rounding size must not be normalised up to 1).
  StructureOptions scaled = so;
  scaled.reference_norm_A = A.norm();
  scaled.reference_norm_B = B.norm();
  refuse(controllability(s.T.bottomRightCorner(nu, nu),
                         compress_columns(s.U.rightCols(nu).transpose() * B), scaled),
         nm.b_pair, nm.b_property, nm.b_mode);

  const Eigen::MatrixXd C = weight.factor();
  if (C.rows() == 0) {
    std::ostringstream m;
    m << what << ": " << nm.q_pair << " is not " << nm.q_property << ": " << nm.Q
      << " = 0 reaches none of the " << nu << " unstable or imaginary-axis modes";
    throw std::invalid_argument(m.str());
  }
  std::vector<int> unstable(static_cast<size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) unstable[size_t(i)] = !(s.eigenvalues(i).real() < -delta);
  linalg::reorder_schur(s, unstable);
  const Eigen::Index nu2 = s.selected;
  scaled.reference_norm_B = C.norm();
  refuse(observability(s.T.topLeftCorner(nu2, nu2),
                       compress_columns((C * s.U.leftCols(nu2)).transpose()).transpose(), scaled),
         nm.q_pair, nm.q_property, nm.q_mode);
}

struct Residual {
  Eigen::MatrixXd matrix;
  double normalised = 0;
};

Residual residual_of(const Eigen::MatrixXd& A, const Prepared& p, const Eigen::MatrixXd& Q,
                     const Eigen::MatrixXd& X, double na, double ng, double nq) {
  Eigen::MatrixXd XA;
  gemm(false, false, 1.0, X, A, 0.0, XA);
  const Eigen::MatrixXd W = p.M * X;  // XGX = WᵀW
  Residual r;
  r.matrix = XA + XA.transpose() + Q;
  gemm(true, false, -1.0, W, W, 1.0, r.matrix);
  r.matrix = (0.5 * (r.matrix + r.matrix.transpose())).eval();
  const double nx = X.norm();
  const double den = nq + 2 * na * nx + nx * nx * ng;
  r.normalised = den > 0 ? r.matrix.norm() / den : 0.0;
  return r;
}

}  // namespace

void CareOptions::validate() const {
  if (method != CareMethod::kAuto && method != CareMethod::kModalNewton &&
      method != CareMethod::kDoubling && method != CareMethod::kSchur)
    throw std::invalid_argument(
        "CareOptions: method is not kAuto, kModalNewton, kDoubling or kSchur");
  if (max_modal_newton_steps < 1 || max_modal_newton_steps > 1000)
    throw std::invalid_argument("CareOptions: max_modal_newton_steps must be in [1, 1000], is " +
                                std::to_string(max_modal_newton_steps));
  if (max_doubling_steps < 1 || max_doubling_steps > 1000)
    throw std::invalid_argument("CareOptions: max_doubling_steps must be in [1, 1000], is " +
                                std::to_string(max_doubling_steps));
  if (!(doubling_tolerance > 0 && doubling_tolerance < 1))
    throw std::invalid_argument("CareOptions: doubling_tolerance must be in (0, 1)");
  if (max_refinement_steps < 0 || max_refinement_steps > 100)
    throw std::invalid_argument("CareOptions: max_refinement_steps must be in [0, 100], is " +
                                std::to_string(max_refinement_steps));
  if (!std::isfinite(refinement_target) || refinement_target < 0)
    throw std::invalid_argument("CareOptions: refinement_target must be >= 0");
  if (!std::isfinite(axis_tolerance) || axis_tolerance < 0 || axis_tolerance >= 1)
    throw std::invalid_argument("CareOptions: axis_tolerance must be in [0, 1), is " +
                                detail::num(axis_tolerance));
  structure.validate();
}

double care_residual(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::MatrixXd& Q,
                     const Eigen::MatrixXd& R, const Eigen::MatrixXd& X) {
  CareNames nm;
  nm.equation = "care_residual";
  check_shapes(A, B, Q, R, nm);
  if (X.rows() != A.rows() || X.cols() != A.rows())
    throw std::invalid_argument("care_residual: X has the wrong shape");
  const Prepared p = prepare(B, R, nm);
  return residual_of(A, p, Q, X, A.norm(), p.G.norm(), Q.norm()).normalised;
}

namespace {

// The closed loop A − G X (one GEMM).
Eigen::MatrixXd closed_loop_matrix(const Eigen::MatrixXd& A, const Prepared& p,
                                   const Eigen::MatrixXd& X) {
  Eigen::MatrixXd closed_loop = A;
  gemm(false, false, -1.0, p.G, X, 1.0, closed_loop);
  return closed_loop;
}

// Newton-Kleinman refinement: X += correction(−R(X)) while the normalised residual falls
// (each step solves A_kᵀ Δ + Δ A_k = −R(X) with the method's own factorisation of A_k).
// Sets res.residual and res.refinement_steps.
template <class Correction>
void refine(const Eigen::MatrixXd& A, const Prepared& p, const Eigen::MatrixXd& Q, double na,
            double ng, double nq, const CareOptions& options, Correction&& correction,
            Eigen::MatrixXd& X, Residual& r, CareResult& res) {
  for (int k = 0; k < options.max_refinement_steps; ++k) {
    if (r.normalised <= options.refinement_target) break;
    Eigen::MatrixXd Xn;
    try {
      Xn = X + correction(-r.matrix);
    } catch (const std::runtime_error&) {
      break;  // T and −T numerically share eigenvalues (dtrsyl): keep X
    }
    Residual rn = residual_of(A, p, Q, Xn, na, ng, nq);
    if (!(rn.normalised < r.normalised)) break;
    X = std::move(Xn);
    r = std::move(rn);
    ++res.refinement_steps;
  }
  res.residual = r.normalised;
}

// Laub's Schur method for X̃ = X/ρ on the Hamiltonian [A −ρG; −Q/ρ −Aᵀ], then Newton
// refinement on its own factorization A − G X = U11 T11 U11⁻¹. Fills X's fields of res.
Eigen::MatrixXd solve_by_hamiltonian_schur(const Eigen::MatrixXd& A, const Prepared& p,
                                           const Eigen::MatrixXd& Q, double rho, double na,
                                           double ng, double nq, const CareOptions& options,
                                           CareResult& res) {
  const char* what = options.names.equation.c_str();
  const Eigen::Index n = A.rows();
  auto t = std::chrono::steady_clock::now();
  linalg::Matrix H(2 * n, 2 * n);
  H.topLeftCorner(n, n) = A;
  H.topRightCorner(n, n) = -rho * p.G;
  H.bottomLeftCorner(n, n) = -Q / rho;
  H.bottomRightCorner(n, n) = -A.transpose();
  const linalg::RealSchur s =
      linalg::real_schur(H, [](std::complex<double> z) { return z.real() < 0; });
  res.seconds.hamiltonian_schur = detail::seconds_since(t);
  if (s.selected != n) {
    std::ostringstream m;
    m << what << ": the Hamiltonian has " << s.selected << " eigenvalues with Re < 0, expected "
      << n << ": eigenvalues on (or numerically at) the imaginary axis, no stabilising solution";
    throw std::runtime_error(m.str());
  }
  t = std::chrono::steady_clock::now();
  const Eigen::MatrixXd U11 = s.U.topLeftCorner(n, n), U21 = s.U.bottomLeftCorner(n, n);
  // X U11 = U21  <=>  U11ᵀ Xᵀ = U21ᵀ (LU with partial pivoting, no inverse).
  const Eigen::PartialPivLU<Eigen::MatrixXd> lu(U11.transpose());
  res.u11_rcond = lu.rcond();
  if (!(res.u11_rcond > kEps)) {
    std::ostringstream m;
    m.precision(3);
    m << what << ": U11 is singular (rcond " << res.u11_rcond << "): no stabilising solution";
    throw std::runtime_error(m.str());
  }
  Eigen::MatrixXd X = rho * lu.solve(U21.transpose()).transpose();
  const double nx0 = X.norm();
  res.symmetry_error = nx0 > 0 ? (X - X.transpose()).norm() / nx0 : 0.0;
  X = (0.5 * (X + X.transpose())).eval();
  Residual r = residual_of(A, p, Q, X, na, ng, nq);
  res.schur_residual = r.normalised;
  res.seconds.solve_x = detail::seconds_since(t);

  t = std::chrono::steady_clock::now();
  const linalg::Matrix T11 = s.T.topLeftCorner(n, n);
  const FrozenNewtonOperator newton(T11, U11, lu);
  refine(
      A, p, Q, na, ng, nq, options, [&](const Eigen::MatrixXd& C) { return newton.solve(C); }, X, r,
      res);
  res.seconds.refinement = detail::seconds_since(t);
  t = std::chrono::steady_clock::now();
  // Of the refined X, by dgeev (the Hamiltonian's stable eigenvalues belong to the Schur X).
  res.closed_loop_eigenvalues = eigenvalues(closed_loop_matrix(A, p, X));
  res.seconds.closed_loop_eigenvalues = detail::seconds_since(t);
  res.method = CareMethod::kSchur;
  return X;
}

// A structure in real modal coordinates: A block diagonal with 1×1 and 2×2 blocks
// (linalg::diagonal_blocks). The blocks' first rows, with n at the end; empty when A has a
// nonzero entry outside them.
std::vector<Eigen::Index> modal_block_starts(const Eigen::MatrixXd& A) {
  const linalg::DiagonalBlocks d = linalg::diagonal_blocks(A);
  if (d.coupling) return {};
  std::vector<Eigen::Index> starts;
  for (const linalg::DiagonalBlock& b : d.blocks) starts.push_back(b.first);
  starts.push_back(A.rows());
  return starts;
}

// Whether every eigenvalue of a block-diagonal A (blocks at `starts`) has Re λ < −delta.
bool modal_blocks_stable(const Eigen::MatrixXd& A, const std::vector<Eigen::Index>& starts,
                         double delta) {
  for (size_t b = 0; b + 1 < starts.size(); ++b) {
    const Eigen::Index i = starts[b];
    if (starts[b + 1] - i == 1) {
      if (!(A(i, i) < -delta)) return false;
      continue;
    }
    const double tr = A(i, i) + A(i + 1, i + 1);
    const double det = A(i, i) * A(i + 1, i + 1) - A(i, i + 1) * A(i + 1, i);
    const double disc = tr * tr / 4 - det;
    const double right = disc < 0 ? tr / 2 : tr / 2 + std::sqrt(disc);
    if (!(right < -delta)) return false;
  }
  return true;
}

// L(X) = AᵀX + XA for a block-diagonal A, inverted block by block: X_IJ solves the small
// Sylvester equation A_Iᵀ X_IJ + X_IJ A_J = C_IJ (at most 4 unknowns, vec(X_IJ) column-
// major; the Kronecker matrix I ⊗ A_Iᵀ + A_Jᵀ ⊗ I inverted once per pair of blocks).
class ModalLyapunov {
 public:
  ModalLyapunov(const Eigen::MatrixXd& A, std::vector<Eigen::Index> starts)
      : starts_(std::move(starts)), blocks_(starts_.size() - 1), inverse_(blocks_ * blocks_) {
    for (size_t J = 0; J < blocks_; ++J)
      for (size_t I = 0; I < blocks_; ++I) {
        const Eigen::Index p = size(I), q = size(J), oi = start(I), oj = start(J);
        Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 4, 4> K(p * q, p * q);  // no heap
        K.setZero();
        for (Eigen::Index l = 0; l < q; ++l)
          for (Eigen::Index k = 0; k < p; ++k)
            for (Eigen::Index l2 = 0; l2 < q; ++l2)
              for (Eigen::Index k2 = 0; k2 < p; ++k2)
                K(k + p * l, k2 + p * l2) =
                    (l == l2 ? A(oi + k2, oi + k) : 0.0) + (k == k2 ? A(oj + l2, oj + l) : 0.0);
        Eigen::Matrix4d inv = Eigen::Matrix4d::Zero();
        inv.topLeftCorner(p * q, p * q) = K.inverse();
        inverse_[J * blocks_ + I] = inv;
      }
  }
  size_t blocks() const { return blocks_; }
  Eigen::Index start(size_t b) const { return starts_[b]; }
  Eigen::Index size(size_t b) const { return starts_[b + 1] - starts_[b]; }
  // vec(X_IJ) of vec(C_IJ) (both padded to 4).
  Eigen::Vector4d solve(size_t I, size_t J, const Eigen::Vector4d& c) const {
    return inverse_[J * blocks_ + I] * c;
  }

 private:
  std::vector<Eigen::Index> starts_;
  size_t blocks_;
  std::vector<Eigen::Matrix4d> inverse_;  // [J * blocks + I]
};

// Newton-Kleinman for a structure in modal coordinates with few inputs (kModalNewton in
// care.h). With B̂ = Mᵀ (G = B̂B̂ᵀ) and Z = X B̂ (n×m), the step's Lyapunov equation
//   (A − B̂Z_kᵀ)ᵀX + X(A − B̂Z_kᵀ) = −Q − Z_kZ_kᵀ
// reads L(X) = −Q − Z_kZ_kᵀ + Z_kZᵀ + ZZ_kᵀ with L(X) = AᵀX + XA, which a block-diagonal A
// inverts block by block (ModalLyapunov). Multiplied by B̂ it is the n·m-unknown linear
// system (I − T_k) Z = L⁻¹(−Q − Z_kZ_kᵀ) B̂, T_k(Z) = L⁻¹(Z_kZᵀ + ZZ_kᵀ) B̂ (the
// Sherman-Morrison-Woodbury form of the closed loop's Lyapunov operator): each step one
// dense LU of n·m unknowns, O(n²m²) to form, instead of an n×n Lyapunov solve. From
// Z_0 = 0 (A stable, so K = 0 stabilises) the iterates converge monotonically to the
// stabilising solution, quadratically near it; X itself is formed once, at the end.
Eigen::MatrixXd solve_by_modal_newton(const Eigen::MatrixXd& A, const Prepared& p,
                                      const Eigen::MatrixXd& Q, std::vector<Eigen::Index> starts,
                                      double na, double ng, double nq, const CareOptions& options,
                                      CareResult& res) {
  auto t = std::chrono::steady_clock::now();
  const Eigen::Index n = A.rows(), m = p.M.rows(), nm = n * m;
  const Eigen::MatrixXd Bh = p.M.transpose();
  const ModalLyapunov L(A, std::move(starts));
  const size_t nb = L.blocks();
  // Σ_J X_IJ B̂_J for X = L⁻¹(C) with C_IJ(k, l) = c(I, J, k, l), added into `out` (n×m).
  auto add_solution_times_b = [&](auto&& c, Eigen::MatrixXd& out) {
    for (size_t J = 0; J < nb; ++J)
      for (size_t I = 0; I < nb; ++I) {
        const Eigen::Index pi = L.size(I), qj = L.size(J), oi = L.start(I), oj = L.start(J);
        Eigen::Vector4d v = Eigen::Vector4d::Zero();
        for (Eigen::Index l = 0; l < qj; ++l)
          for (Eigen::Index k = 0; k < pi; ++k) v(k + pi * l) = c(oi + k, oj + l);
        const Eigen::Vector4d x = L.solve(I, J, v);
        for (Eigen::Index b = 0; b < m; ++b)
          for (Eigen::Index k = 0; k < pi; ++k) {
            double sum = 0;
            for (Eigen::Index l = 0; l < qj; ++l) sum += x(k + pi * l) * Bh(oj + l, b);
            out(oi + k, b) += sum;
          }
      }
  };
  Eigen::MatrixXd Z = Eigen::MatrixXd::Zero(n, m), Zprev = Z;  // Z = X B̂
  // One n·m × n·m buffer for every step's I − T_k, factored in place: a new one per step
  // cost its first-touch page faults (0.15 s a step at n·m = 4000 here).
  Eigen::MatrixXd T(nm, nm);
  std::vector<lapack_int> pivots(static_cast<size_t>(nm));
  std::string failure;
  int steps = 0;
  double last_change = INFINITY;
  for (;;) {
    if (steps == options.max_modal_newton_steps) {
      failure = "no convergence in " + std::to_string(steps) + " modal Newton steps";
      break;
    }
    // I − T_k column by column: Z = e_j e_aᵀ gives L⁻¹(z e_jᵀ + e_j zᵀ), z = Z_k(:, a),
    // nonzero only in block row and column J of j: X_IJ for every I, and X_JI = X_IJᵀ.
    std::vector<double> row_j(size_t(2 * m));
    for (Eigen::Index a = 0; a < m; ++a)
      for (size_t J = 0; J < nb; ++J)
        for (Eigen::Index jj = 0; jj < L.size(J); ++jj) {
          const Eigen::Index qj = L.size(J), oj = L.start(J), col = oj + jj + n * a;
          double* column = T.col(col).data();
          std::fill(row_j.begin(), row_j.end(), 0.0);
          for (size_t I = 0; I < nb; ++I) {
            const Eigen::Index pi = L.size(I), oi = L.start(I);
            Eigen::Vector4d v = Eigen::Vector4d::Zero();
            for (Eigen::Index k = 0; k < pi; ++k) v(k + pi * jj) = Z(oi + k, a);
            if (I == J)
              for (Eigen::Index l = 0; l < qj; ++l) v(jj + pi * l) += Z(oj + l, a);
            const Eigen::Vector4d x = L.solve(I, J, v);
            for (Eigen::Index b = 0; b < m; ++b) {
              for (Eigen::Index k = 0; k < pi; ++k) {
                double sum = 0;  // (X_IJ B̂_J)(k, b)
                for (Eigen::Index l = 0; l < qj; ++l) sum += x(k + pi * l) * Bh(oj + l, b);
                if (I != J)
                  column[oi + k + n * b] = -sum;
                else
                  row_j[size_t(k + 2 * b)] += sum;
              }
              if (I != J)
                for (Eigen::Index l = 0; l < qj; ++l) {
                  double sum = 0;  // (X_IJᵀ B̂_I)(l, b)
                  for (Eigen::Index k = 0; k < pi; ++k) sum += x(k + pi * l) * Bh(oi + k, b);
                  row_j[size_t(l + 2 * b)] += sum;
                }
            }
          }
          for (Eigen::Index b = 0; b < m; ++b)
            for (Eigen::Index l = 0; l < qj; ++l)
              column[oj + l + n * b] = -row_j[size_t(l + 2 * b)];
          column[col] += 1.0;
        }
    Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(n, m);
    add_solution_times_b(
        [&](Eigen::Index i, Eigen::Index j) { return -Q(i, j) - Z.row(i).dot(Z.row(j)); }, rhs);
    const double tnorm = T.cwiseAbs().colwise().sum().maxCoeff();
    double rcond = 0;
    const lapack_int info = LAPACKE_dgetrf(LAPACK_COL_MAJOR, lapack_int(nm), lapack_int(nm),
                                           T.data(), lapack_int(nm), pivots.data());
    if (info == 0 && std::isfinite(tnorm) &&
        LAPACKE_dgecon(LAPACK_COL_MAJOR, '1', lapack_int(nm), T.data(), lapack_int(nm), tnorm,
                       &rcond) != 0)
      rcond = 0;
    if (!(rcond > kEps)) {
      failure = "a modal Newton step's system is singular (rcond " + detail::num(rcond) + ")";
      break;
    }
    Eigen::MatrixXd Znk = rhs;
    if (LAPACKE_dgetrs(LAPACK_COL_MAJOR, 'N', lapack_int(nm), 1, T.data(), lapack_int(nm),
                       pivots.data(), Znk.data(), lapack_int(nm)) != 0)
      throw std::runtime_error("LAPACK dgetrs: invalid argument");
    if (!Znk.allFinite()) {
      failure = "a modal Newton step produced Inf or NaN";
      break;
    }
    Zprev = Z;
    Z = Znk;
    ++steps;
    // Done at the tolerance, or one step after the change fell below 1e-8: quadratic
    // convergence takes that step to rounding level. (From Z = 0 the first ~10 steps only
    // halve X on a lightly damped structure; an exact line search on the residual
    // (Benner & Byers 1998) was tried and took as many: its minimum lies at tiny steps.)
    const double change = (Z - Zprev).norm() / std::max(Z.norm(), 1e-300);
    if (change <= options.doubling_tolerance || last_change < 1e-8) break;
    last_change = change;
  }
  res.modal_newton_steps = steps;
  res.seconds.modal_newton = detail::seconds_since(t);
  if (!failure.empty()) {
    res.fallback = failure;
    return {};
  }
  // The last step's X: L⁻¹(−Q − Z_kZ_kᵀ + Z_kZ_{k+1}ᵀ + Z_{k+1}Z_kᵀ), block by block.
  t = std::chrono::steady_clock::now();
  Eigen::MatrixXd X(n, n);
  for (size_t J = 0; J < nb; ++J)
    for (size_t I = 0; I <= J; ++I) {
      const Eigen::Index pi = L.size(I), qj = L.size(J), oi = L.start(I), oj = L.start(J);
      Eigen::Vector4d v = Eigen::Vector4d::Zero();
      for (Eigen::Index l = 0; l < qj; ++l)
        for (Eigen::Index k = 0; k < pi; ++k)
          v(k + pi * l) = -Q(oi + k, oj + l) - Zprev.row(oi + k).dot(Zprev.row(oj + l)) +
                          Zprev.row(oi + k).dot(Z.row(oj + l)) +
                          Z.row(oi + k).dot(Zprev.row(oj + l));
      const Eigen::Vector4d x = L.solve(I, J, v);
      for (Eigen::Index l = 0; l < qj; ++l)
        for (Eigen::Index k = 0; k < pi; ++k) X(oi + k, oj + l) = X(oj + l, oi + k) = x(k + pi * l);
    }
  res.symmetry_error = 0;  // formed symmetric
  const Residual r = residual_of(A, p, Q, X, na, ng, nq);
  res.schur_residual = r.normalised;
  res.residual = r.normalised;  // Newton-Kleinman to convergence: no refinement after it
  res.seconds.solve_x = detail::seconds_since(t);
  // A step stops the iteration once the change fell below 1e-8, which quadratic
  // convergence makes rounding level; a linearly converging run (an ill-conditioned
  // system, a nearly marginal mode) would stop short, so its residual decides.
  if (!(r.normalised <= kModalNewtonResidual)) {
    res.fallback = "the modal Newton solution's normalised residual is " +
                   detail::num(r.normalised) + " (above " + detail::num(kModalNewtonResidual) + ")";
    return {};
  }
  t = std::chrono::steady_clock::now();
  res.closed_loop_eigenvalues = eigenvalues(closed_loop_matrix(A, p, X));
  res.seconds.closed_loop_eigenvalues = detail::seconds_since(t);
  const double right =
      res.closed_loop_eigenvalues.size() ? res.closed_loop_eigenvalues.real().maxCoeff() : -1.0;
  if (!(right < 0)) {
    res.fallback =
        "the modal Newton solution is not stabilising (closed-loop eigenvalue with real part " +
        detail::num(right) + ")";
    return {};
  }
  res.method = CareMethod::kModalNewton;
  return X;
}

// Structure-preserving doubling for X̃ = X/ρ, then Newton refinement with the real Schur
// form of A − G X (whose eigenvalues are the closed loop's). Returns an empty matrix and
// sets res.fallback when doubling fails or its X is not stabilising.
// join_checks() is called right after the doubling steps, before any other LAPACK call and
// also when they throw: the structure checks run beside the doubling, their refusal must win,
// and no BLAS thread count may change while they run (linalg/blas_threads.h).
template <class JoinChecks>
Eigen::MatrixXd solve_by_doubling(const Eigen::MatrixXd& A, const Prepared& p,
                                  const Eigen::MatrixXd& Q, double rho, double na, double ng,
                                  double nq, double g2, double q2,
                                  Eigen::VectorXcd eigenvalues_of_a, const CareOptions& options,
                                  CareResult& res, JoinChecks&& join_checks) {
  auto t = std::chrono::steady_clock::now();
  if (eigenvalues_of_a.size() == 0) eigenvalues_of_a = eigenvalues(A);
  res.doubling_shift = doubling_shift(eigenvalues_of_a, std::sqrt(g2 * q2));
  std::string failure;
  Eigen::MatrixXd X;
  try {
    X = structured_doubling(A, rho * p.G, Q / rho, res.doubling_shift, options.max_doubling_steps,
                            options.doubling_tolerance, res.doubling_steps, failure);
  } catch (...) {
    join_checks();
    throw;
  }
  res.seconds.doubling = detail::seconds_since(t);
  join_checks();
  // After a modal Newton fallback its reason stays first.
  auto fall_back = [&res](const std::string& why) {
    res.fallback += (res.fallback.empty() ? "" : "; then ") + why;
  };
  if (X.size() == 0) {
    fall_back(failure);
    return {};
  }
  t = std::chrono::steady_clock::now();
  X *= rho;
  res.symmetry_error = 0;  // every doubling step symmetrises G_k and H_k
  Residual r = residual_of(A, p, Q, X, na, ng, nq);
  res.schur_residual = r.normalised;
  res.seconds.solve_x = detail::seconds_since(t);

  t = std::chrono::steady_clock::now();
  const linalg::RealSchur cl = linalg::real_schur(closed_loop_matrix(A, p, X));
  res.closed_loop_eigenvalues = cl.eigenvalues;
  res.seconds.closed_loop_eigenvalues = detail::seconds_since(t);
  const double right = cl.eigenvalues.size() ? cl.eigenvalues.real().maxCoeff() : -1.0;
  if (!(right < 0)) {
    std::ostringstream m;
    m.precision(6);
    m << "the doubling solution is not stabilising (closed-loop eigenvalue with real part " << right
      << ")";
    fall_back(m.str());
    return {};
  }
  t = std::chrono::steady_clock::now();
  refine(
      A, p, Q, na, ng, nq, options,
      [&](const Eigen::MatrixXd& C) { return newton_correction(cl, C); }, X, r, res);
  res.seconds.refinement = detail::seconds_since(t);
  res.method = CareMethod::kDoubling;
  return X;
}

}  // namespace

CareResult solve_care(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::MatrixXd& Q,
                      const Eigen::MatrixXd& R, const CareOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  options.validate();
  const CareNames& nm = options.names;
  check_shapes(A, B, Q, R, nm);
  const Eigen::Index n = A.rows();
  const Prepared p = prepare(B, R, nm);
  const StateWeight weight(Q, nm);
  const double na = A.norm(), ng = p.G.norm(), nq = Q.norm();

  CareResult res;
  res.seconds.weights = detail::seconds_since(t0);
  if (n == 0) return res;
  auto t = std::chrono::steady_clock::now();
  Eigen::VectorXcd eigenvalues_of_a;
  // The structure checks of unstable modes run beside the doubling, which needs only A's
  // eigenvalues (its shift); their refusal is raised before any result is used.
  std::future<void> pending_checks;
  if (options.check_stabilizability) {
    const double delta = options.axis_tolerance * na;
    linalg::RealSchur s =
        linalg::real_schur(A, [delta](std::complex<double> z) { return z.real() < -delta; });
    eigenvalues_of_a = s.eigenvalues;
    const bool unstable_modes = s.selected < n;
    auto verify = [&A, &B, &weight, delta, &options, &nm, s = std::move(s)]() mutable {
      check_stabilisable_and_detectable(A, B, weight, delta, options.structure, nm, std::move(s));
    };
    if (unstable_modes && options.method != CareMethod::kSchur)
      pending_checks = std::async(std::launch::async, std::move(verify));
    else
      verify();
  }
  res.seconds.checks = detail::seconds_since(t);

  // X̃ = X/ρ balances the Hamiltonian's off-diagonal blocks (both methods).
  double rho = 1;
  if (options.scale_hamiltonian && ng > 0 && nq > 0) rho = std::sqrt(nq / ng);
  Eigen::MatrixXd X;
  auto join_checks = [&] {
    if (!pending_checks.valid()) return;
    const auto t_wait = std::chrono::steady_clock::now();
    pending_checks.get();  // rethrows the refusal
    res.seconds.checks += detail::seconds_since(t_wait);
  };
  bool doubling = options.method == CareMethod::kDoubling || options.method == CareMethod::kAuto;
  if (options.method == CareMethod::kAuto || options.method == CareMethod::kModalNewton) {
    std::vector<Eigen::Index> blocks = modal_block_starts(A);
    // Strictly stable is what K = 0 needs to stabilise; a nearly marginal mode may slow or
    // spoil the iteration, which the final residual bar and stability check catch.
    const bool modal = !blocks.empty() && modal_blocks_stable(A, blocks, 0.0);
    const bool small = B.cols() <= kModalNewtonMaxInputs &&
                       Eigen::Index(blocks.size()) - 1 <= kModalNewtonMaxBlocks;
    if (modal && small) {
      join_checks();
      X = solve_by_modal_newton(A, p, Q, std::move(blocks), na, ng, nq, options, res);
      doubling = X.size() == 0;
    } else if (options.method == CareMethod::kModalNewton) {
      res.fallback =
          !modal
              ? "A is not a stable structure in modal coordinates (block diagonal, 1×1/2×2 blocks)"
              : "more than " + std::to_string(kModalNewtonMaxInputs) + " inputs or " +
                    std::to_string(kModalNewtonMaxBlocks) +
                    " modal blocks for the modal Newton method";
      doubling = true;
    }
  }
  if (doubling && X.size() == 0)
    X = solve_by_doubling(A, p, Q, rho, na, ng, nq, p.norm2_G(), weight.norm2(), eigenvalues_of_a,
                          options, res, join_checks);
  join_checks();
  if (X.size() == 0) X = solve_by_hamiltonian_schur(A, p, Q, rho, na, ng, nq, options, res);
  res.max_closed_loop_real = res.closed_loop_eigenvalues.real().maxCoeff();
  res.X = std::move(X);
  res.seconds.total = detail::seconds_since(t0);
  return res;
}

LqrResult lqr(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::MatrixXd& Q,
              const Eigen::MatrixXd& R, const LqrOptions& options) {
  options.validate();
  CareResult c = solve_care(A, B, Q, R, options.care);
  LqrResult r;
  // K = R⁻¹ Bᵀ X by the Cholesky factor of R.
  Eigen::LLT<Eigen::MatrixXd> llt(0.5 * (R + R.transpose()));
  r.K = llt.solve(B.transpose() * c.X);
  r.S = std::move(c.X);
  r.closed_loop_eigenvalues = std::move(c.closed_loop_eigenvalues);
  r.residual = c.residual;
  r.schur_residual = c.schur_residual;
  r.refinement_steps = c.refinement_steps;
  r.u11_rcond = c.u11_rcond;
  return r;
}

LqrResult lqr(const StateSpace& sys, const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R,
              const LqrOptions& options) {
  sys.validate_continuous("lqr");
  return lqr(sys.A, sys.B, Q, R, options);
}

}  // namespace modalab::core::control
