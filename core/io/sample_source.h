// A recorded run read range by range: what lets an analysis of a run larger than the
// host's memory read it piece by piece (a store file, the ingest service over DDS) instead
// of holding a TimeHistory of every sample. The estimators that consume it (Welch spectra,
// FRFs, output correlations) accumulate segment by segment.
#pragma once

#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include "core/io/time_history.h"

namespace modalab::core::io {

// How much a streaming pass reads at a time unless its source says otherwise: large enough
// that a store or a DDS request per piece costs little, small beside any host's memory.
inline constexpr uint64_t kDefaultPieceBytes = uint64_t(16) << 20;

class SampleSource {
 public:
  virtual ~SampleSource() = default;
  // Bytes of float samples a streaming pass should read per piece from this source.
  virtual uint64_t piece_bytes() const { return kDefaultPieceBytes; }
  // The run: every channel's description (spec().channels[c] is channel c).
  virtual const data::RunSpec& spec() const = 0;
  // Samples per channel, every channel the same.
  virtual uint64_t sample_count() const = 0;
  // Samples [first, first + count) of `channels` (indices into spec().channels): out[j]
  // gets `count` samples of channel channels[j], in its engineering unit (out is resized).
  // Throws std::invalid_argument naming the range or the channel when first + count
  // exceeds sample_count() or a channel does not exist, and what the medium throws
  // (storage::StoreError, services::TimeoutError) when it cannot be read.
  virtual void read(uint64_t first, uint64_t count, std::span<const int> channels,
                    std::vector<std::vector<float>>& out) = 0;

 protected:
  // The precondition of read(); its message names the run (spec().run_id).
  void check_read(uint64_t first, uint64_t count, std::span<const int> channels) const;
};

// A TimeHistory in memory as a source (a file a user gave, a test's record). It refers to
// `history`, which must outlive it.
class TimeHistorySource : public SampleSource {
 public:
  // Throws std::invalid_argument when the samples do not match the channels or piece_bytes
  // is 0. A small piece_bytes makes a test's streaming passes cut the run in many pieces.
  explicit TimeHistorySource(const TimeHistory& history, uint64_t piece_bytes = kDefaultPieceBytes);
  uint64_t piece_bytes() const override { return piece_bytes_; }
  const data::RunSpec& spec() const override { return history_.spec; }
  uint64_t sample_count() const override { return history_.sample_count(); }
  void read(uint64_t first, uint64_t count, std::span<const int> channels,
            std::vector<std::vector<float>>& out) override;

 private:
  const TimeHistory& history_;
  uint64_t piece_bytes_;
};

// Samples [first, first + count) of `source` read in consecutive pieces of at most
// `piece` samples per channel, each given to `consume(piece_first, samples)` (samples[j]
// of channels[j]); `progress` (optional) gets the fraction read after each piece. The one
// loop behind every streaming pass. Throws std::invalid_argument for piece 0 and what
// read() and `consume` throw.
void for_each_piece(
    SampleSource& source, uint64_t first, uint64_t count, std::span<const int> channels,
    uint64_t piece,
    const std::function<void(uint64_t, const std::vector<std::vector<float>>&)>& consume,
    const std::function<void(double)>& progress = {});

// Samples per channel of a piece of `source` holding about source.piece_bytes() of float
// samples of `channels` channels (at least 1). A streaming pass holds one piece, and its
// accumulators less than one segment of what came before.
uint64_t piece_samples(const SampleSource& source, size_t channels);

}  // namespace modalab::core::io
