// Joint stiffness from a test of components joined (journal note 1: "a vibration test of
// the two components combined with joints is possible in most cases"; the joints'
// "stiffness parameters may be experimentally determined"): scale factors on joint
// stiffness that minimise the frequency and (1 - MAC) errors of the synthesis against the
// test, by Levenberg-Marquardt (Ceres, numeric derivatives), with uncertainties from the
// Jacobian at the solution.
#pragma once

#include <string>
#include <vector>

#include "core/modal/modal_model.h"
#include "core/synthesis/synthesis.h"

namespace modalab::core::synthesis {

// One identified factor: it multiplies `quantity` of every joint in `joints`.
// quantity: "EA", "EIy", "EIz", "GJ", "EI" (EIy and EIz), "beam" (all four), a spring
// "kx" .. "krz", "k" (all six springs) or "all" (whatever stiffness the joint has).
struct JointParameter {
  std::vector<std::string> joints;
  std::string quantity = "EIy";
  std::string label;  // for reports; default "<quantity>(<joints>)"
};

struct IdentificationOptions {
  std::vector<JointParameter> parameters;
  // Residual weights: a frequency error of `frequency_sigma` (relative) and a MAC shortfall
  // of `mac_sigma` each count as one unit. They also set the a-priori covariance.
  double frequency_sigma = 0.01;
  double mac_sigma = 0.05;
  bool use_mac = true;
  // Test modes used: the first max_test_modes (0: all) that pair with MAC >= min_pair_mac.
  int max_test_modes = 0;
  double min_pair_mac = 0.5;
  // Factors stay within [1/max_factor, max_factor] of their initial value.
  double max_factor = 1e3;
  int max_iterations = 100;
  // After convergence the modes are re-paired by MAC; when the pairing changed, solve
  // again, at most this many times.
  int max_repairings = 3;
  // Throws std::invalid_argument: no parameters, an unknown quantity, a parameter without
  // joints, sigmas <= 0, max_factor <= 1, max_iterations < 1.
  void validate() const;
};

struct IdentifiedParameter {
  std::string label;
  double factor = 1;  // multiplies the spec's (initial) value
  // One standard deviation of the factor, from the covariance of log(factor):
  // a posteriori (scaled by the residual variance s² = 2·cost/(m - n); 0 when m <= n) and
  // a priori (the sigmas taken as the measurement's standard deviations).
  double factor_std = 0;
  double factor_std_prior = 0;
  double relative_std = 0;  // factor_std / factor
};

struct IdentificationResult {
  std::vector<IdentifiedParameter> parameters;
  std::vector<Joint> joints;  // the joints with the identified stiffness
  std::vector<ComparisonRow> initial_comparison, final_comparison;
  SynthesisResult synthesis;  // at the identified joints, comparison filled
  // How the numerics went.
  bool converged = false;
  std::string termination;  // Ceres' message
  int iterations = 0;
  int repairings = 0;
  int residuals = 0;
  double initial_cost = 0, final_cost = 0;  // ½ Σ r²
  // Condition number of the weighted Jacobian in log-parameters; large: parameters that
  // the test cannot tell apart (their correlation is in `correlation`).
  double jacobian_condition = 0;
  Eigen::MatrixXd correlation;
  std::vector<std::string> warnings;
};

// Identifies the factors of options.parameters from `test` (modes of the joined
// components at DOFs the synthesis shares). The joints' given stiffness is the start.
// Throws std::invalid_argument for bad options, a parameter naming an unknown joint or a
// quantity the joint does not have (a spring quantity of a beam joint), fewer paired test
// modes than parameters, and whatever prepare_synthesis throws.
IdentificationResult identify_joint_stiffness(const std::vector<Component>& components,
                                              const std::vector<Joint>& joints,
                                              const modal::ModalModel& test,
                                              const IdentificationOptions& options,
                                              const SynthesisOptions& synthesis_options = {});

}  // namespace modalab::core::synthesis
