// The on-disk and on-wire encoding of a block's samples (docs/storage.md, "block blob").
//
//   offset size  field
//   0      4     magic "MLB1"
//   4      4     channel_count   (uint32, little endian)
//   8      4     sample_count    (uint32, little endian)
//   12     4     CRC-32 (IEEE 802.3) of the payload
//   16     4*n   payload: channel-major float32 little endian, n = channels * samples
//
// The CRC lets a reader tell a torn or corrupt blob from a good one.
#pragma once

#include <cstdint>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace modalab::core::data {

struct SampleBlock;

class BlockCodecError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

uint32_t crc32(std::span<const uint8_t> bytes, uint32_t crc = 0);

std::vector<uint8_t> encode_block_samples(uint32_t channel_count, uint32_t sample_count,
                                          std::span<const float> samples);

// Fills block.channel_count, block.sample_count and block.samples. Throws BlockCodecError
// naming `what` (e.g. "run r1 block 17") for a short blob, wrong magic, size mismatch or
// CRC mismatch.
void decode_block_samples(std::span<const uint8_t> blob, SampleBlock& block,
                          const std::string& what);

}  // namespace modalab::core::data
