// Welch's averaged modified periodogram: P. D. Welch, "The use of fast Fourier transform for
// the estimation of power spectra", IEEE Trans. Audio Electroacoust. 15 (1967) 70-73;
// one-sided density scaling as Bendat and Piersol, "Random Data" (4th ed.), Eq. 11.102,
// and Heinzel et al. (2002), section 9 (S2 normalisation). Real FFT: FFTW3 r2c.
#include "core/signal/spectra.h"
#include "core/detail/check.h"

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

WelchResult welch_spectra(const ChannelSamples& x, double sample_rate_hz,
                          const std::vector<Eigen::Index>& rows,
                          const std::vector<Eigen::Index>& cols, const WelchOptions& options,
                          const std::vector<std::optional<WindowOptions>>& channel_windows) {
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
      if (c < 0 || c >= x.channels())
        throw std::invalid_argument("welch_spectra: channel index " + std::to_string(c) +
                                    " is not one of the " + std::to_string(x.channels()) +
                                    " channels");
  if (!channel_windows.empty() && Eigen::Index(channel_windows.size()) != x.channels())
    throw std::invalid_argument("welch_spectra: " + std::to_string(channel_windows.size()) +
                                " channel windows for " + std::to_string(x.channels()) +
                                " channels");
  const Eigen::Index n = options.segment_length;
  const Eigen::Index length = x.samples();
  if (n > length)
    throw std::invalid_argument("WelchOptions::segment_length = " + std::to_string(n) +
                                ": longer than the data (" + std::to_string(length) + " samples)");

  WelchResult r;
  r.rows = rows;
  r.cols = cols;
  for (const auto* list : {&rows, &cols})
    for (Eigen::Index c : *list)
      if (std::find(r.channels.begin(), r.channels.end(), c) == r.channels.end())
        r.channels.push_back(c);
  const Eigen::Index used = Eigen::Index(r.channels.size());

  // Windows: the common one, and any per-channel replacement.
  const Eigen::VectorXd common = make_window(options.window, n, sample_rate_hz);
  r.window = window_scaling(common);
  std::vector<Eigen::VectorXd> own;  // per used channel, empty when the common one applies
  own.resize(size_t(used));
  if (!channel_windows.empty())
    for (Eigen::Index u = 0; u < used; ++u)
      if (const auto& w = channel_windows[size_t(r.channels[size_t(u)])])
        own[size_t(u)] = make_window(*w, n, sample_rate_hz);

  const Eigen::Index lines = n / 2 + 1;
  r.step = std::max<Eigen::Index>(1, n - Eigen::Index(std::llround(options.overlap * double(n))));
  r.averages = int(1 + (length - n) / r.step);
  r.segment_length = n;
  r.effective_overlap = 1.0 - double(r.step) / double(n);
  r.frequency_resolution_hz = sample_rate_hz / double(n);
  r.enbw_hz = r.window.enbw_hz(sample_rate_hz);
  r.samples_used = Eigen::Index(r.averages - 1) * r.step + n;
  r.frequency_hz =
      Eigen::VectorXd::LinSpaced(lines, 0, double(lines - 1)) * r.frequency_resolution_hz;

  // Spectra of one segment of every used channel, one column each; columns start on
  // 64-byte boundaries (ld a multiple of 4 complex) so every column has the alignment of
  // the planning arrays.
  const Eigen::Index ld = (lines + 3) / 4 * 4;
  FftwBuffer<double> in(fftw_alloc_real(size_t(n)));
  FftwBuffer<fftw_complex> spectra(fftw_alloc_complex(size_t(ld * used)));
  if (!in || !spectra) throw std::bad_alloc();
  auto* spectra_data = reinterpret_cast<std::complex<double>*>(spectra.get());
  Eigen::Map<const Eigen::MatrixXcd, 0, Eigen::OuterStride<>> S(spectra_data, lines, used,
                                                                Eigen::OuterStride<>(ld));
  const fftw_plan plan = r2c_plan(int(n));

  std::vector<std::pair<Eigen::Index, Eigen::Index>> pairs;  // (row, col) positions in `channels`
  for (Eigen::Index c : cols)
    for (Eigen::Index rr : rows) pairs.emplace_back(r.auto_index(rr), r.auto_index(c));
  r.cross = Eigen::MatrixXcd::Zero(lines, Eigen::Index(pairs.size()));
  r.auto_spectra = Eigen::MatrixXd::Zero(lines, used);

  for (int k = 0; k < r.averages; ++k) {
    const Eigen::Index start = Eigen::Index(k) * r.step;
    for (Eigen::Index u = 0; u < used; ++u) {
      const float* p = x.channel(r.channels[size_t(u)]) + start;
      const double* w = own[size_t(u)].size() ? own[size_t(u)].data() : common.data();
      double* b = in.get();
      for (Eigen::Index i = 0; i < n; ++i) b[i] = w[i] * double(p[i]);
      fftw_complex* out = spectra.get() + u * ld;
      fftw_execute_dft_r2c(plan, b, out);
      // A NaN or Inf sample makes the 0 Hz bin (Σ w x, with 0 · Inf = NaN) non-finite: one
      // test per segment instead of one per sample. Then find the sample to name it.
      if (!std::isfinite(out[0][0])) {
        for (Eigen::Index i = 0; i < n; ++i)
          if (!std::isfinite(p[i]))
            throw std::invalid_argument("channel " + std::to_string(r.channels[size_t(u)]) +
                                        ": sample " + std::to_string(start + i) + " is " +
                                        precise(double(p[i])));
        throw std::invalid_argument("channel " + std::to_string(r.channels[size_t(u)]) +
                                    ": spectrum of the segment at sample " + std::to_string(start) +
                                    " is not finite");
      }
    }
    for (size_t q = 0; q < pairs.size(); ++q)
      r.cross.col(Eigen::Index(q)).noalias() +=
          S.col(pairs[q].first).conjugate().cwiseProduct(S.col(pairs[q].second));
    for (Eigen::Index u = 0; u < used; ++u) r.auto_spectra.col(u) += S.col(u).cwiseAbs2();
  }

  // One-sided density: 2 / (fs S2 K), except the 0 Hz line and (N even) the Nyquist line,
  // which have no negative-frequency twin.
  Eigen::VectorXd scale = Eigen::VectorXd::Constant(
      lines, 2.0 / (sample_rate_hz * r.window.sum_squares * double(r.averages)));
  scale(0) *= 0.5;
  if (n % 2 == 0) scale(lines - 1) *= 0.5;
  r.cross = scale.asDiagonal() * r.cross;
  r.auto_spectra = scale.asDiagonal() * r.auto_spectra;
  return r;
}

WelchResult welch_psd(const std::vector<float>& x, double sample_rate_hz,
                      const WelchOptions& options) {
  const ChannelSamples one(x.data(), 1, Eigen::Index(x.size()), Eigen::Index(x.size()));
  return welch_spectra(one, sample_rate_hz, {0}, {0}, options);
}

}  // namespace modalab::core::signal
