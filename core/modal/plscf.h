// Polyreference least-squares complex frequency-domain estimator (pLSCF, "PolyMAX"):
// poles and participation factors of every model order of a stabilization diagram, from a
// set of FRFs (input-output identification). Mode shapes come from LSFD (core/modal/lsfd.h);
// pole selection from core/modal/stabilization.
#pragma once

#include <Eigen/Dense>
#include <vector>

#include "core/modal/modal_model.h"
#include "core/signal/frf_set.h"

namespace modalab::core::modal {

struct PlscfOptions {
  // Analysis band [low, high], Hz, inside the FRF grid; {0, 0} takes the whole grid. The
  // z-domain basis uses the sample time Δt = 1/(2·high), so the band maps onto the upper
  // half of the unit circle up to z = -1.
  double band_hz[2] = {0, 0};
  // Polynomial orders n of the matrix denominator A(z) = Σ_{r=0..n} α_r z^r (α_r: m×m, m
  // references): min_order, min_order + order_step, ... up to max_order. An order n gives
  // up to n·m/2 poles (companion matrix of size n·m). The numerator order of every order is
  // max_order: that makes each order's reduced normal matrix a leading block of the one
  // built for max_order.
  int min_order = 1;
  int max_order = 40;
  int order_step = 1;
  // Weight of each line's equation error, e.g. coherence: empty (all 1), lines×1 (one
  // weight per line of the FRF grid, shared by all outputs), or lines×outputs. Rows are the
  // FrfSet's grid lines (the whole grid, not only the band); weights >= 0, finite.
  Eigen::MatrixXd line_weights;
  // Keep poles with Re λ >= 0 (growing); dropped by default.
  bool keep_unstable = false;

  // Throws std::invalid_argument naming the field: orders < 1, min > max, step < 1, band
  // not finite or not low < high (unless {0, 0}), a negative or non-finite weight.
  void validate() const;
};

// How the numerics went, Ceres style.
struct PlscfResult {
  PoleSweep sweep;           // one OrderPoles per computed order, ascending order
  double sample_time_s = 0;  // Δt of the basis z = exp(-jωΔt); λ = -ln(z)/Δt
  double band_hz[2] = {0, 0};
  int lines = 0;  // grid lines in the band
  int outputs = 0, references = 0;
  int numerator_order = 0;  // shared by every order (= max_order)
  // Numerator Gram matrix R = Re ΓᴴΓ (Toeplitz, (n+1)²): its condition number and the
  // numerator directions kept. When R is well conditioned (a band reaching down to about
  // 0 Hz) it is factored by Cholesky and the condition is the squared pivot-ratio estimate;
  // otherwise by eigen decomposition, the 2-norm condition, keeping eigenvalues above
  // 1e-12·max (the others are numerator polynomials that vanish on the band). Worst over
  // outputs when weights differ per output.
  double numerator_condition = 0;
  int numerator_rank = 0;
  // max/min squared pivot of the Cholesky factor of the reduced matrix at max_order: a
  // cheap lower estimate of its condition number (0 when it was not positive definite).
  double reduced_condition_estimate = 0;
  // Orders whose reduced block was not numerically positive definite (noise-free data
  // over-modelled): solved by the minimum-norm least-squares solution instead.
  std::vector<int> minimum_norm_orders;
  // Orders whose roots came from the companion-matrix eigenvalues (LAPACK dgeev): every
  // order for m > 1; for m = 1 only when the Aberth iteration did not converge.
  int companion_orders = 0;
  // Wall-clock seconds per stage: weighted sums over the lines (the R, S, T Toeplitz
  // sequences), the reduction M = Σ_o (T_o - S_oᵀR_o⁻¹S_o), the denominators of all orders,
  // the roots and participation factors.
  struct Seconds {
    double sums = 0, reduction = 0, denominators = 0, poles = 0;
  } seconds;
};

// Estimates the poles of every order of options on the FRFs in the band.
//
// Model (Peeters, Van der Auweraer, Guillaume, Leuridan 2004; Guillaume et al. 2003):
// H_o(ω) (row o of the FRF matrix, 1×m) = B_o(z) A(z)⁻¹ with z = exp(-jωΔt), real matrix
// coefficients, α_n = I; linearised least squares on w_o(ω)(B_o - H_o A); numerator
// coefficients eliminated per output. Poles λ = -ln(z_i)/Δt of the roots of det A(z) with
// Im λ > 0; participation factor L_i: the left null vector of A(z_i) (unit norm, largest
// component real positive; [1] for one reference). PoleEstimate::shape is left empty.
//
// Units: frequency_hz in Hz, poles in rad/s. The FRF units are free (the pole set does not
// depend on them). Preconditions: frf.data lines × outputs·inputs, frequencies strictly
// ascending and finite, data finite in the band, at least one output and input, at least
// 2·(max_order + 1) lines in the band (two per numerator coefficient).
// Throws std::invalid_argument naming the field or value at fault (band outside the grid,
// order too high for the lines, NaN at line/column, weight matrix of the wrong shape).
PlscfResult plscf(const signal::FrfSet& frf, const PlscfOptions& options);

// Test and script helper (no clustering): at `order` of the sweep, the pole nearest each
// of `frequencies_hz` in natural frequency (Hz), in the same sequence. Throws
// std::invalid_argument when the order is not in the sweep or has no poles.
std::vector<PoleEstimate> poles_nearest(const PoleSweep& sweep, int order,
                                        const std::vector<double>& frequencies_hz);

}  // namespace modalab::core::modal
