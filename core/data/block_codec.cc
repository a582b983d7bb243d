#include "core/data/block_codec.h"

#include <array>
#include <bit>
#include <cstring>

#include "core/data/run.h"

namespace modalab::core::data {
namespace {

static_assert(std::endian::native == std::endian::little,
              "block codec assumes a little-endian host (x86-64, aarch64)");

// Slicing-by-8 tables for the reflected IEEE polynomial: table[0] is the classic
// bytewise table, table[k][b] the CRC of byte b followed by k zero bytes. Eight bytes per
// step instead of one (about 5x faster), same CRC-32 as zlib.
constexpr std::array<std::array<uint32_t, 256>, 8> make_crc_tables() {
  std::array<std::array<uint32_t, 256>, 8> t{};
  for (uint32_t i = 0; i < 256; ++i) {
    uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
    t[0][i] = c;
  }
  for (uint32_t i = 0; i < 256; ++i)
    for (int k = 1; k < 8; ++k) t[k][i] = (t[k - 1][i] >> 8) ^ t[0][t[k - 1][i] & 0xFF];
  return t;
}
constexpr auto kCrc = make_crc_tables();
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
  crc = ~crc;
  const uint8_t* p = bytes.data();
  size_t n = bytes.size();
  for (; n >= 8; n -= 8, p += 8) {
    uint32_t lo, hi;
    std::memcpy(&lo, p, 4);
    std::memcpy(&hi, p + 4, 4);
    lo ^= crc;
    crc = kCrc[7][lo & 0xFF] ^ kCrc[6][(lo >> 8) & 0xFF] ^ kCrc[5][(lo >> 16) & 0xFF] ^
          kCrc[4][lo >> 24] ^ kCrc[3][hi & 0xFF] ^ kCrc[2][(hi >> 8) & 0xFF] ^
          kCrc[1][(hi >> 16) & 0xFF] ^ kCrc[0][hi >> 24];
  }
  for (; n > 0; --n, ++p) crc = kCrc[0][(crc ^ *p) & 0xFF] ^ (crc >> 8);
  return ~crc;
}

std::vector<uint8_t> encode_block_samples(uint32_t channel_count, uint32_t sample_count,
                                          std::span<const float> samples) {
  if (samples.size() != size_t(channel_count) * sample_count)
    throw BlockCodecError("encode: " + std::to_string(samples.size()) + " samples given for " +
                          std::to_string(channel_count) + " x " + std::to_string(sample_count));
  std::vector<uint8_t> out(kHeader + samples.size_bytes());
  std::memcpy(out.data(), kMagic, 4);
  put_u32(out.data() + 4, channel_count);
  put_u32(out.data() + 8, sample_count);
  if (!samples.empty()) std::memcpy(out.data() + kHeader, samples.data(), samples.size_bytes());
  put_u32(out.data() + 12, crc32({out.data() + kHeader, samples.size_bytes()}));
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
  if (n) std::memcpy(block.samples.data(), payload.data(), payload.size());  // (null data when empty)
}

}  // namespace modalab::core::data
