// Welch-averaged auto and cross spectral densities (one-sided, physical units) of
// channel-major float samples, with a real FFT (FFTW3, plans made once per length and reused).
#pragma once

#include <Eigen/Dense>
#include <memory>
#include <optional>
#include <vector>

#include "core/signal/window.h"

namespace modalab::core::signal {

// Read-only view of channel-major float samples: channel c is channel(c)[0 .. samples()).
// It points into the caller's storage, which must outlive it.
class ChannelSamples {
 public:
  using RowMajorMatrixXf = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  // One vector per channel (io::TimeHistory::samples). Throws std::invalid_argument
  // naming the channel when the channels differ in length.
  ChannelSamples(const std::vector<std::vector<float>>& channels);  // NOLINT: implicit on purpose
  // One row per channel (the layout of data::SampleBlock::samples mapped with
  // Eigen::Map<const RowMajorMatrixXf>(p, channels, samples)).
  ChannelSamples(const Eigen::Ref<const RowMajorMatrixXf>& channels);  // NOLINT
  // Channel c at channels[c], `samples` each; a null pointer for a channel that is never
  // read (not among the rows and columns asked for).
  ChannelSamples(std::vector<const float*> channels, Eigen::Index samples);
  // `count` channels of `samples` each at data + c * stride.
  ChannelSamples(const float* data, Eigen::Index count, Eigen::Index samples, Eigen::Index stride);

  Eigen::Index channels() const { return Eigen::Index(data_.size()); }
  Eigen::Index samples() const { return samples_; }
  const float* channel(Eigen::Index c) const { return data_[size_t(c)]; }

 private:
  std::vector<const float*> data_;
  Eigen::Index samples_ = 0;
};

struct WelchOptions {
  // Samples per segment N, >= 2 (FFTW takes any length; 2^k is fastest). The line spacing
  // is fs / N.
  Eigen::Index segment_length = 4096;
  // Fraction of a segment shared with the next, in [0, 1). The step between segments is
  // N - round(overlap N) samples (at least 1); Result::effective_overlap reports it.
  double overlap = 0.5;
  WindowOptions window;  // applied to every channel

  // Throws std::invalid_argument naming the field and value (segment_length < 2, overlap
  // outside [0, 1) or not finite, an invalid window).
  void validate() const;
};

// The spectra of `rows` × `cols` channel pairs plus the auto spectra of every channel used.
//
// Convention (Bendat and Piersol, "Random Data", 4th ed., section 11.5): with X_c(f) the
// DFT of the windowed segment of channel c,
//   G_ab(f) = 2 / (fs · S2) · mean over segments of conj(X_a(f)) X_b(f),   S2 = Σ w²,
// one-sided (the 0 Hz and Nyquist lines are not doubled), so G_aa is the power spectral
// density in unit²/Hz (unit = the channels' engineering unit, e.g. (m/s²)²/Hz, N²/Hz), and
// (Parseval) Σ_f G_aa(f) · fs/N = mean over segments of Σ w²x² / Σ w², the mean square of
// x for stationary data whatever the window.
// G_ab = conj(G_ba). With x a force and y = h * x, G_xy = H G_xx (H1 = G_xy / G_xx).
struct WelchResult {
  Eigen::VectorXd frequency_hz;          // lines k fs / N, k = 0 .. floor(N/2)
  std::vector<Eigen::Index> rows, cols;  // channel indices of the cross spectra
  // cross(line, i + rows.size() * j) = G_{rows[i], cols[j]}(line), unit_a·unit_b/Hz.
  Eigen::MatrixXcd cross;
  // auto_spectra(line, k) = G_{channels[k], channels[k]}(line) (real, >= 0), unit²/Hz, for
  // channels = the union of rows and cols in order of first appearance (rows first).
  std::vector<Eigen::Index> channels;
  Eigen::MatrixXd auto_spectra;
  // How the averaging went.
  int averages = 0;                    // segments K (the relative std of a PSD line is 1/√K)
  Eigen::Index segment_length = 0;     // N
  Eigen::Index step = 0;               // samples between segment starts
  double effective_overlap = 0;        // 1 - step / N
  double frequency_resolution_hz = 0;  // fs / N
  double enbw_hz = 0;                  // the window's noise bandwidth, fs S2 / S1²
  Eigen::Index samples_used = 0;       // (K-1) step + N; the rest at the end is not used
  WindowScaling window;                // of WelchOptions::window

  // Index of channel `c` in `channels`, or -1.
  Eigen::Index auto_index(Eigen::Index c) const;
};

// Welch's method (Welch 1967): segments of N samples every `step`, each windowed,
// FFT'd once per channel; every cross product needed is formed from those spectra.
// `channel_windows` (optional) gives channel c its own window instead of options.window
// (e.g. a force window on the hammer channel); the scaling S2 stays that of
// options.window for all channels, so that ratios of spectra (FRFs) of transients are not
// distorted. Preconditions: options valid, 0 < sample_rate_hz finite, row/col indices in
// range, at least one row and one column, segment_length <= samples. Throws
// std::invalid_argument naming the field/value, the channel index, or the channel and
// sample index of a NaN/Inf sample inside a segment.
WelchResult welch_spectra(const ChannelSamples& x, double sample_rate_hz,
                          const std::vector<Eigen::Index>& rows,
                          const std::vector<Eigen::Index>& cols, const WelchOptions& options,
                          const std::vector<std::optional<WindowOptions>>& channel_windows = {});

// Welch's method fed piece by piece, for records longer than memory: the channels' samples
// arrive in consecutive pieces of any length; each segment is transformed as soon as its
// last sample has arrived, and only the samples of the next unfinished segment are kept
// (fewer than segment_length per channel). welch_spectra is one add() of all the data, and
// the result does not depend on how the samples were cut into pieces.
class WelchAccumulator {
 public:
  // `channels`: the channel count of every piece; the rest as welch_spectra. Throws what
  // welch_spectra throws for the options, the sample rate, the indices and the windows.
  WelchAccumulator(Eigen::Index channels, double sample_rate_hz,
                   const std::vector<Eigen::Index>& rows, const std::vector<Eigen::Index>& cols,
                   const WelchOptions& options,
                   const std::vector<std::optional<WindowOptions>>& channel_windows = {});
  ~WelchAccumulator();
  WelchAccumulator(WelchAccumulator&&) noexcept;
  WelchAccumulator& operator=(WelchAccumulator&&) noexcept;

  // The next samples of every channel (x.channels() as constructed, else
  // std::invalid_argument). A NaN or Inf sample inside a segment throws
  // std::invalid_argument naming the channel and the sample, counted from the first add().
  void add(const ChannelSamples& x);
  // Messages count samples from `first` (the index in its record of the first sample
  // added) instead of 0. Call before the first add().
  void count_samples_from(Eigen::Index first);
  Eigen::Index samples() const;  // added so far, per channel
  int segments() const;          // transformed so far
  // The averaged spectra of the segments so far. Throws std::invalid_argument when fewer
  // samples than one segment were added.
  WelchResult result() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

// One-sided PSD (unit²/Hz) of one channel: welch_spectra with rows = cols = {0}.
// Same preconditions and throws.
WelchResult welch_psd(const std::vector<float>& x, double sample_rate_hz,
                      const WelchOptions& options);

}  // namespace modalab::core::signal
