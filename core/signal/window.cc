// Windows: Heinzel, Rüdiger and Schilling, "Spectrum and spectral density estimation by the
// Discrete Fourier transform (DFT), including a comprehensive list of window functions and
// some new flat-top windows", AEI Hannover 2002 (periodic forms, section 8; scaling,
// section 9; HFT95, appendix C). Exponential window damping: Ewins, "Modal Testing" (2000),
// section 3.9 (the window adds the decay rate 1/τ to every mode).
#include "core/signal/window.h"

#include <cmath>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <string>

#include "core/detail/check.h"

namespace modalab::core::signal {
namespace {

using detail::precise;

[[noreturn]] void bad(const std::string& field, double value, const std::string& why) {
  throw std::invalid_argument("WindowOptions::" + field + " = " + precise(value) + ": " + why);
}

// Sum-of-cosines window Σ (-1)^k a_k cos(k z), z = 2πn/N (periodic).
Eigen::VectorXd cosine_sum(std::initializer_list<double> a, Eigen::Index n) {
  Eigen::VectorXd w(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double z = 2 * std::numbers::pi * double(i) / double(n);
    double v = 0, sign = 1;
    int k = 0;
    for (double ak : a) {
      v += sign * ak * std::cos(k * z);
      sign = -sign;
      ++k;
    }
    w(i) = v;
  }
  return w;
}

}  // namespace

std::string_view to_string(WindowType type) {
  switch (type) {
    case WindowType::kRectangular:
      return "rectangular";
    case WindowType::kHann:
      return "hann";
    case WindowType::kFlatTop:
      return "flattop";
    case WindowType::kForce:
      return "force";
    case WindowType::kExponential:
      return "exponential";
  }
  return "unknown";
}

void WindowOptions::validate() const {
  switch (type) {
    case WindowType::kRectangular:
    case WindowType::kHann:
    case WindowType::kFlatTop:
      return;
    case WindowType::kForce:
      if (!std::isfinite(force_width_s) || force_width_s <= 0)
        bad("force_width_s", force_width_s,
            "must be > 0 s (the impulse duration kept at full weight)");
      if (!std::isfinite(force_taper_s) || force_taper_s < 0)
        bad("force_taper_s", force_taper_s, "must be >= 0 s");
      if (!std::isfinite(exponential_tau_s) || exponential_tau_s < 0)
        bad("exponential_tau_s", exponential_tau_s,
            "must be 0 (no exponential) or > 0 s for a force window");
      return;
    case WindowType::kExponential:
      if (!std::isfinite(exponential_tau_s) || exponential_tau_s <= 0)
        bad("exponential_tau_s", exponential_tau_s, "must be > 0 s for an exponential window");
      return;
  }
  throw std::invalid_argument("WindowOptions::type = " + std::to_string(int(type)) +
                              ": not a window type");
}

Eigen::VectorXd make_window(const WindowOptions& options, Eigen::Index length,
                            double sample_rate_hz) {
  options.validate();
  if (length < 2)
    throw std::invalid_argument("window length " + std::to_string(length) +
                                ": must be >= 2 samples");
  if (!std::isfinite(sample_rate_hz) || sample_rate_hz <= 0)
    throw std::invalid_argument("window sample rate " + precise(sample_rate_hz) +
                                " Hz: must be > 0");
  const double dt = 1.0 / sample_rate_hz;
  switch (options.type) {
    case WindowType::kRectangular:
      return Eigen::VectorXd::Ones(length);
    case WindowType::kHann:
      return cosine_sum({0.5, 0.5}, length);
    case WindowType::kFlatTop:
      return cosine_sum({1.0, 1.9383379, 1.3045202, 0.4028270, 0.0350665}, length);
    case WindowType::kForce: {
      const double duration = double(length) * dt;
      if (options.force_width_s + options.force_taper_s > duration)
        throw std::invalid_argument("WindowOptions::force_width_s + force_taper_s = " +
                                    precise(options.force_width_s + options.force_taper_s) +
                                    " s: longer than the segment (" + precise(duration) + " s)");
      Eigen::VectorXd w(length);
      for (Eigen::Index i = 0; i < length; ++i) {
        const double t = double(i) * dt;
        double v = 0;
        if (t < options.force_width_s) {
          v = 1;
        } else if (t < options.force_width_s + options.force_taper_s) {
          v = 0.5 * (1 + std::cos(std::numbers::pi * (t - options.force_width_s) /
                                  options.force_taper_s));
        }
        if (options.exponential_tau_s > 0) v *= std::exp(-t / options.exponential_tau_s);
        w(i) = v;
      }
      return w;
    }
    case WindowType::kExponential: {
      Eigen::VectorXd w(length);
      for (Eigen::Index i = 0; i < length; ++i)
        w(i) = std::exp(-double(i) * dt / options.exponential_tau_s);
      return w;
    }
  }
  throw std::invalid_argument("WindowOptions::type: not a window type");
}

WindowScaling window_scaling(const Eigen::VectorXd& w) {
  if (w.size() == 0) throw std::invalid_argument("window_scaling: empty window");
  if (!w.allFinite()) throw std::invalid_argument("window_scaling: window has non-finite values");
  WindowScaling s;
  s.sum = w.sum();
  s.sum_squares = w.squaredNorm();
  if (s.sum == 0 || s.sum_squares == 0)
    throw std::invalid_argument("window_scaling: window sums to 0");
  const double n = double(w.size());
  s.coherent_gain = s.sum / n;
  s.power_gain = s.sum_squares / n;
  s.enbw_bins = n * s.sum_squares / (s.sum * s.sum);
  return s;
}

double exponential_window_damping(double tau_s, double frequency_hz) {
  if (!std::isfinite(tau_s) || tau_s <= 0)
    throw std::invalid_argument("exponential_window_damping: tau_s = " + precise(tau_s) +
                                ": must be > 0 s");
  if (!std::isfinite(frequency_hz) || frequency_hz <= 0)
    throw std::invalid_argument(
        "exponential_window_damping: frequency_hz = " + precise(frequency_hz) + ": must be > 0 Hz");
  return 1.0 / (tau_s * 2 * std::numbers::pi * frequency_hz);
}

}  // namespace modalab::core::signal
