// Welch's averaged modified periodogram: P. D. Welch, "The use of fast Fourier transform for
// the estimation of power spectra", IEEE Trans. Audio Electroacoust. 15 (1967) 70-73;
// one-sided density scaling as Bendat and Piersol, "Random Data" (4th ed.), Eq. 11.102,
// and Heinzel et al. (2002), section 9 (S2 normalisation). Real FFT: FFTW3 r2c.
#include "core/signal/spectra.h"

#include <fftw3.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <string>

#include "core/detail/check.h"

namespace modalab::core::signal {
namespace {

using detail::precise;

struct FftwFree {
  void operator()(void* p) const { fftw_free(p); }
};
template <class T>
using FftwBuffer = std::unique_ptr<T[], FftwFree>;

// One FFTW r2c plan per length, made once (FFTW_MEASURE: a few ms the first time, then
// the fastest algorithm for every later call) and shared: fftw_execute_dft_r2c is
// thread-safe, the planner is not, hence the mutex. Plans live until the process exits.
// Executed on new arrays, which must be fftw_malloc'd so their alignment matches.
fftw_plan r2c_plan(int n) {
  static std::mutex mutex;
  static std::map<int, fftw_plan> plans;
  std::lock_guard lock(mutex);
  auto it = plans.find(n);
  if (it != plans.end()) return it->second;
  FftwBuffer<double> in(fftw_alloc_real(size_t(n)));
  FftwBuffer<fftw_complex> out(fftw_alloc_complex(size_t(n / 2 + 1)));
  fftw_plan plan = fftw_plan_dft_r2c_1d(n, in.get(), out.get(), FFTW_MEASURE);
  if (!plan)
    throw std::runtime_error("FFTW could not plan a real FFT of length " + std::to_string(n));
  plans.emplace(n, plan);
  return plan;
}

}  // namespace

ChannelSamples::ChannelSamples(const std::vector<std::vector<float>>& channels) {
  data_.reserve(channels.size());
  samples_ = channels.empty() ? 0 : Eigen::Index(channels[0].size());
  for (size_t c = 0; c < channels.size(); ++c) {
    if (Eigen::Index(channels[c].size()) != samples_)
      throw std::invalid_argument("channel " + std::to_string(c) + " has " +
                                  std::to_string(channels[c].size()) + " samples, channel 0 has " +
                                  std::to_string(samples_));
    data_.push_back(channels[c].data());
  }
}

ChannelSamples::ChannelSamples(const Eigen::Ref<const RowMajorMatrixXf>& channels)
    : ChannelSamples(channels.data(), channels.rows(), channels.cols(), channels.outerStride()) {}

ChannelSamples::ChannelSamples(std::vector<const float*> channels, Eigen::Index samples)
    : data_(std::move(channels)), samples_(samples) {}

ChannelSamples::ChannelSamples(const float* data, Eigen::Index count, Eigen::Index samples,
                               Eigen::Index stride)
    : samples_(samples) {
  if (count < 0 || samples < 0 || (count > 1 && stride < samples))
    throw std::invalid_argument("ChannelSamples: " + std::to_string(count) + " channels of " +
                                std::to_string(samples) + " samples with stride " +
                                std::to_string(stride));
  for (Eigen::Index c = 0; c < count; ++c) data_.push_back(data + c * stride);
}

void WelchOptions::validate() const {
  if (segment_length < 2)
    throw std::invalid_argument("WelchOptions::segment_length = " + std::to_string(segment_length) +
                                ": must be >= 2 samples");
  if (segment_length > (Eigen::Index(1) << 30))
    throw std::invalid_argument("WelchOptions::segment_length = " + std::to_string(segment_length) +
                                ": larger than 2^30 samples");
  if (!std::isfinite(overlap) || overlap < 0 || overlap >= 1)
    throw std::invalid_argument("WelchOptions::overlap = " + precise(overlap) +
                                ": must be in [0, 1) (a fraction of the segment)");
  window.validate();
}

Eigen::Index WelchResult::auto_index(Eigen::Index c) const {
  auto it = std::find(channels.begin(), channels.end(), c);
  return it == channels.end() ? -1 : Eigen::Index(it - channels.begin());
}

struct WelchAccumulator::State {
  Eigen::Index channels = 0;  // of every piece
  double fs = 0;
  WelchOptions options;
  WelchResult r;  // the fields that do not depend on the data, and the running sums
  Eigen::VectorXd common;
  std::vector<Eigen::VectorXd> own;  // per used channel, empty when the common one applies
  std::vector<std::pair<Eigen::Index, Eigen::Index>> pairs;  // (row, col) positions in r.channels
  Eigen::Index n = 0, lines = 0, ld = 0;
  FftwBuffer<double> in;
  FftwBuffer<fftw_complex> spectra;
  fftw_plan plan = nullptr;
  // Samples [pending_first, seen) of every used channel: what the next segment needs of
  // the pieces already added.
  std::vector<std::vector<float>> pending;
  Eigen::Index pending_first = 0, seen = 0, next = 0;  // next: the next segment's first sample
  Eigen::Index message_offset = 0;                     // added to sample indices in messages
};

WelchAccumulator::WelchAccumulator(Eigen::Index channels, double sample_rate_hz,
                                   const std::vector<Eigen::Index>& rows,
                                   const std::vector<Eigen::Index>& cols,
                                   const WelchOptions& options,
                                   const std::vector<std::optional<WindowOptions>>& channel_windows)
    : state_(std::make_unique<State>()) {
  options.validate();
  if (!std::isfinite(sample_rate_hz) || sample_rate_hz <= 0)
    throw std::invalid_argument("welch_spectra: sample_rate_hz = " + precise(sample_rate_hz) +
                                ": must be > 0");
  if (rows.empty() || cols.empty())
    throw std::invalid_argument("welch_spectra: no channel pairs requested (rows " +
                                std::to_string(rows.size()) + ", cols " +
                                std::to_string(cols.size()) + ")");
  for (const auto* list : {&rows, &cols})
    for (Eigen::Index c : *list)
      if (c < 0 || c >= channels)
        throw std::invalid_argument("welch_spectra: channel index " + std::to_string(c) +
                                    " is not one of the " + std::to_string(channels) + " channels");
  if (!channel_windows.empty() && Eigen::Index(channel_windows.size()) != channels)
    throw std::invalid_argument("welch_spectra: " + std::to_string(channel_windows.size()) +
                                " channel windows for " + std::to_string(channels) + " channels");
  State& s = *state_;
  s.channels = channels;
  s.fs = sample_rate_hz;
  s.options = options;
  WelchResult& r = s.r;
  const Eigen::Index n = s.n = options.segment_length;
  r.rows = rows;
  r.cols = cols;
  for (const auto* list : {&rows, &cols})
    for (Eigen::Index c : *list)
      if (std::find(r.channels.begin(), r.channels.end(), c) == r.channels.end())
        r.channels.push_back(c);
  const Eigen::Index used = Eigen::Index(r.channels.size());

  // Windows: the common one, and any per-channel replacement.
  s.common = make_window(options.window, n, sample_rate_hz);
  r.window = window_scaling(s.common);
  s.own.resize(size_t(used));
  if (!channel_windows.empty())
    for (Eigen::Index u = 0; u < used; ++u)
      if (const auto& w = channel_windows[size_t(r.channels[size_t(u)])])
        s.own[size_t(u)] = make_window(*w, n, sample_rate_hz);

  s.lines = n / 2 + 1;
  r.step = std::max<Eigen::Index>(1, n - Eigen::Index(std::llround(options.overlap * double(n))));
  r.segment_length = n;
  r.effective_overlap = 1.0 - double(r.step) / double(n);
  r.frequency_resolution_hz = sample_rate_hz / double(n);
  r.enbw_hz = r.window.enbw_hz(sample_rate_hz);
  r.frequency_hz =
      Eigen::VectorXd::LinSpaced(s.lines, 0, double(s.lines - 1)) * r.frequency_resolution_hz;

  // Spectra of one segment of every used channel, one column each; columns start on
  // 64-byte boundaries (ld a multiple of 4 complex) so every column has the alignment of
  // the planning arrays.
  s.ld = (s.lines + 3) / 4 * 4;
  s.in.reset(fftw_alloc_real(size_t(n)));
  s.spectra.reset(fftw_alloc_complex(size_t(s.ld * used)));
  if (!s.in || !s.spectra) throw std::bad_alloc();
  s.plan = r2c_plan(int(n));

  for (Eigen::Index c : cols)
    for (Eigen::Index rr : rows) s.pairs.emplace_back(r.auto_index(rr), r.auto_index(c));
  r.cross = Eigen::MatrixXcd::Zero(s.lines, Eigen::Index(s.pairs.size()));
  r.auto_spectra = Eigen::MatrixXd::Zero(s.lines, used);
  s.pending.resize(size_t(used));
}

WelchAccumulator::~WelchAccumulator() = default;
WelchAccumulator::WelchAccumulator(WelchAccumulator&&) noexcept = default;
WelchAccumulator& WelchAccumulator::operator=(WelchAccumulator&&) noexcept = default;

Eigen::Index WelchAccumulator::samples() const { return state_->seen; }
void WelchAccumulator::count_samples_from(Eigen::Index first) { state_->message_offset = first; }
int WelchAccumulator::segments() const { return state_->r.averages; }

void WelchAccumulator::add(const ChannelSamples& x) {
  State& s = *state_;
  WelchResult& r = s.r;
  if (x.channels() != s.channels)
    throw std::invalid_argument("welch_spectra: a piece of " + std::to_string(x.channels()) +
                                " channels, " + std::to_string(s.channels) + " expected");
  const Eigen::Index n = s.n, used = Eigen::Index(r.channels.size()), length = x.samples();
  const Eigen::Index end = s.seen + length;
  // Sample g (counted from the first add) of used channel u: kept from earlier pieces, or in x.
  auto at = [&](Eigen::Index u, Eigen::Index g) {
    return g < s.seen ? s.pending[size_t(u)][size_t(g - s.pending_first)]
                      : x.channel(r.channels[size_t(u)])[g - s.seen];
  };
  Eigen::Map<const Eigen::MatrixXcd, 0, Eigen::OuterStride<>> S(
      reinterpret_cast<const std::complex<double>*>(s.spectra.get()), s.lines, used,
      Eigen::OuterStride<>(s.ld));
  for (; s.next + n <= end; s.next += r.step) {
    const Eigen::Index start = s.next;
    for (Eigen::Index u = 0; u < used; ++u) {
      const double* w = s.own[size_t(u)].size() ? s.own[size_t(u)].data() : s.common.data();
      double* b = s.in.get();
      // The part of the segment kept from earlier pieces, then the part in x.
      Eigen::Index i = 0;
      for (; i < n && start + i < s.seen; ++i) b[i] = w[i] * double(at(u, start + i));
      if (i < n) {
        const float* p = x.channel(r.channels[size_t(u)]) + (start + i - s.seen);
        for (Eigen::Index k = 0; i < n; ++i, ++k) b[i] = w[i] * double(p[k]);
      }
      fftw_complex* out = s.spectra.get() + u * s.ld;
      fftw_execute_dft_r2c(s.plan, b, out);
      // A NaN or Inf sample makes the 0 Hz bin (Σ w x, with 0 · Inf = NaN) non-finite: one
      // test per segment instead of one per sample. Then find the sample to name it.
      if (!std::isfinite(out[0][0])) {
        for (Eigen::Index k = 0; k < n; ++k)
          if (!std::isfinite(at(u, start + k)))
            throw std::invalid_argument("channel " + std::to_string(r.channels[size_t(u)]) +
                                        ": sample " + std::to_string(s.message_offset + start + k) +
                                        " is " + precise(double(at(u, start + k))));
        throw std::invalid_argument("channel " + std::to_string(r.channels[size_t(u)]) +
                                    ": spectrum of the segment at sample " +
                                    std::to_string(s.message_offset + start) + " is not finite");
      }
    }
    for (size_t q = 0; q < s.pairs.size(); ++q)
      r.cross.col(Eigen::Index(q)).noalias() +=
          S.col(s.pairs[q].first).conjugate().cwiseProduct(S.col(s.pairs[q].second));
    for (Eigen::Index u = 0; u < used; ++u) r.auto_spectra.col(u) += S.col(u).cwiseAbs2();
    ++r.averages;
  }
  // Keep what the next segment needs: samples [next, end), fewer than n.
  const Eigen::Index keep_first = std::min(s.next, end);
  for (Eigen::Index u = 0; u < used; ++u) {
    std::vector<float> kept(size_t(end - keep_first));
    for (Eigen::Index g = keep_first; g < end; ++g) kept[size_t(g - keep_first)] = at(u, g);
    s.pending[size_t(u)] = std::move(kept);
  }
  s.pending_first = keep_first;
  s.seen = end;
}

WelchResult WelchAccumulator::result() const {
  const State& s = *state_;
  if (s.r.averages == 0)
    throw std::invalid_argument("WelchOptions::segment_length = " + std::to_string(s.n) +
                                ": longer than the data (" + std::to_string(s.seen) + " samples)");
  WelchResult r = s.r;
  r.samples_used = Eigen::Index(r.averages - 1) * r.step + s.n;
  // One-sided density: 2 / (fs S2 K), except the 0 Hz line and (N even) the Nyquist line,
  // which have no negative-frequency twin.
  Eigen::VectorXd scale =
      Eigen::VectorXd::Constant(s.lines, 2.0 / (s.fs * r.window.sum_squares * double(r.averages)));
  scale(0) *= 0.5;
  if (s.n % 2 == 0) scale(s.lines - 1) *= 0.5;
  r.cross = scale.asDiagonal() * r.cross;
  r.auto_spectra = scale.asDiagonal() * r.auto_spectra;
  return r;
}

WelchResult welch_spectra(const ChannelSamples& x, double sample_rate_hz,
                          const std::vector<Eigen::Index>& rows,
                          const std::vector<Eigen::Index>& cols, const WelchOptions& options,
                          const std::vector<std::optional<WindowOptions>>& channel_windows) {
  WelchAccumulator accumulator(x.channels(), sample_rate_hz, rows, cols, options, channel_windows);
  accumulator.add(x);
  return accumulator.result();
}

WelchResult welch_psd(const std::vector<float>& x, double sample_rate_hz,
                      const WelchOptions& options) {
  const ChannelSamples one(x.data(), 1, Eigen::Index(x.size()), Eigen::Index(x.size()));
  return welch_spectra(one, sample_rate_hz, {0}, {0}, options);
}

}  // namespace modalab::core::signal
