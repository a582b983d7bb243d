#include "core/data/block_codec.h"

#include <zlib.h>

#include <bit>
#include <cstring>

#include "core/data/run.h"

namespace modalab::core::data {
namespace {

static_assert(std::endian::native == std::endian::little,
              "block codec assumes a little-endian host (x86-64, aarch64)");

constexpr char kMagic[4] = {'M', 'L', 'B', '1'};
constexpr size_t kHeader = 16;

void put_u32(uint8_t* p, uint32_t v) { std::memcpy(p, &v, 4); }
uint32_t get_u32(const uint8_t* p) {
  uint32_t v;
  std::memcpy(&v, p, 4);
  return v;
}

}  // namespace

uint32_t crc32(std::span<const uint8_t> bytes, uint32_t crc) {
  // zlib's: the same IEEE CRC-32, braided, 5.8 GB/s here against 2.1 GB/s for the
  // slicing-by-8 tables this replaced (8 MiB buffers), and the store writes and reads
  // every block through it.
  if (bytes.empty()) return crc;  // zlib answers 0 for a null buffer, whatever crc
  return uint32_t(::crc32_z(crc, bytes.data(), bytes.size()));
}

std::vector<uint8_t> encode_block_samples(uint32_t channel_count, uint32_t sample_count,
                                          std::span<const float> samples) {
  if (samples.size() != size_t(channel_count) * sample_count)
    throw BlockCodecError("encode: " + std::to_string(samples.size()) + " samples given for " +
                          std::to_string(channel_count) + " x " + std::to_string(sample_count));
  const auto* payload = reinterpret_cast<const uint8_t*>(samples.data());
  uint8_t header[kHeader];
  std::memcpy(header, kMagic, 4);
  put_u32(header + 4, channel_count);
  put_u32(header + 8, sample_count);
  put_u32(header + 12, crc32({payload, samples.size_bytes()}));
  // The header, then the payload appended into reserved room: no zero fill of a blob of
  // megabytes before it is overwritten.
  std::vector<uint8_t> out(header, header + kHeader);
  out.reserve(kHeader + samples.size_bytes());
  out.insert(out.end(), payload, payload + samples.size_bytes());
  return out;
}

void decode_block_samples(std::span<const uint8_t> blob, SampleBlock& block,
                          const std::string& what) {
  if (blob.size() < kHeader)
    throw BlockCodecError(what + ": blob of " + std::to_string(blob.size()) +
                          " bytes is shorter than its 16-byte header");
  if (std::memcmp(blob.data(), kMagic, 4) != 0)
    throw BlockCodecError(what + ": blob does not start with MLB1");
  const uint32_t channels = get_u32(blob.data() + 4);
  const uint32_t samples = get_u32(blob.data() + 8);
  // channels x samples may not fit in the payload's size type: compared by division, so a
  // header declaring 2^31 x 2^31 values cannot wrap around to a match (fuzz finding).
  const uint64_t n = uint64_t(channels) * samples;
  const size_t payload_bytes = blob.size() - kHeader;
  if (payload_bytes % 4 != 0 || payload_bytes / 4 != n)
    throw BlockCodecError(what + ": blob holds " + std::to_string(blob.size() - kHeader) +
                          " payload bytes, header says " + std::to_string(channels) + " x " +
                          std::to_string(samples) + " float32");
  const auto payload = blob.subspan(kHeader);
  if (crc32(payload) != get_u32(blob.data() + 12))
    throw BlockCodecError(what + ": CRC mismatch (corrupt block)");
  block.channel_count = channels;
  block.sample_count = samples;
  block.samples.resize(size_t(n));
  if (n)
    std::memcpy(block.samples.data(), payload.data(), payload.size());  // (null data when empty)
}

}  // namespace modalab::core::data
