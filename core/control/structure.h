// Controllability and observability of linear state-space models by orthogonal
// transformations: the staircase (controllability Hessenberg) form, with the PBH test per
// eigenvalue as a cross-check. Journal note 2 ("Dynamic Evaluation of the NASA-ORNL
// Traction-Drive Joint") uses both properties; the rank of the Kalman matrix
// [B AB A²B ...] is never formed here: for the traction drive its condition number is
// astronomic (‖A‖ ≈ 5e5, so the powers of A span some 40 decades).
#pragma once

#include <Eigen/Dense>
#include <complex>
#include <vector>

#include "core/control/state_space.h"

namespace modalab::core::control {

struct StructureOptions {
  // Rank decisions are made on A/‖A‖_F and B/‖B‖_F (C/‖C‖_F for observability): a
  // singular value of a staircase block at or below `rank_tolerance` counts as zero.
  // Dimensionless; the default sits well below the smallest genuine singular value of
  // the traction-drive staircase (≈1e-7) and well above rounding (≈1e-15).
  double rank_tolerance = 1e-11;
  // PBH test: an eigenvalue λ is flagged uncontrollable when
  // σ_min([A − λI, B]) (of the normalised matrices) is at or below this. Larger than
  // `rank_tolerance` because a computed eigenvalue carries its own rounding error.
  double pbh_tolerance = 1e-9;
  // Eigenvalues closer than pbh_cluster·‖A‖_F are tested together (see PbhMargin).
  double pbh_cluster = 1e-8;
  // Run the PBH cross-check (one complex SVD of n×(n+m) per eigenvalue) only up to this
  // many states; beyond, the staircase alone decides and `pbh` stays empty.
  Eigen::Index pbh_max_states = 200;
  // The norms the rank decisions are relative to; 0: ‖A‖_F and ‖B‖_F of the pair given.
  // Set them when the pair is a projection of a larger one (e.g. the unstable block of a
  // Schur form), so that rounding-size projections are not normalised up to 1.
  double reference_norm_A = 0, reference_norm_B = 0;

  // Throws std::invalid_argument naming the field: tolerances must be finite and in
  // [0, 1), pbh_max_states >= 0, reference norms finite and >= 0.
  void validate() const;
};

// PBH test at one eigenvalue (or one cluster of eigenvalues closer than
// pbh_cluster·‖A‖, evaluated at the cluster's centre: nearly equal eigenvalues, such as
// the traction drive's two −0.0749 poles 4e-6 apart, cannot be told apart one by one).
// Conjugate clusters are listed once (Im λ >= 0).
struct PbhMargin {
  std::complex<double> eigenvalue;  // eigenvalue or cluster centre, 1/s
  int multiplicity = 1;             // eigenvalues of A in the cluster
  // n − rank([A − λI, B]): the number of independent uncontrollable eigenvectors (the
  // geometric count; the staircase gives the algebraic one). Observability: unobservable.
  int deficiency = 0;
  // The smallest singular value of the normalised [A − λI, B] counted as nonzero
  // (dimensionless): how far the remaining modes of the cluster are from uncontrollable.
  double margin = 0;
  bool controllable = true;  // deficiency == 0 ("observable" for the dual)
};

struct StructureResult {
  Eigen::Index n = 0;          // states
  Eigen::Index dimension = 0;  // dimension of the controllable (observable) subspace
  // Staircase block sizes: the ranks found at each step (sum = dimension).
  std::vector<Eigen::Index> block_sizes;
  // Orthogonal Z (n×n): Zᵀ A Z = [Ac *; 0 Au], Zᵀ B = [Bc; 0]; the first `dimension`
  // columns span the controllable subspace. For observability the dual: Zᵀ Aᵀ Z, Zᵀ Cᵀ, so
  // the last n − dimension columns span the unobservable subspace.
  Eigen::MatrixXd Z;
  Eigen::MatrixXd A_staircase, B_staircase;  // Zᵀ A Z and Zᵀ B (dual: Zᵀ Aᵀ Z, Zᵀ Cᵀ)
  // Eigenvalues of Au (1/s): the uncontrollable (unobservable) modes.
  Eigen::VectorXcd uncontrollable_eigenvalues;
  // Rank-decision quality (normalised singular values): the smallest one counted as
  // nonzero and the largest one counted as zero (0 when none was dropped). A ratio close
  // to 1 means the decision is fragile.
  double smallest_kept = 0, largest_dropped = 0;
  std::vector<PbhMargin> pbh;  // empty when n > pbh_max_states
  // True when PBH and the staircase agree cluster by cluster: a cluster has a PBH
  // deficiency exactly when Au has eigenvalues in it, and no more than it has there.
  bool pbh_consistent = true;

  bool complete() const { return dimension == n; }
};

// Controllable subspace of (A, B) by the orthogonal staircase: at each step the current
// block of B (then of the subdiagonal of A) is compressed by Householder QR and its rank
// decided by the SVD of the triangular factor. Preconditions: A square, B with A's rows,
// finite. Throws std::invalid_argument for a bad shape or non-finite entry and for bad
// options.
StructureResult controllability(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                                const StructureOptions& options = {});
StructureResult controllability(const StateSpace& sys, const StructureOptions& options = {});

// Observable subspace of (A, C), by duality: controllability of (Aᵀ, Cᵀ). `dimension`
// is the observable subspace's dimension; `uncontrollable_eigenvalues` and each PbhMargin's
// `controllable` then mean unobservable / observable.
StructureResult observability(const Eigen::MatrixXd& A, const Eigen::MatrixXd& C,
                              const StructureOptions& options = {});
StructureResult observability(const StateSpace& sys, const StructureOptions& options = {});

struct OutputSubsetObservability {
  std::vector<int> outputs;  // 0-based output indices, ascending
  Eigen::Index dimension = 0;
};

// For every non-empty subset of the outputs (2^p − 1 of them, in order of the bit mask
// 1..2^p−1), the dimension of the observable subspace. Throws std::invalid_argument for
// an invalid model or more than 16 outputs.
std::vector<OutputSubsetObservability> observability_by_output_subsets(
    const StateSpace& sys, const StructureOptions& options = {});

}  // namespace modalab::core::control
