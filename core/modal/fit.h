// Modal identification of a recorded test, end to end: the one function behind
// `modalab fit FILE`, `modalab fit run:ID` and modalab-modald. It picks the channels,
// estimates what the method needs (FRFs by H1 for pLSCF; output correlations for SSI-COV;
// free-decay records or FRF impulse responses for ERA), sweeps the model orders, draws
// the stabilization diagram, selects the modes automatically (or at given frequencies),
// and reports how well they fit.
#pragma once

#include <array>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/io/sample_source.h"
#include "core/io/time_history.h"
#include "core/modal/modal_model.h"
#include "core/modal/stabilization.h"
#include "core/signal/frf_set.h"

namespace modalab::core::modal {

enum class FitMethod {
  kPolymax,  // pLSCF on H1 FRFs + LSFD shapes: tests with measured force (random, impact)
  kSsiCov,   // covariance-driven SSI on the responses only: ambient / unmeasured excitation
  kEra,      // eigensystem realization: free decay, or the impulse responses of the FRFs
};
const char* to_string(FitMethod method);  // "polymax", "ssi", "era"
// Accepts "polymax", "plscf", "ssi", "ssi-cov", "era"; throws std::invalid_argument naming it.
FitMethod fit_method_from_string(const std::string& text);

struct FitOptions {
  FitMethod method = FitMethod::kPolymax;
  // Analysis band, Hz; {0, 0}: 0 to 0.4 × the sample rate (below the anti-alias roll-off
  // of a real acquisition). Must lie below Nyquist.
  std::array<double, 2> band_hz{0, 0};
  // Model order range, the method's own order parameter (pLSCF: polynomial order; SSI-COV
  // and ERA: state dimension); 0: the method's default (pLSCF 2..40, fewer when the band
  // has fewer than 82 lines; SSI-COV and ERA 2..min(80, limit)).
  int min_order = 0, max_order = 0;
  // Channels to use (0-based indices into the run); empty: all. Force channels are the
  // references of pLSCF (and of ERA on FRFs); every other channel is a response.
  std::vector<int> channels;
  // Time window, s from the run's first sample; duration 0: to the end.
  double start_s = 0, duration_s = 0;
  // Welch segment length (samples) for FRFs and spectra; 0: automatic (impact tests: the
  // spacing of the hits; otherwise the largest power of two giving at least 16 averages
  // at 50 % overlap, at most 16384, then for pLSCF lengthened (to a multiple of 256)
  // when a selected mode's half-power band spans fewer than kMinHalfPowerLines lines, as
  // far as kMinAutomaticAverages averages allow, and the FRFs and modes estimated again).
  int segment_length = 0;
  // SSI-COV / ERA block rows; 0: automatic (40, fewer for short records).
  int block_rows = 0;
  // Its band is set from band_hz. Default here: MPC >= 0.7 as a hard criterion besides
  // the library defaults: output-only fits of noise-free float32 data over high orders
  // otherwise keep stable "noise modes" (measured: MPC 0.58-0.68 on lumped3 at 512 Hz, the
  // rig's real modes 0.9999); non-proportionally damped modes of real structures stay well
  // above it (the lumped chains' exact MPCs are 0.90-0.99).
  StabilizationOptions stabilization = [] {
    StabilizationOptions s;
    s.mpc_min = 0.7;
    return s;
  }();
  SelectionOptions selection;
  // Manual selection: the stable poles nearest these frequencies (Hz) instead of the
  // automatic clustering.
  std::vector<double> frequencies_hz;
  // The kind of test, overriding the run's own test_kind (a UFF file cannot say it):
  // one of core::data::known_test_kinds(), "" for the run's. Without either, ERA on
  // responses only (no force channel) is fitted as a free decay.
  std::string test_kind;

  // Throws std::invalid_argument naming the field and value (an unknown test_kind too);
  // with a sample rate, also a
  // band at or above Nyquist ("band 10-900 Hz exceeds Nyquist 256 Hz of run r17").
  void validate(double sample_rate_hz = 0, const std::string& run = "") const;
};

using FitProgress = std::function<void(double fraction, const std::string& stage)>;

// Lines per half-power band an automatic pLSCF segment aims for: a Hann-windowed Welch
// FRF overestimates ζ by roughly 0.5·(1/lines)² relative (measured on 6-mode shaker
// random: 2.6 lines +6.6..9.3 %, 10.4 lines +0.3 %), so 8 lines keep the bias under 1 %.
inline constexpr double kMinHalfPowerLines = 8;
// Fewest Welch averages an automatic segment may leave (the variance of H1 and of its
// damping grows as the averages fall).
inline constexpr int kMinAutomaticAverages = 6;

struct FitResult {
  FitMethod method = FitMethod::kPolymax;
  ModalModel model;
  StabilizationDiagram diagram;
  std::vector<PoleCluster> clusters;
  std::array<double, 2> band_hz{0, 0};
  std::array<int, 2> orders{0, 0};
  // pLSCF (and ERA from FRFs): the measured FRFs in the band and those synthesized from
  // the modes (same grid), with the fit error.
  std::optional<signal::FrfSet> measured, synthesized;
  double fit_error_percent = -1;  // -1 when there are no FRFs
  double mean_frac = -1;
  // The background of the stabilization diagram: the first singular value of the FRF
  // matrix per line (pLSCF), or the sum of the response auto spectra (SSI-COV, ERA).
  Eigen::VectorXd indicator_frequency_hz, indicator;
  std::string indicator_name;
  int averages = 0;  // Welch segments averaged (FRFs / spectra)
  // The Welch segment (samples) behind the FRFs, 0 when the method works on time records
  // (SSI-COV, ERA on a free decay) or on given FRFs; segment_reason: how it was chosen
  // (automatic: re-estimated when a first pass found a mode too sharp for the grid).
  long segment_length = 0;
  std::string segment_reason;
  long samples_used = 0;  // per channel
  double sample_rate_hz = 0;
  // The FRFs' line spacing (Hz) behind each damping figure, fs / segment_length (0
  // without a segment): a mode's half-power band 2ζf spans 2ζf / this many lines
  // ("half_power_lines" per mode in the JSON); fewer than kMinHalfPowerLines bias ζ high
  // by window leakage.
  double frequency_resolution_hz() const {
    return segment_length > 0 ? sample_rate_hz / double(segment_length) : 0.0;
  }
  std::vector<int> response_channels, reference_channels;
  std::vector<std::string> warnings;
  struct Seconds {
    double estimation = 0, identification = 0, selection = 0, shapes = 0, total = 0;
  } seconds;
};

// Identifies the modes of `history` (the run named `run` in messages).
// Throws std::invalid_argument naming the run, the field or the value for bad requests: a
// band above Nyquist, orders above what the data supports, too few samples for the
// segment (fewer than 4 averages), no force channel for pLSCF, a singular force spectrum,
// a non-finite sample in a channel the method reads, an unknown channel. Numerical
// outcomes (no stable pole found, a poor fit) are warnings in the result, not exceptions.
FitResult fit_modes(const io::TimeHistory& history, const FitOptions& options,
                    const std::string& run = "", const FitProgress& progress = {});
// The same for a run read piece by piece from `source` (a store file, the ingest service),
// for runs larger than memory: every estimate streams (FRFs and the indicator's spectra
// by Welch segments, SSI-COV's correlations by FFT segments, an impact test's hits and a
// free decay's release by one channel pass); only a free decay's first 5 × block_rows
// samples after the release are held. Memory: a few pieces of ~16 MB
// (io::piece_samples) plus the estimates, whatever the run's length. The samples are read
// once per estimate: pLSCF's automatic segment lengthening reads them again per pass (up
// to 4), an impact test's hits and the force's crest factor one more channel. The same
// result as the TimeHistory overload on the same samples, and the same throws, plus what
// the source's read() throws. (Either overload refuses a non-finite sample in a channel the
// method reads; one in a channel it does not read, a second force channel for SSI-COV,
// say, does not affect the fit and is not looked at.)
FitResult fit_modes(io::SampleSource& source, const FitOptions& options,
                    const std::string& run = "", const FitProgress& progress = {});

// pLSCF + LSFD on measured FRFs (e.g. a UFF 58 file of function type 4): the same path as
// fit_modes' polymax after its H1 estimate. The band defaults to the FRFs' grid; the
// options' channels, time window and segment do not apply. Throws std::invalid_argument
// naming `source` for another method, no FRFs, a band outside the grid, and what plscf/lsfd
// throw for FRFs they cannot fit (too few lines for the orders, non-finite values).
FitResult fit_frfs(const signal::FrfSet& frf, const FitOptions& options,
                   const std::string& source = "the FRFs", const FitProgress& progress = {});

// The `fit` JSON of CONTRACT.md: {"modes": [{"frequency_hz", "damping_ratio", "mpc", "mpd",
// "shape": [{"node", "direction", "re", "im"}], ...}], "method", "band_hz", "orders"}, plus
// "frequency_std_hz", "damping_std", "cluster_size", "participation" per mode, and
// "fit_error_percent", "stabilization" (every pole: order, frequency_hz, damping_ratio,
// status, physical, selected), "indicator", "warnings", "seconds", "channels".
// With include_frfs, "frfs": measured and synthesized FRFs (for plots); with a run_id,
// "run_id".
nlohmann::json fit_result_json(const FitResult& result, bool include_frfs = false,
                               const std::string& run_id = "");

// The options of a fit request body (the format modalab-modald takes and `modalab fit`
// sends: {"method"?, "band_hz": [F1, F2]?, "orders": [N1, N2]?, "channels"?, "start_s"?,
// "duration_s"?, "segment_length"?, "block_rows"?, "frequencies_hz"?, "test_kind"?}; other
// keys ignored), validated. Throws std::invalid_argument naming the key and its value.
FitOptions fit_options_from_json(const nlohmann::json& body);

}  // namespace modalab::core::modal
