// Time responses of continuous state-space models by exact (zero-order-hold)
// discretisation, and step-response figures. Journal note 2 uses unit torque steps for its
// open-loop runs (pure roll, pure pitch, torque distribution) and the closed-loop roll
// step of its Fig. 3a.
#pragma once

#include <Eigen/Dense>

#include "core/control/state_space.h"

namespace modalab::core::control {

struct ResponseOptions {
  double dt = 1e-3;       // sample time, s (> 0)
  double duration = 1.0;  // s (>= dt); samples at t = 0, dt, ..., floor(duration/dt)·dt
  // Throws std::invalid_argument naming the field; also when more than 1e8 samples.
  void validate() const;
};

struct TimeResponse {
  Eigen::VectorXd t;  // s, N samples
  Eigen::MatrixXd x;  // N × n states
  Eigen::MatrixXd y;  // N × p outputs
};

// Response to u(t) = u for t >= 0 (x(0) = 0; u in input units, one entry per input: any
// combination of inputs). Exact at the samples: x[k+1] = Ad x[k] + Bd u with
// (Ad, Bd) = discretize_zoh(sys, dt); y[k] = C x[k] + D u. Precondition: continuous
// model. Throws std::invalid_argument for a bad model, size of u or options.
TimeResponse step_response(const StateSpace& sys, const Eigen::VectorXd& u,
                           const ResponseOptions& options = {});

// Response to u(t) = u δ(t): x(0⁺) = B u, then free motion, y = C x (the direct
// feedthrough D u δ(t) is not representable on samples and is omitted). Exact at the
// samples (Ad = e^{A dt}). Same throws as step_response.
TimeResponse impulse_response(const StateSpace& sys, const Eigen::VectorXd& u,
                              const ResponseOptions& options = {});

// Free response from x(0) = x0 (same throws; x0 must have n entries).
TimeResponse initial_response(const StateSpace& sys, const Eigen::VectorXd& x0,
                              const ResponseOptions& options = {});

struct StepInfoOptions {
  double rise_low = 0.1, rise_high = 0.9;  // rise time between these fractions of the step
  double settling_band = 0.02;             // settling: |y − y_ss| <= band·|y_ss| thereafter
  void validate() const;                   // 0 <= low < high <= 1, 0 < band < 1
};

// Figures of a step response of one channel (SISO) toward steady_state y_ss (y(0) taken
// as the initial value). Crossing times are linearly interpolated between samples.
struct StepInfo {
  double initial = 0, steady_state = 0;  // output units
  double peak = 0, peak_time = 0;        // largest excursion toward/past y_ss; s
  double overshoot_percent = 0;          // (peak − y_ss)/(y_ss − y0)·100, >= 0
  double rise_time = NAN;                // s, 10 % → 90 % of the step; NaN if never reached
  double settling_time = NAN;            // s, last entry into the band; NaN if not settled
  bool settled = false;                  // inside the band at the last sample
};

// From samples: t ascending (s), y the channel, steady_state the final value (e.g. from
// dc_gain). Throws std::invalid_argument for mismatched or short (< 2) series, or
// steady_state equal to y(0) (no step to measure).
StepInfo step_info(const Eigen::VectorXd& t, const Eigen::VectorXd& y, double steady_state,
                   const StepInfoOptions& options = {});

// Unit step on `input`, figures of `output`; y_ss from the DC gain. Throws
// std::invalid_argument for bad indices, and when A is not Hurwitz (max Re λ >= 0: the
// step has no steady state, e.g. the open-loop traction drive whose angles ramp).
StepInfo step_info(const StateSpace& sys, int input, int output, const ResponseOptions& options,
                   const StepInfoOptions& info_options = {});

// Steady-state gain D − C A⁻¹ B (LU solve). Throws std::invalid_argument when A is
// singular (rcond < 1e-14: free integrators).
Eigen::MatrixXd dc_gain(const StateSpace& sys);

// Closed loop under u = −K x + v: A − B K, B, C − D K, D (input v, same outputs).
// Throws std::invalid_argument when K is not m×n.
StateSpace state_feedback(const StateSpace& sys, const Eigen::MatrixXd& K);

}  // namespace modalab::core::control
