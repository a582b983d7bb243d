// FRF estimators from Welch spectra. H1/H2 and coherence: Bendat and Piersol, "Random
// Data" (4th ed.), sections 6.1 and 7.2-7.3 (multiple-input systems, Eq. 7.111 for the
// multiple coherence); Hv (total least squares per response): Leuridan, Otte, Van der
// Auweraer, "A comparison of FRF estimation techniques", IMAC 1988, and Heylen, Lammens,
// Sas, "Modal Analysis Theory and Testing" (KU Leuven 1997), section 2.2.4. The MIMO H2 is
// the square form of Bendat and Piersol section 7.3.
#include "core/signal/frf.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <string>

#include "core/detail/check.h"
#include "core/io/sample_source.h"

namespace modalab::core::signal {
namespace {

using Index = Eigen::Index;
using data::ChannelKind;

using detail::num;

std::string list(const std::vector<Index>& v) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + std::to_string(v[i]);
  return s;
}

int order(FrfType t) {
  switch (t) {
    case FrfType::kReceptance:
      return 0;
    case FrfType::kMobility:
      return 1;
    case FrfType::kAccelerance:
      return 2;
  }
  throw std::invalid_argument("FrfType " + std::to_string(int(t)) + ": not an FRF type");
}

void check_channel_list(const char* field, const std::vector<Index>& v) {
  for (size_t i = 0; i < v.size(); ++i) {
    if (v[i] < 0)
      throw std::invalid_argument(std::string("FrfOptions::") + field + "[" + std::to_string(i) +
                                  "] = " + std::to_string(v[i]) + ": not a channel index");
    for (size_t j = 0; j < i; ++j)
      if (v[j] == v[i])
        throw std::invalid_argument(std::string("FrfOptions::") + field + " lists channel " +
                                    std::to_string(v[i]) + " twice");
  }
}

// Inverse (or, below the threshold, pseudo-inverse) of a Hermitian positive semi-definite
// matrix from its eigen-decomposition, which also gives the condition directly.
struct HermitianInverse {
  Eigen::MatrixXcd inverse;
  double reciprocal_condition = 0;
};
HermitianInverse hermitian_inverse(const Eigen::MatrixXcd& s, double threshold) {
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXcd> eig(s);
  const Eigen::VectorXd& l = eig.eigenvalues();  // ascending
  const double lmax = l(l.size() - 1);
  HermitianInverse r;
  r.reciprocal_condition = lmax > 0 ? std::max(0.0, l(0)) / lmax : 0.0;
  Eigen::VectorXd inv_l = Eigen::VectorXd::Zero(l.size());
  for (Index k = 0; k < l.size(); ++k)
    if (lmax > 0 && l(k) > threshold * lmax) inv_l(k) = 1.0 / l(k);
  r.inverse = eig.eigenvectors() * inv_l.asDiagonal() * eig.eigenvectors().adjoint();
  return r;
}

// The estimation behind both entries. `measured` is the type of each response; `label`
// names the data in messages ("run r17", "the data").
// `spectra(rows, cols, windows)` gives the Welch spectra of those pairs of the data's
// `channels` channels: at once from samples in memory, or streamed from a source.
using SpectraFn = std::function<WelchResult(const std::vector<Index>&, const std::vector<Index>&,
                                            const std::vector<std::optional<WindowOptions>>&)>;
FrfEstimate estimate(Index channels, const SpectraFn& spectra, double fs, const FrfOptions& o,
                     const std::vector<FrfType>& measured, FrfType target,
                     const std::string& label) {
  o.validate();
  const auto& refs = o.reference_channels;
  const auto& resps = o.response_channels;
  if (refs.empty()) throw std::invalid_argument("FrfOptions::reference_channels is empty");
  if (resps.empty()) throw std::invalid_argument("FrfOptions::response_channels is empty");
  for (const auto* v : {&refs, &resps})
    for (Index c : *v)
      if (c >= channels)
        throw std::invalid_argument(
            "FrfOptions::" + std::string(v == &refs ? "reference_channels" : "response_channels") +
            " names channel " + std::to_string(c) + " of " + label + ", which has " +
            std::to_string(channels) + " channels");
  const Index r = Index(refs.size()), no = Index(resps.size());
  const bool square_h2 = o.estimator == FrfEstimator::kH2 && r > 1;
  if (square_h2 && no != r)
    throw std::invalid_argument("FrfOptions::estimator = h2 with " + std::to_string(r) +
                                " references needs as many responses (has " + std::to_string(no) +
                                "): H2 is defined for one reference or a square set; use h1 or hv");
  if (!std::isfinite(fs) || fs <= 0)
    throw std::invalid_argument("sample rate " + num(fs) + " Hz of " + label + ": must be > 0");
  const double nyquist = fs / 2;
  const double fmax = o.max_frequency_hz > 0 ? o.max_frequency_hz : nyquist;
  if (fmax > nyquist * (1 + 1e-12) || o.min_frequency_hz > nyquist * (1 + 1e-12))
    throw std::invalid_argument("FRF band " + num(o.min_frequency_hz) + "-" + num(fmax) +
                                " Hz exceeds Nyquist " + num(nyquist) + " Hz of " + label);

  // Rows: references (and, for the square H2, the responses); columns: references then
  // responses. cross(ℓ, a + rows·b) = G_{rows[a], cols[b]} = E[conj(X_rows[a]) X_cols[b]].
  std::vector<Index> rows = refs, cols = refs;
  cols.insert(cols.end(), resps.begin(), resps.end());
  if (square_h2) rows = cols;
  std::vector<std::optional<WindowOptions>> windows;
  if (o.reference_window) {
    windows.resize(size_t(channels));
    for (Index c : refs) windows[size_t(c)] = *o.reference_window;
  }
  const WelchResult w = spectra(rows, cols, windows);
  const Index nr = Index(rows.size());
  auto G = [&](Index line, Index a, Index b) { return w.cross(line, a + nr * b); };

  std::vector<Index> band;
  const double tol = 1e-9 * w.frequency_resolution_hz;
  for (Index l = 0; l < w.frequency_hz.size(); ++l)
    if (w.frequency_hz(l) >= o.min_frequency_hz - tol && w.frequency_hz(l) <= fmax + tol)
      band.push_back(l);
  if (band.empty())
    throw std::invalid_argument("FRF band " + num(o.min_frequency_hz) + "-" + num(fmax) +
                                " Hz holds no line of spacing " + num(w.frequency_resolution_hz) +
                                " Hz (" + label + ")");

  FrfEstimate e;
  e.estimator = o.estimator;
  e.reference_channels = refs;
  e.response_channels = resps;
  e.averages = w.averages;
  e.segment_length = w.segment_length;
  e.effective_overlap = w.effective_overlap;
  e.frequency_resolution_hz = w.frequency_resolution_hz;
  e.enbw_hz = w.enbw_hz;
  FrfSet& f = e.frf;
  const Index lines = Index(band.size());
  f.frequency_hz.resize(lines);
  f.outputs.assign(size_t(no), core::data::Dof{});
  f.inputs.assign(size_t(r), core::data::Dof{});
  f.type = target;
  f.averages = w.averages;
  f.data.resize(lines, no * r);
  f.coherence.resize(lines, no * r);
  f.multiple_coherence.resize(lines, no);

  std::vector<Index> ref_auto(static_cast<size_t>(r)), resp_auto(static_cast<size_t>(no));
  for (Index i = 0; i < r; ++i) ref_auto[size_t(i)] = w.auto_index(refs[size_t(i)]);
  for (Index k = 0; k < no; ++k) resp_auto[size_t(k)] = w.auto_index(resps[size_t(k)]);

  Eigen::MatrixXcd s_ff(r, r), s_yf(no, r), h(no, r);
  for (Index li = 0; li < lines; ++li) {
    const Index l = band[size_t(li)];
    const double freq = w.frequency_hz(l);
    f.frequency_hz(li) = freq;
    // S_ff(i, j) = E[F_i conj(F_j)] = G_{f_j f_i}; S_yf(k, i) = E[Y_k conj(F_i)] = G_{f_i y_k}.
    for (Index i = 0; i < r; ++i)
      for (Index j = 0; j < r; ++j) s_ff(i, j) = G(l, j, i);
    s_ff = (0.5 * (s_ff + s_ff.adjoint())).eval();  // Hermitian up to rounding; make it exact
    for (Index k = 0; k < no; ++k)
      for (Index i = 0; i < r; ++i) s_yf(k, i) = G(l, i, r + k);

    const HermitianInverse inv = hermitian_inverse(s_ff, o.min_reciprocal_condition);
    if (li == 0 || inv.reciprocal_condition < e.worst_reciprocal_condition) {
      e.worst_reciprocal_condition = inv.reciprocal_condition;
      e.worst_condition_frequency_hz = freq;
    }
    bool ill = inv.reciprocal_condition < o.min_reciprocal_condition;
    if (ill && o.throw_if_ill_conditioned)
      throw std::invalid_argument(
          "force spectral matrix S_ff of reference channels " + list(refs) + " is " +
          (inv.reciprocal_condition == 0 ? std::string("singular") : "ill-conditioned") +
          " at line " + std::to_string(l) + " (" + num(freq) + " Hz) of " + label +
          ": λmin/λmax = " + num(inv.reciprocal_condition) + " < min_reciprocal_condition " +
          num(o.min_reciprocal_condition) +
          " (no force there, or correlated forces); restrict the band with FrfOptions::"
          "min_frequency_hz/max_frequency_hz or set throw_if_ill_conditioned = false");

    const Eigen::MatrixXcd h1 = s_yf * inv.inverse;
    for (Index k = 0; k < no; ++k) {
      const double gyy = w.auto_spectra(l, resp_auto[size_t(k)]);
      for (Index i = 0; i < r; ++i) {
        const double gff = w.auto_spectra(l, ref_auto[size_t(i)]);
        const double den = gff * gyy;
        f.coherence(li, f.column(k, i)) =
            den > 0 ? std::min(1.0, std::norm(s_yf(k, i)) / den) : 0.0;
      }
      // γ²_y:F = S_yf S_ff⁻¹ S_fy / G_yy (real and in [0, 1] up to rounding).
      const double explained = (h1.row(k) * s_yf.row(k).adjoint())(0, 0).real();
      f.multiple_coherence(li, k) = gyy > 0 ? std::clamp(explained / gyy, 0.0, 1.0) : 0.0;
    }

    switch (o.estimator) {
      case FrfEstimator::kH1:
        h = h1;
        break;
      case FrfEstimator::kH2:
        if (r == 1) {
          for (Index k = 0; k < no; ++k) {
            // H2 = G_yy / G_yf, G_yf = E[conj(Y) F] = conj(S_yf).
            const std::complex<double> gyf = std::conj(s_yf(k, 0));
            h(k, 0) = std::abs(gyf) > 0 ? w.auto_spectra(l, resp_auto[size_t(k)]) / gyf : 0.0;
          }
        } else {
          // S_yy(a, b) = E[Y_a conj(Y_b)] = G_{y_b y_a}; H2 = S_yy S_fy⁻¹, S_fy = S_yfᴴ.
          Eigen::MatrixXcd s_yy(no, no);
          for (Index a = 0; a < no; ++a)
            for (Index b = 0; b < no; ++b) s_yy(a, b) = G(l, r + b, r + a);
          const Eigen::MatrixXcd s_fy = s_yf.adjoint();
          Eigen::JacobiSVD<Eigen::MatrixXcd> svd(s_fy, Eigen::ComputeFullU | Eigen::ComputeFullV);
          const Eigen::VectorXd& sv = svd.singularValues();  // descending
          const double rc = sv(0) > 0 ? sv(sv.size() - 1) / sv(0) : 0.0;
          if (rc < o.min_reciprocal_condition) {
            if (o.throw_if_ill_conditioned)
              throw std::invalid_argument(
                  "H2: force-response spectral matrix S_fy is singular at line " +
                  std::to_string(l) + " (" + num(freq) + " Hz) of " + label + ": σmin/σmax = " +
                  num(rc) + " < min_reciprocal_condition " + num(o.min_reciprocal_condition));
            ill = true;
          }
          Eigen::VectorXd inv_s = Eigen::VectorXd::Zero(sv.size());
          for (Index k = 0; k < sv.size(); ++k)
            if (sv(0) > 0 && sv(k) > o.min_reciprocal_condition * sv(0)) inv_s(k) = 1.0 / sv(k);
          h = s_yy * (svd.matrixV() * inv_s.asDiagonal() * svd.matrixU().adjoint());
        }
        break;
      case FrfEstimator::kHv: {
        Eigen::MatrixXcd s_zz(r + 1, r + 1);
        s_zz.topLeftCorner(r, r) = s_ff;
        for (Index k = 0; k < no; ++k) {
          s_zz.block(0, r, r, 1) = s_yf.row(k).adjoint();  // E[F conj(Y_k)]
          s_zz.block(r, 0, 1, r) = s_yf.row(k);
          s_zz(r, r) = w.auto_spectra(l, resp_auto[size_t(k)]);
          Eigen::SelfAdjointEigenSolver<Eigen::MatrixXcd> eig(s_zz);
          const Eigen::VectorXcd v = eig.eigenvectors().col(0);  // smallest eigenvalue
          // vᴴ z ≈ 0 with z = [F; Y_k] ⇒ Y_k = -(conj(v_f)ᵀ / conj(v_y)) F. A response
          // with no part correlated to the forces has v_y ≈ 0: take H1 there (≈ 0 too).
          if (std::abs(v(r)) > 1e-12) {
            for (Index i = 0; i < r; ++i) h(k, i) = -std::conj(v(i)) / std::conj(v(r));
          } else {
            h.row(k) = h1.row(k);
          }
        }
        break;
      }
    }
    if (ill) e.ill_conditioned_lines.push_back(li);
    for (Index k = 0; k < no; ++k) {
      const std::complex<double> c = frf_conversion_factor(measured[size_t(k)], target, freq);
      for (Index i = 0; i < r; ++i) f.data(li, f.column(k, i)) = c * h(k, i);
    }
  }
  return e;
}

}  // namespace

std::string_view to_string(FrfEstimator estimator) {
  switch (estimator) {
    case FrfEstimator::kH1:
      return "h1";
    case FrfEstimator::kH2:
      return "h2";
    case FrfEstimator::kHv:
      return "hv";
  }
  return "unknown";
}

void FrfOptions::validate() const {
  if (estimator != FrfEstimator::kH1 && estimator != FrfEstimator::kH2 &&
      estimator != FrfEstimator::kHv)
    throw std::invalid_argument("FrfOptions::estimator = " + std::to_string(int(estimator)) +
                                ": not h1, h2 or hv");
  welch.validate();
  if (reference_window) {
    try {
      reference_window->validate();
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(std::string("FrfOptions::reference_window: ") + e.what());
    }
  }
  if (!std::isfinite(min_frequency_hz) || min_frequency_hz < 0)
    throw std::invalid_argument("FrfOptions::min_frequency_hz = " + num(min_frequency_hz) +
                                ": must be >= 0 Hz");
  if (!std::isfinite(max_frequency_hz) || max_frequency_hz < 0)
    throw std::invalid_argument("FrfOptions::max_frequency_hz = " + num(max_frequency_hz) +
                                ": must be >= 0 Hz (0: Nyquist)");
  if (max_frequency_hz > 0 && max_frequency_hz < min_frequency_hz)
    throw std::invalid_argument("FrfOptions::max_frequency_hz = " + num(max_frequency_hz) +
                                ": below min_frequency_hz = " + num(min_frequency_hz));
  if (!std::isfinite(min_reciprocal_condition) || min_reciprocal_condition <= 0 ||
      min_reciprocal_condition >= 1)
    throw std::invalid_argument("FrfOptions::min_reciprocal_condition = " +
                                num(min_reciprocal_condition) + ": must be in (0, 1)");
  check_channel_list("reference_channels", reference_channels);
  check_channel_list("response_channels", response_channels);
  if (frf_type) order(*frf_type);
}

FrfEstimate estimate_frf_from_channels(const ChannelSamples& samples, double sample_rate_hz,
                                       const FrfOptions& options, FrfType measured_type) {
  order(measured_type);
  const std::vector<FrfType> measured(options.response_channels.size(), measured_type);
  const SpectraFn spectra = [&](const std::vector<Index>& rows, const std::vector<Index>& cols,
                                const std::vector<std::optional<WindowOptions>>& windows) {
    return welch_spectra(samples, sample_rate_hz, rows, cols, options.welch, windows);
  };
  return estimate(samples.channels(), spectra, sample_rate_hz, options, measured,
                  options.frf_type.value_or(measured_type), "the data");
}

namespace {

std::string run_label(const data::RunSpec& spec) {
  return "run " + (spec.run_id.empty() ? std::string("(unnamed)") : spec.run_id);
}

// The run-level part of estimate_frf_run: channels by kind, the measured types, the DOFs;
// `spectra` gives the Welch spectra of the run's channels. Messages name the run.
FrfEstimate estimate_run(const data::RunSpec& spec, const FrfOptions& options,
                         const SpectraFn& spectra) {
  const std::string label = run_label(spec);
  try {
    const double fs = spec.sample_rate_hz();
    for (const auto& ch : spec.channels)
      if (ch.sample_rate_hz != fs)
        throw std::invalid_argument("channel '" + ch.name + "' has sample rate " +
                                    num(ch.sample_rate_hz) + " Hz, channel 0 " + num(fs) + " Hz");
    FrfOptions o = options;
    auto is_motion = [](ChannelKind k) {
      return k == ChannelKind::kAcceleration || k == ChannelKind::kVelocity ||
             k == ChannelKind::kDisplacement;
    };
    if (o.reference_channels.empty())
      for (size_t c = 0; c < spec.channels.size(); ++c)
        if (spec.channels[c].kind == ChannelKind::kForce) o.reference_channels.push_back(Index(c));
    if (o.reference_channels.empty()) {
      std::string kinds;
      for (const auto& ch : spec.channels)
        kinds += (kinds.empty() ? "" : ", ") + ch.name + " (" +
                 std::string(data::to_string(ch.kind)) + ")";
      throw std::invalid_argument("no force channel to use as FRF reference among " +
                                  std::to_string(spec.channels.size()) + " channels [" + kinds +
                                  "]; set FrfOptions::reference_channels");
    }
    if (o.response_channels.empty())
      for (size_t c = 0; c < spec.channels.size(); ++c)
        if (is_motion(spec.channels[c].kind)) o.response_channels.push_back(Index(c));
    if (o.response_channels.empty())
      throw std::invalid_argument(
          "no acceleration, velocity or displacement channel to use as FRF response");
    o.validate();
    for (const auto* v : {&o.reference_channels, &o.response_channels})
      for (Index c : *v)
        if (c >= Index(spec.channels.size()))
          throw std::invalid_argument(
              "FrfOptions::" +
              std::string(v == &o.reference_channels ? "reference_channels" : "response_channels") +
              " names channel " + std::to_string(c) + ", the run has " +
              std::to_string(spec.channels.size()));
    std::vector<FrfType> measured;
    for (Index c : o.response_channels) {
      const auto& ch = spec.channels[size_t(c)];
      switch (ch.kind) {
        case ChannelKind::kAcceleration:
          measured.push_back(FrfType::kAccelerance);
          break;
        case ChannelKind::kVelocity:
          measured.push_back(FrfType::kMobility);
          break;
        case ChannelKind::kDisplacement:
          measured.push_back(FrfType::kReceptance);
          break;
        default:
          throw std::invalid_argument(
              "response channel " + std::to_string(c) + " '" + ch.name + "' is a " +
              std::string(data::to_string(ch.kind)) +
              " channel; FRF responses are acceleration, velocity or displacement");
      }
    }
    FrfEstimate e = estimate(Index(spec.channels.size()), spectra, fs, o, measured,
                             o.frf_type.value_or(measured[0]), label);
    for (size_t k = 0; k < o.response_channels.size(); ++k) {
      const auto& ch = spec.channels[size_t(o.response_channels[k])];
      e.frf.outputs[k] = core::data::Dof{ch.node, ch.direction};
    }
    for (size_t i = 0; i < o.reference_channels.size(); ++i) {
      const auto& ch = spec.channels[size_t(o.reference_channels[i])];
      e.frf.inputs[i] = core::data::Dof{ch.node, ch.direction};
    }
    return e;
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    if (what.find(label) != std::string::npos) throw;
    throw std::invalid_argument(label + ": " + what);
  }
}

}  // namespace

FrfEstimate estimate_frf_run(const io::TimeHistory& history, const FrfOptions& options) {
  const auto& spec = history.spec;
  if (history.samples.size() != spec.channels.size())
    throw std::invalid_argument(run_label(spec) + ": " + std::to_string(history.samples.size()) +
                                " sample vectors for " + std::to_string(spec.channels.size()) +
                                " channels");
  const SpectraFn spectra = [&](const std::vector<Index>& rows, const std::vector<Index>& cols,
                                const std::vector<std::optional<WindowOptions>>& windows) {
    return welch_spectra(ChannelSamples(history.samples), spec.sample_rate_hz(), rows, cols,
                         options.welch, windows);
  };
  return estimate_run(spec, options, spectra);
}

FrfEstimate estimate_frf_run(io::SampleSource& source, const FrfOptions& options, uint64_t first,
                             uint64_t count, const std::function<void(double)>& progress) {
  const auto& spec = source.spec();
  if (first > source.sample_count())
    throw std::invalid_argument(run_label(spec) + ": the FRFs from sample " +
                                std::to_string(first) + " lie beyond its " +
                                std::to_string(source.sample_count()) + " samples");
  if (count == 0) count = source.sample_count() - first;
  const SpectraFn spectra = [&](const std::vector<Index>& rows, const std::vector<Index>& cols,
                                const std::vector<std::optional<WindowOptions>>& windows) {
    WelchAccumulator accumulator(Index(spec.channels.size()), spec.sample_rate_hz(), rows, cols,
                                 options.welch, windows);
    accumulator.count_samples_from(Index(first));
    // Only the channels of the pairs are read; the others stay null in the piece.
    std::vector<int> read;
    for (const auto* list : {&rows, &cols})
      for (Index c : *list)
        if (std::find(read.begin(), read.end(), int(c)) == read.end()) read.push_back(int(c));
    std::vector<const float*> pointers(spec.channels.size(), nullptr);
    io::for_each_piece(
        source, first, count, read, io::piece_samples(source, read.size()),
        [&](uint64_t, const std::vector<std::vector<float>>& piece) {
          for (size_t j = 0; j < read.size(); ++j) pointers[size_t(read[j])] = piece[j].data();
          accumulator.add(ChannelSamples(pointers, Index(piece.empty() ? 0 : piece[0].size())));
        },
        progress);
    return accumulator.result();
  };
  return estimate_run(spec, options, spectra);
}

FrfSet estimate_frf(const io::TimeHistory& history, const FrfOptions& options) {
  return estimate_frf_run(history, options).frf;
}

std::complex<double> frf_conversion_factor(FrfType from, FrfType to, double frequency_hz) {
  const int k = order(to) - order(from);
  if (k == 0) return 1.0;
  const std::complex<double> jw(0, 2 * std::numbers::pi * frequency_hz);
  if (frequency_hz == 0) return 0.0;  // multiplication: 0 exactly; division: defined as 0
  std::complex<double> c = 1;
  for (int i = 0; i < std::abs(k); ++i) c *= jw;
  return k > 0 ? c : 1.0 / c;
}

FrfSet convert_frf(const FrfSet& frf, FrfType to) {
  if (frf.data.rows() != frf.lines())
    throw std::invalid_argument("convert_frf: data has " + std::to_string(frf.data.rows()) +
                                " rows for " + std::to_string(frf.lines()) + " lines");
  FrfSet out = frf;
  out.type = to;
  for (Index l = 0; l < frf.lines(); ++l)
    out.data.row(l) *= frf_conversion_factor(frf.type, to, frf.frequency_hz(l));
  return out;
}

}  // namespace modalab::core::signal
