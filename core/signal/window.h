// Data windows for spectral estimation (periodic, DFT-even variants), their scaling
// factors, and the damping correction of the exponential window used in impact testing.
#pragma once

#include <Eigen/Dense>
#include <string_view>

namespace modalab::core::signal {

enum class WindowType {
  kRectangular,  // w = 1 (transients that decay within the segment; burst random)
  kHann,         // w = 0.5 - 0.5 cos(2πn/N): the default for random excitation
  // Flat top HFT95 (Heinzel, Rüdiger and Schilling 2002, "Spectrum and spectral density
  // estimation by the DFT", App. C): 1 - 1.9383379 cos z + 1.3045202 cos 2z
  // - 0.4028270 cos 3z + 0.0350665 cos 4z, z = 2πn/N. Amplitude flat within 0.0044 dB over
  // a bin, sidelobes -95 dB, NENBW 3.8112 bins: for amplitude of sinusoids (calibration).
  // Chosen over the ISO 18431-2 coefficients (1, 1.933, 1.286, 0.388, 0.0322), whose
  // flatness (about 0.01 dB) leaves no margin for a 0.01 dB amplitude check.
  kFlatTop,
  // Force (transient) window for the hammer channel of an impact test: 1 over the first
  // force_width_s seconds of the segment (the impulse), then a half-cosine taper from 1 to
  // 0 over force_taper_s, then 0 (removes the noise the force channel records after the
  // hit). When exponential_tau_s > 0 it is also multiplied by exp(-t/τ), the response
  // window, which keeps the windowed FRF exact (see exponential_window_damping).
  kForce,
  // Exponential window exp(-t/τ), τ = exponential_tau_s, t = n/fs from the segment start:
  // forces a lightly damped response to decay within the segment. It adds damping: see
  // exponential_window_damping.
  kExponential,
};

// "rectangular", "hann", "flattop", "force", "exponential".
std::string_view to_string(WindowType type);

struct WindowOptions {
  WindowType type = WindowType::kHann;
  double force_width_s = 0.01;   // kForce: s at full weight from the segment start, > 0
  double force_taper_s = 0.002;  // kForce: s of half-cosine taper after it, >= 0
  // kExponential: decay time constant τ (s), > 0 (no default that fits every test: set it
  // so the window ends near 1 % of its start, τ ≈ T/4.6 for a segment of T seconds).
  // kForce: 0 (none) or the τ of the response window, > 0.
  double exponential_tau_s = 0;

  // Throws std::invalid_argument naming the field and its value when a parameter the
  // type uses is not finite or out of range. Parameters other types ignore are not checked.
  void validate() const;
};

// The window of `length` samples at `sample_rate_hz` (Hz; the force and exponential
// windows are defined in seconds). Periodic: w[n] for n = 0..length-1 with the period
// length (the DFT-even form, whose DFT has exact nulls on the bins). Unitless.
// Preconditions: options valid, length >= 2, sample_rate_hz > 0 and finite; for kForce
// force_width_s + force_taper_s no longer than the segment (length / sample_rate_hz).
// Throws std::invalid_argument naming the field and value otherwise.
Eigen::VectorXd make_window(const WindowOptions& options, Eigen::Index length,
                            double sample_rate_hz);

// Scaling factors of a window w of N samples (Heinzel et al. 2002, section 9):
struct WindowScaling {
  double sum = 0;            // S1 = Σ w
  double sum_squares = 0;    // S2 = Σ w²
  double coherent_gain = 0;  // S1 / N: amplitude of a bin-centred sinusoid is |X| / (S1/2)
  double power_gain = 0;     // S2 / N: mean square of white noise is scaled by it
  double enbw_bins = 0;      // normalised equivalent noise bandwidth N S2 / S1² (bins)
  double enbw_hz(double sample_rate_hz) const { return sample_rate_hz * sum_squares / (sum * sum); }
};
// Throws std::invalid_argument when w is empty, not finite, or sums to 0.
WindowScaling window_scaling(const Eigen::VectorXd& w);

// The damping ratio an exponential window exp(-t/τ) adds to a mode at `frequency_hz`:
// the window multiplies every modal decay e^{-ζωt} by e^{-t/τ}, so the identified decay
// rate is ζω + 1/τ and ζ_added = 1 / (τ ω), ω = 2π frequency_hz (rad/s). Subtract it from
// the damping ratio identified from exponentially windowed FRFs. (Exact for the decay
// rate; the natural frequency shift it causes, of order ζ_added², is ignored.)
// Preconditions: tau_s > 0 and frequency_hz > 0, both finite; throws
// std::invalid_argument naming the value otherwise.
double exponential_window_damping(double tau_s, double frequency_hz);

}  // namespace modalab::core::signal
