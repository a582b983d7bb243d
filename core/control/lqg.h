// Output feedback for the servo of journal note 2: the note concludes that "satisfactory
// performance of the traction-drive joint would be possible with a suitable joint servo
// using at least roll- and pitch-angle feedback". The state feedback u = −K x of its LQR
// needs all eight states; a steady-state Kalman filter estimates them from the measured
// outputs (roll and pitch alone suffice: the pair is observable), and the LQG controller
// feeds the estimate back, u = −K x̂ + v.
#pragma once

#include <Eigen/Dense>
#include <vector>

#include "core/control/care.h"
#include "core/control/state_space.h"

namespace modalab::core::control {

struct KalmanOptions {
  CareOptions care;  // of the filter Riccati equation (its messages are renamed)
  void validate() const { care.validate(); }
};

struct KalmanResult {
  Eigen::MatrixXd L;  // n×p observer gain (state units per output unit)
  Eigen::MatrixXd P;  // steady-state estimation-error covariance (state units²), PSD
  Eigen::VectorXcd observer_eigenvalues;  // of A − L C (1/s), all Re < 0
  double residual = 0;                    // normalised residual of the filter Riccati equation
  double schur_residual = 0;              // before Newton refinement
  int refinement_steps = 0;
};

// Steady-state Kalman-Bucy filter for
//   x' = A x + B u + B w,   y = C x + D u + v,
// w and v zero-mean white noise with intensities W (m×m, input units²·s: disturbance
// torques entering where the motor torques do) and V (p×p, output units²·s), uncorrelated:
//   A P + P Aᵀ − P Cᵀ V⁻¹ C P + B W Bᵀ = 0,   L = P Cᵀ V⁻¹,
// the dual of the LQR equation, solved by solve_care(Aᵀ, Cᵀ, B W Bᵀ, V). The estimate is
// x̂' = A x̂ + B u + L (y − C x̂ − D u). Preconditions: continuous model; W symmetric PSD,
// V symmetric positive definite; (A, C) detectable and (A, B W^{1/2}) stabilisable.
// Throws std::invalid_argument naming the fault: a shape, "V is not positive definite",
// "(A, C) is not detectable: ... unobservable by the measured outputs (eigenvalue(s) ...)",
// "(A, B W^{1/2}) is not stabilisable"; std::runtime_error as solve_care does.
KalmanResult kalman_filter(const StateSpace& sys, const Eigen::MatrixXd& W,
                           const Eigen::MatrixXd& V, const KalmanOptions& options = {});

// The closed loop of the plant and the observer-based controller u = −K x̂ + v, with
// states [x; x̂] (2n), input v (m, the plant's input units) and all of the plant's outputs
// y; the observer sees the rows `measured` of y (y_m = C_m x + D_m u; all rows if empty):
//   [x']   [A       −B K             ] [x]   [B]
//   [x̂'] = [L C_m   A − B K − L C_m  ] [x̂] + [B] v,   y = [C  −D K] [x; x̂] + D v.
// With x̂(0) = x(0) the estimation error stays zero and the response to v equals that of
// the state feedback (separation principle); the eigenvalues are those of A − B K and of
// A − L C_m. Throws std::invalid_argument when K is not m×n, L not n×|measured| or a
// measured index is out of range.
StateSpace lqg_closed_loop(const StateSpace& sys, const Eigen::MatrixXd& K,
                           const Eigen::MatrixXd& L, const std::vector<int>& measured = {});

}  // namespace modalab::core::control
