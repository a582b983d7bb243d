// Test-data sources for model reduction: modal state-space models from measured modes,
// FRFs from universal files, and resonances (peak, half-power bandwidth) of measured FRFs.
#include "core/reduction/resonance_indices.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <complex>
#include <numbers>
#include <sstream>
#include <stdexcept>

#include "core/detail/format.h"
#include "core/reduction/balanced.h"

namespace modalab::core::reduction {
namespace {
constexpr double kTwoPi = 2 * std::numbers::pi;

std::string mode_name(const modal::ModalModel& model, size_t r) {
  return "mode " + std::to_string(r + 1) + " (" + detail::number(model.modes[r].frequency_hz) +
         " Hz)";
}

// Index of the model DOF with the DOF's node and |direction|, and the sign (+1/-1) that
// maps the model's component to the requested sense; throws naming `role`.
std::pair<size_t, double> find_dof(const modal::ModalModel& model, const modal::Dof& dof,
                                   const std::string& role) {
  for (size_t k = 0; k < model.dofs.size(); ++k) {
    const modal::Dof& d = model.dofs[k];
    if (d.node == dof.node && std::abs(d.direction) == std::abs(dof.direction))
      return {k, (d.direction < 0) == (dof.direction < 0) ? 1.0 : -1.0};
  }
  std::string some;
  for (size_t k = 0; k < model.dofs.size() && k < 6; ++k)
    some += (k ? ", " : "") + data::dof_string(model.dofs[k]);
  if (model.dofs.size() > 6) some += ", ...";
  throw std::invalid_argument(role + " DOF " + data::dof_string(dof) +
                              " is not in the modal model (" + std::to_string(model.dofs.size()) +
                              " DOFs: " + some + ")");
}
}  // namespace

const char* to_string(OutputQuantity q) {
  switch (q) {
    case OutputQuantity::kDisplacement:
      return "displacement";
    case OutputQuantity::kVelocity:
      return "velocity";
    case OutputQuantity::kAcceleration:
      return "acceleration";
  }
  return "?";
}

OutputQuantity output_quantity_from_string(const std::string& text) {
  if (text == "displacement") return OutputQuantity::kDisplacement;
  if (text == "velocity") return OutputQuantity::kVelocity;
  if (text == "acceleration") return OutputQuantity::kAcceleration;
  throw std::invalid_argument("output quantity '" + text +
                              "' is not displacement, velocity or acceleration");
}

control::StateSpace modal_state_space(const modal::ModalModel& model, const modal::Dof& actuator,
                                      const modal::Dof& sensor, OutputQuantity output) {
  if (model.modes.empty()) throw std::invalid_argument("the modal model has no modes");
  const auto [ia, sa] = find_dof(model, actuator, "actuator");
  const auto [is, ss] = find_dof(model, sensor, "sensor");
  const Eigen::Index N = Eigen::Index(model.modes.size());
  control::StateSpace sys;
  sys.A = Eigen::MatrixXd::Zero(2 * N, 2 * N);
  sys.B = Eigen::MatrixXd::Zero(2 * N, 1);
  sys.C = Eigen::MatrixXd::Zero(1, 2 * N);
  sys.D = Eigen::MatrixXd::Zero(1, 1);
  sys.inputs = {"force " + data::dof_string(actuator)};
  sys.outputs = {std::string(to_string(output)) + " " + data::dof_string(sensor)};
  for (Eigen::Index r = 0; r < N; ++r) {
    const modal::Mode& m = model.modes[size_t(r)];
    const std::string name = mode_name(model, size_t(r));
    if (m.shape.size() != Eigen::Index(model.dofs.size()))
      throw std::invalid_argument(name + ": shape has " + std::to_string(m.shape.size()) +
                                  " components, the model " + std::to_string(model.dofs.size()) +
                                  " DOFs");
    const double re_max = m.shape.real().cwiseAbs().maxCoeff();
    if (!m.shape.allFinite() || !(m.shape.imag().cwiseAbs().maxCoeff() <= 1e-6 * re_max))
      throw std::invalid_argument(
          name +
          ": the shape is complex or not finite (needs a real normal mode, UFF 55 "
          "analysis type 2)");
    double mass = 1;
    if (!m.mass_normalised) {
      if (!m.modal_mass)
        throw std::invalid_argument(
            name +
            ": no modal mass (record 8 of its dataset 55 is 0) and the shape is "
            "not mass-normalised");
      mass = *m.modal_mass;
    }
    if (!(mass > 0) || !std::isfinite(mass))
      throw std::invalid_argument(name + ": modal mass " + detail::number(mass) +
                                  " kg is not positive and finite");
    const double w = kTwoPi * m.frequency_hz, z = m.damping_ratio;
    if (!(w > 0) || !std::isfinite(w))
      throw std::invalid_argument(name + ": natural frequency must be > 0");
    if (!(z > 0 && z < 1))
      throw std::invalid_argument(name + ": damping ratio " + detail::number(z) +
                                  " is not in (0, 1) (an undamped mode has "
                                  "infinite Hankel singular values)");
    const double pa = sa * m.shape(Eigen::Index(ia)).real(),
                 ps = ss * m.shape(Eigen::Index(is)).real();
    // States q1 = ω x, q2 = ẋ: q̇1 = ω q2, q̇2 = -ω q1 - 2ζω q2 + ψ_a u / m.
    const Eigen::Index k = 2 * r;
    sys.A(k, k + 1) = w;
    sys.A(k + 1, k) = -w;
    sys.A(k + 1, k + 1) = -2 * z * w;
    sys.B(k + 1, 0) = pa / mass;
    switch (output) {
      case OutputQuantity::kDisplacement:
        sys.C(0, k) = ps / w;
        break;
      case OutputQuantity::kVelocity:
        sys.C(0, k + 1) = ps;
        break;
      case OutputQuantity::kAcceleration:
        sys.C(0, k) = -w * ps;
        sys.C(0, k + 1) = -2 * z * w * ps;
        sys.D(0, 0) += ps * pa / mass;
        break;
    }
    sys.states.push_back("w*x " + name);
    sys.states.push_back("dx/dt " + name);
  }
  sys.validate();
  return sys;
}

void ResonanceSearchOptions::validate() const {
  if (!std::isfinite(band_hz[0]) || !std::isfinite(band_hz[1]) || band_hz[0] < 0 ||
      (band_hz[1] != 0 && !(band_hz[1] > band_hz[0])))
    throw std::invalid_argument("band " + detail::number(band_hz[0]) + ":" +
                                detail::number(band_hz[1]) +
                                " Hz: need 0 <= F1 < F2 (or 0:0 for the whole grid)");
  for (double f : frequencies_hz)
    if (!(f > 0) || !std::isfinite(f))
      throw std::invalid_argument("given modal frequency " + detail::number(f) +
                                  " Hz must be positive and finite");
  if (!(relative_threshold >= 0 && relative_threshold < 1))
    throw std::invalid_argument("relative_threshold must be in [0, 1)");
  if (min_lines < 0) throw std::invalid_argument("min_lines must be >= 0");
  if (!(min_phase_turn_deg >= 0 && min_phase_turn_deg < 90))
    throw std::invalid_argument("min_phase_turn_deg must be in [0, 90), is " +
                                detail::number(min_phase_turn_deg));
}

std::vector<FrfResonance> resonances_from_frfs(const signal::FrfSet& frfs,
                                               const ResonanceSearchOptions& options,
                                               std::vector<RejectedPeak>* rejected) {
  options.validate();
  const Eigen::Index L = frfs.lines(), no = Eigen::Index(frfs.outputs.size()),
                     ni = Eigen::Index(frfs.inputs.size());
  if (L < 3) throw std::invalid_argument("FRFs: fewer than 3 frequency lines");
  if (no == 0 || ni == 0 || frfs.data.rows() != L || frfs.data.cols() != no * ni)
    throw std::invalid_argument("FRFs: data is not lines x (outputs x inputs)");
  const Eigen::VectorXd& f = frfs.frequency_hz;
  for (Eigen::Index k = 1; k < L; ++k)
    if (!(f(k) > f(k - 1)))
      throw std::invalid_argument("FRFs: frequencies are not ascending at line " +
                                  std::to_string(k + 1));
  if (!frfs.data.allFinite()) throw std::invalid_argument("FRFs: data is not finite");
  Eigen::Index lo = 0, hi = L - 1;  // band lines, inclusive
  if (options.band_hz[1] > 0) {
    while (lo < L && f(lo) < options.band_hz[0]) ++lo;
    while (hi >= 0 && f(hi) > options.band_hz[1]) --hi;
    if (hi - lo + 1 < 3)
      throw std::invalid_argument("band " + detail::number(options.band_hz[0]) + ":" +
                                  detail::number(options.band_hz[1]) +
                                  " Hz holds fewer than 3 lines of the FRFs (" +
                                  detail::number(f(0)) + ".." + detail::number(f(L - 1)) + " Hz)");
  }
  // H at line k, outputs × inputs.
  auto matrix_at = [&](Eigen::Index k) {
    Eigen::MatrixXcd H(no, ni);
    for (Eigen::Index i = 0; i < ni; ++i)
      for (Eigen::Index o = 0; o < no; ++o) H(o, i) = frfs.data(k, frfs.column(o, i));
    return H;
  };
  Eigen::VectorXd N(L);
  for (Eigen::Index k = 0; k < L; ++k) N(k) = spectral_norm(matrix_at(k));
  const double nmax = N.segment(lo, hi - lo + 1).maxCoeff();

  // Refines the peak at line k (a local maximum inside (lo, hi)); false with `why` when the
  // half-power band is not resolved inside the band or runs into a higher neighbour.
  auto refine = [&](Eigen::Index k, FrfResonance& out, std::string& why) {
    if (k <= lo || k >= hi) {
      why = "the largest sample is at the band edge";
      return false;
    }
    // Parabola through (f, 1/N²) at k-1, k, k+1: its minimum is the peak.
    const double x0 = f(k - 1), x1 = f(k), x2 = f(k + 1);
    const double y0 = 1 / (N(k - 1) * N(k - 1)), y1 = 1 / (N(k) * N(k)),
                 y2 = 1 / (N(k + 1) * N(k + 1));
    const double d01 = (y1 - y0) / (x1 - x0), d12 = (y2 - y1) / (x2 - x1),
                 a = (d12 - d01) / (x2 - x0);
    double fp = x1, yp = y1;
    if (a > 0) {  // Newton form y = y0 + d01 (x - x0) + a (x - x0)(x - x1)
      fp = std::clamp(0.5 * (x0 + x1) - d01 / (2 * a), x0, x2);
      yp = y0 + d01 * (fp - x0) + a * (fp - x0) * (fp - x1);
      if (!(yp > 0) || yp > y1) yp = y1, fp = x1;
    }
    const double Y = 1 / std::sqrt(yp), half = Y / std::sqrt(2.0);
    // Walk down each side to the half-power level; interpolate 1/N² linearly.
    auto crossing = [&](int dir, double& fc) {
      Eigen::Index j = k;
      while (true) {
        const Eigen::Index nxt = j + dir;
        if (nxt < lo || nxt > hi) return false;
        if (N(nxt) > N(k)) return false;  // a higher neighbour before the half-power point
        if (N(nxt) <= half) {
          const double ya = 1 / (N(j) * N(j)), yb = 1 / (N(nxt) * N(nxt)), yh = 1 / (half * half);
          fc = f(j) + (f(nxt) - f(j)) * (yh - ya) / (yb - ya);
          return true;
        }
        j = nxt;
      }
    };
    double f1 = 0, f2 = 0;
    if (!crossing(-1, f1) || !crossing(+1, f2)) {
      why =
          "its half-power band is not resolved inside the band (it overlaps a neighbour or the "
          "band edge)";
      return false;
    }
    out.frequency_hz = fp;
    out.lower_hz = f1;
    out.upper_hz = f2;
    out.line = int(k);
    out.resonance.omega = kTwoPi * fp;
    out.resonance.zeta = (f2 - f1) / (2 * fp);
    out.resonance.peak_norm = Y;
    return true;
  };

  // The phase turn of H across a peak's half-power band, projected on the leading singular
  // vectors (u, v) of H at the peak line: h(f) = uᴴ H(f) v, unwrapped from the last line at
  // or below f₁ to the first at or above f₂, phases interpolated linearly to f₁ and f₂.
  auto phase_turn_deg = [&](const FrfResonance& r) {
    const Eigen::Index k = r.line;
    Eigen::JacobiSVD<Eigen::MatrixXcd> svd(matrix_at(k), Eigen::ComputeThinU | Eigen::ComputeThinV);
    const Eigen::VectorXcd u = svd.matrixU().col(0), v = svd.matrixV().col(0);
    auto h = [&](Eigen::Index j) { return u.dot(matrix_at(j) * v); };  // uᴴ H v (dot conjugates u)
    Eigen::Index a = k, b = k;
    while (a > lo && f(a) > r.lower_hz) --a;
    while (b < hi && f(b) < r.upper_hz) ++b;
    std::vector<double> phase;
    double prev = 0;
    for (Eigen::Index j = a; j <= b; ++j) {
      double ph = std::arg(h(j));
      if (j > a) ph = prev + std::remainder(ph - prev, kTwoPi);
      phase.push_back(ph);
      prev = ph;
    }
    auto at = [&](double fq) {  // linear in frequency between the bracketing lines
      for (Eigen::Index j = a; j < b; ++j)
        if (fq <= f(j + 1)) {
          const double t = std::clamp((fq - f(j)) / (f(j + 1) - f(j)), 0.0, 1.0);
          return phase[size_t(j - a)] + t * (phase[size_t(j - a + 1)] - phase[size_t(j - a)]);
        }
      return phase.back();
    };
    return std::abs(at(r.upper_hz) - at(r.lower_hz)) * 360 / kTwoPi;
  };

  std::vector<FrfResonance> result;
  if (!options.frequencies_hz.empty()) {
    for (double fg : options.frequencies_hz) {
      if (fg < f(lo) || fg > f(hi))
        throw std::invalid_argument("given modal frequency " + detail::number(fg) +
                                    " Hz is outside the FRFs' band " + detail::number(f(lo)) +
                                    ".." + detail::number(f(hi)) + " Hz");
      Eigen::Index k = lo;
      for (Eigen::Index j = lo; j <= hi; ++j)
        if (std::abs(f(j) - fg) < std::abs(f(k) - fg)) k = j;
      while (true) {  // uphill to the local maximum
        if (k > lo && N(k - 1) > N(k))
          --k;
        else if (k < hi && N(k + 1) > N(k))
          ++k;
        else
          break;
      }
      FrfResonance r;
      std::string why;
      if (!refine(k, r, why))
        throw std::invalid_argument("given modal frequency " + detail::number(fg) +
                                    " Hz: no resolvable peak (" + why + ")");
      r.phase_turn_deg = phase_turn_deg(r);
      result.push_back(r);
    }
  } else {
    for (Eigen::Index k = lo + 1; k < hi; ++k) {
      if (!(N(k) > N(k - 1) && N(k) >= N(k + 1))) continue;
      if (N(k) < options.relative_threshold * nmax) continue;
      FrfResonance r;
      std::string why;
      if (!refine(k, r, why)) continue;
      // Lines inside the half-power band: a noise spike covers fewer than min_lines.
      int inside = 0;
      for (Eigen::Index j = lo; j <= hi; ++j)
        if (f(j) >= r.lower_hz && f(j) <= r.upper_hz) ++inside;
      if (inside < options.min_lines) continue;
      const double turn = phase_turn_deg(r);
      r.phase_turn_deg = turn;
      if (turn < options.min_phase_turn_deg) {
        if (rejected)
          rejected->push_back({r.frequency_hz, r.resonance.peak_norm, r.resonance.zeta, turn,
                               "no pole: the phase turns " + detail::number(turn) +
                                   " deg across its half-power band " + detail::number(r.lower_hz) +
                                   "-" + detail::number(r.upper_hz) +
                                   " Hz (a mode turns it 90, at least " +
                                   detail::number(options.min_phase_turn_deg) + " required)"});
        continue;
      }
      result.push_back(r);
    }
  }
  std::sort(result.begin(), result.end(), [](const FrfResonance& a, const FrfResonance& b) {
    return a.resonance.omega < b.resonance.omega;
  });
  return result;
}

std::vector<double> response_norm(const control::StateSpace& sys,
                                  const std::vector<double>& frequency_hz) {
  const FrequencyResponse g(sys);
  std::vector<double> out;
  out.reserve(frequency_hz.size());
  for (double fh : frequency_hz) {
    if (!(fh >= 0) || !std::isfinite(fh))
      throw std::invalid_argument("response frequency " + detail::number(fh) +
                                  " Hz must be >= 0 and finite");
    out.push_back(spectral_norm(g(kTwoPi * fh)));
  }
  return out;
}

std::vector<double> log_frequency_grid_hz(const control::StateSpace& sys, int points) {
  if (points < 2) throw std::invalid_argument("frequency grid needs at least 2 points");
  sys.validate();
  const Eigen::VectorXcd ev = sys.A.eigenvalues();
  double wmin = INFINITY, wmax = 0;
  for (Eigen::Index k = 0; k < ev.size(); ++k) {
    const double w = std::abs(ev(k));
    if (w > 1e-12) {
      wmin = std::min(wmin, w);
      wmax = std::max(wmax, w);
    }
  }
  if (!(wmax > 0))
    throw std::invalid_argument("frequency grid: the model has no non-zero eigenvalue");
  const double a = std::log10(0.1 * wmin / kTwoPi), b = std::log10(10 * wmax / kTwoPi);
  std::vector<double> out(static_cast<size_t>(points));
  for (int k = 0; k < points; ++k) out[size_t(k)] = std::pow(10.0, a + (b - a) * k / (points - 1));
  return out;
}

}  // namespace modalab::core::reduction
