// Output correlation functions. Method choice (measured on this project's 2-core EPYC,
// single thread, 16 channels × 360 000 samples × 81 lags):
//   direct per-lag GEMM (OpenBLAS dgemm 16×16×N per lag) 0.57 s, sgemm 0.25 s (and float
//   accumulation over 360 000 terms costs ~1e-4 relative accuracy);
//   segment-wise FFT with cross-spectrum accumulation (Eigen's kissfft) ~0.1 s in double.
// The direct sum needs N·p·r·(K+1)·2 ≈ 15 GFLOP whatever the blocking; the FFT route
// ~0.7 GFLOP, so it wins by an order of magnitude in flops and keeps double accuracy.
// It is exact, not an approximation: every lag's sum is formed in full (Bendat & Piersol,
// Random Data, 4th ed., §11.4.2, "overlap-save" correlation via FFT with zero padding).
#include "core/modal/correlation.h"

#include <cmath>
#include <complex>
#include <limits>
#include <stdexcept>
#include <string>
#include <unsupported/Eigen/FFT>

namespace modalab::core::modal {
namespace {

bool is_power_of_two(long v) { return v > 0 && (v & (v - 1)) == 0; }

int automatic_fft_length(int max_lag) {
  long m = 1024;
  while (m < 16L * (max_lag + 1)) m *= 2;
  return int(m);
}

std::vector<int> resolved_references(const CorrelationOptions& o, int channels) {
  if (!o.reference_channels.empty()) return o.reference_channels;
  std::vector<int> all(static_cast<size_t>(channels));
  for (int c = 0; c < channels; ++c) all[size_t(c)] = c;
  return all;
}

template <typename Scalar>
Eigen::VectorXd checked_means(const Eigen::Ref<const Eigen::Matrix<Scalar, -1, -1>>& y,
                              bool remove_mean) {
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(y.cols());
  for (Eigen::Index c = 0; c < y.cols(); ++c) {
    double sum = 0;
    for (Eigen::Index t = 0; t < y.rows(); ++t) sum += double(y(t, c));
    if (!std::isfinite(sum)) {
      for (Eigen::Index t = 0; t < y.rows(); ++t)
        if (!std::isfinite(double(y(t, c))))
          throw std::invalid_argument("correlations: channel " + std::to_string(c) + " sample " +
                                      std::to_string(t) + " is not finite (" +
                                      std::to_string(double(y(t, c))) + ")");
      throw std::invalid_argument("correlations: channel " + std::to_string(c) +
                                  " overflows double precision");
    }
    if (remove_mean) mean(c) = sum / double(y.rows());
  }
  return mean;
}

template <typename Scalar>
void correlate_direct(const Eigen::Ref<const Eigen::Matrix<Scalar, -1, -1>>& y,
                      const Eigen::VectorXd& mean, const std::vector<int>& refs, int K,
                      std::vector<Eigen::MatrixXd>& lags) {
  const long N = y.rows();
  Eigen::MatrixXd centred = y.template cast<double>();
  centred.rowwise() -= mean.transpose();
  Eigen::MatrixXd ref(N, Eigen::Index(refs.size()));
  for (size_t j = 0; j < refs.size(); ++j) ref.col(Eigen::Index(j)) = centred.col(refs[j]);
  for (int k = 0; k <= K; ++k)
    lags[size_t(k)].noalias() =
        centred.middleRows(k, N - k).transpose() * ref.topRows(N - k) / double(N - k);
}

template <typename Scalar>
OutputCorrelations correlate(const Eigen::Ref<const Eigen::Matrix<Scalar, -1, -1>>& y,
                             const CorrelationOptions& options) {
  options.validate(int(y.cols()), long(y.rows()));
  if (options.method == CorrelationMethod::kFft) {
    CorrelationAccumulator accumulator(int(y.cols()), options);
    std::vector<const Scalar*> columns;
    for (Eigen::Index c = 0; c < y.cols(); ++c) columns.push_back(y.col(c).data());
    accumulator.add(columns, long(y.rows()));
    return accumulator.result();
  }
  OutputCorrelations out;
  out.reference_channels = resolved_references(options, int(y.cols()));
  out.samples = long(y.rows());
  out.channel_mean = checked_means<Scalar>(y, options.remove_mean);
  const int K = options.max_lag;
  out.lags.assign(size_t(K) + 1,
                  Eigen::MatrixXd(y.cols(), Eigen::Index(out.reference_channels.size())));
  if (options.method == CorrelationMethod::kDirect) {
    correlate_direct<Scalar>(y, out.channel_mean, out.reference_channels, K, out.lags);
    out.method = "direct";
  }
  return out;
}

}  // namespace

struct CorrelationAccumulator::State {
  int p = 0, r = 0, K = 0, M = 0, L = 0, bins = 0;
  std::vector<int> refs;
  bool remove_mean = true;
  Eigen::FFT<double> fft;
  std::vector<double> segment;
  Eigen::MatrixXcd fy, fr;
  // Accumulated cross spectra Σ_segments Y_i(f) conj(Ref_j(f)), column i + p·j.
  Eigen::MatrixXcd cross;
  bool shifted = false;
  Eigen::VectorXd shift;  // subtracted from every sample: the first piece's means (or 0)
  Eigen::VectorXd sum;    // Σ of the shifted samples, per channel
  std::vector<std::vector<double>> head;       // the first K shifted samples, per channel
  std::vector<std::vector<double>> pending;    // shifted samples [pending_first, seen)
  long pending_first = 0, seen = 0, next = 0;  // next: the next segment's first sample
  bool done = false;

  // Shifted sample g of channel c, kept or in the piece `x` that starts at sample `seen`.
  template <typename Scalar>
  double at(const std::vector<const Scalar*>& x, int c, long g) const {
    return g < seen ? pending[size_t(c)][size_t(g - pending_first)]
                    : double(x[size_t(c)][g - seen]) - shift(c);
  }
  // Transforms the segment at t0: responses [t0, t0 + min(L + K, end - t0)), references
  // [t0, t0 + min(L, end - t0)), zero-padded to M (the FFT length is L + K: no wrap).
  template <typename Scalar>
  void segment_at(const std::vector<const Scalar*>& x, long t0, long end) {
    const long response_count = std::min<long>(L + K, end - t0),
               reference_count = std::min<long>(L, end - t0);
    auto load = [&](int c, long count) {
      for (long n = 0; n < count; ++n) segment[size_t(n)] = at(x, c, t0 + n);
      for (long n = count; n < M; ++n) segment[size_t(n)] = 0;
    };
    for (int c = 0; c < p; ++c) {
      load(c, response_count);
      fft.fwd(fy.col(c).data(), segment.data(), M);
    }
    for (int j = 0; j < r; ++j) {
      load(refs[size_t(j)], reference_count);
      fft.fwd(fr.col(j).data(), segment.data(), M);
    }
    for (int j = 0; j < r; ++j) {
      const auto conj_ref = fr.col(j).conjugate();
      for (int i = 0; i < p; ++i)
        cross.col(i + Eigen::Index(p) * j).array() += fy.col(i).array() * conj_ref.array();
    }
  }

  template <typename Scalar>
  void add(const std::vector<const Scalar*>& x, long n) {
    if (done) throw std::logic_error("correlations: add() after result()");
    if (int(x.size()) != p)
      throw std::invalid_argument("correlations: a piece of " + std::to_string(x.size()) +
                                  " channels, " + std::to_string(p) + " expected");
    if (n <= 0) return;
    // Finite samples, and the shift from the first piece.
    for (int c = 0; c < p; ++c) {
      double total = 0;
      for (long t = 0; t < n; ++t) total += double(x[size_t(c)][t]);
      if (!std::isfinite(total)) {
        for (long t = 0; t < n; ++t)
          if (!std::isfinite(double(x[size_t(c)][t])))
            throw std::invalid_argument("correlations: channel " + std::to_string(c) + " sample " +
                                        std::to_string(seen + t) + " is not finite (" +
                                        std::to_string(double(x[size_t(c)][t])) + ")");
        throw std::invalid_argument("correlations: channel " + std::to_string(c) +
                                    " overflows double precision");
      }
      if (!shifted) shift(c) = remove_mean ? total / double(n) : 0.0;
    }
    shifted = true;
    for (int c = 0; c < p; ++c) {
      auto& h = head[size_t(c)];
      for (long t = 0; t < n; ++t) {
        const double v = double(x[size_t(c)][t]) - shift(c);
        sum(c) += v;
        if (long(h.size()) < K) h.push_back(v);
      }
    }
    const long end = seen + n;
    for (; next + L + K <= end; next += L) segment_at(x, next, end);
    // Keep what later segments need: samples [next, end).
    for (int c = 0; c < p; ++c) {
      std::vector<double> kept(size_t(end - next));
      for (long g = next; g < end; ++g) kept[size_t(g - next)] = at(x, c, g);
      pending[size_t(c)] = std::move(kept);
    }
    pending_first = next;
    seen = end;
  }
};

CorrelationAccumulator::CorrelationAccumulator(int channels, const CorrelationOptions& options)
    : state_(std::make_unique<State>()) {
  options.validate(channels, std::numeric_limits<long>::max());
  if (options.method != CorrelationMethod::kFft)
    throw std::invalid_argument(
        "correlations: a piece-by-piece estimate needs method kFft (kDirect needs the whole "
        "record)");
  State& s = *state_;
  s.p = channels;
  s.refs = resolved_references(options, channels);
  s.r = int(s.refs.size());
  s.K = options.max_lag;
  s.M = options.fft_length > 0 ? options.fft_length : automatic_fft_length(s.K);
  s.L = s.M - s.K;  // reference samples per segment; the response part has L + K
  s.bins = s.M / 2 + 1;
  s.remove_mean = options.remove_mean;
  s.fft.SetFlag(Eigen::FFT<double>::HalfSpectrum);
  s.segment.resize(size_t(s.M));
  s.fy.resize(s.bins, s.p);
  s.fr.resize(s.bins, s.r);
  s.cross = Eigen::MatrixXcd::Zero(s.bins, Eigen::Index(s.p) * s.r);
  s.shift = Eigen::VectorXd::Zero(s.p);
  s.sum = Eigen::VectorXd::Zero(s.p);
  s.head.resize(size_t(s.p));
  s.pending.resize(size_t(s.p));
}

CorrelationAccumulator::~CorrelationAccumulator() = default;
CorrelationAccumulator::CorrelationAccumulator(CorrelationAccumulator&&) noexcept = default;
CorrelationAccumulator& CorrelationAccumulator::operator=(CorrelationAccumulator&&) noexcept =
    default;

void CorrelationAccumulator::add(const std::vector<const float*>& channels, long samples) {
  state_->add(channels, samples);
}
void CorrelationAccumulator::add(const std::vector<const double*>& channels, long samples) {
  state_->add(channels, samples);
}
long CorrelationAccumulator::samples() const { return state_->seen; }

OutputCorrelations CorrelationAccumulator::result() {
  State& s = *state_;
  if (s.done) throw std::logic_error("correlations: result() twice");
  const long N = s.seen;
  const int K = s.K, p = s.p, r = s.r;
  if (K >= N)
    throw std::invalid_argument("correlations: max_lag " + std::to_string(K) + " needs more than " +
                                std::to_string(K) + " samples, the records have " +
                                std::to_string(N));
  // The last K shifted samples of every channel are pending (N - pending_first >= K).
  Eigen::MatrixXd tail(K + 1, p);  // tail(k, c) = Σ of channel c's last k shifted samples
  for (int c = 0; c < p; ++c) {
    tail(0, c) = 0;
    for (int k = 1; k <= K; ++k)
      tail(k, c) = tail(k - 1, c) + s.pending[size_t(c)][size_t(N - k - s.pending_first)];
  }
  const std::vector<const double*> none(size_t(p), nullptr);  // every sample is pending now
  for (; s.next < N; s.next += s.L) s.segment_at(none, s.next, N);
  s.done = true;

  OutputCorrelations out;
  out.reference_channels = s.refs;
  out.samples = N;
  out.method = "fft " + std::to_string(s.M);
  // δ: the mean left in the shifted samples (0 without mean removal, where nothing was shifted).
  const Eigen::VectorXd delta =
      s.remove_mean ? Eigen::VectorXd(s.sum / double(N)) : Eigen::VectorXd::Zero(p);
  out.channel_mean = s.remove_mean ? Eigen::VectorXd(s.shift + delta) : Eigen::VectorXd::Zero(p);
  Eigen::MatrixXd head(K + 1, p);  // head(k, c) = Σ of channel c's first k shifted samples
  for (int c = 0; c < p; ++c) {
    head(0, c) = 0;
    for (int k = 1; k <= K; ++k) head(k, c) = head(k - 1, c) + s.head[size_t(c)][size_t(k - 1)];
  }
  out.lags.assign(size_t(K) + 1, Eigen::MatrixXd(p, r));
  // Inverse: c[k] = Σ_t a_i(t+k) b_j(t) for k = 0..K (lags K+1.. hold wrapped negative lags),
  // a, b the shifted samples; then Σ_{t<N-k} (a_i(t+k) - δ_i)(b_j(t) - δ_j)
  //   = c[k] - δ_j (Σa_i - head_i(k)) - δ_i (Σb_j - tail_j(k)) + (N - k) δ_i δ_j.
  std::vector<double> c(static_cast<size_t>(s.M));
  for (int j = 0; j < r; ++j) {
    const int q = s.refs[size_t(j)];
    for (int i = 0; i < p; ++i) {
      s.fft.inv(c.data(), s.cross.col(i + Eigen::Index(p) * j).data(), s.M);
      for (int k = 0; k <= K; ++k) {
        const double centred = c[size_t(k)] - delta(q) * (s.sum(i) - head(k, i)) -
                               delta(i) * (s.sum(q) - tail(k, q)) +
                               double(N - k) * delta(i) * delta(q);
        out.lags[size_t(k)](i, j) = centred / double(N - k);
      }
    }
  }
  return out;
}

void CorrelationOptions::validate(int channels, long samples) const {
  if (channels < 1) throw std::invalid_argument("correlations: no channels");
  if (max_lag < 0)
    throw std::invalid_argument("correlations: max_lag must be >= 0, is " +
                                std::to_string(max_lag));
  if (max_lag >= samples)
    throw std::invalid_argument("correlations: max_lag " + std::to_string(max_lag) +
                                " needs more than " + std::to_string(max_lag) +
                                " samples, the records have " + std::to_string(samples));
  std::vector<bool> seen(size_t(channels), false);
  for (int c : reference_channels) {
    if (c < 0 || c >= channels)
      throw std::invalid_argument("correlations: reference channel " + std::to_string(c) +
                                  " outside 0.." + std::to_string(channels - 1));
    if (seen[size_t(c)])
      throw std::invalid_argument("correlations: reference channel " + std::to_string(c) +
                                  " repeated");
    seen[size_t(c)] = true;
  }
  if (fft_length != 0 && (!is_power_of_two(fft_length) || fft_length <= max_lag))
    throw std::invalid_argument("correlations: fft_length " + std::to_string(fft_length) +
                                " must be 0 or a power of two above max_lag " +
                                std::to_string(max_lag));
}

OutputCorrelations output_correlations(const Eigen::Ref<const Eigen::MatrixXf>& samples,
                                       const CorrelationOptions& options) {
  return correlate<float>(samples, options);
}

OutputCorrelations output_correlations(const Eigen::Ref<const Eigen::MatrixXd>& samples,
                                       const CorrelationOptions& options) {
  return correlate<double>(samples, options);
}

Eigen::MatrixXf samples_matrix(const io::TimeHistory& history, const std::vector<int>& channels) {
  std::vector<int> chosen = channels;
  if (chosen.empty())
    for (size_t c = 0; c < history.samples.size(); ++c) chosen.push_back(int(c));
  const size_t n = history.sample_count();
  Eigen::MatrixXf out(Eigen::Index(n), Eigen::Index(chosen.size()));
  for (size_t j = 0; j < chosen.size(); ++j) {
    const int c = chosen[j];
    if (c < 0 || size_t(c) >= history.samples.size())
      throw std::invalid_argument("samples_matrix: channel " + std::to_string(c) + " outside 0.." +
                                  std::to_string(int(history.samples.size()) - 1));
    if (history.samples[size_t(c)].size() != n)
      throw std::invalid_argument("samples_matrix: channel " + std::to_string(c) + " has " +
                                  std::to_string(history.samples[size_t(c)].size()) +
                                  " samples, channel 0 " + std::to_string(n));
    out.col(Eigen::Index(j)) =
        Eigen::Map<const Eigen::VectorXf>(history.samples[size_t(c)].data(), Eigen::Index(n));
  }
  return out;
}

}  // namespace modalab::core::modal
