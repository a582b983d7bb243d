#include <gtest/gtest.h>

#include <cstring>

#include "core/data/block_codec.h"
#include "core/data/run.h"

using namespace modalab::core::data;

TEST(Crc32, MatchesTheStandardCheckValue) {
  const char* s = "123456789";  // CRC-32/ISO-HDLC check value 0xCBF43926
  EXPECT_EQ(crc32({reinterpret_cast<const uint8_t*>(s), 9}), 0xCBF43926u);
}

TEST(BlockCodec, RoundTripsBitExact) {
  std::vector<float> v = {1.f, -0.f, 3.4028235e38f, 1.17549435e-38f, 1e-45f, 0.1f};
  auto blob = encode_block_samples(2, 3, v);
  EXPECT_EQ(blob.size(), 16 + 4 * v.size());
  SampleBlock b;
  decode_block_samples(blob, b, "test");
  EXPECT_EQ(b.channel_count, 2u);
  EXPECT_EQ(b.sample_count, 3u);
  ASSERT_EQ(b.samples.size(), v.size());
  EXPECT_EQ(std::memcmp(b.samples.data(), v.data(), v.size() * 4), 0);
}

TEST(BlockCodec, DetectsCorruptionAndNamesTheBlock) {
  std::vector<float> v(64, 1.5f);
  auto blob = encode_block_samples(4, 16, v);
  SampleBlock b;
  auto flipped = blob;
  flipped[40] ^= 0x01;
  try {
    decode_block_samples(flipped, b, "run r9 block 3");
    FAIL();
  } catch (const BlockCodecError& e) {
    EXPECT_NE(std::string(e.what()).find("run r9 block 3"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("CRC"), std::string::npos);
  }
  auto torn = blob;
  torn.resize(blob.size() - 4);
  EXPECT_THROW(decode_block_samples(torn, b, "x"), BlockCodecError);
  EXPECT_THROW(decode_block_samples(std::vector<uint8_t>(8), b, "x"), BlockCodecError);
  EXPECT_THROW(encode_block_samples(2, 2, v), BlockCodecError);
}

TEST(Crc32, SlicedAndBytewiseAgreeAtEveryLengthAndOffset) {
  // Reference: the bitwise definition, one bit at a time.
  auto reference = [](const uint8_t* p, size_t n) {
    uint32_t c = 0xFFFFFFFFu;
    for (size_t i = 0; i < n; ++i) {
      c ^= p[i];
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
    }
    return ~c;
  };
  std::vector<uint8_t> v(300);
  for (size_t i = 0; i < v.size(); ++i) v[i] = uint8_t(i * 131 + 7);
  for (size_t off = 0; off < 9; ++off)
    for (size_t n = 0; n + off <= v.size(); n += 7)
      ASSERT_EQ(crc32({v.data() + off, n}), reference(v.data() + off, n)) << off << " " << n;
  // Incremental use continues the same CRC.
  EXPECT_EQ(crc32({v.data() + 100, 200}, crc32({v.data(), 100})), crc32(v));
}

// Issue 15: a header whose channels x samples overflow 4 x the payload size in 64 bits
// (2^31 x 2^31 values: 4 n wraps to 0) must not pass for an empty block, and an empty
// block (0 x 0, which encode accepts) decodes to an empty block (a fuzz finding: a
// memcpy from null).
TEST(BlockCodec, HeadersThatOverflowOrDeclareNothingAreHandled) {
  std::vector<uint8_t> wrap = encode_block_samples(0, 0, {});
  ASSERT_EQ(wrap.size(), 16u);
  SampleBlock empty;
  decode_block_samples(wrap, empty, "empty");
  EXPECT_EQ(empty.channel_count, 0u);
  EXPECT_TRUE(empty.samples.empty());
  const uint32_t big = 0x80000000u;
  std::memcpy(wrap.data() + 4, &big, 4);  // little-endian, as the codec writes
  std::memcpy(wrap.data() + 8, &big, 4);
  SampleBlock b;
  try {
    decode_block_samples(wrap, b, "run r1 block 9");
    ADD_FAILURE() << "a 2^31 x 2^31 header with no payload decoded";
  } catch (const BlockCodecError& e) {
    EXPECT_NE(std::string(e.what()).find("header says 2147483648 x 2147483648"), std::string::npos)
        << e.what();
  }
}
