#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "core/data/limits.h"
#include "core/data/run.h"

using namespace modalab::core::data;

namespace {
RunSpec two_channel_run() {
  RunSpec r;
  r.run_id = "r1";
  for (uint32_t i = 0; i < 2; ++i) {
    ChannelSpec c;
    c.index = i;
    c.name = "ch" + std::to_string(i);
    c.sample_rate_hz = 1024;
    r.channels.push_back(c);
  }
  return r;
}
SampleBlock block_for(const RunSpec& r, uint32_t n) {
  SampleBlock b;
  b.run_id = r.run_id;
  b.source = "s";
  b.channel_count = uint32_t(r.channels.size());
  b.sample_count = n;
  b.sample_rate_hz = r.sample_rate_hz();
  b.samples.assign(size_t(b.channel_count) * n, 0.5f);
  return b;
}
}  // namespace

TEST(Direction, RoundTripsEveryCode) {
  for (int d = -6; d <= 6; ++d) EXPECT_EQ(direction_from_string(direction_to_string(d)), d);
  EXPECT_EQ(direction_from_string("z"), 3);
  EXPECT_EQ(direction_from_string("-ry"), -5);
  EXPECT_THROW(direction_from_string("+W"), std::invalid_argument);
}

TEST(ChannelKind, NamesRoundTripAndUnknownIsNamed) {
  for (int k = 0; k <= 6; ++k) {
    auto kind = static_cast<ChannelKind>(k);
    EXPECT_EQ(channel_kind_from_string(to_string(kind)), kind);
  }
  try {
    channel_kind_from_string("strain");
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("strain"), std::string::npos);
  }
}

TEST(ValidateRun, AcceptsGoodRunAndNamesBadField) {
  RunSpec r = two_channel_run();
  EXPECT_NO_THROW(validate_run(r));
  r.channels[1].sample_rate_hz = 2048;
  try {
    validate_run(r);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("channel 1"), std::string::npos) << e.what();
  }
  r = two_channel_run();
  r.run_id = "bad id!";
  EXPECT_THROW(validate_run(r), std::invalid_argument);
  r = two_channel_run();
  r.channels[0].kind = ChannelKind::kEncoderAngle;
  EXPECT_THROW(validate_run(r), std::invalid_argument);
}

TEST(CheckBlock, RejectsWithReason) {
  const RunSpec r = two_channel_run();
  SampleBlock b = block_for(r, 16);
  EXPECT_EQ(check_block(r, b), "");
  SampleBlock nan = b;
  nan.samples[16 + 3] = std::numeric_limits<float>::quiet_NaN();
  nan.first_sample = 100;
  const std::string why = check_block(r, nan);
  EXPECT_NE(why.find("channel 1"), std::string::npos) << why;
  EXPECT_NE(why.find("sample 103"), std::string::npos) << why;
  SampleBlock wrong = b;
  wrong.channel_count = 3;
  EXPECT_NE(check_block(r, wrong).find("3 channels"), std::string::npos);
  SampleBlock rate = b;
  rate.sample_rate_hz = 1000;
  EXPECT_NE(check_block(r, rate).find("sample rate"), std::string::npos);
  SampleBlock inf = b;
  inf.samples[0] = std::numeric_limits<float>::infinity();
  EXPECT_NE(check_block(r, inf), "");
}

// Issue 15: what a peer declares is checked against core/data/limits.h, naming the field.
TEST(Limits, RunsAndBlocksBeyondTheLimitsAreRefusedNamingThem) {
  RunSpec r = two_channel_run();
  RunSpec wide = r;
  for (uint32_t i = 2; i <= kMaxChannels; ++i) {  // kMaxChannels + 1 channels
    ChannelSpec c = r.channels[0];
    c.index = i;
    c.name = "ch" + std::to_string(i);
    wide.channels.push_back(c);
  }
  try {
    validate_run(wide);
    ADD_FAILURE() << "a run of " << wide.channels.size() << " channels was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(
        std::string(e.what()).find("the number of channels is 16385, more than the limit of 16384"),
        std::string::npos)
        << e.what();
  }
  wide.channels.pop_back();
  EXPECT_NO_THROW(validate_run(wide));  // exactly at the limit

  RunSpec long_name = r;
  long_name.channels[1].name.assign(kMaxNameBytes + 1, 'n');
  EXPECT_THROW(validate_run(long_name), std::invalid_argument);

  // A block that claims more values than the limit: refused on its declaration, whatever
  // it carries (here nothing), so the check never reads past what was received.
  RunSpec one = r;
  one.channels.pop_back();
  SampleBlock claims;
  claims.run_id = one.run_id;
  claims.source = "s";
  claims.channel_count = 1;
  claims.sample_count = uint32_t(kMaxBlockValues + 1);
  claims.sample_rate_hz = one.sample_rate_hz();
  const std::string why = check_block(one, claims);
  EXPECT_NE(why.find("more than the limit of 67108864"), std::string::npos) << why;
}
