// Least-squares frequency-domain (LSFD) estimation of mode shapes, participation and
// residual terms from FRFs, given the poles (e.g. the ones selected from a pLSCF
// stabilization diagram).
//
// Model, in receptance-equivalent terms (whatever the FRF type):
//   H_d(ω) = Σ_r [ A_r/(jω - λ_r) + conj(A_r)/(jω - conj λ_r) ] - LR/ω² + UR,
//   A_r = ψ_r L_rᵀ (outputs × inputs), LR and UR real (outputs × inputs),
// and the measured FRF is (jω)^p H_d(ω) with p = 0 receptance, 1 mobility, 2 accelerance.
// So for accelerance the terms fitted are -ω²·modes + LR - ω²·UR: LR is the mass line of the
// modes below the band (LR = 1/m for a rigid-body mass m, constant in accelerance) and UR
// the flexibility of the modes above it (a constant in receptance, -ω²UR in accelerance).
// LR is in FRF units·(rad/s)^(2-p), UR in FRF units·(rad/s)^(-p) (SI accelerance: LR in
// 1/kg, UR in m/N). Stored in ModalModel::lower_residual / upper_residual (real parts).
#pragma once

#include <vector>

#include "core/modal/modal_model.h"
#include "core/signal/frf_set.h"

namespace modalab::core::modal {

struct LsfdOptions {
  // Fit band [low, high], Hz, inside the FRF grid; {0, 0} takes the whole grid. Lines at
  // 0 Hz are skipped when the lower residual is fitted (-LR/ω² is singular there).
  double band_hz[2] = {0, 0};
  enum class ModeModel {
    // Complex residues A_r (a pole and its conjugate per mode): general viscous damping.
    kComplex,
    // Real modes (proportional damping): A_r = R_r/(2jω_d) with R_r real, i.e. the
    // term R_r/((jω-λ)(jω-λ*)); one real unknown per mode and FRF instead of two.
    kRealNormal,
  };
  ModeModel mode_model = ModeModel::kComplex;
  bool lower_residual = true;
  bool upper_residual = true;
  // With several references and a participation vector (size = inputs) on every pole, fit
  // ψ_r per output with the given L_r (polyreference LSFD: 2·modes + 2·inputs unknowns per
  // output, the same basis for all outputs). Otherwise, or for kRealNormal, fit the residue
  // of every FRF column and factor each A_r into ψ_r L_rᵀ (rank-1, SVD).
  bool use_participation = true;

  // Throws std::invalid_argument naming the field (band not 0 <= low < high or {0, 0}).
  void validate() const;
};

struct LsfdResult {
  // method "lsfd"; dofs = FRF outputs, references = FRF inputs; modes ascending in
  // frequency with pole, frequency, damping, shape, participation, mpc, mpd; residuals
  // (outputs × inputs, real values) when fitted, else empty; band_hz the fit band.
  //
  // Scaling. Without a driving point: L_r unit norm with its largest component real
  // positive, ψ_r such that A_r = ψ_r L_rᵀ; mass_normalised false, modal_mass empty.
  // With a driving point (output DOF == input DOF; per mode the one with the largest
  // |A_pp|): for a real normal mode of a proportionally damped structure the receptance
  // residue is A_pq = φ_p φ_q/(2jω_d) with φᵀMφ = 1 (ω_d = Im λ), so
  //   ψ_p = sqrt(2jω_d A_pp),  ψ_o = 2jω_d A_op/ψ_p,
  // and L is rescaled to keep A_r = ψ_r L_rᵀ; mass_normalised true, modal_mass 1 kg (for
  // SI FRFs; units of the shape 1/√kg). For complex modes the same relation defines the
  // scaling (modal A = 2jω_d); it is a unit-mass normalisation only when MPC is near 1.
  ModalModel model;
  // How the numerics went: condition number (2-norm) of the column-scaled real basis, the
  // real unknowns per least-squares problem, the lines used, whether the polyreference form
  // was used, and the fit error 100·‖H - Ĥ‖/‖H‖ (%) over all FRFs in the band.
  double basis_condition = 0;
  int unknowns = 0;
  int lines = 0;
  bool polyreference = false;
  int driving_points = 0;
  double error_percent = 0;
};

// Fits the residues of `poles` (Im λ > 0, rad/s; one per mode, the conjugate is implied) to
// the FRFs in the band, for all FRFs with one QR factorisation of the basis (the basis is
// the same for every output; all FRFs are right-hand sides of one solve).
// Preconditions: frf as for plscf (finite in the band), poles non-empty with Im λ > 0 and
// finite, distinct; at least 2 lines per real unknown (per FRF column: 2 per complex mode or
// 1 per real mode + 1 per residual; polyreference: lines·inputs >= 2·unknowns).
// Throws std::invalid_argument naming the field or value (pole index, line, column, band).
LsfdResult lsfd(const signal::FrfSet& frf, const std::vector<PoleEstimate>& poles,
                const LsfdOptions& options);

}  // namespace modalab::core::modal
