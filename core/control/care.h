// Continuous algebraic Riccati equation and the linear quadratic regulator.
//   AᵀX + XA − X B R⁻¹ Bᵀ X + Q = 0,   K = R⁻¹ Bᵀ X,   u = −K x
// minimises ∫₀^∞ xᵀQx + uᵀRu dt. The API follows Drake's LinearQuadraticRegulator
// (K and S = X, no cross term). Journal note 2 designs the traction-drive servo this way
// (weights R_x, R_u in its "servo control" section); docs/servo.md has the figures.
#pragma once

#include <Eigen/Dense>
#include <string>

#include "core/control/state_space.h"
#include "core/control/structure.h"

namespace modalab::core::control {

// What solve_care's error messages call the equation, its weights and the properties it
// checks. The Kalman filter solves the dual equation (Aᵀ, Cᵀ, B W Bᵀ, V) and names them as
// they are there: "(A, C) is not detectable", "V is not positive definite".
struct CareNames {
  std::string equation = "CARE";
  std::string Q = "Q", R = "R";
  std::string b_pair = "(A, B)", b_property = "stabilisable", b_mode = "uncontrollable";
  std::string q_pair = "(A, Q^{1/2})", q_property = "detectable",
              q_mode = "unobservable (not seen by Q)";
};

// How solve_care finds the stabilising solution before the Newton refinement.
enum class CareMethod {
  // kModalNewton when it applies (A a stable structure in modal coordinates, at most 2
  // inputs, at most 1500 modal blocks), else kDoubling. Never reported as the method used.
  kAuto,
  // Newton-Kleinman from K = 0 on a structure in real modal coordinates (A block diagonal
  // with 1×1 and 2×2 blocks, every eigenvalue Re λ < 0) with few inputs: each step's
  // Lyapunov equation for the closed loop A − G X_k is solved through the n·m unknowns
  // Z = X B L⁻ᵀ, R = L Lᵀ (Sherman-Morrison-Woodbury on AᵀX + XA, which the blocks invert in
  // O(n²)): one LU of n·m unknowns per step instead of the doubling's n×n products
  // (modal n = 2000, m = 2: docs/servo.md). Converges quadratically to the stabilising
  // solution and needs no refinement after it. Falls back to kDoubling when A is not such
  // a structure, a step fails, or the normalised residual of its X is above 1e-12.
  kModalNewton,
  // Structure-preserving doubling (SDA; Chu, Fan & Lin, Linear Algebra Appl. 396, 2005):
  // a Cayley transform of the Hamiltonian, then doubling steps of n×n matrix products and
  // one LU each (level 3, what two cores run well), converging quadratically. Falls back
  // to kSchur when it does not converge or a factorisation is singular.
  kDoubling,
  // Laub's ordered real Schur form of the 2n×2n Hamiltonian, X = U21 U11⁻¹.
  kSchur,
};

struct CareOptions {
  CareMethod method = CareMethod::kAuto;
  // kModalNewton: at most this many Newton steps (it stops at doubling_tolerance's
  // relative change of Z = X B L⁻ᵀ, or one step after the change fell below 1e-8).
  int max_modal_newton_steps = 60;
  // Doubling: at most this many steps, done when ‖X_{k+1} − X_k‖_F ≤ doubling_tolerance·
  // ‖X_{k+1}‖_F (quadratic convergence: the step after 1e-8 is at rounding level).
  int max_doubling_steps = 60;
  double doubling_tolerance = 1e-14;
  // Newton-Kleinman refinement steps after the Schur solution, each one quasi-triangular
  // Sylvester solve on the Schur step's own factorization A − G X = U11 T11 U11⁻¹ (no new
  // Schur form); a step is kept only when it reduces the normalised residual, and
  // refinement stops at the first one that does not.
  int max_refinement_steps = 2;
  // Refinement is skipped once the normalised residual is at or below this. Default 0:
  // always try. The normalised residual can be tiny while K is not: for the traction
  // drive the Schur solution has residual 1e-18 but K off by 7e-6 relative; one Newton
  // step brings K to 1e-15 (tests/unit/core/control_lqr_test.cc).
  double refinement_target = 0;
  // Balance the Hamiltonian: solve for X/ρ with ρ = sqrt(‖Q‖/‖G‖) (G = B R⁻¹ Bᵀ), so that
  // its off-diagonal blocks have equal norms (matters for the traction drive, where
  // ‖G‖/‖Q‖ ≈ 1e9).
  bool scale_hamiltonian = true;
  // Eigenvalues of A with Re λ >= −axis_tolerance·‖A‖_F are "unstable or on the imaginary
  // axis" and must be controllable (by B) and observable (by Q^{1/2}). Dimensionless.
  double axis_tolerance = 1e-9;
  // Check stabilisability of (A, B) and detectability of (A, Q^{1/2}) before solving.
  bool check_stabilizability = true;
  // Rank decisions of those checks. Their PBH cross-check costs one complex SVD of
  // nu×(nu+m) per unstable eigenvalue, O(nu⁴): 8-10 s for the 200 unstable modes of a
  // dense random n = 400 system, 20× the rest of the solve. So beyond 32 unstable modes the
  // staircase alone decides (the traction drive has 2-4).
  CareNames names;  // for the messages only
  StructureOptions structure = [] {
    StructureOptions o;
    o.pbh_max_states = 32;
    return o;
  }();

  // Throws std::invalid_argument naming the field.
  void validate() const;
};

struct CareResult {
  Eigen::MatrixXd X;  // the stabilising solution, symmetric positive semidefinite
  // Normalised residual (Frobenius norms)
  //   ‖AᵀX + XA − XGX + Q‖ / (‖Q‖ + 2‖A‖‖X‖ + ‖X‖²‖G‖),   G = B R⁻¹ Bᵀ,
  // after refinement, and of the solution before it (Schur or doubling; the name stays).
  double residual = 0;
  double schur_residual = 0;
  int refinement_steps = 0;                // Newton steps taken and kept
  CareMethod method = CareMethod::kSchur;  // the one that gave X (after any fallback)
  std::string fallback;        // why a method fell back (modal Newton to doubling, doubling
                               // to kSchur); empty when none did
  int modal_newton_steps = 0;  // Newton steps of kModalNewton
  int doubling_steps = 0;      // doubling steps taken (0 for kSchur)
  double doubling_shift = 0;   // γ of the Cayley transform (1/s)
  double u11_rcond = 0;        // kSchur: reciprocal condition estimate of U11 in X = U21 U11⁻¹
  double symmetry_error = 0;   // ‖X − Xᵀ‖/‖X‖ before symmetrising
  Eigen::VectorXcd closed_loop_eigenvalues;  // eigenvalues of A − G X (1/s), all Re < 0
  double max_closed_loop_real = 0;           // largest real part of those (1/s)
  // Wall-clock seconds per stage (bench/control_bench.cc prints them).
  struct Seconds {
    double weights = 0;            // R's and Q's checks and factors
    double checks = 0;             // stabilisability and detectability (one Schur form of A);
                                   // with doubling, the staircase runs beside it: only the
                                   // wait for it after the doubling counts here
    double modal_newton = 0;       // the Newton steps (kModalNewton)
    double doubling = 0;           // the doubling steps (kDoubling)
    double hamiltonian_schur = 0;  // ordered real Schur form of the 2n×2n Hamiltonian (kSchur)
    double solve_x = 0;            // X from the invariant subspace and its residual
    double refinement = 0;         // Newton steps (kDoubling: with the Schur form of A − G X)
    double closed_loop_eigenvalues = 0;
    double total = 0;  // all of solve_care
  } seconds;
};

// Stabilising solution of the CARE, by modal Newton-Kleinman for a stable structure in
// modal coordinates with one or two inputs, else structure-preserving doubling (kAuto, the
// default), or Laub's
// Schur method on the Hamiltonian H = [A −G; −Q −Aᵀ] (ordered real Schur form with the n
// stable eigenvalues leading, LAPACK dgees/dtrsen, X = U21 U11⁻¹ by an LU solve),
// symmetrised, then Newton-Kleinman refinement. Preconditions: A n×n, B n×m, Q n×n symmetric
// positive semidefinite, R m×m symmetric positive definite, all finite; (A, B) stabilisable, (A,
// Q^{1/2}) detectable. Throws std::invalid_argument naming what fails (a shape, "R is not positive
// definite",
// "(A, B) is not stabilisable: eigenvalue ... is uncontrollable", "(A, Q^{1/2}) is not
// detectable: ..."), and std::runtime_error when the Hamiltonian does not split into n
// stable and n anti-stable eigenvalues (eigenvalues on the imaginary axis) or U11 is
// singular.
CareResult solve_care(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::MatrixXd& Q,
                      const Eigen::MatrixXd& R, const CareOptions& options = {});

struct LqrOptions {
  CareOptions care;
  void validate() const { care.validate(); }
};

struct LqrResult {
  Eigen::MatrixXd K;  // m×n state-feedback gain, u = −K x (input units per state unit)
  Eigen::MatrixXd S;  // n×n Riccati solution X: the optimal cost is x0ᵀ S x0
  Eigen::VectorXcd closed_loop_eigenvalues;  // of A − B K (1/s)
  double residual = 0;                       // normalised CARE residual, see CareResult
  double schur_residual = 0;                 // before Newton refinement
  int refinement_steps = 0;
  double u11_rcond = 0;
};

// Continuous-time LQR for x' = A x + B u with cost ∫ xᵀQx + uᵀRu dt (Q n×n in cost per
// state unit², R m×m per input unit²). Same preconditions and throws as solve_care; the
// model must be continuous (dt = 0).
LqrResult lqr(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::MatrixXd& Q,
              const Eigen::MatrixXd& R, const LqrOptions& options = {});
LqrResult lqr(const StateSpace& sys, const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R,
              const LqrOptions& options = {});

// Normalised CARE residual of a candidate X (see CareResult::residual). Shapes as in
// solve_care; R must be positive definite (throws std::invalid_argument otherwise).
double care_residual(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::MatrixXd& Q,
                     const Eigen::MatrixXd& R, const Eigen::MatrixXd& X);

}  // namespace modalab::core::control
