// FRF estimation from time histories of forces and responses: H1, H2 and Hv for one or
// several references (MIMO), ordinary and multiple coherence, and conversions between
// receptance, mobility and accelerance.
#pragma once

#include <Eigen/Dense>
#include <complex>
#include <cstdint>
#include <functional>
#include <optional>
#include <string_view>
#include <vector>

#include "core/io/time_history.h"

namespace modalab::core::io {
class SampleSource;
}
#include "core/signal/frf_set.h"
#include "core/signal/spectra.h"
#include "core/signal/window.h"

namespace modalab::core::signal {

// With F the reference (force) spectra and Y the response spectra of a segment,
// S_ff = E[F Fᴴ] (r×r), S_yf = E[Y Fᴴ] (o×r), S_yy = E[Y Yᴴ]:
enum class FrfEstimator {
  // H1 = S_yf S_ff⁻¹: least squares with noise on the responses only; unbiased by output
  // noise, biased low (|H1| ≤ |H|) by noise on the forces. The default for shaker tests.
  kH1,
  // One reference: H2 = G_yy / G_yf per response (= S_yy / conj(S_yf)); unbiased by input
  // noise, biased high by output noise. Several references (r > 1): defined for the square
  // case only, as many responses as references, H2 = S_yy S_fy⁻¹ (S_fy = S_yfᴴ), which is
  // unbiased by input noise; other shapes throw (use H1 or Hv).
  kH2,
  // Hv (total least squares, per response o and line): the eigenvector v of the smallest
  // eigenvalue of the (r+1)×(r+1) spectral matrix of z = [F; Y_o] gives vᴴz ≈ 0, hence
  // H_o = -conj(v_f)ᵀ / conj(v_y). Noise on forces and responses is weighted equally in
  // their own units; for one reference |H1| ≤ |Hv| ≤ |H2| always.
  kHv,
};

// "h1", "h2", "hv".
std::string_view to_string(FrfEstimator estimator);

struct FrfOptions {
  FrfEstimator estimator = FrfEstimator::kH1;
  // Segment length, overlap and the window of every channel (default Hann). Impact tests:
  // window = exponential(τ), segment = one hit, overlap 0, and reference_window below.
  WelchOptions welch;
  // Replaces welch.window on the reference channels when set (e.g. a force window, with
  // the same exponential_tau_s as the response window). Spectra stay scaled by welch.window.
  std::optional<WindowOptions> reference_window;
  // Channel indices (into the samples). estimate_frf(TimeHistory) picks them by kind when
  // empty: force channels as references, acceleration, velocity and displacement channels
  // as responses. estimate_frf_from_channels needs both.
  std::vector<Eigen::Index> reference_channels;
  std::vector<Eigen::Index> response_channels;
  // Band of lines kept (Hz): min_frequency_hz <= f <= max_frequency_hz; max 0 = Nyquist.
  // Only these lines are checked for a singular force matrix.
  double min_frequency_hz = 0;
  double max_frequency_hz = 0;
  // A line's force spectral matrix S_ff is ill-conditioned when λ_min / λ_max of it is
  // below this (or it is 0: no force at that line). 1e-10 keeps the inverse meaningful in
  // double precision with float32 data; two fully correlated forces give about 1e-14.
  double min_reciprocal_condition = 1e-10;
  // At an ill-conditioned line: throw (true) or use the pseudo-inverse (eigenvalues below
  // the threshold dropped), keep going and list the line in FrfEstimate.
  bool throw_if_ill_conditioned = true;
  // Type of the FrfSet produced. Unset: the type of the (first) response as measured.
  // Each column is converted from its response's measured type (see convert_frf).
  std::optional<FrfType> frf_type;

  // Throws std::invalid_argument naming the field and value: invalid welch or
  // reference_window, a band limit negative/not finite or max below min, reciprocal
  // condition outside (0, 1), a negative or repeated channel index.
  void validate() const;
};

// An FRF estimate and how it went.
struct FrfEstimate {
  FrfSet frf;  // lines of the band; coherence and multiple_coherence filled
  FrfEstimator estimator = FrfEstimator::kH1;
  std::vector<Eigen::Index> reference_channels, response_channels;
  int averages = 0;                    // segments averaged, K
  Eigen::Index segment_length = 0;     // N samples
  double effective_overlap = 0;        // 1 - step / N
  double frequency_resolution_hz = 0;  // fs / N
  double enbw_hz = 0;                  // of welch.window
  // Lines (indices into frf.frequency_hz) where S_ff was ill-conditioned and the
  // pseudo-inverse was used (only with throw_if_ill_conditioned = false).
  std::vector<Eigen::Index> ill_conditioned_lines;
  // The worst λ_min / λ_max of S_ff over the band, and where (H1, Hv, and every estimator's
  // multiple coherence depend on it). 1 for one reference with force at every line.
  double worst_reciprocal_condition = 1;
  double worst_condition_frequency_hz = 0;
};

// FRFs of options.response_channels per unit of options.reference_channels of channel
// data sampled at `sample_rate_hz` (Hz). `measured_type` is what the responses are
// (kAccelerance: accelerations, ...); the result has options.frf_type (default
// measured_type). FRF units: response unit / force unit as the samples are. frf.outputs
// and frf.inputs are left as Dof{} (the samples carry no geometry): the caller sets them.
// Preconditions: options valid, both channel lists non-empty and in range, enough samples
// for one segment, band within Nyquist, finite samples in the segments used, H2 with one
// reference or a square MIMO set. Throws std::invalid_argument naming the field/value, the
// channel and sample, or (throw_if_ill_conditioned) the line, frequency and reciprocal
// condition of a singular force matrix.
FrfEstimate estimate_frf_from_channels(const ChannelSamples& samples, double sample_rate_hz,
                                       const FrfOptions& options,
                                       FrfType measured_type = FrfType::kAccelerance);

// FRFs of a run: channels by kind (or options' lists), DOFs from each channel's node and
// direction, the sample rate of the run, type from the response kinds (acceleration →
// accelerance, velocity → mobility, displacement → receptance; mixed kinds are converted
// to options.frf_type or the first response's type). Throws std::invalid_argument naming
// the run (run_id, or "(unnamed)"): no force channel, no response channel, a chosen
// response that is not acceleration/velocity/displacement, samples and channels that do not
// match, and every error of estimate_frf_from_channels.
FrfEstimate estimate_frf_run(const io::TimeHistory& history, const FrfOptions& options);

// The same for a run read piece by piece from `source` (a store, the ingest service):
// samples [first, first + count) (count 0: to the end), each Welch segment transformed as
// it arrives, so memory stays a few pieces of the channels used whatever the run's length
// (io::piece_samples); `progress` gets the fraction read. The same result as the
// TimeHistory overload on the same samples, and the same throws, plus what the source's
// read() throws.
FrfEstimate estimate_frf_run(io::SampleSource& source, const FrfOptions& options,
                             uint64_t first = 0, uint64_t count = 0,
                             const std::function<void(double)>& progress = {});

// estimate_frf_run(history, options).frf.
FrfSet estimate_frf(const io::TimeHistory& history, const FrfOptions& options);

// (jω)^(k_to - k_from), k = 0 receptance, 1 mobility, 2 accelerance, ω = 2π frequency_hz:
// the factor that turns an FRF of type `from` into type `to` at one frequency. At 0 Hz a
// division (k_to < k_from) is undefined: the factor is 0 there (the line is set to 0, never
// Inf/NaN), a multiplication gives 0 as it should.
std::complex<double> frf_conversion_factor(FrfType from, FrfType to, double frequency_hz);

// `frf` converted to type `to`, column by column with frf_conversion_factor; coherences
// are unchanged. A receptance → accelerance → receptance round trip restores every line
// except 0 Hz (0 after it). Throws std::invalid_argument when data has not lines() rows.
FrfSet convert_frf(const FrfSet& frf, FrfType to);

}  // namespace modalab::core::signal
