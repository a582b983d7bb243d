// The identification pipeline (fit.h): data preparation per method, the order sweep, the
// stabilization diagram, selection and the quality figures. The algorithms themselves live
// in signal/frf (H1), plscf + lsfd (Peeters et al. 2004), ssi_cov (Peeters and De Roeck
// 1999), era (Juang and Pappa 1985) and stabilization.
#include "core/modal/fit.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>
#include <numeric>
#include <sstream>
#include <stdexcept>

#include "core/detail/check.h"
#include "core/io/json_matrix.h"
#include "core/io/sample_source.h"
#include "core/modal/correlation.h"
#include "core/modal/era.h"
#include "core/modal/frf_synthesis.h"
#include "core/modal/lsfd.h"
#include "core/modal/plscf.h"
#include "core/modal/ssi_cov.h"
#include "core/signal/frf.h"
#include "core/signal/spectra.h"

namespace modalab::core::modal {
namespace {

using Clock = std::chrono::steady_clock;
using data::ChannelKind;

using detail::seconds_since;

using detail::num;

std::string of_run(const std::string& run) { return run.empty() ? "" : " of run " + run; }

bool is_response(ChannelKind k) {
  return k == ChannelKind::kAcceleration || k == ChannelKind::kVelocity ||
         k == ChannelKind::kDisplacement;
}

// The requested time window and channels of a run, as a source whose every read is checked
// for finite samples (naming the run's channel and its sample index in the run).
class FitWindow : public io::SampleSource {
 public:
  FitWindow(io::SampleSource& run, const FitOptions& o, const std::string& run_name)
      : run_(run), name_(run_name) {
    const double fs = run.spec().sample_rate_hz();
    const long n = long(run.sample_count());
    first_ = long(std::llround(o.start_s * fs));
    count_ = o.duration_s > 0 ? long(std::llround(o.duration_s * fs)) : n - first_;
    if (first_ >= n || count_ <= 0 || first_ + count_ > n)
      throw std::invalid_argument("time window " + num(o.start_s) + " s + " + num(o.duration_s) +
                                  " s lies outside the " + num(double(n) / fs) + " s" +
                                  of_run(run_name));
    spec_ = run.spec();
    spec_.channels.clear();
    channels_ = o.channels;
    if (channels_.empty()) {
      channels_.resize(run.spec().channels.size());
      std::iota(channels_.begin(), channels_.end(), 0);
    }
    for (int c : channels_) {
      if (c < 0 || size_t(c) >= run.spec().channels.size())
        throw std::invalid_argument("channel " + std::to_string(c) + " does not exist" +
                                    of_run(run_name) + " (it has " +
                                    std::to_string(run.spec().channels.size()) + ")");
      spec_.channels.push_back(run.spec().channels[size_t(c)]);
    }
  }
  const data::RunSpec& spec() const override { return spec_; }
  uint64_t sample_count() const override { return uint64_t(count_); }
  uint64_t piece_bytes() const override { return run_.piece_bytes(); }
  void read(uint64_t first, uint64_t count, std::span<const int> channels,
            std::vector<std::vector<float>>& out) override {
    check_read(first, count, channels);
    std::vector<int> in_run;
    for (int c : channels) in_run.push_back(channels_[size_t(c)]);
    run_.read(uint64_t(first_) + first, count, in_run, out);
    for (size_t j = 0; j < channels.size(); ++j)
      for (size_t i = 0; i < out[j].size(); ++i)
        if (!std::isfinite(out[j][i]))
          throw std::invalid_argument("channel " + std::to_string(in_run[j]) + " ('" +
                                      spec_.channels[size_t(channels[j])].name + "')" +
                                      of_run(name_) + " has a non-finite sample at " +
                                      std::to_string(uint64_t(first_) + first + i));
  }

 private:
  io::SampleSource& run_;
  std::string name_;
  data::RunSpec spec_;
  std::vector<int> channels_;  // the run's channel behind each of this window's
  long first_ = 0, count_ = 0;
};

// Samples per channel a pass over the window reads at a time (io::piece_samples).
uint64_t piece_for(const io::SampleSource& h, const std::vector<int>& channels) {
  return io::piece_samples(h, channels.size());
}

Dof dof_of(const data::ChannelSpec& c) { return {c.node, c.direction}; }

struct ChannelPeaks {
  std::vector<float> peak;  // max |x| per channel
  std::vector<double> rms;
};
// Peak and RMS of `channels` of the window, one pass.
ChannelPeaks peaks(io::SampleSource& h, const std::vector<int>& channels) {
  ChannelPeaks out{std::vector<float>(channels.size(), 0.0f),
                   std::vector<double>(channels.size(), 0.0)};
  io::for_each_piece(h, 0, h.sample_count(), channels, piece_for(h, channels),
                     [&](uint64_t, const std::vector<std::vector<float>>& x) {
                       for (size_t j = 0; j < x.size(); ++j)
                         for (float v : x[j]) {
                           out.peak[j] = std::max(out.peak[j], std::abs(v));
                           out.rms[j] += double(v) * v;
                         }
                     });
  for (double& v : out.rms) v = std::sqrt(v / double(std::max<uint64_t>(1, h.sample_count())));
  return out;
}

// Crest factor peak/RMS: an impulsive force (a hammer) has a large one (> 8), random ~4.
double crest_factor(float peak, double rms) { return rms > 0 ? peak / rms : 0; }

// Impact hits of force channel `c` (peak `peak`): rising crossings of half its peak, at
// least 20 ms apart.
std::vector<long> find_hits(io::SampleSource& h, int c, float peak, double fs) {
  std::vector<long> hits;
  if (peak <= 0) return hits;
  const long dead = std::max(1L, long(0.02 * fs));
  float previous = 0;
  io::for_each_piece(h, 0, h.sample_count(), std::vector<int>{c}, piece_for(h, {c}),
                     [&](uint64_t first, const std::vector<std::vector<float>>& x) {
                       for (size_t k = 0; k < x[0].size(); ++k) {
                         const long i = long(first + k);
                         const float v = x[0][k];
                         if (i > 0 && std::abs(v) >= 0.5f * peak &&
                             std::abs(previous) < 0.5f * peak &&
                             (hits.empty() || i - hits.back() > dead))
                           hits.push_back(i);
                         previous = v;
                       }
                     });
  return hits;
}

long auto_segment(long samples) {
  // At least 16 averages at 50 % overlap: K = 2 n / N - 1 >= 16.
  long n = 256;
  while (n * 2 <= 16384 && 2 * samples / (n * 2) - 1 >= 16) n *= 2;
  return n;
}

// First singular value of the FRF matrix (outputs × inputs) per line.
Eigen::VectorXd cmif(const signal::FrfSet& f) {
  const Eigen::Index no = Eigen::Index(f.outputs.size()), ni = Eigen::Index(f.inputs.size());
  Eigen::VectorXd out(f.lines());
  Eigen::MatrixXcd H(no, ni);
  for (Eigen::Index k = 0; k < f.lines(); ++k) {
    for (Eigen::Index i = 0; i < ni; ++i)
      for (Eigen::Index o = 0; o < no; ++o) H(o, i) = f.data(k, f.column(o, i));
    out(k) = ni == 1 ? H.col(0).norm() : Eigen::JacobiSVD<Eigen::MatrixXcd>(H).singularValues()(0);
  }
  return out;
}

// The Welch accumulator behind the indicator of output-only fits, fed pieces of the
// responses alone (piece channel j = response j).
signal::WelchAccumulator psd_accumulator(long samples, size_t responses, double fs) {
  signal::WelchOptions w;
  w.segment_length = std::min<long>(auto_segment(samples), samples);
  std::vector<Eigen::Index> idx(responses);
  std::iota(idx.begin(), idx.end(), 0);
  return signal::WelchAccumulator(Eigen::Index(responses), fs, idx, {0}, w);
}
void add_piece(signal::WelchAccumulator& a, const std::vector<std::vector<float>>& x) {
  a.add(signal::ChannelSamples(x));
}

// Sum of the responses' auto spectra (PSD) over the band, the indicator of output-only fits.
void psd_indicator(const signal::WelchAccumulator& accumulator, const std::array<double, 2>& band,
                   FitResult& r) {
  const signal::WelchResult s = accumulator.result();
  std::vector<double> f, v;
  for (Eigen::Index k = 0; k < s.frequency_hz.size(); ++k) {
    if (s.frequency_hz(k) < band[0] || s.frequency_hz(k) > band[1]) continue;
    f.push_back(s.frequency_hz(k));
    v.push_back(s.auto_spectra.row(k).sum());
  }
  r.indicator_frequency_hz = Eigen::Map<Eigen::VectorXd>(f.data(), Eigen::Index(f.size()));
  r.indicator = Eigen::Map<Eigen::VectorXd>(v.data(), Eigen::Index(v.size()));
  r.indicator_name = "sum of the response auto spectra";
  r.averages = s.averages;
}
// The same in a pass of its own over the responses of the window.
void psd_indicator(io::SampleSource& h, const std::vector<int>& responses, double fs,
                   const std::array<double, 2>& band, FitResult& r) {
  signal::WelchAccumulator a = psd_accumulator(long(h.sample_count()), responses.size(), fs);
  io::for_each_piece(h, 0, h.sample_count(), responses, piece_for(h, responses),
                     [&](uint64_t, const std::vector<std::vector<float>>& x) { add_piece(a, x); });
  psd_indicator(a, band, r);
}

// Impulse responses (Markov parameters) of FRFs on the full grid 0..Nyquist by the inverse
// real DFT: h_k = (1/N) Σ_lines c_l Re(H_l e^{j2πlk/N}) with c = 1 at DC and Nyquist, else 2.
std::vector<Eigen::MatrixXd> impulse_responses(const signal::FrfSet& f, long segment, int count) {
  const Eigen::Index no = Eigen::Index(f.outputs.size()), ni = Eigen::Index(f.inputs.size());
  std::vector<Eigen::MatrixXd> out(size_t(count), Eigen::MatrixXd::Zero(no, ni));
  for (Eigen::Index l = 0; l < f.lines(); ++l) {
    const double c = (l == 0 || 2 * l == segment) ? 1.0 : 2.0;
    for (int k = 0; k < count; ++k) {
      const std::complex<double> e =
          std::polar(c / double(segment), 2 * std::numbers::pi * double(l) * k / double(segment));
      for (Eigen::Index i = 0; i < ni; ++i)
        for (Eigen::Index o = 0; o < no; ++o)
          out[size_t(k)](o, i) += (f.data(l, f.column(o, i)) * e).real();
    }
  }
  return out;
}

// rank_limit: the numerical rank of a subspace method's data matrix (0: none); poles that
// only orders beyond it produce fit round-off and are never selected.
void select(const PoleSweep& sweep, const FitOptions& o, const std::vector<Dof>& dofs,
            const std::vector<Dof>& refs, double fs, const std::string& method, FitResult& r,
            int rank_limit = 0) {
  StabilizationOptions st = o.stabilization;
  if (rank_limit > 0 && (st.max_physical_order == 0 || rank_limit < st.max_physical_order))
    st.max_physical_order = rank_limit;
  if (rank_limit > 0 && !sweep.empty() && sweep.back().order > rank_limit)
    r.warnings.push_back("poles of orders above " + std::to_string(rank_limit) +
                         " (the numerical rank) are not selected: they fit round-off");
  st.band_min_hz = r.band_hz[0];
  st.band_max_hz = r.band_hz[1];
  SelectionOptions sel = o.selection;
  sel.method = method;
  sel.dofs = dofs;
  sel.references = refs;
  SelectionResult s = select_modes(sweep, st, sel, fs);
  r.diagram = std::move(s.diagram);
  r.clusters = std::move(s.clusters);
  r.model = o.frequencies_hz.empty()
                ? std::move(s.model)
                : select_modes_at(sweep, r.diagram, o.frequencies_hz, 0.05, sel);
  if (r.model.modes.empty())
    r.warnings.push_back("no mode was found: no cluster of stable poles in " + num(r.band_hz[0]) +
                         "-" + num(r.band_hz[1]) + " Hz (try a wider order range or band)");
}

void quality(const signal::FrfSet& measured, FitResult& r) {
  if (r.model.modes.empty()) return;
  signal::FrfSet syn = synthesize_frfs(r.model, measured.frequency_hz, measured.type);
  const FrfFitQuality q = compare_frfs(measured, syn, r.band_hz);
  r.fit_error_percent = q.total_error_percent;
  r.mean_frac = q.mean_frac;
  r.measured = measured;
  r.synthesized = std::move(syn);
}

// pLSCF over the orders on measured FRFs, stabilization, selection, LSFD shapes and the
// fit quality: the polymax path for FRFs estimated here or read from a file.
void polymax_on_frfs(const signal::FrfSet& frf, const FitOptions& o, double fs,
                     const std::vector<Dof>& ref_dofs, FitResult& r,
                     const std::function<void(double, const std::string&)>& report) {
  // A short segment's grid may start above the band's lower edge (0.25 s segments: 4 Hz
  // lines): fit what the grid covers.
  r.band_hz[0] = std::max(r.band_hz[0], frf.frequency_hz(0));
  r.band_hz[1] = std::min(r.band_hz[1], frf.frequency_hz(frf.lines() - 1));
  r.indicator_frequency_hz = frf.frequency_hz;
  r.indicator = cmif(frf);
  r.indicator_name = "first singular value of the FRF matrix (CMIF)";
  report(0.3, "pLSCF over the orders");
  const auto t1 = Clock::now();
  PlscfOptions po;
  po.band_hz[0] = r.band_hz[0];
  po.band_hz[1] = r.band_hz[1];
  po.min_order = o.min_order > 0 ? o.min_order : 2;
  // Default up to 40, or what the band's lines support (2 per numerator coefficient).
  Eigen::Index band_lines = 0;
  for (Eigen::Index k = 0; k < frf.lines(); ++k)
    band_lines += frf.frequency_hz(k) >= r.band_hz[0] && frf.frequency_hz(k) <= r.band_hz[1];
  po.max_order =
      o.max_order > 0 ? o.max_order : std::max(po.min_order, std::min(40, int(band_lines / 2) - 1));
  if (o.max_order == 0 && po.max_order < 40)
    r.warnings.push_back("orders limited to " + std::to_string(po.max_order) + " by the " +
                         std::to_string(band_lines) +
                         " lines in the band (record longer, or give --segment for a finer grid)");
  r.orders = {po.min_order, po.max_order};
  const PlscfResult pr = plscf(frf, po);
  r.seconds.identification = seconds_since(t1);
  report(0.6, "stabilization and selection");
  const auto t2 = Clock::now();
  select(pr.sweep, o, {}, ref_dofs, fs, "polymax", r);
  r.seconds.selection = seconds_since(t2);
  if (r.model.modes.empty()) return;
  report(0.8, "LSFD mode shapes");
  const auto t3 = Clock::now();
  std::vector<PoleEstimate> poles;
  for (const Mode& m : r.model.modes) poles.push_back({m.pole, {}, m.participation});
  LsfdOptions lo;
  lo.band_hz[0] = r.band_hz[0];
  lo.band_hz[1] = r.band_hz[1];
  LsfdResult lr = lsfd(frf, poles, lo);
  // Keep the selection's uncertainty figures on the LSFD modes.
  for (size_t k = 0; k < lr.model.modes.size() && k < r.model.modes.size(); ++k) {
    lr.model.modes[k].frequency_std_hz = r.model.modes[k].frequency_std_hz;
    lr.model.modes[k].damping_std = r.model.modes[k].damping_std;
    lr.model.modes[k].cluster_size = r.model.modes[k].cluster_size;
  }
  r.model = std::move(lr.model);
  quality(frf, r);
  r.seconds.shapes = seconds_since(t3);
}

}  // namespace

const char* to_string(FitMethod m) {
  switch (m) {
    case FitMethod::kPolymax:
      return "polymax";
    case FitMethod::kSsiCov:
      return "ssi";
    case FitMethod::kEra:
      return "era";
  }
  return "?";
}

FitMethod fit_method_from_string(const std::string& t) {
  if (t == "polymax" || t == "plscf") return FitMethod::kPolymax;
  if (t == "ssi" || t == "ssi-cov") return FitMethod::kSsiCov;
  if (t == "era") return FitMethod::kEra;
  throw std::invalid_argument("method '" + t + "' is not polymax, ssi or era");
}

void FitOptions::validate(double fs, const std::string& run) const {
  if (!std::isfinite(band_hz[0]) || !std::isfinite(band_hz[1]) || band_hz[0] < 0 ||
      (band_hz[1] != 0 && band_hz[1] <= band_hz[0]))
    throw std::invalid_argument("band " + num(band_hz[0]) + "-" + num(band_hz[1]) +
                                " Hz: give 0 <= F1 < F2");
  if (fs > 0 && band_hz[1] >= fs / 2)
    throw std::invalid_argument("band " + num(band_hz[0]) + "-" + num(band_hz[1]) +
                                " Hz exceeds Nyquist " + num(fs / 2) + " Hz" + of_run(run));
  if (min_order < 0 || max_order < 0 || (max_order > 0 && max_order < min_order))
    throw std::invalid_argument("orders " + std::to_string(min_order) + ":" +
                                std::to_string(max_order) + ": give 1 <= N1 <= N2");
  if (!(start_s >= 0) || !(duration_s >= 0))
    throw std::invalid_argument("time window: start and duration must be >= 0 s");
  if (segment_length < 0 || (segment_length > 0 && segment_length < 16))
    throw std::invalid_argument("segment length " + std::to_string(segment_length) +
                                " must be >= 16 samples");
  if (block_rows < 0) throw std::invalid_argument("block rows must be >= 0");
  if (!test_kind.empty()) data::validate_test_kind(test_kind, "test kind");
  for (double f : frequencies_hz)
    if (!(f > 0) || !std::isfinite(f))
      throw std::invalid_argument("frequency " + num(f) + " Hz must be > 0");
  stabilization.validate(fs);
  selection.validate();
}

FitResult fit_modes(io::SampleSource& source, const FitOptions& o, const std::string& run,
                    const FitProgress& progress) {
  const auto t_all = Clock::now();
  auto report = [&](double f, const std::string& stage) {
    if (progress) progress(f, stage);
  };
  if (source.spec().channels.empty() || source.sample_count() == 0)
    throw std::invalid_argument("no samples to fit" + of_run(run));
  const double fs = source.spec().sample_rate_hz();
  o.validate(fs, run);
  FitWindow h(source, o, run);
  FitResult r;
  r.method = o.method;
  r.sample_rate_hz = fs;
  r.samples_used = long(h.sample_count());
  r.band_hz = {o.band_hz[0], o.band_hz[1] > 0 ? o.band_hz[1] : 0.4 * fs};
  std::vector<int> refs, resp;
  for (size_t c = 0; c < h.spec().channels.size(); ++c) {
    if (h.spec().channels[c].kind == ChannelKind::kForce)
      refs.push_back(int(c));
    else if (is_response(h.spec().channels[c].kind))
      resp.push_back(int(c));
  }
  if (resp.empty())
    throw std::invalid_argument("no acceleration, velocity or displacement channel" + of_run(run));
  for (int c : resp)
    r.response_channels.push_back(int(o.channels.empty() ? c : o.channels[size_t(c)]));
  std::vector<Dof> resp_dofs, ref_dofs;
  for (int c : resp) resp_dofs.push_back(dof_of(h.spec().channels[size_t(c)]));
  for (int c : refs) ref_dofs.push_back(dof_of(h.spec().channels[size_t(c)]));

  // What the state-space methods (SSI-COV, ERA) share after their sweep: their warnings,
  // the stabilization and selection, and the summed auto spectra as the indicator.
  auto select_from_sweep = [&](const PoleSweep& sweep, const std::vector<std::string>& warnings,
                               Clock::time_point t_identification,
                               const std::vector<Dof>& references, const std::string& method,
                               int numerical_rank, const signal::WelchAccumulator* psd = nullptr) {
    r.warnings.insert(r.warnings.end(), warnings.begin(), warnings.end());
    r.seconds.identification = seconds_since(t_identification);
    report(0.6, "stabilization and selection");
    const auto t = Clock::now();
    select(sweep, o, resp_dofs, references, fs, method, r, numerical_rank);
    r.seconds.selection = seconds_since(t);
    if (psd)
      psd_indicator(*psd, r.band_hz, r);
    else
      psd_indicator(h, resp, fs, r.band_hz, r);
  };
  const std::string& test_kind = o.test_kind.empty() ? h.spec().test_kind : o.test_kind;
  // A response-only record fitted by ERA is a free decay unless its kind says otherwise
  // (UFF files do not say; a random, sine or ambient test without force needs SSI).
  const bool forced_kind = test_kind == "random" || test_kind == "impact" || test_kind == "sine" ||
                           test_kind == "ambient";
  const bool free_decay =
      test_kind == "free_decay" || (o.method == FitMethod::kEra && refs.empty() && !forced_kind);
  if (free_decay && test_kind != "free_decay")
    r.warnings.push_back("no force channel" + of_run(run) +
                         ": fitted as a free decay from the release on (test kind '" +
                         (test_kind.empty() ? std::string("unknown") : test_kind) +
                         "'; say --test-kind to change it)");
  // The first force channel's peak, for the FRF methods: an impact test's hits, and its
  // crest factor says impact when the test kind does not (one pass over that channel).
  const bool from_frfs = o.method != FitMethod::kSsiCov && !free_decay;
  const ChannelPeaks force = from_frfs && !refs.empty() ? peaks(h, {refs[0]}) : ChannelPeaks{};
  const bool impact = from_frfs && !refs.empty() &&
                      (test_kind == "impact" || crest_factor(force.peak[0], force.rms[0]) > 8);
  // Progress of a pass over the samples, within [from, to] of the whole fit.
  auto reading = [&](double from, double to, const std::string& stage) {
    return [=, &report](double f) { report(from + (to - from) * f, stage); };
  };
  if (o.method == FitMethod::kPolymax || (o.method == FitMethod::kEra && !free_decay)) {
    if (refs.empty())
      throw std::invalid_argument(
          std::string(o.method == FitMethod::kPolymax ? "polymax" : "era on FRFs") +
          " needs a force channel and" + (run.empty() ? std::string(" the data") : " run " + run) +
          " has none (output-only data: use --method ssi" +
          (o.method == FitMethod::kEra ? ", or --test-kind free_decay for a free decay" : "") +
          ")");
    if (free_decay && o.method == FitMethod::kPolymax)
      throw std::invalid_argument(
          "run" + (run.empty() ? std::string() : " " + run) +
          " is a free decay: the force is a release, not an excitation (use --method era)");
    for (int c : refs)
      r.reference_channels.push_back(int(o.channels.empty() ? c : o.channels[size_t(c)]));
    // FRFs by H1.
    report(0.05, "estimating FRFs (H1)");
    const auto t0 = Clock::now();
    signal::FrfOptions fo;
    fo.reference_channels.assign(refs.begin(), refs.end());
    fo.response_channels.assign(resp.begin(), resp.end());
    long first = 0;
    if (impact) {
      // One segment per hit: from just before a hit to just before the next, rectangular
      // windows (the responses decay within the segment).
      const std::vector<long> hits = find_hits(h, refs[0], force.peak[0], fs);
      long spacing = long(h.sample_count());
      if (hits.size() >= 2) {
        std::vector<long> d;
        for (size_t i = 1; i < hits.size(); ++i) d.push_back(hits[i] - hits[i - 1]);
        std::nth_element(d.begin(), d.begin() + long(d.size() / 2), d.end());
        spacing = d[d.size() / 2];
      }
      const long pre = std::max(2L, spacing / 50);
      first = hits.empty() ? 0 : std::max(0L, hits[0] - pre);
      fo.welch.segment_length = o.segment_length > 0
                                    ? o.segment_length
                                    : std::min(spacing, long(h.sample_count()) - first);
      fo.welch.overlap = 0;
      fo.welch.window.type = signal::WindowType::kRectangular;
    } else {
      fo.welch.segment_length =
          o.segment_length > 0 ? o.segment_length : auto_segment(long(h.sample_count()));
      fo.welch.overlap = 0.5;
    }
    const long usable = long(h.sample_count()) - first;
    const long need =
        impact ? fo.welch.segment_length : 5 * fo.welch.segment_length / 2;  // 4 averages at 50 %
    if (usable < need)
      throw std::invalid_argument(std::to_string(usable) + " samples" + of_run(run) +
                                  " are too few for segments of " +
                                  std::to_string(fo.welch.segment_length) + " (" +
                                  (impact ? "one hit" : "at least 4 averages") +
                                  "); record longer or give a shorter --segment");
    if (o.method == FitMethod::kPolymax) {
      fo.min_frequency_hz = r.band_hz[0];
      fo.max_frequency_hz = r.band_hz[1];
    }
    const signal::FrfEstimate est = signal::estimate_frf_run(
        h, fo, uint64_t(first), 0, reading(0.05, 0.25, "estimating FRFs (H1)"));
    r.averages = est.averages;
    if (!impact && est.averages < 4)
      throw std::invalid_argument("only " + std::to_string(est.averages) + " averages" +
                                  of_run(run) + ": too few for an FRF estimate (need 4)");
    r.seconds.estimation = seconds_since(t0);
    r.segment_length = fo.welch.segment_length;
    r.segment_reason = o.segment_length > 0 ? "given"
                       : impact             ? "the spacing of the hits"
                                            : "at least 16 averages";
    if (o.method == FitMethod::kPolymax) {
      const FitResult before = r;
      polymax_on_frfs(est.frf, o, fs, ref_dofs, r, report);
      // The sharpest selected mode's half-power band 2ζf, Hz.
      auto sharpest = [](const FitResult& fr) {
        double bw = INFINITY, f = 0;
        for (const Mode& m : fr.model.modes)
          if (m.damping_ratio > 0 && 2 * m.damping_ratio * m.frequency_hz < bw)
            bw = 2 * m.damping_ratio * m.frequency_hz, f = m.frequency_hz;
        return std::pair(bw, f);
      };
      // Too coarse a grid for the damping: segments long enough for kMinHalfPowerLines
      // lines across the sharpest mode's band (a multiple of 256 samples), as far as
      // kMinAutomaticAverages averages allow; again with the new estimate, since a coarse
      // grid's ζ is biased high and so understates the length needed (3 passes at most).
      const long longest =
          std::max(fo.welch.segment_length,
                   2 * usable / (kMinAutomaticAverages + 1) / 256 * 256);  // K = 2N/n - 1
      const long first_segment = r.segment_length;
      for (int pass = 0; pass < 3 && !impact && o.segment_length == 0; ++pass) {
        const auto [bw, f_sharp] = sharpest(r);
        const double lines = bw / r.frequency_resolution_hz();
        if (!std::isfinite(bw) || lines >= kMinHalfPowerLines) break;
        const long needed = long(std::ceil(kMinHalfPowerLines * fs / bw / 256)) * 256;
        const long seg = std::min(needed, longest);
        if (seg <= fo.welch.segment_length) break;
        report(0.05, "re-estimating FRFs with segments of " + std::to_string(seg) + " samples");
        const auto t2 = Clock::now();
        fo.welch.segment_length = seg;
        const signal::FrfEstimate finer = signal::estimate_frf_run(
            h, fo, uint64_t(first), 0,
            reading(0.05, 0.25, "re-estimating FRFs with segments of " + std::to_string(seg)));
        const double estimation = r.seconds.estimation + seconds_since(t2);
        std::ostringstream why;
        why.precision(3);
        why << "lengthened from " << first_segment << " samples: a first pass's mode at " << f_sharp
            << " Hz spanned " << lines << " lines per half-power band (" << kMinHalfPowerLines
            << " keep the leakage bias of its damping under 1 %)";
        r = before;
        r.seconds.estimation = estimation;
        r.averages = finer.averages;
        r.segment_length = seg;
        r.segment_reason = why.str();
        polymax_on_frfs(finer.frf, o, fs, ref_dofs, r, report);
      }
      const auto [bw_final, f_final] = sharpest(r);
      if (std::isfinite(bw_final) && bw_final / r.frequency_resolution_hz() < kMinHalfPowerLines) {
        // What would resolve it: segments giving kMinHalfPowerLines lines, 6 averages of them.
        const double segment_s = kMinHalfPowerLines / bw_final;
        const double need_s = segment_s * (kMinAutomaticAverages + 1) / 2;
        std::ostringstream w;
        w.precision(3);
        w << "the damping of the mode at " << f_final << " Hz rests on "
          << bw_final / r.frequency_resolution_hz() << " lines per half-power band (line spacing "
          << r.frequency_resolution_hz() << " Hz): window leakage biases it high; "
          << kMinHalfPowerLines << " lines need segments of " << segment_s << " s, and "
          << kMinAutomaticAverages << " averages of them a record of " << need_s
          << " s (this one has " << double(usable) / fs << " s)"
          << (o.segment_length > 0 ? "; or give a longer --segment" : "");
        r.warnings.push_back(w.str());
      }
    } else {
      // ERA on the impulse responses of the full-band FRFs.
      report(0.3, "ERA on the FRFs' impulse responses");
      const auto t1 = Clock::now();
      EraOptions eo;
      eo.block_rows = o.block_rows > 0 ? o.block_rows : 40;
      eo.block_columns = eo.block_rows;
      eo.min_order = o.min_order > 0 ? o.min_order : 2;
      eo.max_order = o.max_order > 0
                         ? o.max_order
                         : std::min(80, int(std::min(resp.size(), refs.size())) * eo.block_rows);
      r.orders = {eo.min_order, eo.max_order};
      const int count = eo.first_sample + eo.block_rows + eo.block_columns + 1;
      const EraResult er = era(impulse_responses(est.frf, fo.welch.segment_length, count), fs, eo);
      select_from_sweep(er.sweep, er.warnings, t1, ref_dofs, "era", er.numerical_rank);
      r.averages = est.averages;  // of the FRFs, not of the indicator's spectra
    }
  } else if (o.method == FitMethod::kSsiCov) {
    report(0.05, "output correlations and SSI-COV");
    const auto t1 = Clock::now();
    SsiCovOptions so;
    so.block_rows = o.block_rows > 0 ? o.block_rows : 40;
    so.min_order = o.min_order > 0 ? o.min_order : 2;
    so.max_order = o.max_order > 0 ? o.max_order : std::min(80, so.block_rows * int(resp.size()));
    r.orders = {so.min_order, so.max_order};
    // One pass: the correlations and the indicator's spectra, piece by piece.
    const long n = long(h.sample_count());
    check_ssi_cov_data(so, n, int(resp.size()), int(resp.size()));
    CorrelationOptions co;
    co.max_lag = 2 * so.block_rows - 1;
    co.reference_channels = so.reference_channels;
    co.remove_mean = so.remove_mean;
    co.method = so.correlation_method;
    co.validate(int(resp.size()), n);
    CorrelationAccumulator correlations(int(resp.size()), co);
    signal::WelchAccumulator psd = psd_accumulator(n, resp.size(), fs);
    std::vector<const float*> columns(resp.size());
    io::for_each_piece(
        h, 0, uint64_t(n), resp, piece_for(h, resp),
        [&](uint64_t, const std::vector<std::vector<float>>& x) {
          for (size_t j = 0; j < x.size(); ++j) columns[j] = x[j].data();
          correlations.add(columns, long(x[0].size()));
          add_piece(psd, x);
        },
        reading(0.05, 0.3, "output correlations"));
    const double t_correlations = seconds_since(t1);
    SsiCovResult sr = ssi_cov(correlations.result(), fs, so);
    sr.seconds.correlations = t_correlations;
    select_from_sweep(sr.sweep, sr.warnings, t1, {}, "ssi-cov", sr.numerical_rank, &psd);
  } else {
    // ERA on a free decay: the records from the release on.
    report(0.05, "ERA on the free decay");
    const auto t1 = Clock::now();
    // The release: the first sample where a response reaches half its peak.
    const long n = long(h.sample_count());
    const ChannelPeaks response = peaks(h, resp);
    long release = n;
    {
      std::vector<std::vector<float>> x;
      const uint64_t piece = piece_for(h, resp);
      std::vector<bool> found(resp.size(), false);
      for (uint64_t pos = 0; pos < uint64_t(n) && std::count(found.begin(), found.end(), false) > 0;
           pos += piece) {
        h.read(pos, std::min<uint64_t>(piece, uint64_t(n) - pos), resp, x);
        for (size_t j = 0; j < resp.size(); ++j)
          for (size_t i = 0; i < x[j].size() && !found[j]; ++i)
            if (std::abs(x[j][i]) >= 0.5f * response.peak[j]) {
              release = std::min(release, long(pos + i));
              found[j] = true;
            }
      }
    }
    release = std::max(0L, release - 1);
    EraOptions eo;
    eo.block_rows = o.block_rows > 0 ? o.block_rows : 40;
    // ERA reads Markov parameters first_sample .. first_sample + rows + columns (columns at
    // most 4 × rows): the decay beyond is not read, so not kept.
    const long rows = std::min(n - release, long(eo.first_sample) + 5L * eo.block_rows + 2);
    Eigen::MatrixXd rec(rows, long(resp.size()));
    {
      std::vector<std::vector<float>> x;
      h.read(uint64_t(release), uint64_t(rows), resp, x);
      for (size_t j = 0; j < resp.size(); ++j)
        for (long i = 0; i < rows; ++i) rec(i, long(j)) = x[j][size_t(i)];
    }
    eo.block_columns =
        std::max(1, int(std::min<long>(4 * eo.block_rows, (rec.rows() - eo.block_rows - 2))));
    eo.min_order = o.min_order > 0 ? o.min_order : 2;
    eo.max_order = o.max_order > 0 ? o.max_order : std::min(80, eo.block_rows * int(resp.size()));
    r.orders = {eo.min_order, eo.max_order};
    const EraResult er = era(free_decay_markov({rec}), fs, eo);
    select_from_sweep(er.sweep, er.warnings, t1, {}, "era", er.numerical_rank);
  }
  r.model.method = to_string(o.method);
  r.model.band_hz[0] = r.band_hz[0];
  r.model.band_hz[1] = r.band_hz[1];
  if (r.model.dofs.empty()) r.model.dofs = resp_dofs;
  if (r.model.references.empty() && o.method == FitMethod::kPolymax) r.model.references = ref_dofs;
  r.seconds.total = seconds_since(t_all);
  report(1.0, "done");
  return r;
}

FitResult fit_modes(const io::TimeHistory& history, const FitOptions& o, const std::string& run,
                    const FitProgress& progress) {
  if (history.spec.channels.empty() || history.sample_count() == 0)
    throw std::invalid_argument("no samples to fit" + of_run(run));
  io::TimeHistorySource source(history);
  return fit_modes(source, o, run, progress);
}

FitResult fit_frfs(const signal::FrfSet& frf, const FitOptions& o, const std::string& source,
                   const FitProgress& progress) {
  const auto t_all = Clock::now();
  auto report = [&](double f, const std::string& stage) {
    if (progress) progress(f, stage);
  };
  if (o.method != FitMethod::kPolymax)
    throw std::invalid_argument(source + ": measured FRFs are fitted by polymax, not " +
                                to_string(o.method) + " (ssi and era need time histories)");
  if (frf.lines() < 2 || frf.inputs.empty() || frf.outputs.empty())
    throw std::invalid_argument(source + ": no FRFs to fit");
  const double f_max = frf.frequency_hz(frf.lines() - 1), f_min = frf.frequency_hz(0);
  // The grid's last line stands in for Nyquist: a band beyond it cannot be fitted.
  o.validate(0, source);
  if (o.band_hz[1] > f_max || (o.band_hz[1] > 0 && o.band_hz[0] < f_min))
    throw std::invalid_argument("band " + num(o.band_hz[0]) + "-" + num(o.band_hz[1]) +
                                " Hz lies outside the FRFs' " + num(f_min) + "-" + num(f_max) +
                                " Hz of " + source);
  FitResult r;
  r.method = o.method;
  r.band_hz = {o.band_hz[1] > 0 ? o.band_hz[0] : std::max(o.band_hz[0], f_min),
               o.band_hz[1] > 0 ? o.band_hz[1] : f_max};
  r.averages = frf.averages;
  polymax_on_frfs(frf, o, 2 * f_max, frf.inputs, r, report);
  r.model.method = to_string(o.method);
  r.model.band_hz[0] = r.band_hz[0];
  r.model.band_hz[1] = r.band_hz[1];
  if (r.model.dofs.empty()) r.model.dofs = frf.outputs;
  if (r.model.references.empty()) r.model.references = frf.inputs;
  r.seconds.total = seconds_since(t_all);
  report(1.0, "done");
  return r;
}

nlohmann::json fit_result_json(const FitResult& r, bool include_frfs, const std::string& run_id) {
  using nlohmann::json;
  json modes = json::array();
  for (size_t k = 0; k < r.model.modes.size(); ++k) {
    const Mode& m = r.model.modes[k];
    json shape = json::array();
    for (Eigen::Index i = 0; i < m.shape.size() && size_t(i) < r.model.dofs.size(); ++i)
      shape.push_back({{"node", r.model.dofs[size_t(i)].node},
                       {"direction", r.model.dofs[size_t(i)].direction},
                       {"re", m.shape(i).real()},
                       {"im", m.shape(i).imag()}});
    json part = json::array();
    for (Eigen::Index i = 0; i < m.participation.size(); ++i)
      part.push_back({{"re", m.participation(i).real()}, {"im", m.participation(i).imag()}});
    json jm{{"mode", k + 1},
            {"frequency_hz", m.frequency_hz},
            {"damping_ratio", m.damping_ratio},
            {"mpc", io::finite_or_null(m.mpc)},
            {"mpd", io::finite_or_null(m.mpd)},
            {"frequency_std_hz", io::finite_or_null(m.frequency_std_hz)},
            {"damping_std", io::finite_or_null(m.damping_std)},
            {"cluster_size", m.cluster_size},
            {"pole", {{"re", m.pole.real()}, {"im", m.pole.imag()}}},
            {"mass_normalised", m.mass_normalised},
            {"shape", shape},
            {"participation", part}};
    if (m.modal_mass) jm["modal_mass"] = *m.modal_mass;
    jm["half_power_lines"] =
        r.frequency_resolution_hz() > 0
            ? json(2 * m.damping_ratio * m.frequency_hz / r.frequency_resolution_hz())
            : json(nullptr);
    modes.push_back(jm);
  }
  json poles = json::array();
  for (const auto& p : r.diagram.poles)
    poles.push_back({{"order", p.order},
                     {"frequency_hz", p.frequency_hz},
                     {"damping_ratio", p.damping_ratio},
                     {"status", int(p.status)},
                     {"physical", p.physical},
                     {"selected", p.selected}});
  json out{
      {"modes", modes},
      {"method", to_string(r.method)},
      {"band_hz", {r.band_hz[0], r.band_hz[1]}},
      {"orders", {r.orders[0], r.orders[1]}},
      {"sample_rate_hz", r.sample_rate_hz},
      {"samples_used", r.samples_used},
      {"averages", r.averages},
      {"segment",
       {{"length", r.segment_length},
        {"frequency_resolution_hz",
         r.frequency_resolution_hz() > 0 ? json(r.frequency_resolution_hz()) : json(nullptr)},
        {"reason", r.segment_reason}}},
      {"response_channels", r.response_channels},
      {"reference_channels", r.reference_channels},
      {"fit_error_percent", r.fit_error_percent >= 0 ? json(r.fit_error_percent) : json(nullptr)},
      {"mean_frac", r.mean_frac >= 0 ? json(r.mean_frac) : json(nullptr)},
      {"stabilization",
       {{"status_names", {"new", "stable frequency", "stable frequency+damping", "stable"}},
        {"poles", poles}}},
      {"indicator",
       {{"name", r.indicator_name},
        {"frequency_hz",
         std::vector<double>(r.indicator_frequency_hz.data(),
                             r.indicator_frequency_hz.data() + r.indicator_frequency_hz.size())},
        {"value",
         std::vector<double>(r.indicator.data(), r.indicator.data() + r.indicator.size())}}},
      {"warnings", r.warnings},
      {"seconds",
       {{"estimation", r.seconds.estimation},
        {"identification", r.seconds.identification},
        {"selection", r.seconds.selection},
        {"shapes", r.seconds.shapes},
        {"total", r.seconds.total}}}};
  if (include_frfs && r.measured && r.synthesized) {
    // Magnitudes of every FRF column, measured and synthesized, for the fit plot.
    json cols = json::array();
    const auto& m = *r.measured;
    for (Eigen::Index c = 0; c < m.data.cols(); ++c) {
      const auto o = size_t(c % Eigen::Index(m.outputs.size())),
                 i = size_t(c / Eigen::Index(m.outputs.size()));
      std::vector<double> mm(size_t(m.lines())), ss(size_t(m.lines()));
      for (Eigen::Index k = 0; k < m.lines(); ++k) {
        mm[size_t(k)] = std::abs(m.data(k, c));
        ss[size_t(k)] = std::abs(r.synthesized->data(k, c));
      }
      cols.push_back(
          {{"output", {{"node", m.outputs[o].node}, {"direction", m.outputs[o].direction}}},
           {"input", {{"node", m.inputs[i].node}, {"direction", m.inputs[i].direction}}},
           {"measured", mm},
           {"synthesized", ss}});
    }
    out["frfs"] = {{"frequency_hz",
                    std::vector<double>(m.frequency_hz.data(), m.frequency_hz.data() + m.lines())},
                   {"columns", cols}};
  }
  if (!run_id.empty()) out["run_id"] = run_id;
  return out;
}

FitOptions fit_options_from_json(const nlohmann::json& b) {
  using nlohmann::json;
  if (!b.is_object()) throw std::invalid_argument("fit request: the body is not a JSON object");
  FitOptions o;
  auto get = [&](const char* key, auto& into) {
    if (!b.contains(key) || b[key].is_null()) return;
    try {
      b[key].get_to(into);
    } catch (const json::exception&) {
      throw std::invalid_argument(std::string("fit request: '") + key + "' has the wrong type (" +
                                  b[key].dump() + ")");
    }
  };
  std::string method = "polymax";
  get("method", method);
  o.method = fit_method_from_string(method);
  std::vector<double> band;
  get("band_hz", band);
  if (!band.empty()) {
    if (band.size() != 2) throw std::invalid_argument("fit request: 'band_hz' must be [F1, F2]");
    o.band_hz = {band[0], band[1]};
  }
  std::vector<int> orders;
  get("orders", orders);
  if (!orders.empty()) {
    if (orders.size() != 2) throw std::invalid_argument("fit request: 'orders' must be [N1, N2]");
    o.min_order = orders[0];
    o.max_order = orders[1];
  }
  get("channels", o.channels);
  get("start_s", o.start_s);
  get("duration_s", o.duration_s);
  get("segment_length", o.segment_length);
  get("block_rows", o.block_rows);
  get("frequencies_hz", o.frequencies_hz);
  get("test_kind", o.test_kind);
  o.validate();
  return o;
}

}  // namespace modalab::core::modal
