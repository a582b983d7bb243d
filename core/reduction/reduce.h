// Journal note 3's model reduction as one call: the Hankel singular values (square-root
// method), component costs, the note's indices read off the resonances (Eqs. 2-4), and
// balanced or modal truncation with the a-priori bound and the H∞ error, of
//   - a state-space model (the JSON of CONTRACT.md),
//   - a measured modal model (UFF 55 modes, or a stored fit's) with an actuator and a
//     sensor DOF, turned into its modal state-space model, or
//   - measured FRFs (UFF 58): the indices from the resonances only (no exact model).
// With actuator/sensor channel models, the structure's own indices beside the joint's.
// modalab-reduced and `modalab reduce` both call reduce(); reduction_report_json() is the
// `reduce` document of CONTRACT.md (docs/reduction.md).
#pragma once

#include <array>
#include <cmath>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/control/state_space.h"
#include "core/modal/modal_model.h"
#include "core/reduction/balanced.h"
#include "core/reduction/channel_dynamics.h"
#include "core/reduction/modal.h"
#include "core/reduction/resonance_indices.h"
#include "core/signal/frf_set.h"

namespace modalab::core::reduction {

enum class ReductionMethod {
  kBalanced,       // balanced truncation, square-root method
  kBalancingFree,  // balanced truncation, balancing-free square-root method
  kCost,           // modal truncation, modes ranked by component cost
  kModal           // modal truncation, modes ranked by their Hankel singular value
};
const char* to_string(ReductionMethod method);  // "balanced", "balancing-free", "cost", "modal"
// Accepts those four names; throws std::invalid_argument naming --method and the text.
ReductionMethod reduction_method_from_string(const std::string& text);

// What is reduced: one of three kinds.
struct ReductionInput {
  enum class Kind { kStateSpace, kModes, kFrfs };
  Kind kind = Kind::kStateSpace;
  control::StateSpace system;  // kStateSpace
  modal::ModalModel modes;     // kModes
  signal::FrfSet frfs;         // kFrfs
  std::string name;            // names the input in errors: the file, "fit-3", "modes"
  std::string fit_result;      // kModes of a stored fit: its id; the report's source is "fit"
};

// The state-space JSON text of CONTRACT.md ({"A", "B", "C", "D"?, "inputs"?, "outputs"?,
// "states"?}), read by the servo spec's parser. Throws std::invalid_argument naming
// `where` (not a JSON object, a matrix that is not numbers, mismatched dimensions, NaN).
control::StateSpace state_space_from_json_text(const std::string& text, const std::string& where);

// Whether a model file's text is the state-space JSON (its first non-blank character is
// '{'), not a universal file.
bool is_state_space_json(const std::string& text);

// Reads a model file: the state-space JSON (is_state_space_json), or a
// universal file with datasets 55 (modes) or 58 of function type 4 (FRFs). Throws
// std::invalid_argument naming `path` (an unreadable file, a bad model, a universal file
// with neither modes nor FRFs) and io::UffError for a universal file it cannot parse.
ReductionInput read_reduction_input(const std::string& path);

struct ReductionOptions {
  int order = -1;        // states to keep (FRFs: whole modes, 2 states each); -1: by tolerance
  double tolerance = 0;  // when order < 0: the fewest states whose a-priori H∞ bound is ≤ it
  ReductionMethod method = ReductionMethod::kBalanced;
  // Modes only: the force input and the sensor DOF ("NODE:DIR", parse_dof) and what the
  // sensor measures.
  std::string actuator, sensor;
  OutputQuantity output = OutputQuantity::kDisplacement;
  std::array<double, 2> band_hz{0, 0};  // FRFs only: resonance search band, Hz ({0, 0}: all)
  // Actuator and sensor dynamics (channel_dynamics.h); empty: none.
  ChannelDynamics actuator_model, sensor_model;
  // Add the frequency response: σ_max of G and of the reduced model on response_points
  // log-spaced frequencies (FRFs: the measured one on their grid).
  bool include_response = false;
  int response_points = 200;
  void validate() const;  // throws std::invalid_argument naming the option
};

// One structure mode of the channel-dynamics table: the joint index (S·G·A, what the test
// measures) matched to it, and the structure's own.
struct ChannelModeIndices {
  double omega = 0;                    // the structure mode's natural frequency, rad/s
  std::optional<TestDataIndex> joint;  // none: no joint resonance matched to it
  TestDataIndex structure;
  std::vector<double> actuator_gain, sensor_gain;  // |A(jω)|, |S(jω)| per channel; empty: no model
  std::optional<int> rank_joint;                   // 1-based, by the report's ranking
  int rank_structure = 0;
};

struct ChannelDynamicsReport {
  std::optional<int> joint_states;         // exact model: the states of S·G·A
  std::optional<size_t> joint_resonances;  // FRFs: resonances found in the measured FRFs
  std::vector<ChannelModeIndices> modes;   // one per structure mode
  bool by_cost = false;                    // ranked by cost (method kCost), else by γ
  bool ranking_changed = false;            // the matched modes' order differs joint vs structure
  std::vector<std::string> actuator_model, sensor_model;  // ChannelModel::describe(), per channel
  std::optional<Eigen::VectorXd> joint_hsv;               // exact model: the HSVs of S·G·A
  int joint_unstable_states = 0;
};

struct ReductionReport {
  std::string source;      // "state-space", "uff55", "fit" (a stored fit's modes), "uff58"
  std::string fit_result;  // source "fit": its id
  // Modes: the DOFs and quantity of the model, and how many modes it has.
  std::optional<modal::Dof> actuator, sensor;
  OutputQuantity output = OutputQuantity::kDisplacement;
  size_t mode_count = 0;
  bool exact_model = true;  // false for FRFs: no HSVs, costs, reduced model or H∞ error
  int states = 0, inputs = 0, outputs = 0;
  ReductionMethod method = ReductionMethod::kBalanced;
  Eigen::VectorXd hsv;      // exact model: the stable part's HSVs, descending
  int unstable_states = 0;  // kept unreduced, not in hsv
  ModalCostResult costs;    // exact model, unless costs_error
  std::string costs_error;  // why there are no component costs (e.g. a repeated pole)
  TestDataResult indices;   // the note's indices of the resonances
  std::vector<FrfResonance> frf_resonances;  // FRFs: the resonances the indices come from
  std::vector<RejectedPeak> rejected_peaks;  // FRFs
  std::optional<ChannelDynamicsReport> channel_dynamics;
  int order = 0;                      // states of the reduced model (FRFs: 2 per kept mode)
  std::optional<double> error_bound;  // a-priori H∞ bound (none for modal truncation)
  double hinf_error = NAN, hinf_frequency = NAN;  // exact model: ‖G − G_r‖∞ on a grid, at rad/s
  control::StateSpace reduced;                    // exact model
  std::vector<int> kept_modes;                    // FRFs: 1-based mode numbers, in ranking order
  // include_response: frequencies (Hz) and σ_max of the full and the reduced model, or of
  // the measured FRFs.
  std::vector<double> response_frequency_hz, response_full, response_reduced, response_measured;
};

// Throws std::invalid_argument for bad options or a model it cannot reduce, the message
// saying why and, where the input is at fault, naming it (input.name): an order the model
// cannot have, a mode without modal mass, an actuator/sensor DOF missing, not in the
// modes or given for FRFs, no resolvable resonance in the FRFs, a channel model whose
// channel count does not match the model's.
ReductionReport reduce(const ReductionInput& input, const ReductionOptions& options);

// The `reduce` document of CONTRACT.md.
nlohmann::ordered_json reduction_report_json(const ReductionReport& report);

}  // namespace modalab::core::reduction
