// Lagrange-multiplier frequency-based substructuring (LM-FBS: de Klerk, Rixen and
// Voormeeren, AIAA J. 46(5), 2008): components coupled through their receptance FRFs
// instead of their modes,
//   Y_coupled = Y − Y Bᵀ (B Y Bᵀ + Γ)⁻¹ B Y,
// Y the block-diagonal receptance of the uncoupled components on one frequency line, B
// the signed constraints between their interface DOFs, Γ the interface flexibility. The
// joints are those of the modal synthesis (massless beams or springs), so the two
// couplings of the same data can be compared (docs/synthesis.md "LM-FBS").
#pragma once

#include <Eigen/Dense>
#include <array>
#include <string>
#include <vector>

#include "core/synthesis/synthesis.h"

namespace modalab::core::synthesis {

// The coupling of the joints: constraint rows on the stacked DOFs and their flexibility.
struct FbsInterface {
  Eigen::MatrixXd B;            // constraints × DOFs
  Eigen::VectorXd flexibility;  // Γ, diagonal, per constraint (m/N, rad/(N·m) mixes)
  // Joint directions without stiffness (an unset spring, a beam with a zero EI): not
  // coupled at all.
  int uncoupled_directions = 0;
};

// The LM-FBS form of massless joints. A joint's force at b is K_bb (u_b − T u_a) with T
// the rigid transfer from a to b (rigid_transfer) and K_bb its stiffness with a clamped;
// since rigid motion carries no force, K_joint = [−T I]ᵀ K_bb [−T I] exactly. With
// K_bb = V diag(k) Vᵀ the constraints are Vᵀ[−T I] on [u_a θ_a; u_b θ_b] and Γ = 1/k
// (directions with k <= 1e-12 max k are left uncoupled). end_dofs[j] = {index of the
// first of the 6 DOFs [ux uy uz rx ry rz] (global) of end a, of end b} in a vector of
// `dofs` DOFs. Throws std::invalid_argument naming the joint (bad joint: joint_stiffness;
// an end outside 0..dofs-6) or when end_dofs and joints differ in size.
FbsInterface joint_interface(const std::vector<Joint>& joints,
                             const std::vector<std::array<Eigen::Index, 2>>& end_dofs,
                             Eigen::Index dofs);

// One frequency line: the coupled receptance Y − Y Bᵀ (B Y Bᵀ + Γ)⁻¹ B Y (same DOFs as Y).
// A joint loss factor η makes the joints' stiffness k(1 + iη) (Γ/(1 + iη)): hysteretic
// damping, which leaves the peaks of a hinge-dominated mode at its natural frequency.
// `condition` receives the 1-norm condition estimate of B Y Bᵀ + Γ. Throws
// std::invalid_argument when Y is not square, B's columns differ from Y's size or η < 0.
Eigen::MatrixXcd lm_fbs(const Eigen::MatrixXcd& Y, const FbsInterface& interface,
                        double joint_loss_factor = 0, double* condition = nullptr);

// The frequencies (Hz) of the peaks of a positive indicator sampled on an ascending grid:
// interior local maxima, each refined by the parabola through log(value) at its line and
// the two neighbours (against log f). Throws std::invalid_argument when sizes differ, the
// grid is not ascending and positive, or a value is not > 0.
std::vector<double> frf_peaks(const std::vector<double>& frequencies_hz,
                              const std::vector<double>& indicator);

struct FbsOptions {
  std::vector<double> frequencies_hz;  // > 0, ascending
  // Modal damping ratio given to every elastic component mode (the measured ones'
  // damping is not used, as in the modal synthesis; a finite peak needs some).
  double damping_ratio = 0.01;
  // Hysteretic loss factor of the joints (lm_fbs): rigid-body modes carry no modal
  // damping, so a mode that only bends the hinges would otherwise have an infinite peak.
  double joint_loss_factor = 0.02;
  // Inputs: indices into the synthesized DOFs (prepared.dofs); empty takes all.
  std::vector<int> inputs;
  // Throws std::invalid_argument naming the field: no frequency, one <= 0 or not
  // ascending, damping not in [0, 1), a loss factor < 0, an input < 0.
  void validate() const;
};

struct FbsResult {
  std::vector<double> frequencies_hz;
  std::vector<SynthesisDof> dofs;  // outputs: every measured DOF (as SynthesisResult::dofs)
  std::vector<int> inputs;         // indices into dofs
  // Per line: coupled receptance at dofs × inputs (units of the shapes² per N: m/N for
  // mass-scaled measured shapes).
  std::vector<Eigen::MatrixXcd> receptance;
  // Peaks of Σ |Y_c|² over outputs and inputs (frf_peaks).
  std::vector<double> peaks_hz;
  double max_condition = 0;  // of B Y Bᵀ + Γ over the lines
  bool residual_flexibility_applied = false;
  int uncoupled_directions = 0;
  std::vector<std::string> warnings;  // prepare_synthesis's
};

// LM-FBS of the components' FRFs synthesised from their modes: per component
// Y = Σ_r φ φᵀ/(k_r − ω² m_r + 2iζ ω ω_r m_r) (rigid modes −1/ω²) at its measured DOFs
// and joint ends, the joint-end DOFs (translations and rotations) from the same surface
// fits as the modal synthesis, plus the residual flexibility at the joint ends
// (prepared.joint_residual, options.use_residual_flexibility). Coupled with
// joint_interface and lm_fbs at each line. Same inputs and throws as prepare_synthesis,
// plus FbsOptions::validate and an input index outside the DOFs.
FbsResult fbs_synthesize(const std::vector<Component>& components, const std::vector<Joint>& joints,
                         const FbsOptions& fbs, const SynthesisOptions& options = {});

}  // namespace modalab::core::synthesis
