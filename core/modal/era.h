// Eigensystem realization algorithm (Juang & Pappa 1985) for impulse responses (Markov
// parameters) and output-only free decays (one or several records, or correlation
// functions: NExT-ERA), with the per-pole consistency figures EMAC and MPC
// (Pappa, Elliott & Schenk 1993). Feed the PoleSweep to stabilization.h.
#pragma once

#include <Eigen/Dense>
#include <string>
#include <vector>

#include "core/modal/modal_model.h"

namespace modalab::core::modal {

struct EraOptions {
  // Hankel H(k) block (a, b) = Y_{first_sample + k + a + b}, a < i block rows, b < j block
  // columns. 0: automatic, i = max(4, 2⌈n_max/p⌉+2), j = max(i, ⌈n_max/r⌉+2, and as
  // many as the data allows up to 2000/r columns).
  int block_rows = 0;
  int block_columns = 0;
  // The first Markov parameter used: 1 for an impulse response (Y_0 = D is the
  // feedthrough, not C A^k B), 0 for a free decay starting at the release.
  int first_sample = 1;
  int min_order = 2;
  int max_order = 20;  // <= min(p·i, r·j)
  int order_step = 2;

  // Throws std::invalid_argument naming the field and value.
  void validate() const;
};

struct EraPoleQuality {
  // Extended modal amplitude coherence, 0..1: output EMAC (last block row of the
  // identified modal observability matrix against C_m μ^{i-1}) times input EMAC (last
  // block column of the controllability matrix against B_m μ^{j-1}); each component
  // scores min(|a|/|b|, |b|/|a|)·max(0, 1 - |∠(a/b)|/(π/4)) (a identified, b
  // predicted), weighted by |b|².
  double emac = 0;
  double emac_output = 0, emac_input = 0;
  double mpc = 0;  // modal phase collinearity of the shape
  // Modal amplitude: |participation|·|shape| relative to the largest pole of the order,
  // the energy-ish weight that separates real from noise poles.
  double relative_amplitude = 0;
};

struct EraResult {
  // Per order; shape C·ψ (normalised), participation Ψ⁻¹B (per reference / record,
  // unnormalised: the modal initial amplitudes).
  PoleSweep sweep;
  std::vector<std::vector<EraPoleQuality>> quality;  // quality[o][k] ↔ sweep[o].poles[k]
  Eigen::VectorXd singular_values;                   // of H(0), descending
  int numerical_rank = 0;
  int outputs = 0, references = 0, block_rows = 0, block_columns = 0;
  double sample_rate_hz = 0;
  std::vector<std::string> warnings;
};

// ERA on Markov parameters markov[k] (p outputs × r references, k = 0..K, sampled at
// `sample_rate_hz`; impulse responses per unit input, free-decay samples, or correlation
// functions R_k). Poles in rad/s (λ = ln(μ)·fs).
// Throws std::invalid_argument naming the field: invalid options; sample rate not
// positive; fewer than two Markov parameters; matrices of different sizes or not finite
// (naming k); first_sample + i + j > K (too short); max_order above min(p·i, r·j).
// Throws std::runtime_error when LAPACK's SVD fails.
EraResult era(const std::vector<Eigen::MatrixXd>& markov, double sample_rate_hz,
              const EraOptions& options);

// Markov parameters of free-decay records: records[q] is samples × channels (each channel
// a column, all records with the same channels); Y_k column q = records[q] row k, for
// k below the shortest record's length. Throws std::invalid_argument when there are no
// records, the channel counts differ, or a sample is not finite (naming record, sample).
std::vector<Eigen::MatrixXd> free_decay_markov(const std::vector<Eigen::MatrixXd>& records);

}  // namespace modalab::core::modal
