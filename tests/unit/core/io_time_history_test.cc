// core/io time histories: UFF <-> TimeHistory conversion and the CSV format.
#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <functional>
#include <limits>
#include <random>

#include "core/data/limits.h"
#include "core/io/text_file.h"
#include "core/io/time_history.h"
#include "io_test_util.h"

namespace modalab::core::io {
namespace {

using core::data::ChannelKind;
using core::data::ChannelSpec;
using testing::ScratchDir;
using testing::shared_uff;
using testing::slurp;
using testing::spit;
using testing::test_data;
using testing::Throws;

void expect_same_channel(const ChannelSpec& a, const ChannelSpec& b) {
  EXPECT_EQ(a.index, b.index);
  EXPECT_EQ(a.name, b.name);
  EXPECT_EQ(a.kind, b.kind);
  EXPECT_EQ(a.node, b.node);
  EXPECT_EQ(a.direction, b.direction);
  EXPECT_EQ(a.unit, b.unit);
  EXPECT_EQ(a.sensitivity, b.sensitivity);
  EXPECT_EQ(a.sample_rate_hz, b.sample_rate_hz);
  EXPECT_EQ(a.counts_per_rev, b.counts_per_rev);
}

void expect_bit_exact(const std::vector<float>& a, const std::vector<float>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i)
    ASSERT_EQ(std::bit_cast<uint32_t>(a[i]), std::bit_cast<uint32_t>(b[i]))
        << "sample " << i << ": " << a[i] << " vs " << b[i];
}

// One channel of every kind, with awkward names, units and sensitivities.
TimeHistory lab_history(double fs, size_t n) {
  TimeHistory th;
  th.spec.run_id = "r17.paddle-A_2";
  auto ch = [&](uint32_t index, std::string name, ChannelKind kind, int node, int dir,
                std::string unit, double sens, uint32_t cpr) {
    ChannelSpec c;
    c.index = index;
    c.name = std::move(name);
    c.kind = kind;
    c.node = node;
    c.direction = dir;
    c.unit = std::move(unit);
    c.sensitivity = sens;
    c.sample_rate_hz = fs;
    c.counts_per_rev = cpr;
    th.spec.channels.push_back(c);
  };
  ch(0, "n12+Z acc, left", ChannelKind::kAcceleration, 12, 3, "m/s^2", 0.1 + 0.2, 0);
  ch(1, "drive \"F\"", ChannelKind::kForce, 1, -3, "N", 2.2480894387096, 0);
  ch(2, "encoder", ChannelKind::kEncoderAngle, 7, 4, "rad", 1, 4096);
  ch(3, "tacho", ChannelKind::kTachoSpeed, 0, 0, "rpm", 1e-3, 0);
  ch(4, "shaft torque", ChannelKind::kTorque, 7, -6, "N m", 12.5, 0);
  ch(5, "gap", ChannelKind::kDisplacement, 30, 2, "\xc2\xb5m", 7.874e-3, 0);
  ch(6, "vel", ChannelKind::kVelocity, 31, -1, "mm/s", 100, 0);
  std::mt19937 rng(42);
  std::normal_distribution<float> g(0.0f, 10.0f);
  for (size_t c = 0; c < th.spec.channels.size(); ++c) {
    std::vector<float> s(n);
    for (float& v : s) v = g(rng);
    if (n > 3) {
      s[0] = std::numeric_limits<float>::max();
      s[1] = -std::numeric_limits<float>::denorm_min();
      s[2] = 1.0f / 3.0f;
    }
    th.samples.push_back(std::move(s));
  }
  return th;
}

void expect_same_history(const TimeHistory& a, const TimeHistory& b) {
  EXPECT_EQ(a.spec.run_id, b.spec.run_id);
  ASSERT_EQ(a.spec.channels.size(), b.spec.channels.size());
  ASSERT_EQ(a.samples.size(), b.samples.size());
  for (size_t c = 0; c < a.spec.channels.size(); ++c) {
    SCOPED_TRACE("channel " + std::to_string(c));
    expect_same_channel(a.spec.channels[c], b.spec.channels[c]);
    expect_bit_exact(a.samples[c], b.samples[c]);
  }
}

// ---------------------------------------------------------------------------------------
// UFF

TEST(TimeHistoryUff, FromHandWrittenFixture) {
  TimeHistory th = read_uff_time_history(test_data("uff_two_channel_58.uff"));
  ASSERT_EQ(th.spec.channels.size(), 2u);  // the FRF dataset is not a channel
  EXPECT_EQ(th.spec.run_id, "");           // no modalab metadata: record 2 is free text
  const ChannelSpec& a = th.spec.channels[0];
  EXPECT_EQ(a.index, 0u);
  EXPECT_EQ(a.name, "acc n12+Z");
  EXPECT_EQ(a.kind, ChannelKind::kAcceleration);
  EXPECT_EQ(a.node, 12);
  EXPECT_EQ(a.direction, 3);
  EXPECT_EQ(a.unit, "m/s^2");
  EXPECT_EQ(a.sensitivity, 1.0);
  EXPECT_EQ(a.sample_rate_hz, 51200.0);
  EXPECT_EQ(a.counts_per_rev, 0u);
  const ChannelSpec& f = th.spec.channels[1];
  EXPECT_EQ(f.index, 1u);
  EXPECT_EQ(f.kind, ChannelKind::kForce);
  EXPECT_EQ(f.direction, -3);
  EXPECT_EQ(f.unit, "N");
  EXPECT_EQ(f.sample_rate_hz, 51200.0);  // 1.95313E-05 and 1.95312E-05 agree
  EXPECT_EQ(th.samples[0], (std::vector<float>{0.1f, -0.2f, 0.3f, -0.4f, 0.5f}));
  EXPECT_EQ(th.samples[1], (std::vector<float>{1.5f, 2.25f, -3.125f, 4.0625f, 1e-3f}));
}

TEST(TimeHistoryUff, FromOtherToolsFiles) {
  TimeHistory th = read_uff_time_history(shared_uff("Sample_UFF58b_bin.uff"));
  ASSERT_EQ(th.spec.channels.size(), 1u);
  EXPECT_EQ(th.spec.channels[0].sample_rate_hz, 65536.0);
  EXPECT_EQ(th.spec.channels[0].name, "Mic 01.0Scalar");
  EXPECT_EQ(th.spec.channels[0].unit, "Pa");
  EXPECT_EQ(th.samples[0].size(), 79292u);
  TimeHistory g = read_uff_time_history(shared_uff("binary8byte.uff"));
  EXPECT_EQ(g.spec.channels[0].kind, ChannelKind::kAcceleration);
  EXPECT_EQ(g.spec.channels[0].unit, "g");
  EXPECT_EQ(g.spec.channels[0].node, 1);
  EXPECT_EQ(g.spec.channels[0].sample_rate_hz, 100.0);
}

TEST(TimeHistoryUff, KindFromSpecificDataTypeAndDirection) {
  UffFile u;
  auto add = [&](int spec_type, int dir, std::string unit) {
    UffFunction f;
    f.id[0] = "c" + std::to_string(u.functions.size());
    f.dx = 1e-3;
    f.re = {0, 1};
    f.ordinate.spec_data_type = spec_type;
    f.ordinate.unit_label = std::move(unit);
    f.response_direction = dir;
    u.functions.push_back(f);
  };
  add(12, 1, "g");
  add(13, 2, "N");
  add(13, 4, "N*m");
  add(8, 3, "m");
  add(8, -5, "rad");
  add(11, 1, "m/s");
  add(19, 0, "rpm");
  add(0, 0, "N");
  add(1, 0, "NONE");
  TimeHistory th = time_history_from_uff(u, "kinds.uff");
  std::vector<ChannelKind> kinds;
  for (const auto& c : th.spec.channels) kinds.push_back(c.kind);
  EXPECT_EQ(kinds,
            (std::vector<ChannelKind>{
                ChannelKind::kAcceleration, ChannelKind::kForce, ChannelKind::kTorque,
                ChannelKind::kDisplacement, ChannelKind::kEncoderAngle, ChannelKind::kVelocity,
                ChannelKind::kTachoSpeed, ChannelKind::kForce, ChannelKind::kAcceleration}));
  EXPECT_EQ(th.spec.channels[8].unit, "m/s^2");  // NONE: the kind's SI unit
  EXPECT_EQ(th.spec.channels[0].sample_rate_hz, 1000.0);
}

TEST(TimeHistoryUff, EveryChannelFieldRoundTripsAsciiAndBinary) {
  ScratchDir dir;
  for (double fs : {51200.0, 1000.5}) {
    TimeHistory th = lab_history(fs, 517);
    for (bool binary : {false, true}) {
      SCOPED_TRACE(std::string(binary ? "58b" : "58") + " at " + std::to_string(fs));
      write_uff_time_history(dir / "th.uff", th, binary);
      TimeHistory back = read_uff_time_history(dir / "th.uff");
      expect_same_history(th, back);
      // Other readers still see standard records.
      UffFile raw = read_uff(dir / "th.uff");
      ASSERT_EQ(raw.functions.size(), th.spec.channels.size());
      EXPECT_EQ(raw.functions[0].id[0], "n12+Z acc, left");
      EXPECT_EQ(raw.functions[0].id[1], "r17.paddle-A_2");
      EXPECT_EQ(raw.functions[0].ordinate.spec_data_type, 12);
      EXPECT_EQ(raw.functions[2].response_direction, 4);
      EXPECT_EQ(raw.functions[2].id[3].rfind("modalab ", 0), 0u);
      EXPECT_NE(raw.functions[2].id[3].find("counts_per_rev=4096"), std::string::npos);
      EXPECT_EQ(raw.functions[4].ordinate.unit_label, "N m");
      EXPECT_EQ(raw.functions[0].ordinate_precision, binary ? 2 : 4);
    }
  }
}

TEST(TimeHistoryUff, ChannelOrderAndIndicesAreKept) {
  ScratchDir dir;
  TimeHistory th = lab_history(2048, 10);
  std::swap(th.spec.channels[0].index, th.spec.channels[3].index);
  write_uff_time_history(dir / "th.uff", th, true);
  expect_same_history(th, read_uff_time_history(dir / "th.uff"));
}

TEST(TimeHistoryUff, MismatchedDxNamesTheDataset) {
  UffFile u;
  for (int i = 0; i < 3; ++i) {
    UffFunction f;
    f.dx = i == 2 ? 1.0 / 25600 : 1.0 / 51200;
    f.re = {1, 2, 3};
    f.dataset_ordinal = i + 1;
    f.line = 1 + 20 * i;
    u.functions.push_back(f);
  }
  EXPECT_TRUE(Throws<UffError>(
      [&] { time_history_from_uff(u, "runs/r9.uff"); },
      {"runs/r9.uff", "dataset #3 (type 58)", "line 41", "dx", "25600 Hz", "dataset #1"}));
  u.functions[2].dx = 1.0 / 51200;
  u.functions[1].re.pop_back();
  EXPECT_TRUE(Throws<UffError>([&] { time_history_from_uff(u, "runs/r9.uff"); },
                               {"runs/r9.uff", "dataset #2 (type 58)", "number of points"}));
  // Through a file: the second dataset's dx edited.
  ScratchDir dir;
  std::string text = slurp(test_data("uff_two_channel_58.uff"));
  size_t p = text.find("1.95313E-05");
  ASSERT_NE(p, std::string::npos);
  text.replace(p, 11, "3.90625E-05");
  spit(dir / "dx.uff", text);
  EXPECT_TRUE(
      Throws<UffError>([&] { read_uff_time_history(dir / "dx.uff"); },
                       {(dir / "dx.uff").string(), "dataset #2 (type 58)", "line 16", "25600 Hz"}));
}

TEST(TimeHistoryUff, NoTimeResponse) {
  EXPECT_TRUE(Throws<UffError>([&] { read_uff_time_history(shared_uff("uff55_translation.uff")); },
                               {"uff55_translation.uff", "no time-history dataset"}));
  EXPECT_TRUE(Throws<UffError>([&] { read_uff_time_history(shared_uff("non_ascii_header.uff")); },
                               {"non_ascii_header.uff", "function types present: 4"}));
}

TEST(TimeHistoryUff, WriterRejectsInconsistentHistories) {
  TimeHistory th = lab_history(100, 5);
  th.samples[3].pop_back();
  EXPECT_THROW(uff_from_time_history(th), std::invalid_argument);
  th = lab_history(100, 5);
  th.spec.channels[1].sample_rate_hz = 200;
  EXPECT_THROW(uff_from_time_history(th), std::invalid_argument);
  th = lab_history(100, 5);
  th.spec.channels[1].name = std::string(81, 'x');
  EXPECT_THROW(uff_from_time_history(th), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------
// CSV

TEST(TimeHistoryCsv, EveryFieldRoundTrips) {
  ScratchDir dir;
  for (double fs : {51200.0, 1000.5, 3.0}) {
    TimeHistory th = lab_history(fs, 300);
    th.spec.rig = "paddle rig";
    th.spec.component = "ETS-V paddle";
    th.spec.test_kind = "random";
    th.spec.source = "modalab-acquire@lab2";
    th.spec.description = "free-free, 3 shakers: 0-400 Hz";
    th.spec.start_time_ns = 1710237600123456789;
    write_csv_time_history(dir / "th.csv", th);
    TimeHistory back = read_csv_time_history(dir / "th.csv");
    expect_same_history(th, back);
    EXPECT_EQ(back.spec.rig, th.spec.rig);
    EXPECT_EQ(back.spec.component, th.spec.component);
    EXPECT_EQ(back.spec.test_kind, th.spec.test_kind);
    EXPECT_EQ(back.spec.source, th.spec.source);
    EXPECT_EQ(back.spec.description, th.spec.description);
    EXPECT_EQ(back.spec.start_time_ns, th.spec.start_time_ns);
    // And on through UFF.
    write_uff_time_history(dir / "th.uff", back, true);
    expect_same_history(th, read_uff_time_history(dir / "th.uff"));
  }
}

TEST(TimeHistoryCsv, PlainCsvWithHeaderOnly) {
  ScratchDir dir;
  spit(dir / "p.csv",
       "time_s,acc_x,force_in,Torque,disp_1,vel,speed\r\n"
       "0.0,1,2,3,4,5,6\r\n"
       "0.000488281,1.5,2.5,3.5,4.5,5.5,6.5\r\n"
       "0.000976563,-1,-2,-3,-4,-5,-6\r\n"
       "0.001464844,0,0,0,0,0,1e-3\r\n");
  TimeHistory th = read_csv_time_history(dir / "p.csv");
  ASSERT_EQ(th.spec.channels.size(), 6u);
  const auto& c = th.spec.channels;
  EXPECT_EQ(c[0].name, "acc_x");
  EXPECT_EQ(c[0].kind, ChannelKind::kAcceleration);
  EXPECT_EQ(c[0].unit, "m/s^2");
  EXPECT_EQ(c[1].kind, ChannelKind::kForce);
  EXPECT_EQ(c[1].unit, "N");
  EXPECT_EQ(c[2].kind, ChannelKind::kTorque);
  EXPECT_EQ(c[3].kind, ChannelKind::kDisplacement);
  EXPECT_EQ(c[4].kind, ChannelKind::kVelocity);
  EXPECT_EQ(c[5].kind, ChannelKind::kTachoSpeed);
  EXPECT_EQ(c[5].index, 5u);
  for (const auto& ch : c) {
    EXPECT_EQ(ch.sample_rate_hz, 2048.0);  // 3 / 0.001464844 s, within 1e-4 of 2048
    EXPECT_EQ(ch.sensitivity, 1.0);
    EXPECT_EQ(ch.node, 0);
    EXPECT_EQ(ch.direction, 0);
  }
  EXPECT_EQ(th.samples[0], (std::vector<float>{1, 1.5f, -1, 0}));
  EXPECT_EQ(th.samples[5][3], 1e-3f);
  EXPECT_TRUE(th.spec.run_id.empty());
}

TEST(TimeHistoryCsv, BadInputNamesFileLineAndColumn) {
  ScratchDir dir;
  const std::string good =
      "# channel: 0,a,acceleration,1,+X,m/s^2,1,100,0\n"
      "# channel: 1,b,force,2,-Z,N,1,100,0\n"
      "time_s,a,b\n"
      "0,1,2\n"
      "0.01,1,2\n"
      "0.02,1,2\n";
  spit(dir / "ok.csv", good);
  EXPECT_EQ(read_csv_time_history(dir / "ok.csv").samples[1].size(), 3u);

  std::string t = good;
  t.replace(t.find("0.01,1,2"), 8, "0.01,1,x");
  spit(dir / "garbage.csv", t);
  EXPECT_TRUE(Throws<CsvError>(
      [&] { read_csv_time_history(dir / "garbage.csv"); },
      {(dir / "garbage.csv").string(), "line 5", "column 8", "'b'", "'x' is not a number"}));

  t = good;
  t.replace(t.find("0.02,1,2"), 8, "0.05,1,2");
  spit(dir / "gap.csv", t);
  EXPECT_TRUE(Throws<CsvError>([&] { read_csv_time_history(dir / "gap.csv"); },
                               {"gap.csv", "line 6", "not uniform"}));

  t = good;
  t.replace(t.find("0,1,2\n"), 6, "0,1\n");
  spit(dir / "short.csv", t);
  EXPECT_TRUE(Throws<CsvError>([&] { read_csv_time_history(dir / "short.csv"); },
                               {"short.csv", "line 4", "2 fields"}));

  t = good;
  t.replace(t.find("force"), 5, "forse");
  spit(dir / "kind.csv", t);
  EXPECT_TRUE(Throws<CsvError>([&] { read_csv_time_history(dir / "kind.csv"); },
                               {"kind.csv", "line 2", "column 16", "forse"}));

  t = good;
  t.replace(t.find("time_s,a,b"), 10, "time_s,a,c");
  spit(dir / "names.csv", t);
  EXPECT_TRUE(Throws<CsvError>([&] { read_csv_time_history(dir / "names.csv"); },
                               {"names.csv", "line 3", "column 10", "'c'", "line 2"}));

  spit(dir / "notime.csv", "t,a\n0,1\n1,2\n");
  EXPECT_TRUE(Throws<CsvError>([&] { read_csv_time_history(dir / "notime.csv"); },
                               {"notime.csv", "line 1", "column 1", "time_s"}));

  spit(dir / "jitter.csv", "time_s,a\n0,1\n0.001,1\n0.0025,1\n0.003,1\n");
  EXPECT_TRUE(Throws<CsvError>([&] { read_csv_time_history(dir / "jitter.csv"); },
                               {"jitter.csv", "line 4", "not uniform"}));

  EXPECT_TRUE(Throws<CsvError>([&] { read_csv_time_history(dir / "missing.csv"); },
                               {"missing.csv", "cannot open file: No such file"}));
}

TEST(TextFile, ReadsEveryByteAndSaysWhyAFileCannotBeRead) {
  ScratchDir dir;
  const std::string bytes = std::string("{\"a\": 1}\r\n", 10) + std::string(1, '\0') + "end";
  spit(dir / "spec.json", bytes);
  EXPECT_EQ(read_text_file(dir / "spec.json", "the spec"), bytes);
  spit(dir / "empty.json", "");
  EXPECT_EQ(read_text_file(dir / "empty.json", "the spec"), "");
  // Read in 1 MiB pieces: a file of a whole number of them and one just past, every byte.
  for (std::size_t size : {std::size_t(1) << 21, (std::size_t(1) << 20) + 1}) {
    std::string large(size, 'x');
    for (std::size_t i = 0; i < size; i += 4093) large[i] = char('a' + i % 26);
    spit(dir / "large.json", large);
    EXPECT_EQ(read_text_file(dir / "large.json", "the model"), large) << size;
  }
  EXPECT_TRUE(Throws<std::invalid_argument>(
      [&] { read_text_file(dir / "missing.json", "the servo spec"); },
      {"missing.json: cannot read the servo spec: No such file or directory"}));
  EXPECT_TRUE(Throws<std::invalid_argument>([&] { read_text_file(dir / "", "the model"); },
                                            {": cannot read the model: it is a directory"}));
  if (::geteuid() != 0) {  // root reads a file of mode 000 anyway
    spit(dir / "locked.json", "{}");
    std::filesystem::permissions(dir / "locked.json", std::filesystem::perms::none);
    EXPECT_TRUE(
        Throws<std::invalid_argument>([&] { read_text_file(dir / "locked.json", "the model"); },
                                      {"locked.json: cannot read the model: Permission denied"}));
  }
}

// Issue 15: a header of more channels than core/data/limits.h allows is refused, naming
// the limit, before any column is kept.
TEST(TimeHistoryCsv, AHeaderOfMoreChannelsThanTheLimitIsRefused) {
  ScratchDir dir;
  std::string header = "time_s";
  for (size_t i = 0; i <= core::data::kMaxChannels; ++i) header += ",c" + std::to_string(i);
  spit(dir / "wide.csv", header + "\n0" + std::string(core::data::kMaxChannels + 1, ',') + "\n");
  EXPECT_TRUE(
      Throws<CsvError>([&] { read_csv_time_history(dir / "wide.csv"); },
                       {"wide.csv", "line 1", "16385 channels, more than the limit of 16384"}));
}

}  // namespace
}  // namespace modalab::core::io
