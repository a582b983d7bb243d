// Gramian factors, Hankel singular values and balanced truncation (square-root and
// balancing-free square-root) of continuous-time models, with the stable/unstable split:
// rigid-body and unstable modes are kept unreduced and added back.
#pragma once

#include <Eigen/Dense>
#include <complex>
#include <vector>

#include "core/control/state_space.h"
#include "core/linalg/schur.h"
#include "core/reduction/lyapunov.h"

namespace modalab::core::reduction {

using control::StateSpace;

// Default stability split: eigenvalues with Re λ ≥ -tol are "unstable" (kept unreduced),
// tol = 10·√(ε·max(‖A‖₁, 1)) 1/s (ε = 2.2e-16). Rigid-body modes (double eigenvalue 0, a
// Jordan block) come out of the QR algorithm about √(ε‖A‖) away from 0, inside this tol;
// a flexible mode needs ζω above it (e.g. 3e-5 1/s for ‖A‖ = 1e5) to count as stable.
double default_stability_tolerance(const Matrix& A);

// Frequency response G(jω) = C (jωI - A)⁻¹ B + D evaluated on the real Schur form of A,
// O(n²·m) per frequency (a quasi-triangular back substitution, no dense solve), less when
// T's columns start below row 0: the substitution skips the exact zeros above each
// column's first nonzero (its cost is T's column profile times m), so a model in modal
// coordinates (T block diagonal) costs O(n·m) per frequency.
class FrequencyResponse {
 public:
  // Precondition: sys valid and continuous; throws std::invalid_argument otherwise.
  explicit FrequencyResponse(const StateSpace& sys);
  // From a Schur form already at hand: A = U T Uᵀ, so pass T, Uᵀ B, C U, D.
  FrequencyResponse(Matrix T, Matrix B, Matrix C, Matrix D);
  // From a real Schur form of sys.A at hand (linalg::real_schur). Throws
  // std::invalid_argument as the first, or for a Schur form of another size.
  FrequencyResponse(const linalg::RealSchur& schur, const StateSpace& sys);
  // ω in rad/s. Returns the p×m complex matrix; Inf/NaN when jω is an eigenvalue of A.
  Eigen::MatrixXcd operator()(double omega) const;

 private:
  void find_column_tops();
  Matrix T_, B_, C_, D_;
  // top_[j]: the first row of column j of T above its diagonal block that is not an exact
  // zero (j's block's first row when there is none): rows above it are never updated.
  std::vector<Eigen::Index> top_;
};

// Largest singular value of a complex matrix (the spectral norm).
double spectral_norm(const Eigen::MatrixXcd& G);

// The Gramian factors of a stable model from ONE real Schur factorisation A = U T Uᵀ,
// P = Lc Lcᵀ (A P + P Aᵀ + B Bᵀ = 0) and Q = Lo Loᵀ (Aᵀ Q + Q A + Cᵀ C = 0), both by
// Hammarling's method. Factors are kept in the Schur basis: P = U Lc Lcᵀ Uᵀ.
struct GramianFactors {
  linalg::RealSchur schur;  // of A
  Matrix Bs, Cs;            // Uᵀ B and C U
  Matrix Lc;                // upper triangular, P_schur = Lc Lcᵀ
  Matrix Lo;                // lower triangular, Q_schur = Lo Loᵀ
  // Relative Lyapunov residuals (as lyapunov.h), NaN when not computed.
  double residual_c = 0, residual_o = 0;
};

struct GramianOptions {
  bool compute_residuals = false;  // O(n³) extra
  // Eigenvalues with Re λ ≥ -stability_tolerance (1/s) are refused as unstable or marginal
  // (rigid-body modes). < 0: default_stability_tolerance(A).
  double stability_tolerance = -1;
  void validate() const;  // throws std::invalid_argument for NaN
};

// Precondition: sys valid, continuous (dt = 0) and A stable (Re λ < -tol). Throws
// std::invalid_argument for an invalid or discrete model, or an unstable or marginally
// stable A (naming the eigenvalue; hankel_singular_values and balanced_truncation split
// such modes off instead).
GramianFactors gramian_factors(const StateSpace& sys, const GramianOptions& options = {});

// How the square-root method gets the Cholesky factors of the stable part's Gramians.
enum class GramianMethod {
  kAuto,        // kModalClosedForm when the stable part's Schur form is block diagonal
                // (a model in modal coordinates), else kHammarling
  kHammarling,  // Hammarling's method on the Schur form, O(n³), any stable model
  // Each Gramian in closed form, one 1×1/2×2 Sylvester equation per pair of modes
  // (block_diagonal_gramian, O(n²·m)), then its pivoted Cholesky factor (LAPACK dpstrf,
  // level 3). Needs a block-diagonal Schur form: std::invalid_argument otherwise.
  kModalClosedForm,
};

// Wall-clock seconds of each stage of hankel_singular_values and balanced_truncation. The
// LAPACK floor of a case is schur + svd: the Schur form and the singular values of Loᵀ·Lc,
// which every square-root method computes; the rest is ours.
struct ReductionSeconds {
  double schur = 0;        // ordered real Schur form of A and the stable/unstable split
  double gramians = 0;     // both Gramian factors (run side by side when n ≥ 200)
  double product = 0;      // Loᵀ·Lc
  double svd = 0;          // its singular values (bidiagonalisation + dqds)
  double realisation = 0;  // balanced truncation: the kept singular vectors, the projection
  double hinf = 0;         // balanced truncation: the H∞ error on the frequency grid
  double total = 0;
};

struct HsvOptions {
  // Re λ ≥ -stability_tolerance (1/s) counts as unstable/marginal: not part of the HSVs.
  // < 0: default_stability_tolerance(A).
  double stability_tolerance = -1;
  bool compute_residuals = false;
  GramianMethod gramian_method = GramianMethod::kAuto;
  void validate() const;  // throws std::invalid_argument for NaN
};

struct HsvResult {
  // Hankel singular values of the stable part, descending (units of the output per
  // input, like the transfer function): svd(Loᵀ Lc), the square-root method.
  Eigen::VectorXd hsv;
  int n_unstable = 0;  // states with Re λ ≥ -tol, excluded from hsv (kept by truncation)
  double stability_tolerance = 0;
  double split_condition = 0;  // ‖Z‖_F of the block-diagonalising Sylvester solution (0: none)
  double residual_c = 0, residual_o = 0;                      // NaN when not computed
  GramianMethod gramian_method = GramianMethod::kHammarling;  // the one used (never kAuto)
  ReductionSeconds seconds;
};

// Hankel singular values by the square-root method, never sqrt(eig(P·Q)) (which loses
// the small ones and is inaccurate for lightly damped structures). Models with unstable or
// rigid-body modes are split first (as balanced_truncation does) and the HSVs of the
// stable part are returned. Throws std::invalid_argument for an invalid or discrete model.
HsvResult hankel_singular_values(const StateSpace& sys, const HsvOptions& options = {});

enum class BalancingMethod {
  kSquareRoot,     // Tl = Σ^-½ Wᵀ Loᵀ, Tr = Lc V Σ^-½: the reduced model is balanced
  kBalancingFree,  // Varga's balancing-free square root: orthonormal bases of the same
                   // subspaces, better conditioned when the model is nearly non-minimal
};

struct ModalForm;  // modal.h

struct BalancedTruncationOptions {
  // Order of the reduced model (states, including the kept unstable part). -1: choose from
  // `tolerance`. The order must be ≥ the number of unstable/marginal states; an order above
  // n_unstable + n_minimal is lowered to it (the states beyond are uncontrollable or
  // unobservable to working precision), so check the result's `order`.
  int order = -1;
  // Used when order < 0: the smallest order with the a-priori bound 2·Σ tail HSVs ≤
  // tolerance (same units as the transfer function). Must be > 0 then.
  double tolerance = 0;
  BalancingMethod method = BalancingMethod::kSquareRoot;
  // Singular perturbation instead of truncation: the reduced model matches the stable
  // part's DC gain exactly (needs kSquareRoot). Same a-priori bound.
  bool match_dc_gain = false;
  double stability_tolerance = -1;  // as HsvOptions
  // H∞ error estimate on a frequency grid: `frequency_points` log-spaced points over
  // [0.1·min|λ|, 10·max|λ|] of the stable part plus every stable pole's |Im λ| and |λ|,
  // then a golden-section refinement around the largest value. 0 points: no estimate.
  int frequency_points = 200;
  bool compute_residuals = false;  // Lyapunov residuals of the two Gramians, O(n³)
  GramianMethod gramian_method = GramianMethod::kAuto;  // as HsvOptions
  // The model's own modal form (modal_form_with_condition), when the caller has it: the
  // error grid is evaluated in it instead of an eigendecomposition of the stable part,
  // when the whole model is stable (then the two have one transfer function, D aside) and
  // its condition number passes the same limit. Not owned; must outlive the call.
  // balanced_truncation throws std::invalid_argument when its shape is not the model's.
  const ModalForm* model_modal_form = nullptr;
  // A real Schur form of the model's A (linalg::real_schur, any order), when the caller
  // has one: used instead of computing one, the stable eigenvalues moved to lead. Not
  // owned; the same size as the model or balanced_truncation throws.
  const linalg::RealSchur* model_schur = nullptr;
  // Throws std::invalid_argument: tolerance ≤ 0 without an order, NaN, match_dc_gain with
  // kBalancingFree, negative frequency_points.
  void validate() const;
};

struct BalancedTruncationResult {
  StateSpace reduced;   // order() states: the reduced stable part, then the kept unstable part
  Eigen::VectorXd hsv;  // HSVs of the stable part of the full model, descending
  int order = 0;        // states of the reduced model
  int n_unstable = 0;   // unstable/marginal states kept unreduced
  int n_minimal = 0;  // stable HSVs above n·ε·σ₁ (numerically minimal order of the stable part)
  double error_bound = 0;     // a-priori bound 2·Σ_{i>r} σ_i on ‖G − G_r‖∞
  double hinf_error = 0;      // max over the grid (the poles of G and G_r, refined) of
                              // σ_max(G(jω) − G_r(jω)); NaN when off
  double hinf_frequency = 0;  // rad/s where it was attained
  int frequencies_evaluated = 0;
  // The grid evaluated in the stable part's modal form (≥ 200 states, eigenvectors
  // conditioned so that its rounding stays below 1e-6·σ_{r+1}; the caller's
  // model_modal_form when given and the whole model is stable), else on its Schur form.
  bool error_grid_in_modal_form = false;
  double stability_tolerance = 0;
  double split_condition = 0;             // ‖Z‖_F of the stable/unstable Sylvester solution
  double residual_c = 0, residual_o = 0;  // NaN when not computed
  bool split_inside_cluster = false;      // σ_r ≈ σ_{r+1} (relative 1e-8): reduced model may
                                          // be non-minimal
  GramianMethod gramian_method = GramianMethod::kHammarling;  // the one used (never kAuto)
  ReductionSeconds seconds;
};

// Balanced truncation of a continuous model, A = U T Uᵀ with the stable eigenvalues first
// (ordered real Schur, dtrsen), block-diagonalised by the Sylvester solve T11 Z − Z T22 =
// −T12; the stable part (T11, ...) is reduced, the rest added back unchanged, D kept.
// Throws std::invalid_argument for an invalid or discrete model or options, an order below
// the number of kept unstable states or above n; std::runtime_error when LAPACK fails
// (e.g. eigenvalues too close to the stability boundary to separate).
BalancedTruncationResult balanced_truncation(const StateSpace& sys,
                                             const BalancedTruncationOptions& options = {});

struct HinfErrorEstimate {
  double value = 0, frequency = 0;
  int evaluations = 0;
};

// max_ω σ_max(G₁(jω) − G₂(jω)) over `omegas` (rad/s, > 0), refined by golden section
// between the neighbours of each of the 8 largest local maxima on the grid (a lower bound
// of the H∞ norm, equal to it when the grid has a point near every peak: give it the
// poles of both models). Both models continuous, same m, p.
HinfErrorEstimate hinf_error_on_grid(const FrequencyResponse& g1, const FrequencyResponse& g2,
                                     std::vector<double> omegas, bool refine = true);

// The grid balanced_truncation uses: `points` log-spaced over [0.1·min|λ|, 10·max|λ|] plus
// |Im λ| and |λ| of each eigenvalue with |λ| > 0, sorted and de-duplicated.
std::vector<double> frequency_grid(const Eigen::VectorXcd& eigenvalues, int points);

}  // namespace modalab::core::reduction
