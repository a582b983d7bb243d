// FRFs of a modal model on a frequency grid, and figures of how well they match measured
// FRFs (normalised error, FRAC).
#pragma once

#include <Eigen/Dense>
#include <array>

#include "core/modal/modal_model.h"
#include "core/signal/frf_set.h"

namespace modalab::core::modal {

// The FRFs H(line, o + outputs·i) of `model` at `frequency_hz` (Hz, >= 0, finite), response
// model.dofs[o] per unit force at model.references[i], of FRF type `type`:
//   (jω)^p [ Σ_r ψ_r L_rᵀ/(jω - λ_r) + conj(ψ_r L_rᵀ)/(jω - conj λ_r) - LR/ω² + UR ]
// (p = 0 receptance, 1 mobility, 2 accelerance; the residual convention of lsfd.h; the
// -LR/ω² term is left out at 0 Hz where it is singular). A mode without participation must
// be mass_normalised: then L_r = ψ_r(reference DOFs)/(2jω_d), the real-normal-mode residue
// (the reference DOFs must be among model.dofs). averages = 0, no coherence.
// Throws std::invalid_argument naming the mode or field: shape size != dofs, participation
// size != references, a mode without participation that is not mass-normalised or whose
// reference DOF is not a response DOF, residual matrices of the wrong shape, bad grid.
signal::FrfSet synthesize_frfs(const ModalModel& model, const Eigen::VectorXd& frequency_hz,
                               signal::FrfType type);

struct FrfFitQuality {
  // Per FRF column (FrfSet layout): normalised error 100·‖H_m - H_s‖₂/‖H_m‖₂ (%) over the
  // band, and FRAC |H_mᴴH_s|²/((H_mᴴH_m)(H_sᴴH_s)) (0..1, 1: same shape up to a scale).
  Eigen::VectorXd error_percent;
  Eigen::VectorXd frac;
  // Over all FRFs: 100·‖H_m - H_s‖_F/‖H_m‖_F, the worst per-FRF error, mean and worst FRAC.
  double total_error_percent = 0;
  double max_error_percent = 0;
  double mean_frac = 0;
  double min_frac = 0;
  int lines = 0;  // lines in the band
};

// Compares `synthesized` with `measured` over band_hz (Hz; {0, 0}: the whole grid).
// Preconditions: same grid (same frequencies to 1e-9 relative), same outputs, inputs and
// FRF type, data finite in the band, no all-zero measured FRF in the band.
// Throws std::invalid_argument naming what differs.
FrfFitQuality compare_frfs(const signal::FrfSet& measured, const signal::FrfSet& synthesized,
                           std::array<double, 2> band_hz = {0, 0});

}  // namespace modalab::core::modal
