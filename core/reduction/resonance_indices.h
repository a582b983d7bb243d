// Test-data sources for model reduction (issue 5, journal note 3 "Model Reduction for
// Flexible Structures: Test Data Approach"):
//   - a measured modal model (UFF 55 real normal modes with modal mass) plus one actuator
//     and one sensor DOF → the modal state-space model, from which both the exact Hankel
//     singular values and the note's indices (via resonances_from_model) follow;
//   - measured FRFs (UFF 58, function type 4) → the resonances (peak of the FRF norm,
//     half-power bandwidth → ζ) → the note's indices (test_data_indices in modal.h).
#pragma once

#include <array>
#include <filesystem>
#include <string>
#include <vector>

#include "core/control/state_space.h"
#include "core/io/uff.h"
#include "core/modal/modal_model.h"
#include "core/reduction/modal.h"
#include "core/signal/frf_set.h"

namespace modalab::core::reduction {

// What the sensor measures.
enum class OutputQuantity { kDisplacement, kVelocity, kAcceleration };
const char* to_string(OutputQuantity q);  // "displacement", "velocity", "acceleration"
// Accepts those three names; throws std::invalid_argument naming the text.
OutputQuantity output_quantity_from_string(const std::string& text);

// The single-input single-output modal state-space model of real normal modes r = 1..N:
//   ẍ_r + 2ζ_r ω_r ẋ_r + ω_r² x_r = ψ_r(actuator)·u / m_r,
//   y = Σ_r ψ_r(sensor)·(x_r, ẋ_r or ẍ_r)       (displacement, velocity or acceleration),
// with the states scaled per mode as (ω_r·x_r, ẋ_r), so each 2×2 block of A is
// [0 ω_r; −ω_r −2ζ_rω_r] (A is modal/block diagonal and balanced in size; the HSVs and
// G(s) are those of the unscaled (x, ẋ) form). D = 0 except for acceleration output,
// D = Σ_r ψ_r(sensor)ψ_r(actuator)/m_r. Units: SI as the model's shapes (u in N when ψ is
// in 1/√kg or the shape's units with m_r in kg; y in m, m/s or m/s² accordingly).
// m_r is 1 for a mass-normalised mode, else its modal_mass (kg). A DOF matches a model DOF
// with the same node and |direction|; an opposite sign negates the shape component.
// Preconditions/throws std::invalid_argument naming the mode (1-based, with its frequency)
// or the DOF: no modes; a mode without modal mass that is not mass-normalised, or a
// non-positive/non-finite modal mass; a complex shape (|Im| > 1e-6·|Re| max: not a real
// normal mode); ω ≤ 0 or non-finite; ζ ≤ 0 or ≥ 1 (a test-data model must be damped
// under-critically); shape size differing from the model's DOFs; the actuator or sensor
// DOF not among the model's DOFs (the message lists a few that are).
control::StateSpace modal_state_space(const modal::ModalModel& model, const modal::Dof& actuator,
                                      const modal::Dof& sensor, OutputQuantity output);

struct ResonanceSearchOptions {
  // Search band, Hz; {0, 0}: the whole grid.
  std::array<double, 2> band_hz{0, 0};
  // Given modal frequencies (Hz): the peak of the norm nearest each (the line nearest it,
  // then uphill to the local maximum) instead of the automatic peak search.
  std::vector<double> frequencies_hz;
  // Automatic search: a peak must reach relative_threshold × the largest norm in the band,
  // and its half-power band must span at least min_lines lines (rejects one-line noise
  // spikes; an unresolved resonance cannot give ζ anyway).
  double relative_threshold = 1e-3;
  int min_lines = 2;
  // Evidence of a pole (automatic search): the phase of the FRF at the peak, projected on
  // its leading singular vectors, must turn by at least this many degrees across the
  // half-power band. One lightly damped mode turns it by 90° there whatever the
  // background; a local maximum of |H| between two modes of opposite sign (no pole)
  // barely turns it. 0 switches the check off.
  double min_phase_turn_deg = 45;
  void validate() const;  // throws std::invalid_argument naming the field
};

// A local maximum of the FRF norm that looked like a resonance (above the threshold, its
// half-power band resolved) but was not taken as one, and why.
struct RejectedPeak {
  double frequency_hz = 0, peak_norm = 0;
  double apparent_damping_ratio = 0;  // from its half-power band
  double phase_turn_deg = 0;          // across that band
  std::string reason;
};

struct FrfResonance {
  Resonance resonance;                // ω (rad/s), ζ, Y = peak spectral norm
  double frequency_hz = 0;            // ω/2π
  double lower_hz = 0, upper_hz = 0;  // half-power frequencies
  int line = 0;                       // the grid line of the largest sample
  double phase_turn_deg =
      0;  // across the half-power band (see min_phase_turn_deg); 90 for one mode
};

// The resonances of a measured FRF matrix H(f) (p×m per line): N(f) = ‖H(f)‖₂ (spectral
// norm, as test_data_indices expects). Each peak is refined by a parabola through the
// three lines around the largest sample of 1/N² (exact for a single lightly damped mode
// with velocity output, whose 1/|H|² is quadratic in ω near ω_i), which gives ω_i and
// Y_i = N(ω_i); ζ_i = (f₂ − f₁)/(2f_i) from the half-power frequencies where N = Y_i/√2
// (linear interpolation of 1/N² between lines). Accuracy: about 1 % in Y and ζ when the
// half-power band spans ≥ 4 lines and the modes are well separated (their bands do not
// overlap). Peaks whose half-power band is not inside the grid/band, or overlaps a higher
// neighbour's, are skipped (automatic search) or throw (given frequencies). Sorted by ω.
// Throws std::invalid_argument: bad options, an empty or non-ascending grid, fewer than
// 3 lines in the band, non-finite data, a given frequency outside the band or without a
// resolvable peak (naming it).
// Automatic search only: a peak without evidence of a pole (min_phase_turn_deg) is not a
// resonance; it goes to `rejected` (when given) with the reason.
std::vector<FrfResonance> resonances_from_frfs(const signal::FrfSet& frfs,
                                               const ResonanceSearchOptions& options = {},
                                               std::vector<RejectedPeak>* rejected = nullptr);

// Frequency-response norm on a grid: σ_max(G(j2πf)) for each f (Hz), of a continuous model.
// Throws std::invalid_argument for an invalid model or a negative/non-finite frequency.
std::vector<double> response_norm(const control::StateSpace& sys,
                                  const std::vector<double>& frequency_hz);

// `points` log-spaced frequencies (Hz) from 0.1·min|λ| to 10·max|λ| of the model's
// eigenvalues with |λ| > 0 (rad/s → Hz). Throws std::invalid_argument for points < 2 or a
// model with no non-zero eigenvalue.
std::vector<double> log_frequency_grid_hz(const control::StateSpace& sys, int points);

}  // namespace modalab::core::reduction
