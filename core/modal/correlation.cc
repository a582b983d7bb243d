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
void correlate_fft(const Eigen::Ref<const Eigen::Matrix<Scalar, -1, -1>>& y,
                   const Eigen::VectorXd& mean, const std::vector<int>& refs, int K, int M,
                   std::vector<Eigen::MatrixXd>& lags) {
  const long N = y.rows();
  const int p = int(y.cols()), r = int(refs.size());
  const int L = M - K;  // reference samples per segment; the response part has L + K
  const int bins = M / 2 + 1;
  Eigen::FFT<double> fft;
  fft.SetFlag(Eigen::FFT<double>::HalfSpectrum);
  std::vector<double> segment(static_cast<size_t>(M));
  Eigen::MatrixXcd fy(bins, p), fr(bins, r);
  // Accumulated cross spectra Σ_segments Y_i(f) conj(Ref_j(f)), column i + p·j.
  Eigen::MatrixXcd cross = Eigen::MatrixXcd::Zero(bins, Eigen::Index(p) * r);
  auto load = [&](int c, long t0, long count) {
    const Scalar* src = y.col(c).data() + t0;
    const double m = mean(c);
    for (long n = 0; n < count; ++n) segment[size_t(n)] = double(src[n]) - m;
    for (long n = count; n < M; ++n) segment[size_t(n)] = 0;
  };
  for (long t0 = 0; t0 < N; t0 += L) {
    const long response_count = std::min<long>(L + K, N - t0);
    const long reference_count = std::min<long>(L, N - t0);
    for (int c = 0; c < p; ++c) {
      load(c, t0, response_count);
      fft.fwd(fy.col(c).data(), segment.data(), M);
    }
    for (int j = 0; j < r; ++j) {
      load(refs[size_t(j)], t0, reference_count);
      fft.fwd(fr.col(j).data(), segment.data(), M);
    }
    for (int j = 0; j < r; ++j) {
      const auto conj_ref = fr.col(j).conjugate();
      for (int i = 0; i < p; ++i)
        cross.col(i + Eigen::Index(p) * j).array() += fy.col(i).array() * conj_ref.array();
    }
  }
  // Inverse: c[k] = Σ_t y_i(t+k) y_j(t) for k = 0..K (lags K+1.. hold wrapped negative lags).
  std::vector<double> c(static_cast<size_t>(M));
  for (int j = 0; j < r; ++j)
    for (int i = 0; i < p; ++i) {
      fft.inv(c.data(), cross.col(i + Eigen::Index(p) * j).data(), M);
      for (int k = 0; k <= K; ++k) lags[size_t(k)](i, j) = c[size_t(k)] / double(N - k);
    }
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
  OutputCorrelations out;
  out.reference_channels = resolved_references(options, int(y.cols()));
  out.samples = long(y.rows());
  out.channel_mean = checked_means<Scalar>(y, options.remove_mean);
  const int K = options.max_lag;
  out.lags.assign(size_t(K) + 1, Eigen::MatrixXd(y.cols(), Eigen::Index(out.reference_channels.size())));
  if (options.method == CorrelationMethod::kDirect) {
    correlate_direct<Scalar>(y, out.channel_mean, out.reference_channels, K, out.lags);
    out.method = "direct";
  } else {
    const int M = options.fft_length > 0 ? options.fft_length : automatic_fft_length(K);
    correlate_fft<Scalar>(y, out.channel_mean, out.reference_channels, K, M, out.lags);
    out.method = "fft " + std::to_string(M);
  }
  return out;
}

}  // namespace

void CorrelationOptions::validate(int channels, long samples) const {
  if (channels < 1) throw std::invalid_argument("correlations: no channels");
  if (max_lag < 0)
    throw std::invalid_argument("correlations: max_lag must be >= 0, is " + std::to_string(max_lag));
  if (max_lag >= samples)
    throw std::invalid_argument("correlations: max_lag " + std::to_string(max_lag) +
                                " needs more than " + std::to_string(max_lag) + " samples, the records have " +
                                std::to_string(samples));
  std::vector<bool> seen(size_t(channels), false);
  for (int c : reference_channels) {
    if (c < 0 || c >= channels)
      throw std::invalid_argument("correlations: reference channel " + std::to_string(c) +
                                  " outside 0.." + std::to_string(channels - 1));
    if (seen[size_t(c)])
      throw std::invalid_argument("correlations: reference channel " + std::to_string(c) + " repeated");
    seen[size_t(c)] = true;
  }
  if (fft_length != 0 && (!is_power_of_two(fft_length) || fft_length <= max_lag))
    throw std::invalid_argument("correlations: fft_length " + std::to_string(fft_length) +
                                " must be 0 or a power of two above max_lag " + std::to_string(max_lag));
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
    out.col(Eigen::Index(j)) = Eigen::Map<const Eigen::VectorXf>(history.samples[size_t(c)].data(), Eigen::Index(n));
  }
  return out;
}

}  // namespace modalab::core::modal
