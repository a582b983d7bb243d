// Grey-box identification of the NASA-ORNL traction-drive joint (journal note 2, Eqs.
// 1-14) from one test run: measured motor torques in, tachometer speeds and roller torques
// (optionally encoder angles) out. docs/servo.md, "Identification from a joint test",
// has the derivation, the choices and the figures.
//
// Parameters. Eqs. 7-14 contain the ten inertias and damping constants only through
// J1eq, J2eq ± J3eq, b1eq, b2eq ± b3eq (Eqs. 3-5), plus K and the gear ratios: every entry
// of A, B and C is a function of those, so no measurement at the motors, tachometers,
// torque sensors or encoders can tell J1 from J2 (or J3, J4, J51, J52, J6 apart). The
// seven combinations themselves are all determined (the sensors fix the state basis; the
// Fisher matrix of a random-torque run is regular, scaled condition ~1e3-1e4):
//   J1eq  motor-side inertia (each motor, Eq. 3)  b1eq   its damping
//   Jroll = J2eq − J3eq, Jpitch = J2eq + J3eq     broll = b2eq − b3eq, bpitch = b2eq + b3eq
//   K     roller stiffness
// The gear ratios nR and n1 are known (geometry) and held; so is Jceq (the note neglects
// it; it stays at the start value). All seven are positive and estimated as logarithms.
//
// Method: maximum likelihood of the one-step-ahead prediction errors (innovations) of a
// steady-state Kalman predictor on the exact zero-order-hold discretisation, with
//  - a speed-and-twist state (θ̇1, θ̇2, ψ̇, φ̇, δ1, δ2; δi = Ti/K the roller twist) in
//    which the model has no free integrator: the rigid-body angles only matter to the
//    encoders (use_encoders adds ψ and φ back);
//  - the noise of the measured motor torques as process noise (Q = Bd diag(σu²) Bdᵀ,
//    exact for a held input) and white sensor noise, one level per channel. Without the
//    process noise (output error) the torque noise integrates into random-walk speed
//    errors, the residuals are far from white and the uncertainties far too small;
//  - the noise levels estimated with the parameters and the initial state, in one
//    Levenberg-Marquardt problem (Ceres; central differences in the log-parameters and
//    log noise levels, exact derivatives for the initial state);
//  - round 0 robust: a large assumed torque noise makes the predictor lean on the
//    measurements (an equation-error-like criterion with a wide basin: 30 % off every
//    parameter, or K 10 times off, converge), damping and noise held; round 1 keeps the
//    torque noise above 1/100 of that (continuation); later rounds are free, and for
//    noise-free torques tend to output error;
//  - a likelihood-ratio test of "no torque noise" when its estimate is negligible.
// Uncertainty: Gauss-Newton covariance (JᵀJ)⁻¹·s², J the Jacobian of the whitened
// innovations (with the rows Ceres uses for the log-det terms), s² = Σr²/(m − n) from the
// residual at the solution; the noise levels and the initial state are marginalised;
// std(value) = value · std(log value). Checked by Monte Carlo on the rig (docs/servo.md).
#pragma once

#include <Eigen/Dense>
#include <array>
#include <complex>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/control/state_space.h"
#include "core/control/traction_drive.h"
#include "core/io/time_history.h"

namespace modalab::core::control {

// One joint run in SI units, N samples per signal at sample_rate_hz. Columns are samples.
struct JointTestData {
  std::string run;                                         // for messages; may be empty
  double sample_rate_hz = 0;                               // Hz
  Eigen::Matrix<double, 2, Eigen::Dynamic> motor_torque;   // Tm1, Tm2 (N·m), held per sample
  Eigen::Matrix<double, 2, Eigen::Dynamic> tacho;          // θ̇1, θ̇2 (rad/s)
  Eigen::Matrix<double, 2, Eigen::Dynamic> roller_torque;  // T1, T2 (N·m)
  Eigen::Matrix<double, 4, Eigen::Dynamic> encoder;  // θ1, θ2, ψ, φ (rad); 0 columns: none
  std::array<uint32_t, 4> counts_per_rev{};          // encoder resolution; 0: unknown

  Eigen::Index samples() const { return motor_torque.cols(); }
  bool has_encoders() const { return encoder.cols() > 0; }
  // Throws std::invalid_argument naming the run and the fault: a sample rate that is not
  // positive and finite, signals of different lengths, fewer than kMinSamples samples, a
  // non-finite sample (naming the signal and the sample index).
  void validate() const;

  static constexpr Eigen::Index kMinSamples = 1024;
};

// Finds the joint's channels in a run by kind and the first word of the channel name
// (case-insensitive): torque "Tm1", "Tm2", "T1", "T2"; tacho_speed "theta1", "theta2";
// encoder_angle "theta1", "theta2", "psi" (or "roll"), "phi" (or "pitch") — the names of
// the traction-drive rig (docs/rigs.md). Encoders are optional (all four or none).
// Throws std::invalid_argument naming the run and the missing (or doubly present) channel,
// and what JointTestData::validate throws.
JointTestData joint_test_data(const io::TimeHistory& history, const std::string& run = "");

// A starting point `fraction` off every parameter of `e` (0.3: 30 %), in the directions
// that also put both flexible frequencies off (K/Jroll and K/Jpitch up by (1+f)/(1−f)):
// J1eq·(1+f), Jroll·(1−f), Jpitch·(1−f), b1eq·(1−f), broll·(1+f), bpitch·(1+f), K·(1+f);
// the held values (Jceq, nR, n1) as in `e`. For tests and benchmarks of convergence from
// a start far off (round 0's basin takes 30 %). Throws std::invalid_argument naming the
// fraction when it is not in [0, 1).
TractionDriveEquivalent offset_start(const TractionDriveEquivalent& e, double fraction);

struct JointIdentificationOptions {
  // Starting point and the held values (nR, n1, Jceq); default the note's parameters.
  std::optional<TractionDriveEquivalent> start;
  // Use the four encoders as outputs too (8 states; their noise levels start at the
  // quantisation q/√12, q = 2π/counts_per_rev, and are estimated like the others). Default
  // off: at 4096 counts/rev a count (1.5e-3 rad) is ~25 times the roller twist, the
  // encoders repeat what the tachometers integrate (measured: no uncertainty improves by
  // more than 2 %), the run takes twice as long, and the quantisation error of the slow
  // roll and pitch angles is far from white (the innovation whiteness warning fires).
  bool use_encoders = false;
  // Levenberg-Marquardt iterations per round, and rounds: round 0 robust (noise levels
  // and damping held), round 1 with the torque noise kept above 1/100 of round 0's, then
  // maximum-likelihood rounds, each restarted from the last (the initial state refitted),
  // until no parameter moved by more than round_tolerance of its standard deviation from
  // one round to the next, or max_rounds in all (the 3-5 rounds the method needs always run).
  int max_iterations = 100;
  int max_rounds = 8;
  double round_tolerance = 0.1;
  // Round 0's assumed motor-torque noise, relative to the RMS of the measured torques,
  // against sensors at 1 % of theirs: a predictor that leans on the measurements, robust
  // far from the solution. Much larger and the motor inertia drifts (the torques count for
  // nothing); much smaller and the predictor tends to output error, whose cost has local
  // minima in the lightly damped frequencies.
  double start_process_noise = 0.1;
  // The noise of the measured motor torques, N·m (standard deviation per sample). < 0:
  // estimated by maximum likelihood; a level below 1/100 of start_process_noise (0.1 % of
  // the torques' RMS by default), or one the likelihood-ratio test cannot tell from zero,
  // is taken as none (its likelihood is flat there; see the .cc). ≥ 0: known, e.g. 0 when
  // the torques are the drive's commands rather than measurements; give a known small
  // level rather than let it be taken as none (Monte Carlo: 0.03 % of torque noise taken
  // as none leaves the uncertainties up to 2.3 times too small).
  double motor_torque_noise_std = -1;
  // Throws std::invalid_argument naming the field: iterations or rounds < 1, tolerance or
  // start noise not positive and finite, a non-finite torque noise, an invalid start (its
  // validate(), or a damping constant of 0: it is estimated as a logarithm).
  void validate() const;
};

struct IdentifiedValue {
  std::string name;  // "J1eq", "Jroll", ..., "K"; derived: "J2eq", "J3eq", "b2eq", "b3eq"
  std::string unit;  // "kg*m^2", "N*m*s/rad", "N*m/rad"
  double value = 0;  // identified
  double std = 0;    // 1-σ standard uncertainty (Gauss-Newton, a posteriori)
  double start = 0;  // the starting value
};

// Residuals of one output group at the solution: the one-step-ahead prediction errors
// (innovations), and the RMS of its channels' white-noise levels (maximum likelihood, one
// per channel).
struct OutputGroupResidual {
  std::string group;  // "roller torque", "tacho", "encoder"
  std::string unit;
  double innovation_rms = 0;
  double noise_std = 0;
};

// How the numerics went, Ceres style.
struct JointIdentificationSummary {
  bool converged = false;   // the last round's Ceres termination was CONVERGENCE
  std::string termination;  // Ceres' message of the last round
  int iterations = 0;       // Ceres iterations, all rounds
  int rounds = 0;
  std::vector<int> round_iterations;  // per round (the last may be the likelihood-ratio test)
  // Ceres' cost at the start of round 0 and at the end of the last round (the log-det
  // blocks carry an offset: compare costs within a round only).
  double initial_cost = 0, final_cost = 0;
  long residuals = 0;                 // per round
  double motor_torque_noise_std = 0;  // N·m, RMS of the two motors' σu used (0: none)
  // "estimated", "given", "none (below 0.1 % of the torques' RMS)", "none (likelihood-ratio test)"
  std::string motor_torque_noise;
  // The largest autocorrelation of the whitened innovations at lags 1-10: about 1/√N
  // when the model and the noise model fit the run.
  double innovation_autocorrelation = 0;
  double seconds = 0;
};

struct JointIdentificationResult {
  TractionDriveEquivalent parameters;  // identified (nR, n1, Jceq held)
  TractionDriveEquivalent start;
  // J1eq, Jroll, Jpitch, b1eq, broll, bpitch, K, then J2eq, J3eq, b2eq, b3eq derived.
  std::vector<IdentifiedValue> values;
  // Of the seven log-parameters, in the order above.
  Eigen::Matrix<double, 7, 7> covariance_log = Eigen::Matrix<double, 7, 7>::Zero();
  Eigen::Matrix<double, 7, 7> correlation = Eigen::Matrix<double, 7, 7>::Zero();
  double jacobian_condition = 0;  // of the log-parameter columns (column-scaled)
  std::vector<OutputGroupResidual> residuals;
  // Estimated, of the identification model: [θ̇1, θ̇2, ψ̇, φ̇, δ1, δ2 (, ψ, φ)] (rad/s,
  // rad), δ the roller twists T/K.
  Eigen::VectorXd initial_state;
  // Eigenvalues (1/s) of the 8-state model of Eqs. 7-14, sorted by imaginary part then
  // real part: identified and at the start.
  Eigen::VectorXcd eigenvalues, start_eigenvalues;
  StateSpace model;  // equivalent_traction_drive_model(parameters)
  JointIdentificationSummary summary;
  std::vector<std::string> warnings;

  const IdentifiedValue& value(const std::string& name) const;  // throws std::out_of_range
};

// Identifies the seven equivalent parameters from `data`. Preconditions: the run excites
// both motors (any persistently exciting torques; the rig's are white), starts anywhere
// (the initial state is estimated), and the sample rate resolves the flexible modes.
// Runtime: about linear in the samples (docs/servo.md has the figure for 10 s at 2048 Hz).
// Throws std::invalid_argument for bad options, what data.validate() throws, no encoders
// with use_encoders, and a sample rate below twice the start model's highest natural
// frequency. A run that does not determine the parameters is not an exception: the
// uncertainties say so and `warnings` names it.
JointIdentificationResult identify_traction_drive(const JointTestData& data,
                                                  const JointIdentificationOptions& options = {});

// The identification of a joint run as modalab-servod's "identify" requests and `modalab
// servo identify` answer it: `options` is the request body (keys "use_encoders",
// "max_rounds"; others ignored). Returns {"run_id", "parameters": [{"name", "unit", "value",
// "std", "start"}], "eigenvalues", "start_eigenvalues" ([{"re", "im"}], 1/s), "residuals":
// [{"group", "unit", "innovation_rms", "noise_std"}], "summary": {"converged",
// "termination", "iterations", "rounds", "seconds", "samples", "sample_rate_hz",
// "used_encoders", "motor_torque_noise_std", "innovation_autocorrelation",
// "jacobian_condition"}, "warnings"}. Throws std::invalid_argument naming the run and the
// missing channel or the bad option.
nlohmann::json identify_joint_json(const io::TimeHistory& history, const std::string& run,
                                   const nlohmann::json& options);

}  // namespace modalab::core::control
