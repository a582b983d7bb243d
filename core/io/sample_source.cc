#include "core/io/sample_source.h"

#include <algorithm>
#include <stdexcept>

namespace modalab::core::io {
namespace {
std::string of_run(const data::RunSpec& spec) {
  return spec.run_id.empty() ? std::string("the run") : "run " + spec.run_id;
}
}  // namespace

void SampleSource::check_read(uint64_t first, uint64_t count, std::span<const int> channels) const {
  const uint64_t n = sample_count();
  if (first > n || count > n - first)
    throw std::invalid_argument("samples " + std::to_string(first) + " + " + std::to_string(count) +
                                " lie outside the " + std::to_string(n) + " samples of " +
                                of_run(spec()));
  for (int c : channels)
    if (c < 0 || size_t(c) >= spec().channels.size())
      throw std::invalid_argument("channel " + std::to_string(c) + " does not exist in " +
                                  of_run(spec()) + " (it has " +
                                  std::to_string(spec().channels.size()) + ")");
}

TimeHistorySource::TimeHistorySource(const TimeHistory& history, uint64_t piece_bytes)
    : history_(history), piece_bytes_(piece_bytes) {
  if (piece_bytes == 0) throw std::invalid_argument("TimeHistorySource: piece_bytes must be > 0");
  if (history.samples.size() != history.spec.channels.size())
    throw std::invalid_argument(std::to_string(history.samples.size()) + " sample vectors for " +
                                std::to_string(history.spec.channels.size()) + " channels of " +
                                of_run(history.spec));
  for (size_t c = 0; c < history.samples.size(); ++c)
    if (history.samples[c].size() != history.sample_count())
      throw std::invalid_argument("channel " + std::to_string(c) + " of " + of_run(history.spec) +
                                  " has " + std::to_string(history.samples[c].size()) +
                                  " samples, channel 0 " + std::to_string(history.sample_count()));
}

void TimeHistorySource::read(uint64_t first, uint64_t count, std::span<const int> channels,
                             std::vector<std::vector<float>>& out) {
  check_read(first, count, channels);
  out.resize(channels.size());
  for (size_t j = 0; j < channels.size(); ++j) {
    const auto& s = history_.samples[size_t(channels[j])];
    out[j].assign(s.begin() + long(first), s.begin() + long(first + count));
  }
}

void for_each_piece(
    SampleSource& source, uint64_t first, uint64_t count, std::span<const int> channels,
    uint64_t piece,
    const std::function<void(uint64_t, const std::vector<std::vector<float>>&)>& consume,
    const std::function<void(double)>& progress) {
  if (piece == 0) throw std::invalid_argument("for_each_piece: a piece of 0 samples");
  std::vector<std::vector<float>> samples;
  for (uint64_t done = 0; done < count;) {
    const uint64_t n = std::min(piece, count - done);
    source.read(first + done, n, channels, samples);
    consume(first + done, samples);
    done += n;
    if (progress) progress(double(done) / double(count));
  }
}

uint64_t piece_samples(const SampleSource& source, size_t channels) {
  return std::max<uint64_t>(1, source.piece_bytes() / (4 * std::max<size_t>(1, channels)));
}

}  // namespace modalab::core::io
