// Modal truncation with Skelton's component (modal) costs and Hankel singular values, and
// the reduction indices from resonance test data of the journal note "Model Reduction for
// Flexible Structures: Test Data Approach" (Eqs. 2-4).
#pragma once

#include <Eigen/Dense>
#include <complex>
#include <vector>

#include "core/control/state_space.h"
#include "core/linalg/schur.h"
#include "core/reduction/balanced.h"

namespace modalab::core::reduction {

// Which number a "component cost" is. For a lightly damped mode the two differ by √2
// exactly to first order in ζ (derivation in modal.cc and docs/reduction.md):
//   kModeH2:       σ_i = ‖G_i‖₂ = √tr(C_i X_i C_iᵀ), Skelton's cost of the whole mode (both
//                  of its state coordinates) = √2·γ_i·√Δ_i;
//   kNotePerState: σ_i = γ_i·√Δ_i, the note's Eq. (4) = the cost of ONE of the mode's two
//                  (balanced) state coordinates = ‖G_i‖₂/√2.
enum class CostConvention { kModeH2, kNotePerState };

enum class ModalRanking { kHankelSingularValue, kCost };

// One diagonal block of a block-diagonal (modal) A: states [first, first+size).
struct ModalBlock {
  int first = 0, size = 1;
};

// The 1×1 and 2×2 diagonal blocks of a block-diagonal A. An entry outside the blocks
// larger than `relative_tolerance`·max|A_ij| makes it not modal: throws
// std::invalid_argument naming the entry (also for a non-square or non-finite A).
std::vector<ModalBlock> modal_blocks(const Matrix& A, double relative_tolerance = 1e-12);

// Real modal form: A block diagonal, the blocks in ascending natural frequency. A model
// already so (1×1 blocks and 2×2 blocks of complex pairs, e.g. modal_state_space's) keeps
// its blocks as they are; any other gets 2×2 blocks [σ ω; −ω σ] for its complex pairs from
// LAPACK's real eigendecomposition (dgeev). Throws std::invalid_argument when A is
// defective or nearly so (eigenvector condition number > max_eigenvector_condition, ≥ 1,
// LAPACK's 1-norm estimate; rigid-body Jordan blocks are): build the modal model directly
// then. What the modal model computes (its responses) is accurate to about that condition
// number times ε, relative.
StateSpace modal_form(const StateSpace& sys, double max_eigenvector_condition = 1e10);

// A modal form with the condition number of the eigenvectors that made it, so that one
// eigendecomposition can serve every step of a request that needs one (component costs,
// resonances, the H∞ error grid), each deciding whether κ·ε is accurate enough for it.
struct ModalForm {
  StateSpace system;                 // as modal_form's
  double eigenvector_condition = 1;  // κ₁(V), LAPACK's estimate; 1 when A was already modal
};
// As modal_form (the same preconditions and throws), with the condition number. Given a
// real Schur form of sys.A (`schur`, e.g. the one a balanced truncation of the same model
// needs), the eigenvectors come from it (dtrevc3) instead of dgeev's own Hessenberg and
// QR steps: dense n = 2000 0.35 s instead of 3.1 s. Throws std::invalid_argument for a
// Schur form of another size.
// Throws std::invalid_argument ("<who>: the modal form is of another model (…)") unless
// `modal` has sys's states, inputs and outputs: the check of every function that takes a
// caller's modal form of its model.
void check_modal_form_of(const ModalForm& modal, const StateSpace& sys, const std::string& who);
ModalForm modal_form_with_condition(const StateSpace& sys, double max_eigenvector_condition = 1e10,
                                    const linalg::RealSchur* schur = nullptr);

struct ModalCostOptions {
  CostConvention convention = CostConvention::kModeH2;
  double stability_tolerance = -1;  // as HsvOptions: blocks with Re λ ≥ -tol are kept, no index
  double block_tolerance = 1e-12;   // as modal_blocks
  void validate() const;            // throws std::invalid_argument for NaN or a negative tolerance
};

struct ModeIndex {
  ModalBlock block;
  std::complex<double> pole;  // the eigenvalue with Im ≥ 0 (1/s)
  double omega = 0;           // |λ| (rad/s)
  double zeta = 0;            // −Re λ/|λ|
  bool unstable = false;      // Re λ ≥ −tol: always kept, hsv and cost are +Inf
  Eigen::VectorXd hsv;        // the block's own Hankel singular values (block Gramians)
  double cost = 0;            // component cost in the chosen convention
  double h2_norm = 0;         // ‖G_i‖₂ = √tr(C_i X_i C_iᵀ), X_i the block Gramian
};

struct ModalCostResult {
  std::vector<ModeIndex> modes;  // in the model's block order
  CostConvention convention = CostConvention::kModeH2;
};

// Component costs (Skelton) and block HSVs of each mode of a modal model (block-diagonal
// A): X_i solves A_i X_i + X_i A_iᵀ + B_i B_iᵀ = 0 for the block alone. Precondition: sys
// valid, continuous, A block diagonal. Throws std::invalid_argument otherwise.
ModalCostResult modal_costs(const StateSpace& sys, const ModalCostOptions& options = {});

struct ModalTruncationOptions {
  // Reduced order (states): modes are kept in ranking order until at least `order` states
  // are kept, so the order is rounded up to a whole mode. Unstable/marginal modes always
  // count first. -1: keep the modes whose index is ≥ `tolerance` (> 0 then).
  int order = -1;
  double tolerance = 0;
  ModalRanking ranking = ModalRanking::kHankelSingularValue;
  ModalCostOptions costs;
  int frequency_points = 200;  // H∞ estimate of the discarded modes' response; 0: none
  void validate() const;       // throws std::invalid_argument
};

struct ModalTruncationResult {
  StateSpace reduced;        // the kept blocks, in the model's order
  ModalCostResult indices;   // every mode's indices
  std::vector<int> ranking;  // mode numbers (into indices.modes), most important first
  std::vector<int> kept;     // kept mode numbers, ascending
  int order = 0;
  double hinf_error = 0;  // grid estimate of ‖Σ_dropped G_i‖∞ (= ‖G − G_r‖∞); NaN when off
  double hinf_frequency = 0;  // rad/s
};

// Modal truncation ranked by block HSV (largest of the block's two) or by component cost.
// Throws std::invalid_argument for a non-modal or invalid model, bad options, or an order
// above n.
ModalTruncationResult modal_truncation(const StateSpace& sys,
                                       const ModalTruncationOptions& options = {});

// ---- Reduction indices from resonance test data (the note, Eqs. 2-4) -------------------

// One resonance read off a measured FRF (or a fitted modal model).
struct Resonance {
  double omega = 0;      // natural frequency ω_i, rad/s (> 0)
  double zeta = 0;       // damping ratio ζ_i (> 0)
  double peak_norm = 0;  // Y_i = ‖H(jω_i)‖₂, the spectral norm (largest singular value) of
                         // the p×m FRF matrix at ω_i, in output units per input unit (≥ 0)
};

struct TestDataOptions {
  CostConvention convention = CostConvention::kNotePerState;
  void validate() const {}
};

struct TestDataIndex {
  Resonance resonance;
  double hsv = 0;        // γ_i = 0.5·Y_i  (Eq. 2)
  double bandwidth = 0;  // Δ_i = 2ζ_iω_i, the half-power bandwidth (rad/s)
  double cost = 0;       // σ_i = γ_i·√Δ_i (Eq. 4), times √2 for kModeH2
};

struct TestDataResult {
  std::vector<TestDataIndex> modes;            // in input order
  std::vector<int> rank_by_hsv, rank_by_cost;  // mode numbers, largest index first
  CostConvention convention = CostConvention::kNotePerState;
};

// The note's indices. Throws std::invalid_argument naming the resonance with a
// non-positive or non-finite ω or ζ, or a negative or non-finite Y.
TestDataResult test_data_indices(const std::vector<Resonance>& resonances,
                                 const TestDataOptions& options = {});

// "Test data" of a model: for each stable complex pair (Im λ > 0, Re λ < −tol) ω = |λ|,
// ζ = −Re λ/|λ| and Y = ‖G(jω)‖₂ of the whole model (all modes and D, as a measurement
// would see it), sorted by ω. tol < 0: default_stability_tolerance(sys.A). Given sys's
// modal form (`modal`, from modal_form_with_condition) with κ ≤ 1e6, the eigenvalues and
// Y come from it, O(n·m) a frequency (rounding κ·ε·‖G‖ ≤ 2e-10 relative); else from a
// Schur form of A, O(n²·m) a frequency (dense n = 2000: 5.1 s). Throws
// std::invalid_argument for an invalid or discrete model.
std::vector<Resonance> resonances_from_model(const StateSpace& sys, double stability_tolerance = -1,
                                             const ModalForm* modal = nullptr);

}  // namespace modalab::core::reduction
