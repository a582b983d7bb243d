// libFuzzer harness: the stored block format (core/data/block_codec.h). A blob decodes
// or throws BlockCodecError; what decodes must re-encode to the same bytes.
#include <cstdlib>
#include <span>

#include "core/data/block_codec.h"
#include "core/data/run.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace modalab::core::data;
  SampleBlock b;
  try {
    decode_block_samples(std::span<const uint8_t>(data, size), b, "fuzz input");
  } catch (const BlockCodecError&) {
    return 0;
  }
  const std::vector<uint8_t> again =
      encode_block_samples(b.channel_count, b.sample_count, b.samples);
  if (again.size() != size || !std::equal(again.begin(), again.end(), data)) std::abort();
  return 0;
}
