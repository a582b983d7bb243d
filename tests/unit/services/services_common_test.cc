// services/common pieces that need no second process: DDS type mapping, run JSON, the
// plot writer, the CLI parse helper.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <thread>

#include "../../support/test_domain.h"
#include "services/common/cli.h"
#include "services/common/convert.h"
#include "services/common/dds.h"
#include "services/common/plot.h"
#include "services/common/process.h"
#include "services/common/run_json.h"

using namespace modalab;
using namespace modalab::services;

namespace {
core::data::RunSpec sample_run() {
  core::data::RunSpec r;
  r.run_id = "r-42";
  r.rig = "rig";
  r.component = "paddle B";
  r.test_kind = "impact";
  r.source = "lab-pc";
  r.description = "hammer at node 3, \"soft\" tip";
  r.start_time_ns = 1797000000123456789;
  for (uint32_t i = 0; i < 3; ++i) {
    core::data::ChannelSpec c;
    c.index = i;
    c.name = "ch " + std::to_string(i);
    c.kind = i == 2 ? core::data::ChannelKind::kEncoderAngle : core::data::ChannelKind::kForce;
    c.node = int32_t(100 + i);
    c.direction = -int32_t(i + 1);
    c.unit = i == 2 ? "rad" : "N";
    c.sensitivity = 2.5 + i;
    c.sample_rate_hz = 51200;
    c.counts_per_rev = i == 2 ? 8192 : 0;
    r.channels.push_back(c);
  }
  return r;
}
}  // namespace

TEST(Convert, RunAndChannelsRoundTripThroughTheDdsTypes) {
  const auto r = sample_run();
  std::vector<msg::ChannelSpec> chans;
  for (auto it = r.channels.rbegin(); it != r.channels.rend(); ++it)
    chans.push_back(to_msg(r.run_id, *it));
  EXPECT_EQ(from_msg(to_msg(r), chans), r);
  chans.pop_back();  // channel 0 missing
  try {
    from_msg(to_msg(r), chans);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("channel 0 not received"), std::string::npos) << e.what();
  }
}

// Issue 15: a RunSpec from another host that declares more channels than the limit is
// refused naming it, before the channels are allocated.
TEST(Convert, ARunDeclaringMoreChannelsThanTheLimitIsRefusedBeforeAllocating) {
  msg::RunSpec m = to_msg(sample_run());
  m.channel_count(1000000000);
  try {
    from_msg(m, {});
    FAIL() << "accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(
        std::string(e.what()).find("channel_count is 1000000000, more than the limit of 16384"),
        std::string::npos)
        << e.what();
  }
}

TEST(Convert, SampleBlockRoundTripsBitExact) {
  core::data::SampleBlock b;
  b.run_id = "r";
  b.source = "s";
  b.sequence = 17;
  b.first_sample = 17 * 512;
  b.channel_count = 2;
  b.sample_count = 3;
  b.sample_rate_hz = 51200;
  b.samples = {1.f, -0.f, 1e-40f, 3.4e38f, NAN, -7.25f};
  msg::SampleBlock m;
  to_msg(b, m);
  auto back = from_msg(m);
  EXPECT_EQ(back.sequence, 17u);
  EXPECT_EQ(back.first_sample, b.first_sample);
  EXPECT_EQ(std::memcmp(back.samples.data(), b.samples.data(), 6 * 4), 0);
}

TEST(RunJson, RoundTripsAndNamesBadKeys) {
  const auto r = sample_run();
  EXPECT_EQ(run_from_json(run_to_json(r)), r);
  auto j = run_to_json(r);
  j["channels"][1]["kind"] = "strain";
  EXPECT_THROW(run_from_json(j), std::invalid_argument);
  j = run_to_json(r);
  j.erase("run_id");
  try {
    run_from_json(j);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("run_id"), std::string::npos) << e.what();
  }
}

TEST(Plot, NiceTicksAreRoundAndCoverTheRange) {
  EXPECT_EQ(nice_ticks(0, 10, 5), (std::vector<double>{0, 2, 4, 6, 8, 10}));
  auto t = nice_ticks(-0.037, 0.051, 4);
  ASSERT_GE(t.size(), 3u);
  for (double v : t) {
    EXPECT_GE(v, -0.037);
    EXPECT_LE(v, 0.051);
    const double k = v / 0.02;
    EXPECT_NEAR(k, std::round(k), 1e-9);  // steps of 0.02
  }
}

TEST(Plot, LogTicksAreTheDecadesInsideTheRange) {
  // reduce-frf.png's range for modes at 10..47 Hz: 0.1·10 Hz to 10·47 Hz.
  EXPECT_EQ(log_ticks(1.0, 470.0), (std::vector<double>{1, 10, 100}));
  EXPECT_EQ(log_ticks(0.15, 470.0), (std::vector<double>{1, 10, 100}));
  // A range ending on a decade keeps it (floating-point slack), and 1e-3..1e3 has 7.
  const auto six = log_ticks(0.01, 1000.0);
  ASSERT_EQ(six.size(), 6u);
  for (size_t k = 0; k < six.size(); ++k)
    EXPECT_NEAR(six[k], std::pow(10.0, int(k) - 2), 1e-15 * six[k]);
  ASSERT_EQ(log_ticks(1e-3, 1e3).size(), 7u);
  // Fewer than two decades inside: 1, 2, 5 × 10^k.
  EXPECT_EQ(log_ticks(3.0, 60.0), (std::vector<double>{5, 10, 20, 50}));
  EXPECT_EQ(log_ticks(1.5, 9.0), (std::vector<double>{2, 5}));
  // Many decades: every third of the 25 (at most max_decades ticks), from the lowest.
  const auto wide = log_ticks(1e-12, 1e12, 12);
  ASSERT_EQ(wide.size(), 9u);
  EXPECT_NEAR(wide.front(), 1e-12, 1e-27);
  for (size_t k = 1; k < wide.size(); ++k)
    EXPECT_NEAR(std::log10(wide[k] / wide[k - 1]), 3.0, 1e-12);
  // Every tick is a power of ten inside the range (the invariant).
  for (double v : log_ticks(0.37, 5.2e4)) {
    EXPECT_GE(v, 0.37);
    EXPECT_LE(v, 5.2e4);
    EXPECT_NEAR(std::log10(v), std::round(std::log10(v)), 1e-12);
  }
  // Not a log range: no ticks.
  EXPECT_TRUE(log_ticks(0, 10).empty());
  EXPECT_TRUE(log_ticks(10, 1).empty());
  EXPECT_TRUE(log_ticks(-1, 10).empty());
}

TEST(Plot, WritesAReadablePngAndNamesAFileItCannotWrite) {
  Panel p;
  p.title = "sine";
  Series s;
  for (int i = 0; i < 100000; ++i) {
    s.x.push_back(i * 1e-4);
    s.y.push_back(std::sin(i * 1e-3));
  }
  s.y[10] = NAN;  // skipped, not drawn
  p.series.push_back(s);
  const std::string file = ::testing::TempDir() + "/plot_test.png";
  write_png(file, {p, p});
  cv::Mat img = cv::imread(file);
  ASSERT_FALSE(img.empty());
  EXPECT_EQ(img.cols, 1400);
  try {
    write_png("/nonexistent-dir/x.png", {p});
    FAIL();
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent-dir/x.png"), std::string::npos);
  }
  FigureOptions bad;
  bad.width = 10;
  EXPECT_THROW(write_png(file, {p}, bad), std::invalid_argument);
}

TEST(WatchdogDeathTest, ExitsWithItsCodeWhenNotKicked) {
  EXPECT_EXIT(
      {
        Watchdog w(std::chrono::milliseconds(200), std::chrono::seconds(5), 5, "stuck loop");
        std::this_thread::sleep_for(std::chrono::seconds(5));  // a wedged write()
        std::exit(0);
      },
      ::testing::ExitedWithCode(5), "watchdog: stuck loop: no progress for 200 ms");
}

TEST(WatchdogDeathTest, ShutdownThatHangsExitsWithTheWorksCode) {
  EXPECT_EXIT(
      {
        Watchdog w(std::chrono::seconds(10), std::chrono::milliseconds(200), 5, "client");
        w.finishing(0);  // the work succeeded; then deleting the writer hangs
        std::this_thread::sleep_for(std::chrono::seconds(5));
        std::exit(1);
      },
      ::testing::ExitedWithCode(0), "shutdown did not finish within 200 ms");
}

TEST(StopHandlersDeathTest, OneStopDeliveredTwiceStopsGracefully) {
  // `timeout CMD` passes a SIGTERM to CMD and then to its process group: two signals at
  // once. The process stops as asked (here: exit 0 after seeing the stop), not with 130.
  EXPECT_EXIT(
      {
        install_stop_handlers();
        kill(getpid(), SIGTERM);
        kill(getpid(), SIGTERM);
        for (int i = 0; i < 100 && !stop_requested(); ++i)
          std::this_thread::sleep_for(std::chrono::milliseconds(10));
        std::this_thread::sleep_for(std::chrono::milliseconds(200));  // a graceful shutdown
        std::fprintf(stderr, "stopped gracefully\n");
        std::exit(stop_requested() ? 0 : 1);
      },
      ::testing::ExitedWithCode(0), "stopped gracefully");
}

TEST(StopHandlersDeathTest, ASecondStopLaterExitsAtOnce) {
  // A user's second Ctrl-C while a shutdown hangs: exit 130 at once.
  EXPECT_EXIT(
      {
        install_stop_handlers();
        kill(getpid(), SIGINT);
        std::this_thread::sleep_for(std::chrono::milliseconds(1200));
        kill(getpid(), SIGINT);
        std::this_thread::sleep_for(std::chrono::seconds(5));  // the hanging shutdown
        std::exit(0);
      },
      ::testing::ExitedWithCode(130), "");
}

TEST(Watchdog, KickedWorkIsLeftAlone) {
  Watchdog w(std::chrono::milliseconds(300), std::chrono::seconds(5), 5, "busy loop");
  for (int i = 0; i < 10; ++i) {
    w.kick();
    std::this_thread::sleep_for(std::chrono::milliseconds(60));
  }
  SUCCEED();  // still alive after 600 ms, twice the limit
}

TEST(Plot, MatrixCellsAreDarkerForLargerValues) {
  const std::string file = ::testing::TempDir() + "/matrix_test.png";
  write_matrix_png(file, {{1.0, 0.0}, {0.5, 1.0}}, {"1", "2"}, {"a", "b"}, "MAC", "fit", "test");
  cv::Mat img = cv::imread(file, cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(img.empty());
  // Cells are 64 px from (110, 70); sample each near its corner, away from the printed value.
  auto grey = [&](int i, int j) { return int(img.at<uchar>(70 + i * 64 + 8, 110 + j * 64 + 8)); };
  EXPECT_LT(grey(0, 0), 10);   // 1.0: black
  EXPECT_GT(grey(0, 1), 245);  // 0.0: white
  EXPECT_NEAR(grey(1, 0), 128, 3);
  EXPECT_THROW(write_matrix_png(file, {{1.0}}, {"1", "2"}, {"a"}, "", "", ""),
               std::invalid_argument);
}

TEST(Plot, OverlayAndMarkerShapesDrawInsideThePanel) {
  Panel p;
  p.y_min = 0;
  p.y_max = 10;
  Series poles;
  poles.markers = true;
  poles.marker = Marker::kCross;
  poles.x = {1, 2, 3};
  poles.y = {2, 4, 6};
  Series mif;
  mif.overlay = true;
  for (int i = 1; i < 100; ++i) {
    mif.x.push_back(i * 0.04);
    mif.y.push_back(1e-3 * i * i);
  }
  p.series = {poles, mif};
  const std::string file = ::testing::TempDir() + "/overlay_test.png";
  write_png(file, {p});
  EXPECT_FALSE(cv::imread(file).empty());
}

TEST(Cli, UsageErrorsExitTwoAndHelpExitsZero) {
  CLI::App app{"t"};
  int n = 0;
  app.add_option("--n", n)->check(CLI::Range(0, 5));
  const char* bad[] = {"t", "--n", "9"};
  EXPECT_EQ(parse_command_line(app, 3, const_cast<char**>(bad)), kExitUsage);
  CLI::App app2{"t"};
  const char* help[] = {"t", "--help"};
  EXPECT_EQ(parse_command_line(app2, 2, const_cast<char**>(help)), kExitOk);
  CLI::App app3{"t"};
  const char* ok[] = {"t"};
  EXPECT_EQ(parse_command_line(app3, 1, const_cast<char**>(ok)), std::nullopt);
}

// A killed process's shared-memory port keeps its lock file ("_el", unlocked); a new
// participant must not take that participant id (services/common/dds.cc says why, and
// tests/integration/participant_restart_test.cc shows what goes wrong when it does). Here
// the lock files of ids 0 and 1 of a domain are left as a kill leaves them.
TEST(Participant, TakesNoIdWhosePortsAKilledProcessLeft) {
  const modalab::testing::TestDomain domain(160, 40, unsigned(getpid()));
  const int d = domain.id();
  // Fast DDS's default port mapping: metatraffic unicast 7400 + 250 d + 10 + 2 id, user
  // unicast 7400 + 250 d + 11 + 2 id.
  auto lock_file = [&](int id, int offset) {
    return "/dev/shm/fastrtps_port" + std::to_string(7400 + 250 * d + offset + 2 * id) + "_el";
  };
  const std::vector<std::string> left = {lock_file(0, 10), lock_file(0, 11), lock_file(1, 11)};
  // Removed however the test ends: left behind, they would keep those ids taken.
  struct Remove {
    std::vector<std::string> files;
    ~Remove() {
      for (const auto& f : files) std::filesystem::remove(f);
    }
  } cleanup;
  for (const auto& f : left) {
    ASSERT_FALSE(std::filesystem::exists(f)) << f << " exists: domain " << d << " is in use";
    std::ofstream(f).put('\0');
    cleanup.files.push_back(f);
  }
  modalab::services::DdsOptions o;
  o.domain = d;
  int first_id = -1;
  {
    modalab::services::Participant p(o);
    first_id = p.get()->get_qos().wire_protocol().participant_id;
    // A second participant of the process takes the next id: the first one's ports are live.
    modalab::services::Participant q(o);
    EXPECT_EQ(q.get()->get_qos().wire_protocol().participant_id, 3);
  }
  for (const auto& f : cleanup.files) std::filesystem::remove(f);
  cleanup.files.clear();
  EXPECT_EQ(first_id, 2) << "ids 0 and 1 have a killed process's port each";
  // With the lock files gone, id 0 is taken again.
  modalab::services::Participant r(o);
  EXPECT_EQ(r.get()->get_qos().wire_protocol().participant_id, 0);
}
