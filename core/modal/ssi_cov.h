// Covariance-driven stochastic subspace identification (SSI-COV) of output-only records:
// block Toeplitz matrix of output correlations, one SVD, and a state-space model of every
// order n_min..n_max from truncations of that one factorisation. Feed the PoleSweep to
// stabilization.h to pick the modes.
#pragma once

#include <Eigen/Dense>
#include <string>
#include <vector>

#include "core/modal/correlation.h"
#include "core/modal/modal_model.h"

namespace modalab::core::modal {

// How the SVD of the Toeplitz matrix T is computed.
enum class ToeplitzSvd {
  // Eigen-decomposition of the Gram matrix T Tᵀ (OpenBLAS dsyrk, LAPACK dsytrd + dsterf
  // for every singular value, dstemr + dormtr for the n_max leading vectors only): ~3×
  // faster than dgesdd at 640×640. Squaring T limits the relative accuracy of singular
  // values below ~√ε·σ_1 ≈ 1e-8·σ_1, far below the statistical noise floor of estimated
  // correlations (typically 1e-6..1e-3·σ_1), so identification from data is unaffected.
  kGramEigen,
  // LAPACK dgesdd (divide and conquer) on T itself: full double accuracy down to ε·σ_1;
  // for exact (analytic) correlations and checks.
  kDivideAndConquer,
};

struct SsiCovOptions {
  // i: the Toeplitz matrix has i block rows and i block columns and uses the lags
  // 1..2i-1 (lag 0 is never used: it carries the sensor-noise variance). The rank limit
  // is i·references; 2i-1 lags must resolve the lowest mode (i/fs ≳ 1/f_min is a good
  // start).
  int block_rows = 20;
  int min_order = 2;                    // state dimension n, >= 1
  int max_order = 40;                   // <= i·min(references, channels)
  int order_step = 2;                   // >= 1
  std::vector<int> reference_channels;  // 0-based; empty: every channel
  bool remove_mean = true;
  // Correlation estimator (correlation.h); max_lag and the references are set from the
  // fields above.
  CorrelationMethod correlation_method = CorrelationMethod::kFft;
  ToeplitzSvd svd = ToeplitzSvd::kGramEigen;

  // Throws std::invalid_argument naming the field and value (orders out of order or < 1,
  // step < 1, block_rows < 2). The data-dependent limits are checked by ssi_cov().
  void validate() const;
};

struct SsiCovResult {
  PoleSweep sweep;  // one entry per order n_min, n_min+step, ..≤ n_max; poles with Im λ > 0
  // Singular values of the Toeplitz matrix, descending, all min(p·i, r·i) of them: the gap
  // after the 2·(number of physical modes)-th value is what the order is read from.
  Eigen::VectorXd singular_values;
  // σ_k > σ_1·max(rows, cols)·ε (kDivideAndConquer) or σ_1·√(max(rows, cols)·ε)
  // (kGramEigen: the accuracy the squared matrix allows).
  int numerical_rank = 0;
  int channels = 0, references = 0, block_rows = 0;
  long samples = 0;  // 0 when called on correlations
  double sample_rate_hz = 0;
  // Numerical remarks that did not stop the identification, e.g. orders above the
  // numerical rank (their extra poles fit round-off).
  std::vector<std::string> warnings;
  struct StageSeconds {
    double correlations = 0, toeplitz = 0, svd = 0, orders = 0;
  } seconds;  // wall-clock per stage
};

// SSI-COV of `samples` (rows = time samples at `sample_rate_hz` Hz, cols = output channels,
// any consistent unit). Poles in rad/s (λ = ln(μ)·fs), shapes C·ψ at every channel,
// normalised (largest component real, 1).
// Throws std::invalid_argument naming the field: invalid options; sample rate not positive;
// max_order above the rank limit block_rows·references (or block_rows·channels); fewer than
// 20·(2·block_rows) samples; a non-finite sample (its channel and index).
// Throws std::runtime_error when LAPACK's SVD fails to converge.
SsiCovResult ssi_cov(const Eigen::Ref<const Eigen::MatrixXf>& samples, double sample_rate_hz,
                     const SsiCovOptions& options);
SsiCovResult ssi_cov(const Eigen::Ref<const Eigen::MatrixXd>& samples, double sample_rate_hz,
                     const SsiCovOptions& options);
// The data-dependent limits ssi_cov checks before it forms correlations, for a caller that
// forms them itself (piece by piece, CorrelationAccumulator): at least 40 · block_rows
// samples, and max_order within min(block_rows · references, (block_rows - 1) · channels).
// Throws std::invalid_argument as ssi_cov does.
void check_ssi_cov_data(const SsiCovOptions& options, long samples, int channels, int references);
// The same from precomputed correlations (lags 0..≥2i-1; options.reference_channels and
// remove_mean are ignored: the correlations' own references are used). Same throws.
SsiCovResult ssi_cov(const OutputCorrelations& correlations, double sample_rate_hz,
                     const SsiCovOptions& options);

// Poles and output shapes of a discrete-time model x[k+1] = A x[k], y = C x (sample rate
// fs Hz): λ = ln(μ)·fs (rad/s) for every eigenvalue μ of A with Im μ > 0 (real and
// negative-real eigenvalues have no oscillating mode and are skipped), shape C·ψ
// normalised. Sorted by ascending |λ|. Throws std::invalid_argument for non-finite or
// mis-sized A, C.
std::vector<PoleEstimate> discrete_model_poles(const Eigen::MatrixXd& A, const Eigen::MatrixXd& C,
                                               double sample_rate_hz);

}  // namespace modalab::core::modal
