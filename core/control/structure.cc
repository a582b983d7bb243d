// Staircase (controllability Hessenberg) form after Van Dooren (1981) and Paige (1981):
// orthogonal similarity transformations compress B, then each subdiagonal block of A, to
// full row rank; the ranks are decided by singular values. The PBH test
// (rank [A − λI, B] = n for every eigenvalue λ, Hautus 1969) cross-checks per mode.
// Journal note 2 states the traction drive's controllability and observability results
// that tests/unit/core/control_structure_test.cc reproduces.
#include "core/control/structure.h"

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "core/detail/format.h"

namespace modalab::core::control {
namespace {

void check_finite(const Eigen::MatrixXd& M, const char* what, const char* name) {
  if (!M.allFinite())
    throw std::invalid_argument(std::string(what) + ": " + name + " has NaN or Inf entries");
}

}  // namespace

void StructureOptions::validate() const {
  auto in_unit = [](double v, const char* name) {
    if (!std::isfinite(v) || v < 0 || v >= 1)
      throw std::invalid_argument(std::string("StructureOptions: ") + name +
                                  " must be in [0, 1), is " + detail::number(v));
  };
  in_unit(rank_tolerance, "rank_tolerance");
  in_unit(pbh_tolerance, "pbh_tolerance");
  in_unit(pbh_cluster, "pbh_cluster");
  for (double v : {reference_norm_A, reference_norm_B})
    if (!std::isfinite(v) || v < 0)
      throw std::invalid_argument("StructureOptions: reference norms must be finite and >= 0");
  if (pbh_max_states < 0)
    throw std::invalid_argument("StructureOptions: pbh_max_states must be >= 0");
}

StructureResult controllability(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                                const StructureOptions& options) {
  options.validate();
  const char* what = "controllability";
  if (A.rows() != A.cols())
    throw std::invalid_argument(std::string(what) + ": A is " + std::to_string(A.rows()) + "x" +
                                std::to_string(A.cols()) + ", must be square");
  if (B.rows() != A.rows())
    throw std::invalid_argument(std::string(what) + ": B has " + std::to_string(B.rows()) +
                                " rows, A has " + std::to_string(A.rows()));
  check_finite(A, what, "A");
  check_finite(B, what, "B");

  const Eigen::Index n = A.rows();
  StructureResult r;
  r.n = n;
  r.Z = Eigen::MatrixXd::Identity(n, n);
  // Normalise: scalar scalings change neither subspace nor the eigenvectors, and they make
  // the tolerances relative to ‖A‖ and ‖B‖ separately (the traction drive has
  // ‖A‖ ≈ 5e5 but ‖C‖ = 1 for an angle output).
  const double na = options.reference_norm_A > 0 ? options.reference_norm_A : A.norm();
  const double nb = options.reference_norm_B > 0 ? options.reference_norm_B : B.norm();
  const double sa = na > 0 ? 1 / na : 1.0;
  Eigen::MatrixXd Ak = A * sa;
  const double tol = options.rank_tolerance;

  Eigen::Index nc = 0;
  r.smallest_kept = nb > 0 ? 1.0 : 0.0;
  if (nb > 0 && n > 0) {
    Eigen::MatrixXd Bk = B / nb;  // the block to compress: rows nc.., one column group
    Eigen::Index prev = 0;
    while (true) {
      const Eigen::Index rows = n - nc;
      // Householder QR: Bk = Q [R; 0]; then the SVD of R (small) decides the rank and
      // rotates the leading rows so the rank-carrying directions come first.
      Eigen::MatrixXd W;  // rows×rows orthogonal
      Eigen::VectorXd sv;
      if (Bk.cols() < rows) {
        Eigen::HouseholderQR<Eigen::MatrixXd> qr(Bk);
        const Eigen::Index k = Bk.cols();
        Eigen::MatrixXd R = qr.matrixQR().topRows(k).triangularView<Eigen::Upper>();
        Eigen::JacobiSVD<Eigen::MatrixXd> svd(R, Eigen::ComputeFullU);
        sv = svd.singularValues();
        W = qr.householderQ();
        W.leftCols(k) = W.leftCols(k) * svd.matrixU();
      } else {
        Eigen::JacobiSVD<Eigen::MatrixXd> svd(Bk, Eigen::ComputeFullU);
        sv = svd.singularValues();
        W = svd.matrixU();
      }
      Eigen::Index rank = 0;
      for (Eigen::Index i = 0; i < sv.size(); ++i) {
        if (sv(i) > tol) {
          ++rank;
          r.smallest_kept = std::min(r.smallest_kept, sv(i));
        } else {
          r.largest_dropped = std::max(r.largest_dropped, sv(i));
        }
      }
      if (rank == 0) break;
      // Similarity on the trailing block: rows and columns nc.. by W.
      Ak.bottomRows(rows) = W.transpose() * Ak.bottomRows(rows);
      Ak.rightCols(rows) = Ak.rightCols(rows) * W;
      r.Z.rightCols(rows) = r.Z.rightCols(rows) * W;
      r.block_sizes.push_back(rank);
      prev = nc;
      nc += rank;
      if (nc == n) break;
      // The next block to compress: A's part below the new leading rows, in the
      // columns just rotated (the next step's similarity acts on these rows too).
      Bk = Ak.block(nc, prev, n - nc, rank);
    }
  }
  r.dimension = nc;
  r.A_staircase = r.Z.transpose() * A * r.Z;
  r.B_staircase = r.Z.transpose() * B;
  // Clean the exact-zero pattern: the uncontrollable block sees no input and no coupling
  // from the controllable part (rounding-level entries only).
  r.A_staircase.bottomLeftCorner(n - nc, nc).setZero();
  r.B_staircase.bottomRows(n - nc).setZero();
  if (nc < n) {
    r.uncontrollable_eigenvalues =
        Eigen::EigenSolver<Eigen::MatrixXd>(r.A_staircase.bottomRightCorner(n - nc, n - nc), false)
            .eigenvalues();
  }

  // PBH cross-check on the normalised pair, cluster by cluster.
  if (n > 0 && n <= options.pbh_max_states) {
    const Eigen::VectorXcd lambda = Eigen::EigenSolver<Eigen::MatrixXd>(A, false).eigenvalues();
    const Eigen::MatrixXcd Bn = (nb > 0 ? B / nb : B).cast<std::complex<double>>();
    const Eigen::MatrixXcd An = (A * sa).cast<std::complex<double>>();
    const double radius = options.pbh_cluster * std::max(na, 1e-300);
    // Single-linkage clusters of the eigenvalues.
    std::vector<int> cluster(static_cast<size_t>(n), -1);
    int nclusters = 0;
    for (Eigen::Index i = 0; i < n; ++i) {
      if (cluster[size_t(i)] >= 0) continue;
      std::vector<Eigen::Index> stack{i};
      cluster[size_t(i)] = nclusters;
      while (!stack.empty()) {
        const Eigen::Index k = stack.back();
        stack.pop_back();
        for (Eigen::Index j = 0; j < n; ++j)
          if (cluster[size_t(j)] < 0 && std::abs(lambda(j) - lambda(k)) <= radius) {
            cluster[size_t(j)] = nclusters;
            stack.push_back(j);
          }
      }
      ++nclusters;
    }
    for (int c = 0; c < nclusters; ++c) {
      std::complex<double> centre = 0;
      int mult = 0;
      for (Eigen::Index i = 0; i < n; ++i)
        if (cluster[size_t(i)] == c) {
          centre += lambda(i);
          ++mult;
        }
      centre /= double(mult);
      if (centre.imag() < -radius) continue;  // the conjugate cluster is listed
      if (std::abs(centre.imag()) <= radius) centre = centre.real();
      Eigen::MatrixXcd M(n, n + B.cols());
      M.leftCols(n) = An;
      M.leftCols(n).diagonal().array() -= centre * sa;
      M.rightCols(B.cols()) = Bn;
      const Eigen::VectorXd sv = Eigen::BDCSVD<Eigen::MatrixXcd>(M).singularValues();
      PbhMargin pm;
      pm.eigenvalue = centre;
      pm.multiplicity = mult;
      // The last `mult` singular values are the candidates; those at or below the
      // tolerance count as deficiency.
      for (Eigen::Index k = n - 1; k >= std::max<Eigen::Index>(0, n - mult); --k)
        if (sv(k) <= options.pbh_tolerance) ++pm.deficiency;
      pm.margin = pm.deficiency < n ? sv(n - 1 - pm.deficiency) : 0.0;
      pm.controllable = pm.deficiency == 0;
      // Staircase eigenvalues of Au in this cluster.
      int in_au = 0;
      for (Eigen::Index j = 0; j < r.uncontrollable_eigenvalues.size(); ++j) {
        double d = 1e300;
        for (Eigen::Index i = 0; i < n; ++i)
          if (cluster[size_t(i)] == c)
            d = std::min(d, std::abs(r.uncontrollable_eigenvalues(j) - lambda(i)));
        if (d <= radius) ++in_au;
      }
      if ((pm.deficiency > 0) != (in_au > 0) || pm.deficiency > in_au) r.pbh_consistent = false;
      r.pbh.push_back(pm);
    }
  }
  return r;
}

StructureResult controllability(const StateSpace& sys, const StructureOptions& options) {
  sys.validate();
  return controllability(sys.A, sys.B, options);
}

StructureResult observability(const Eigen::MatrixXd& A, const Eigen::MatrixXd& C,
                              const StructureOptions& options) {
  if (C.cols() != A.rows())
    throw std::invalid_argument("observability: C has " + std::to_string(C.cols()) +
                                " columns, A has " + std::to_string(A.rows()) + " rows");
  return controllability(A.transpose(), C.transpose(), options);
}

StructureResult observability(const StateSpace& sys, const StructureOptions& options) {
  sys.validate();
  return observability(sys.A, sys.C, options);
}

std::vector<OutputSubsetObservability> observability_by_output_subsets(
    const StateSpace& sys, const StructureOptions& options) {
  sys.validate();
  const Eigen::Index p = sys.p();
  if (p > 16)
    throw std::invalid_argument("observability_by_output_subsets: " + std::to_string(p) +
                                " outputs, at most 16 (2^p − 1 subsets)");
  StructureOptions opt = options;
  opt.pbh_max_states = 0;  // dimension only
  std::vector<OutputSubsetObservability> out;
  for (unsigned mask = 1; mask < (1u << p); ++mask) {
    OutputSubsetObservability s;
    for (int i = 0; i < int(p); ++i)
      if (mask & (1u << i)) s.outputs.push_back(i);
    Eigen::MatrixXd C(Eigen::Index(s.outputs.size()), sys.n());
    for (size_t k = 0; k < s.outputs.size(); ++k) C.row(Eigen::Index(k)) = sys.C.row(s.outputs[k]);
    s.dimension = observability(sys.A, C, opt).dimension;
    out.push_back(std::move(s));
  }
  return out;
}

}  // namespace modalab::core::control
