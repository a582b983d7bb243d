// Test-data sources for model reduction: modal state-space models from measured modes,
// FRFs from universal files, and resonances (peak, half-power bandwidth) of measured FRFs.
#include "core/reduction/resonance_indices.h"

#include "core/detail/format.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <numbers>
#include <complex>
#include <sstream>
#include <stdexcept>

#include "core/reduction/balanced.h"

namespace modalab::core::reduction {
namespace {
constexpr double kTwoPi = 2 * std::numbers::pi;

std::string fmt(double v) { return detail::number(v); }

std::string mode_name(const modal::ModalModel& model, size_t r) {
  return "mode " + std::to_string(r + 1) + " (" + fmt(model.modes[r].frequency_hz) + " Hz)";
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
  for (size_t k = 0; k < model.dofs.size() && k < 6; ++k) some += (k ? ", " : "") + dof_string(model.dofs[k]);
  if (model.dofs.size() > 6) some += ", ...";
  throw std::invalid_argument(role + " DOF " + dof_string(dof) + " is not in the modal model (" +
                              std::to_string(model.dofs.size()) + " DOFs: " + some + ")");
}
}  // namespace

const char* to_string(OutputQuantity q) {
  switch (q) {
    case OutputQuantity::kDisplacement: return "displacement";
    case OutputQuantity::kVelocity: return "velocity";
    case OutputQuantity::kAcceleration: return "acceleration";
  }
  return "?";
}

OutputQuantity output_quantity_from_string(const std::string& text) {
  if (text == "displacement") return OutputQuantity::kDisplacement;
  if (text == "velocity") return OutputQuantity::kVelocity;
  if (text == "acceleration") return OutputQuantity::kAcceleration;
  throw std::invalid_argument("output quantity '" + text + "' is not displacement, velocity or acceleration");
}

modal::Dof parse_dof(const std::string& text, const std::string& field) {
  const auto bad = [&](const std::string& why) {
    return std::invalid_argument(field + " '" + text + "' is not NODE:DIR (" + why +
                                 "; DIR 1..6, X, Y, Z, RX, RY, RZ, optionally signed, e.g. 12:+Z)");
  };
  const size_t colon = text.find(':');
  if (colon == std::string::npos) throw bad("no ':'");
  modal::Dof dof;
  try {
    size_t used = 0;
    const long node = std::stol(text.substr(0, colon), &used);
    if (used != colon || node < 0 || node > 2147483647L) throw bad("bad node number");
    dof.node = int32_t(node);
  } catch (const std::logic_error&) {
    throw bad("bad node number");
  }
  std::string d = text.substr(colon + 1);
  int sign = 1;
  if (!d.empty() && (d[0] == '+' || d[0] == '-')) {
    sign = d[0] == '-' ? -1 : 1;
    d.erase(0, 1);
  }
  for (char& c : d) c = char(std::toupper(static_cast<unsigned char>(c)));
  static const char* names[] = {"X", "Y", "Z", "RX", "RY", "RZ"};
  int dir = 0;
  for (int k = 0; k < 6; ++k)
    if (d == names[k] || d == std::to_string(k + 1)) dir = k + 1;
  if (dir == 0) throw bad("bad direction");
  dof.direction = sign * dir;
  return dof;
}

std::string dof_string(const modal::Dof& dof) {
  static const char* names[] = {"X", "Y", "Z", "RX", "RY", "RZ"};
  const int a = std::abs(dof.direction);
  std::string s = std::to_string(dof.node) + ":";
  if (a >= 1 && a <= 6) return s + (dof.direction < 0 ? "-" : "+") + names[a - 1];
  return s + std::to_string(dof.direction);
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
  sys.inputs = {"force " + dof_string(actuator)};
  sys.outputs = {std::string(to_string(output)) + " " + dof_string(sensor)};
  for (Eigen::Index r = 0; r < N; ++r) {
    const modal::Mode& m = model.modes[size_t(r)];
    const std::string name = mode_name(model, size_t(r));
    if (m.shape.size() != Eigen::Index(model.dofs.size()))
      throw std::invalid_argument(name + ": shape has " + std::to_string(m.shape.size()) + " components, the model " +
                                  std::to_string(model.dofs.size()) + " DOFs");
    const double re_max = m.shape.real().cwiseAbs().maxCoeff();
    if (!m.shape.allFinite() || !(m.shape.imag().cwiseAbs().maxCoeff() <= 1e-6 * re_max))
      throw std::invalid_argument(name + ": the shape is complex or not finite (needs a real normal mode, UFF 55 "
                                  "analysis type 2)");
    double mass = 1;
    if (!m.mass_normalised) {
      if (!m.modal_mass)
        throw std::invalid_argument(name + ": no modal mass (record 8 of its dataset 55 is 0) and the shape is "
                                    "not mass-normalised");
      mass = *m.modal_mass;
    }
    if (!(mass > 0) || !std::isfinite(mass))
      throw std::invalid_argument(name + ": modal mass " + fmt(mass) + " kg is not positive and finite");
    const double w = kTwoPi * m.frequency_hz, z = m.damping_ratio;
    if (!(w > 0) || !std::isfinite(w)) throw std::invalid_argument(name + ": natural frequency must be > 0");
    if (!(z > 0 && z < 1))
      throw std::invalid_argument(name + ": damping ratio " + fmt(z) + " is not in (0, 1) (an undamped mode has "
                                  "infinite Hankel singular values)");
    const double pa = sa * m.shape(Eigen::Index(ia)).real(), ps = ss * m.shape(Eigen::Index(is)).real();
    // States q1 = ω x, q2 = ẋ: q̇1 = ω q2, q̇2 = -ω q1 - 2ζω q2 + ψ_a u / m.
    const Eigen::Index k = 2 * r;
    sys.A(k, k + 1) = w;
    sys.A(k + 1, k) = -w;
    sys.A(k + 1, k + 1) = -2 * z * w;
    sys.B(k + 1, 0) = pa / mass;
    switch (output) {
      case OutputQuantity::kDisplacement: sys.C(0, k) = ps / w; break;
      case OutputQuantity::kVelocity: sys.C(0, k + 1) = ps; break;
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

signal::FrfSet frf_set_from_uff(const io::UffFile& uff, const std::filesystem::path& file_for_errors) {
  const std::string file = file_for_errors.string();
  std::vector<const io::UffFunction*> frfs;
  for (const io::UffFunction& f : uff.functions)
    if (f.function_type == 4) frfs.push_back(&f);
  if (frfs.empty()) {
    std::string types;
    for (const io::UffFunction& f : uff.functions) types += " " + std::to_string(f.function_type);
    throw std::invalid_argument(file + ": no FRF (dataset 58 with function type 4)" +
                                (types.empty() ? std::string(" and no dataset 58 at all") : "; function types:" + types));
  }
  const auto where = [&](const io::UffFunction& f) {
    return file + ": dataset #" + std::to_string(f.dataset_ordinal) + " (FRF " + std::to_string(f.response_node) +
           ":" + std::to_string(f.response_direction) + " / " + std::to_string(f.reference_node) + ":" +
           std::to_string(f.reference_direction) + ")";
  };
  const io::UffFunction& first = *frfs.front();
  const size_t lines = first.size();
  if (lines < 3) throw std::invalid_argument(where(first) + ": fewer than 3 frequency lines");
  signal::FrfSet out;
  out.frequency_hz.resize(Eigen::Index(lines));
  for (size_t k = 0; k < lines; ++k)
    out.frequency_hz(Eigen::Index(k)) = first.even ? first.x_start + double(k) * first.dx : first.x.at(k);
  switch (first.ordinate.spec_data_type) {
    case 8: out.type = signal::FrfType::kReceptance; break;
    case 11: out.type = signal::FrfType::kMobility; break;
    case 12: out.type = signal::FrfType::kAccelerance; break;
    default:
      throw std::invalid_argument(where(first) + ": ordinate specific data type (record 9) " +
                                  std::to_string(first.ordinate.spec_data_type) +
                                  " is not displacement (8), velocity (11) or acceleration (12)");
  }
  auto index_of = [](std::vector<modal::Dof>& v, modal::Dof d) {
    for (size_t k = 0; k < v.size(); ++k)
      if (v[k] == d) return k;
    v.push_back(d);
    return v.size() - 1;
  };
  std::vector<std::pair<size_t, size_t>> pairs;
  for (const io::UffFunction* f : frfs) {
    if (!f->is_complex()) throw std::invalid_argument(where(*f) + ": real ordinates; an FRF must be complex");
    if (f->size() != lines) throw std::invalid_argument(where(*f) + ": " + std::to_string(f->size()) +
                                                        " lines, the first FRF has " + std::to_string(lines));
    for (size_t k = 0; k < lines; ++k) {
      const double x = f->even ? f->x_start + double(k) * f->dx : f->x.at(k);
      const double ref = out.frequency_hz(Eigen::Index(k));
      if (std::abs(x - ref) > 1e-9 * std::max(std::abs(ref), std::abs(out.frequency_hz(Eigen::Index(lines - 1)))))
        throw std::invalid_argument(where(*f) + ": frequency grid differs from the first FRF's at line " +
                                    std::to_string(k + 1) + " (" + fmt(x) + " vs " + fmt(ref) + " Hz)");
    }
    if (f->ordinate.spec_data_type != first.ordinate.spec_data_type)
      throw std::invalid_argument(where(*f) + ": ordinate type " + std::to_string(f->ordinate.spec_data_type) +
                                  " differs from the first FRF's " + std::to_string(first.ordinate.spec_data_type));
    const size_t o = index_of(out.outputs, {f->response_node, f->response_direction});
    const size_t i = index_of(out.inputs, {f->reference_node, f->reference_direction});
    for (const auto& p : pairs)
      if (p == std::make_pair(o, i)) throw std::invalid_argument(where(*f) + ": this response/reference pair appears twice");
    pairs.emplace_back(o, i);
  }
  for (Eigen::Index k = 1; k < out.frequency_hz.size(); ++k)
    if (!(out.frequency_hz(k) > out.frequency_hz(k - 1)))
      throw std::invalid_argument(where(first) + ": frequencies are not ascending at line " + std::to_string(k + 1));
  const size_t no = out.outputs.size(), ni = out.inputs.size();
  if (pairs.size() != no * ni) {
    for (size_t i = 0; i < ni; ++i)
      for (size_t o = 0; o < no; ++o)
        if (std::find(pairs.begin(), pairs.end(), std::make_pair(o, i)) == pairs.end())
          throw std::invalid_argument(file + ": the FRF matrix is incomplete: no FRF of response " +
                                      dof_string(out.outputs[o]) + " to reference " + dof_string(out.inputs[i]));
  }
  out.data.resize(Eigen::Index(lines), Eigen::Index(no * ni));
  for (size_t c = 0; c < frfs.size(); ++c) {
    const io::UffFunction& f = *frfs[c];
    const Eigen::Index col = out.column(Eigen::Index(pairs[c].first), Eigen::Index(pairs[c].second));
    for (size_t k = 0; k < lines; ++k) {
      const std::complex<double> v(f.re[k], f.im[k]);
      if (!std::isfinite(v.real()) || !std::isfinite(v.imag()))
        throw std::invalid_argument(where(f) + ": value at line " + std::to_string(k + 1) + " is not finite");
      out.data(Eigen::Index(k), col) = v;
    }
  }
  return out;
}

void ResonanceSearchOptions::validate() const {
  if (!std::isfinite(band_hz[0]) || !std::isfinite(band_hz[1]) || band_hz[0] < 0 ||
      (band_hz[1] != 0 && !(band_hz[1] > band_hz[0])))
    throw std::invalid_argument("band " + fmt(band_hz[0]) + ":" + fmt(band_hz[1]) +
                                " Hz: need 0 <= F1 < F2 (or 0:0 for the whole grid)");
  for (double f : frequencies_hz)
    if (!(f > 0) || !std::isfinite(f))
      throw std::invalid_argument("given modal frequency " + fmt(f) + " Hz must be positive and finite");
  if (!(relative_threshold >= 0 && relative_threshold < 1))
    throw std::invalid_argument("relative_threshold must be in [0, 1)");
  if (min_lines < 0) throw std::invalid_argument("min_lines must be >= 0");
  if (!(min_phase_turn_deg >= 0 && min_phase_turn_deg < 90))
    throw std::invalid_argument("min_phase_turn_deg must be in [0, 90), is " + fmt(min_phase_turn_deg));
}

std::vector<FrfResonance> resonances_from_frfs(const signal::FrfSet& frfs, const ResonanceSearchOptions& options,
                                               std::vector<RejectedPeak>* rejected) {
  options.validate();
  const Eigen::Index L = frfs.lines(), no = Eigen::Index(frfs.outputs.size()), ni = Eigen::Index(frfs.inputs.size());
  if (L < 3) throw std::invalid_argument("FRFs: fewer than 3 frequency lines");
  if (no == 0 || ni == 0 || frfs.data.rows() != L || frfs.data.cols() != no * ni)
    throw std::invalid_argument("FRFs: data is not lines x (outputs x inputs)");
  const Eigen::VectorXd& f = frfs.frequency_hz;
  for (Eigen::Index k = 1; k < L; ++k)
    if (!(f(k) > f(k - 1))) throw std::invalid_argument("FRFs: frequencies are not ascending at line " + std::to_string(k + 1));
  if (!frfs.data.allFinite()) throw std::invalid_argument("FRFs: data is not finite");
  Eigen::Index lo = 0, hi = L - 1;  // band lines, inclusive
  if (options.band_hz[1] > 0) {
    while (lo < L && f(lo) < options.band_hz[0]) ++lo;
    while (hi >= 0 && f(hi) > options.band_hz[1]) --hi;
    if (hi - lo + 1 < 3)
      throw std::invalid_argument("band " + fmt(options.band_hz[0]) + ":" + fmt(options.band_hz[1]) +
                                  " Hz holds fewer than 3 lines of the FRFs (" + fmt(f(0)) + ".." + fmt(f(L - 1)) + " Hz)");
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
    const double y0 = 1 / (N(k - 1) * N(k - 1)), y1 = 1 / (N(k) * N(k)), y2 = 1 / (N(k + 1) * N(k + 1));
    const double d01 = (y1 - y0) / (x1 - x0), d12 = (y2 - y1) / (x2 - x1), a = (d12 - d01) / (x2 - x0);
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
      why = "its half-power band is not resolved inside the band (it overlaps a neighbour or the band edge)";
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
        throw std::invalid_argument("given modal frequency " + fmt(fg) + " Hz is outside the FRFs' band " + fmt(f(lo)) +
                                    ".." + fmt(f(hi)) + " Hz");
      Eigen::Index k = lo;
      for (Eigen::Index j = lo; j <= hi; ++j)
        if (std::abs(f(j) - fg) < std::abs(f(k) - fg)) k = j;
      while (true) {  // uphill to the local maximum
        if (k > lo && N(k - 1) > N(k)) --k;
        else if (k < hi && N(k + 1) > N(k)) ++k;
        else break;
      }
      FrfResonance r;
      std::string why;
      if (!refine(k, r, why))
        throw std::invalid_argument("given modal frequency " + fmt(fg) + " Hz: no resolvable peak (" + why + ")");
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
                               "no pole: the phase turns " + fmt(turn) + " deg across its half-power band " +
                                   fmt(r.lower_hz) + "-" + fmt(r.upper_hz) + " Hz (a mode turns it 90, at least " +
                                   fmt(options.min_phase_turn_deg) + " required)"});
        continue;
      }
      result.push_back(r);
    }
  }
  std::sort(result.begin(), result.end(),
            [](const FrfResonance& a, const FrfResonance& b) { return a.resonance.omega < b.resonance.omega; });
  return result;
}

std::vector<double> response_norm(const control::StateSpace& sys, const std::vector<double>& frequency_hz) {
  const FrequencyResponse g(sys);
  std::vector<double> out;
  out.reserve(frequency_hz.size());
  for (double fh : frequency_hz) {
    if (!(fh >= 0) || !std::isfinite(fh))
      throw std::invalid_argument("response frequency " + fmt(fh) + " Hz must be >= 0 and finite");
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
  if (!(wmax > 0)) throw std::invalid_argument("frequency grid: the model has no non-zero eigenvalue");
  const double a = std::log10(0.1 * wmin / kTwoPi), b = std::log10(10 * wmax / kTwoPi);
  std::vector<double> out(static_cast<size_t>(points));
  for (int k = 0; k < points; ++k) out[size_t(k)] = std::pow(10.0, a + (b - a) * k / (points - 1));
  return out;
}

namespace {
const nlohmann::json& member(const nlohmann::json& j, const char* key, const std::string& where) {
  if (!j.is_object() || !j.contains(key)) throw std::invalid_argument(where + ": '" + key + "' is missing");
  return j[key];
}
double number(const nlohmann::json& j, const char* key, const std::string& where) {
  const nlohmann::json& v = member(j, key, where);
  if (!v.is_number()) throw std::invalid_argument(where + ": '" + key + "' is not a number");
  return v.get<double>();
}
std::vector<double> numbers(const nlohmann::json& v, const std::string& where) {
  if (!v.is_array()) throw std::invalid_argument(where + " is not an array of numbers");
  std::vector<double> out;
  for (size_t k = 0; k < v.size(); ++k) {
    if (!v[k].is_number()) throw std::invalid_argument(where + "[" + std::to_string(k) + "] is not a number");
    out.push_back(v[k].get<double>());
  }
  return out;
}
modal::Dof dof_from_json(const nlohmann::json& j, const std::string& where) {
  const nlohmann::json& n = member(j, "node", where);
  const nlohmann::json& d = member(j, "direction", where);
  if (!n.is_number_integer() || !d.is_number_integer())
    throw std::invalid_argument(where + ": 'node' and 'direction' must be integers");
  return {n.get<int32_t>(), d.get<int32_t>()};
}
nlohmann::json dof_to_json(const modal::Dof& d) { return {{"node", d.node}, {"direction", d.direction}}; }
}  // namespace

modal::ModalModel modal_model_from_json(const nlohmann::json& result, const std::string& where) {
  const nlohmann::json& modes = member(result, "modes", where);
  if (!modes.is_array() || modes.empty()) throw std::invalid_argument(where + ": 'modes' must be a non-empty array");
  modal::ModalModel m;
  m.method = result.is_object() && result.contains("method") && result["method"].is_string()
                 ? result["method"].get<std::string>()
                 : "json";
  for (size_t r = 0; r < modes.size(); ++r) {
    const std::string at = where + ": modes[" + std::to_string(r) + "]";
    const nlohmann::json& jm = modes[r];
    modal::Mode mode;
    mode.frequency_hz = number(jm, "frequency_hz", at);
    mode.damping_ratio = number(jm, "damping_ratio", at);
    if (jm.contains("pole") && jm["pole"].is_object())
      mode.pole = {number(jm["pole"], "re", at + " pole"), number(jm["pole"], "im", at + " pole")};
    else
      mode.pole = modal::pole_from(mode.frequency_hz, std::clamp(mode.damping_ratio, 0.0, 0.999999));
    if (jm.contains("mass_normalised")) {
      if (!jm["mass_normalised"].is_boolean()) throw std::invalid_argument(at + ": 'mass_normalised' is not true/false");
      mode.mass_normalised = jm["mass_normalised"].get<bool>();
    }
    if (jm.contains("modal_mass") && !jm["modal_mass"].is_null()) {
      mode.modal_mass = number(jm, "modal_mass", at);
      if (!(*mode.modal_mass > 0) || !std::isfinite(*mode.modal_mass))
        throw std::invalid_argument(at + ": modal_mass " + fmt(*mode.modal_mass) + " kg is not positive");
    }
    const nlohmann::json& shape = member(jm, "shape", at);
    if (!shape.is_array() || shape.empty()) throw std::invalid_argument(at + ": 'shape' must be a non-empty array");
    if (r > 0 && shape.size() != m.dofs.size())
      throw std::invalid_argument(at + ": shape has " + std::to_string(shape.size()) + " DOFs, modes[0] " +
                                  std::to_string(m.dofs.size()));
    mode.shape.resize(Eigen::Index(shape.size()));
    for (size_t k = 0; k < shape.size(); ++k) {
      const std::string sk = at + " shape[" + std::to_string(k) + "]";
      const modal::Dof d = dof_from_json(shape[k], sk);
      if (r == 0) m.dofs.push_back(d);
      else if (!(m.dofs[k] == d))
        throw std::invalid_argument(sk + ": DOF " + dof_string(d) + " differs from modes[0]'s " + dof_string(m.dofs[k]));
      mode.shape(Eigen::Index(k)) = {number(shape[k], "re", sk), number(shape[k], "im", sk)};
    }
    m.modes.push_back(std::move(mode));
  }
  return m;
}

nlohmann::json modal_model_to_json(const modal::ModalModel& model) {
  nlohmann::json modes = nlohmann::json::array();
  for (const modal::Mode& m : model.modes) {
    nlohmann::json shape = nlohmann::json::array();
    for (Eigen::Index k = 0; k < m.shape.size() && size_t(k) < model.dofs.size(); ++k) {
      nlohmann::json e = dof_to_json(model.dofs[size_t(k)]);
      e["re"] = m.shape(k).real();
      e["im"] = m.shape(k).imag();
      shape.push_back(e);
    }
    nlohmann::json jm{{"frequency_hz", m.frequency_hz},
                      {"damping_ratio", m.damping_ratio},
                      {"pole", {{"re", m.pole.real()}, {"im", m.pole.imag()}}},
                      {"mass_normalised", m.mass_normalised},
                      {"shape", shape}};
    if (m.modal_mass) jm["modal_mass"] = *m.modal_mass;
    modes.push_back(jm);
  }
  return {{"method", model.method}, {"modes", modes}};
}

nlohmann::json frf_set_to_json(const signal::FrfSet& frfs) {
  nlohmann::json outs = nlohmann::json::array(), ins = nlohmann::json::array(), re = nlohmann::json::array(),
                 im = nlohmann::json::array();
  for (const auto& d : frfs.outputs) outs.push_back(dof_to_json(d));
  for (const auto& d : frfs.inputs) ins.push_back(dof_to_json(d));
  for (Eigen::Index c = 0; c < frfs.data.cols(); ++c) {
    std::vector<double> r(size_t(frfs.lines())), i(size_t(frfs.lines()));
    for (Eigen::Index k = 0; k < frfs.lines(); ++k) r[size_t(k)] = frfs.data(k, c).real(), i[size_t(k)] = frfs.data(k, c).imag();
    re.push_back(r);
    im.push_back(i);
  }
  const char* type = frfs.type == signal::FrfType::kReceptance ? "receptance"
                     : frfs.type == signal::FrfType::kMobility ? "mobility"
                                                               : "accelerance";
  return {{"type", type},
          {"frequency_hz", std::vector<double>(frfs.frequency_hz.data(), frfs.frequency_hz.data() + frfs.lines())},
          {"outputs", outs},
          {"inputs", ins},
          {"re", re},
          {"im", im}};
}

signal::FrfSet frf_set_from_json(const nlohmann::json& j, const std::string& where) {
  signal::FrfSet s;
  const nlohmann::json& type = member(j, "type", where);
  const std::string t = type.is_string() ? type.get<std::string>() : "";
  if (t == "receptance") s.type = signal::FrfType::kReceptance;
  else if (t == "mobility") s.type = signal::FrfType::kMobility;
  else if (t == "accelerance") s.type = signal::FrfType::kAccelerance;
  else throw std::invalid_argument(where + ": 'type' must be receptance, mobility or accelerance");
  const std::vector<double> f = numbers(member(j, "frequency_hz", where), where + ": frequency_hz");
  s.frequency_hz = Eigen::Map<const Eigen::VectorXd>(f.data(), Eigen::Index(f.size()));
  for (const char* key : {"outputs", "inputs"}) {
    const nlohmann::json& v = member(j, key, where);
    if (!v.is_array() || v.empty()) throw std::invalid_argument(where + ": '" + key + "' must be a non-empty array");
    for (size_t k = 0; k < v.size(); ++k)
      (std::string(key) == "outputs" ? s.outputs : s.inputs)
          .push_back(dof_from_json(v[k], where + ": " + key + "[" + std::to_string(k) + "]"));
  }
  const nlohmann::json &re = member(j, "re", where), &im = member(j, "im", where);
  const size_t cols = s.outputs.size() * s.inputs.size();
  if (!re.is_array() || !im.is_array() || re.size() != cols || im.size() != cols)
    throw std::invalid_argument(where + ": 're' and 'im' need " + std::to_string(cols) + " columns (outputs x inputs)");
  s.data.resize(Eigen::Index(f.size()), Eigen::Index(cols));
  for (size_t c = 0; c < cols; ++c) {
    const std::vector<double> r = numbers(re[c], where + ": re[" + std::to_string(c) + "]");
    const std::vector<double> i = numbers(im[c], where + ": im[" + std::to_string(c) + "]");
    if (r.size() != f.size() || i.size() != f.size())
      throw std::invalid_argument(where + ": column " + std::to_string(c) + " has " + std::to_string(r.size()) +
                                  " lines, the grid " + std::to_string(f.size()));
    for (size_t k = 0; k < f.size(); ++k) s.data(Eigen::Index(k), Eigen::Index(c)) = {r[k], i[k]};
  }
  return s;
}

}  // namespace modalab::core::reduction
