// core/io/sample_source.h: a run read range by range covers exactly the range asked for, in
// order, in pieces of the source's size, and refuses reads outside the run naming it.
#include <gtest/gtest.h>

#include "core/io/sample_source.h"
#include "tests/support/error_message.h"

namespace io = modalab::core::io;

namespace {

io::TimeHistory ramp(size_t channels, size_t samples) {
  io::TimeHistory h;
  h.spec.run_id = "r1";
  for (size_t c = 0; c < channels; ++c) {
    modalab::core::data::ChannelSpec ch;
    ch.index = uint32_t(c);
    ch.name = "ch" + std::to_string(c);
    ch.sample_rate_hz = 100;
    h.spec.channels.push_back(ch);
    std::vector<float> s(samples);
    for (size_t i = 0; i < samples; ++i) s[i] = float(1000 * c + i);  // exact in float
    h.samples.push_back(s);
  }
  return h;
}

TEST(SampleSource, PiecesCoverTheRangeInOrderAtTheSourcesSize) {
  const io::TimeHistory h = ramp(3, 1001);
  io::TimeHistorySource source(h, 2 * 4 * 64);  // 64 samples of 2 channels per piece
  const std::vector<int> channels{2, 0};
  EXPECT_EQ(io::piece_samples(source, channels.size()), 64u);
  EXPECT_EQ(io::piece_samples(source, 1000), 1u);  // at least one sample
  uint64_t expected_first = 17, pieces = 0;
  double last_progress = 0;
  io::for_each_piece(
      source, 17, 900, channels, 64,
      [&](uint64_t first, const std::vector<std::vector<float>>& x) {
        EXPECT_EQ(first, expected_first);
        ASSERT_EQ(x.size(), 2u);
        EXPECT_LE(x[0].size(), 64u);
        for (size_t i = 0; i < x[0].size(); ++i) {
          EXPECT_EQ(x[0][i], float(2000 + first + i));
          EXPECT_EQ(x[1][i], float(first + i));
        }
        expected_first += x[0].size();
        ++pieces;
      },
      [&](double f) {
        EXPECT_GT(f, last_progress);
        last_progress = f;
      });
  EXPECT_EQ(expected_first, 917u);  // 17 + 900: every sample once
  EXPECT_EQ(pieces, 15u);           // ceil(900 / 64)
  EXPECT_DOUBLE_EQ(last_progress, 1.0);
}

TEST(SampleSource, ReadsOutsideTheRunAreRefusedNamingIt) {
  const io::TimeHistory h = ramp(2, 100);
  io::TimeHistorySource source(h);
  std::vector<std::vector<float>> out;
  auto message = [&](uint64_t first, uint64_t count, std::vector<int> channels) {
    return modalab::test::error_message([&] { source.read(first, count, channels, out); });
  };
  EXPECT_EQ(message(90, 11, {0}), "samples 90 + 11 lie outside the 100 samples of run r1");
  EXPECT_EQ(message(0, 10, {2}), "channel 2 does not exist in run r1 (it has 2)");
  EXPECT_EQ(message(100, 0, {0}), "no exception");  // an empty read at the end is a read
  EXPECT_THROW(io::TimeHistorySource(h, 0), std::invalid_argument);
  io::TimeHistory ragged = h;
  ragged.samples[1].pop_back();
  EXPECT_THROW(io::TimeHistorySource{ragged}, std::invalid_argument);
  EXPECT_THROW(
      io::for_each_piece(source, 0, 10, std::vector<int>{0}, 0, [](uint64_t, const auto&) {}),
      std::invalid_argument);
}

}  // namespace
