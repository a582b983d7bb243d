// Output correlation functions of multichannel response records: the input of
// covariance-driven stochastic subspace identification (ssi_cov.h) and of NExT-ERA
// (era.h). R_k = E[y(t+k) y_ref(t)ᵀ], k = 0..K, estimated without bias.
#pragma once

#include <Eigen/Dense>
#include <memory>
#include <string>
#include <vector>

#include "core/io/time_history.h"

namespace modalab::core::modal {

enum class CorrelationMethod {
  // Segment-wise FFT: the records are cut into segments of L samples; per segment the
  // reference part (L samples) and the response part (L + K samples) are transformed,
  // their cross spectra accumulated, and one inverse FFT per channel pair at the end gives
  // the exact sum Σ_t y(t+k) y_ref(t) for every lag (no circular wrap: FFT length ≥ L+K).
  // ~O(N·(p+r)·log M + N·p·r) flops against O(N·p·r·K) for the direct sum.
  kFft,
  // The direct sum per lag as one matrix product (Eigen). A reference for tests; ~40×
  // slower at 16 channels × 80 lags.
  kDirect,
};

struct CorrelationOptions {
  int max_lag = 0;                      // K (samples): lags 0..K are returned; K >= 0
  std::vector<int> reference_channels;  // 0-based channel indices; empty: every channel
  bool remove_mean = true;              // subtract each channel's mean first
  CorrelationMethod method = CorrelationMethod::kFft;
  // FFT length M for kFft (a power of two > K); 0: automatic (the power of two >= 16·(K+1),
  // at least 1024: the measured optimum for 16 channels, ~5 % of the work lost to overlap).
  int fft_length = 0;

  // Throws std::invalid_argument naming the field and value: K < 0, K >= samples, a
  // reference channel outside 0..channels-1 or repeated, fft_length not a power of two
  // above K.
  void validate(int channels, long samples) const;
};

struct OutputCorrelations {
  // lags[k] = R_k (channels × references), k = 0..K, in (channel unit)·(reference unit):
  // R_k = 1/(N-k) Σ_{t=0}^{N-k-1} y(t+k) y_ref(t)ᵀ (unbiased; means removed when asked).
  std::vector<Eigen::MatrixXd> lags;
  std::vector<int> reference_channels;  // the columns of R_k, as channel indices
  long samples = 0;                     // N
  Eigen::VectorXd channel_mean;         // removed means (zeros when remove_mean is false)
  std::string method;                   // "fft" (with its length) or "direct"
};

// Correlations of `samples` (rows = time samples, cols = channels; each channel one
// contiguous column, as a rig or TimeHistory stores it). Precondition: finite samples,
// options.validate(cols, rows) passes. Throws std::invalid_argument naming the field, or
// the channel and sample index of the first non-finite value.
OutputCorrelations output_correlations(const Eigen::Ref<const Eigen::MatrixXf>& samples,
                                       const CorrelationOptions& options);
OutputCorrelations output_correlations(const Eigen::Ref<const Eigen::MatrixXd>& samples,
                                       const CorrelationOptions& options);

// Output correlations by the kFft method fed piece by piece, for records longer than
// memory: the channels' samples arrive in consecutive pieces of any length; each FFT
// segment is transformed once its last response sample has arrived, and only the samples
// the next segments still need are kept (fewer than fft_length per channel). The means are
// removed exactly at the end: the samples are shifted by the first piece's means while
// streaming (so the sums keep double precision whatever the offset), and the remaining
// offset is taken out of every lag from running sums and the first and last K samples.
// output_correlations(kFft) is one add() of the whole record: the result does not depend
// on how the samples were cut into pieces, beyond rounding.
class CorrelationAccumulator {
 public:
  // `channels`: the channel count of every piece. Throws std::invalid_argument naming the
  // field: options.validate(channels, any length) fails, or options.method is not kFft.
  CorrelationAccumulator(int channels, const CorrelationOptions& options);
  ~CorrelationAccumulator();
  CorrelationAccumulator(CorrelationAccumulator&&) noexcept;
  CorrelationAccumulator& operator=(CorrelationAccumulator&&) noexcept;

  // The next `samples` samples of every channel: channels[c] points at channel c's. Throws
  // std::invalid_argument for a wrong channel count, or naming the channel and the sample
  // (counted from the first add) of a non-finite value.
  void add(const std::vector<const float*>& channels, long samples);
  void add(const std::vector<const double*>& channels, long samples);
  long samples() const;  // added so far, per channel
  // The correlations of everything added. Throws std::invalid_argument when max_lag is
  // not below the samples added.
  OutputCorrelations result();

 private:
  struct State;
  std::unique_ptr<State> state_;
};

// The chosen channels of a time history as a samples × channels matrix (empty `channels`:
// all). Throws std::invalid_argument for a channel index out of range or channels of
// different lengths.
Eigen::MatrixXf samples_matrix(const io::TimeHistory& history,
                               const std::vector<int>& channels = {});

}  // namespace modalab::core::modal
