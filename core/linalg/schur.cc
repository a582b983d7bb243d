#include "core/linalg/schur.h"

#include <lapacke.h>

#include <algorithm>
#include <cmath>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/linalg/blas_threads.h"

namespace modalab::core::linalg {
namespace {

void check_square_finite(const Matrix& A, const char* what) {
  if (A.rows() != A.cols())
    throw std::invalid_argument(std::string(what) + ": matrix is " + std::to_string(A.rows()) +
                                "x" + std::to_string(A.cols()) + ", must be square");
  if (!A.allFinite()) throw std::invalid_argument(std::string(what) + ": matrix has NaN or Inf");
}

// dgees' select callback has no user pointer: keep the predicate in a thread-local.
thread_local const std::function<bool(std::complex<double>)>* g_select = nullptr;
lapack_logical select_trampoline(const double* re, const double* im) {
  return (*g_select)({*re, *im}) ? 1 : 0;
}

// dtrevc3 (blocked eigenvectors of a quasi-triangular matrix) has no LAPACKE wrapper in
// LAPACK 3.11 either; the trailing lengths are the Fortran character arguments'.
extern "C" void dtrevc3_(const char* side, const char* howmny, lapack_logical* select,
                         const lapack_int* n, const double* T, const lapack_int* ldt, double* VL,
                         const lapack_int* ldvl, double* VR, const lapack_int* ldvr,
                         const lapack_int* mm, lapack_int* m, double* work, const lapack_int* lwork,
                         lapack_int* info, size_t side_len, size_t howmny_len);

// LAPACK's 2x2 standardisation (no LAPACKE wrapper): [a b; c d] = [cs -sn; sn cs] ·
// [aa bb; cc dd] · [cs sn; -sn cs] with the result in standard Schur form (aa = dd and
// bb·cc < 0 for a complex pair, cc = 0 for real eigenvalues).
extern "C" void dlanv2_(double* a, double* b, double* c, double* d, double* rt1r, double* rt1i,
                        double* rt2r, double* rt2i, double* cs, double* sn);

// True when A is already upper quasi-triangular: nothing below the first subdiagonal, and
// no two consecutive subdiagonal entries (which would make a 3x3 block). A matrix in modal
// coordinates (blocks [0 1; -ω² -2ζω] on the diagonal) and a triangular one are.
bool is_quasi_triangular(const Matrix& A) {
  const Eigen::Index n = A.rows();
  for (Eigen::Index j = 0; j < n; ++j)
    for (Eigen::Index i = j + 2; i < n; ++i)
      if (A(i, j) != 0.0) return false;
  for (Eigen::Index i = 0; i + 2 < n; ++i)
    if (A(i + 1, i) != 0.0 && A(i + 2, i + 1) != 0.0) return false;
  return true;
}

// The Schur form of a quasi-triangular A without the QR algorithm: each 2x2 diagonal block
// is standardised by one rotation (dlanv2). A block's rotation touches only its own two
// rows and columns, and its diagonal block is changed by no other rotation, so all
// rotations are computed first and then applied column by column (rows) and as column
// pairs (columns): O(n²) with contiguous access (a row at a time strides through T), instead
// of dgees' O(n³) (~8 s at n = 2000 for a modal A on the lab machine).
void standardise_quasi_triangular(RealSchur& s) {
  const Eigen::Index n = s.T.rows();
  s.U.setIdentity(n, n);
  s.eigenvalues.resize(n);
  struct Rotation {
    Eigen::Index j;
    double cs, sn, a, b, c, d;
  };
  std::vector<Rotation> rotations;
  for (Eigen::Index j = 0; j < n;) {
    if (j + 1 == n || s.T(j + 1, j) == 0.0) {
      s.eigenvalues(j) = {s.T(j, j), 0.0};
      ++j;
      continue;
    }
    Rotation r{j, 0, 0, s.T(j, j), s.T(j, j + 1), s.T(j + 1, j), s.T(j + 1, j + 1)};
    double rt1r, rt1i, rt2r, rt2i;
    dlanv2_(&r.a, &r.b, &r.c, &r.d, &rt1r, &rt1i, &rt2r, &rt2i, &r.cs, &r.sn);
    s.eigenvalues(j) = {rt1r, rt1i};
    s.eigenvalues(j + 1) = {rt2r, rt2i};
    rotations.push_back(r);
    j += 2;
  }
  if (rotations.empty()) return;
  // T <- Gᵀ T G with G = [cs -sn; sn cs] in rows/columns j, j+1 of each block: the rows
  // right of each block, then the columns above it; the blocks themselves are dlanv2's.
  for (Eigen::Index k = 0; k < n; ++k) {
    double* col = s.T.col(k).data();
    for (const Rotation& r : rotations) {
      if (r.j + 2 > k) break;  // rows of blocks at or right of column k: not above the diagonal
      const double x = col[r.j], y = col[r.j + 1];
      col[r.j] = r.cs * x + r.sn * y;
      col[r.j + 1] = -r.sn * x + r.cs * y;
    }
  }
  for (const Rotation& r : rotations) {
    double* cj = s.T.col(r.j).data();
    double* cj1 = s.T.col(r.j + 1).data();
    for (Eigen::Index i = 0; i < r.j; ++i) {
      const double x = cj[i], y = cj1[i];
      cj[i] = r.cs * x + r.sn * y;
      cj1[i] = -r.sn * x + r.cs * y;
    }
    // U <- U G: U is the identity plus the other blocks' rotations in their own rows.
    s.U(r.j, r.j) = r.cs, s.U(r.j, r.j + 1) = -r.sn, s.U(r.j + 1, r.j) = r.sn,
             s.U(r.j + 1, r.j + 1) = r.cs;
    s.T(r.j, r.j) = r.a, s.T(r.j, r.j + 1) = r.b, s.T(r.j + 1, r.j) = r.c,
             s.T(r.j + 1, r.j + 1) = r.d;
  }
}

}  // namespace

RealSchur real_schur(const Matrix& A, const std::function<bool(std::complex<double>)>& select) {
  check_square_finite(A, "real_schur");
  const lapack_int n = lapack_int(A.rows());
  RealSchur s;
  s.T = A;
  s.U.resize(n, n);
  Eigen::VectorXd wr(n), wi(n);
  lapack_int sdim = 0;
  if (n == 0) return s;
  if (is_quasi_triangular(A)) {
    standardise_quasi_triangular(s);
    if (select) select_leading(s, select);
    return s;
  }
  lapack_int info;
  std::optional<BlasThreads> single;
  if (n < kSingleThreadedLapackBelow) single.emplace(1);
  if (select) {
    g_select = &select;
    info = LAPACKE_dgees(LAPACK_COL_MAJOR, 'V', 'S', select_trampoline, n, s.T.data(), n, &sdim,
                         wr.data(), wi.data(), s.U.data(), n);
    g_select = nullptr;
  } else {
    info = LAPACKE_dgees(LAPACK_COL_MAJOR, 'V', 'N', nullptr, n, s.T.data(), n, &sdim, wr.data(),
                         wi.data(), s.U.data(), n);
  }
  if (info < 0)
    throw std::runtime_error("LAPACK dgees: argument " + std::to_string(-info) + " invalid");
  if (info > 0 && info <= n)
    throw std::runtime_error("LAPACK dgees: the QR algorithm did not converge (info " +
                             std::to_string(info) + ")");
  // info n + 1: the selected eigenvalues could not be moved to lead (too close to the others
  // to swap stably), as reorder_schur refuses it; `selected` would not be a split.
  if (info == n + 1)
    throw std::runtime_error("LAPACK dgees: eigenvalues too close to reorder the Schur form");
  s.eigenvalues.resize(n);
  for (lapack_int i = 0; i < n; ++i) s.eigenvalues(i) = {wr(i), wi(i)};
  s.selected = int(sdim);
  if (select && info == n + 2) {
    // Rounding changed some eigenvalues so the selection no longer holds: reorder
    // explicitly by the recomputed eigenvalues.
    std::vector<int> flags(static_cast<size_t>(n));
    for (lapack_int i = 0; i < n; ++i) flags[size_t(i)] = select(s.eigenvalues(i)) ? 1 : 0;
    reorder_schur(s, flags);
  }
  return s;
}

void reorder_schur(RealSchur& s, const std::vector<int>& select) {
  const lapack_int n = lapack_int(s.T.rows());
  if (lapack_int(select.size()) != n)
    throw std::invalid_argument("reorder_schur: " + std::to_string(select.size()) + " flags for " +
                                std::to_string(n) + " eigenvalues");
  std::vector<lapack_logical> flags(select.begin(), select.end());
  // A complex pair must be selected or not as a whole.
  for (lapack_int i = 0; i + 1 < n; ++i)
    if (s.T(i + 1, i) != 0.0) {
      flags[size_t(i)] = flags[size_t(i + 1)] = (flags[size_t(i)] || flags[size_t(i + 1)]);
      ++i;
    }
  Eigen::VectorXd wr(n), wi(n);
  lapack_int m = 0;
  double sep_cond = 0, sep = 0;
  // LAPACKE_dtrsen passes no IWORK for job 'N' while dtrsen writes IWORK(1) anyway: a
  // segfault in LAPACK 3.11 (Reference-LAPACK issue 1144). So the workspace is ours.
  std::vector<double> work(size_t(std::max<lapack_int>(1, n)));
  lapack_int iwork = 0;
  lapack_int info = LAPACKE_dtrsen_work(LAPACK_COL_MAJOR, 'N', 'V', flags.data(), n, s.T.data(), n,
                                        s.U.data(), n, wr.data(), wi.data(), &m, &sep_cond, &sep,
                                        work.data(), lapack_int(work.size()), &iwork, 1);
  if (info == 1)
    throw std::runtime_error("LAPACK dtrsen: eigenvalues too close to reorder the Schur form");
  if (info != 0) throw std::runtime_error("LAPACK dtrsen failed, info " + std::to_string(info));
  s.eigenvalues.resize(n);
  for (lapack_int i = 0; i < n; ++i) s.eigenvalues(i) = {wr(i), wi(i)};
  s.selected = int(m);
}

void check_schur_of(const RealSchur& s, Eigen::Index n, const std::string& who) {
  if (s.T.rows() != n || s.T.cols() != n || s.U.rows() != n || s.U.cols() != n ||
      s.eigenvalues.size() != n)
    throw std::invalid_argument(who + ": the Schur form has " + std::to_string(s.T.rows()) +
                                " states, the model " + std::to_string(n));
}

void select_leading(RealSchur& s, const std::function<bool(std::complex<double>)>& select) {
  const Eigen::Index n = s.T.rows();
  std::vector<int> flags(static_cast<size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) flags[size_t(i)] = select(s.eigenvalues(i)) ? 1 : 0;
  // dgees counts a complex pair as selected when either eigenvalue is; so does
  // reorder_schur. Reorder only when a selected eigenvalue is not already leading.
  bool ordered = true;
  int count = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const bool pair = i + 1 < n && s.T(i + 1, i) != 0.0;
    const bool sel = flags[size_t(i)] || (pair && flags[size_t(i + 1)]);
    if (sel && count != i) ordered = false;
    if (sel) count += pair ? 2 : 1;
    if (pair) ++i;
  }
  if (ordered) {
    s.selected = count;
    return;
  }
  reorder_schur(s, flags);
}

Matrix eigenvectors(const RealSchur& s) {
  const lapack_int n = lapack_int(s.T.rows());
  if (s.U.rows() != n || s.U.cols() != n)
    throw std::invalid_argument("eigenvectors: U is not the Schur form's");
  Matrix V = s.U;
  if (n == 0) return V;
  lapack_int m = 0, info = 0, lwork = -1;
  double query = 0;
  dtrevc3_("R", "B", nullptr, &n, s.T.data(), &n, nullptr, &n, V.data(), &n, &n, &m, &query, &lwork,
           &info, 1, 1);
  if (info != 0)
    throw std::runtime_error("LAPACK dtrevc3: workspace query failed, info " +
                             std::to_string(info));
  lwork = std::max<lapack_int>(lapack_int(query), 3 * n);
  std::vector<double> work(static_cast<size_t>(lwork));
  dtrevc3_("R", "B", nullptr, &n, s.T.data(), &n, nullptr, &n, V.data(), &n, &n, &m, work.data(),
           &lwork, &info, 1, 1);
  if (info != 0) throw std::runtime_error("LAPACK dtrevc3 failed, info " + std::to_string(info));
  // dtrevc3 scales each vector to largest component 1; dgeev's are of unit 2-norm.
  for (lapack_int j = 0; j < n;) {
    const bool pair = j + 1 < n && s.T(j + 1, j) != 0.0;
    const lapack_int w = pair ? 2 : 1;
    const double norm = V.middleCols(j, w).norm();
    if (norm > 0) V.middleCols(j, w) /= norm;
    j += w;
  }
  return V;
}

Matrix solve_quasi_triangular_sylvester(const Matrix& A, const Matrix& B, const Matrix& C, int sign,
                                        bool transA, bool transB, double* scale_out) {
  check_square_finite(A, "sylvester A");
  check_square_finite(B, "sylvester B");
  if (C.rows() != A.rows() || C.cols() != B.rows())
    throw std::invalid_argument("sylvester: C is " + std::to_string(C.rows()) + "x" +
                                std::to_string(C.cols()) + ", expected " +
                                std::to_string(A.rows()) + "x" + std::to_string(B.rows()));
  if (sign != 1 && sign != -1) throw std::invalid_argument("sylvester: sign must be +1 or -1");
  Matrix X = C;
  double scale = 1;
  const lapack_int m = lapack_int(A.rows()), n = lapack_int(B.rows());
  if (m == 0 || n == 0) return X;
  // LAPACK 3.11's blocked dtrsyl3 (level-3 BLAS): 3.3x faster than dtrsyl at n = 1000 and
  // 5.5x at 2000 on this machine (docs/servo.md). Its early versions can return scale = 0
  // where the unblocked solver needs no scaling at all; then dtrsyl solves it again.
  const char ta = transA ? 'T' : 'N', tb = transB ? 'T' : 'N';
  lapack_int info = LAPACKE_dtrsyl3(LAPACK_COL_MAJOR, ta, tb, sign, m, n, A.data(), m, B.data(), n,
                                    X.data(), m, &scale);
  if (info >= 0 && !(scale > 0 && std::isfinite(scale))) {
    X = C;
    scale = 1;
    info = LAPACKE_dtrsyl(LAPACK_COL_MAJOR, ta, tb, sign, m, n, A.data(), m, B.data(), n, X.data(),
                          m, &scale);
  }
  if (info < 0)
    throw std::runtime_error("LAPACK dtrsyl: argument " + std::to_string(-info) + " invalid");
  if (info == 1)
    throw std::runtime_error("LAPACK dtrsyl: A and " + std::string(sign > 0 ? "-B" : "B") +
                             " have common or close eigenvalues: the Sylvester equation is "
                             "(nearly) singular");
  if (scale_out) *scale_out = scale;
  return X;
}

}  // namespace modalab::core::linalg
