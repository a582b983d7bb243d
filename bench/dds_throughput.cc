// bench_dds_throughput: raw DDS throughput of SampleBlocks, no store (docs/benchmarks.md).
//
// Two processes on one domain/partition:
//   bench_dds_throughput --sub --domain 210 --partition p [--timeout 60]
//   bench_dds_throughput --pub --domain 210 --partition p --channels 512 --samples 512 --seconds 10
// The publisher writes SampleBlocks of C channels x S float32 samples on modalab/samples
// with the "samples_writer" profile (RELIABLE, KEEP_ALL, 256 in flight, asynchronous) as
// fast as write() accepts them (or at --rate blocks/s), for T seconds, then an end marker
// (sequence_number = 2^64-1, no samples), then waits until the reader has acknowledged
// everything. The subscriber ("samples_reader" profile) takes every block, checks that
// the sequence numbers are 0, 1, 2, ... with nothing missing, and measures throughput and
// latency (now - sent_time_ns, both CLOCK_REALTIME on one host). Each side prints one JSON
// line on stdout. The transports are those of the QoS file (MODALAB_QOS=..., see
// bench/qos/). A benchmark: it prints figures, it never fails on them.
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <fastdds/dds/core/status/PublicationMatchedStatus.hpp>
#include <fastdds/dds/core/status/SubscriptionMatchedStatus.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <iostream>
#include <limits>
#include <nlohmann/json.hpp>
#include <thread>
#include <vector>

#include "idl/modalabPubSubTypes.h"
#include "services/common/cli.h"
#include "services/common/dds.h"
#include "services/common/process.h"

namespace fdds = eprosima::fastdds::dds;
namespace services = modalab::services;
namespace msg = modalab::msg;
using Clock = std::chrono::steady_clock;
using json = nlohmann::json;

namespace {

constexpr uint64_t kEndMarker = std::numeric_limits<uint64_t>::max();

double cpu_seconds() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return double(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
         double(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec) / 1e6;
}

double seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

double quantile(std::vector<float>& v, double q) {
  if (v.empty()) return 0;
  const size_t k = std::min(v.size() - 1, size_t(q * double(v.size() - 1) + 0.5));
  std::nth_element(v.begin(), v.begin() + long(k), v.end());
  return double(v[k]);
}

struct Options {
  bool pub = false, sub = false;
  uint32_t channels = 512, samples = 512;
  double seconds = 10, rate = 0, timeout = 60, match_timeout = 30;
  std::string label;
};

int run_pub(services::Participant& p, const Options& o) {
  auto* topic = p.topic<msg::SampleBlockPubSubType>(services::kSamplesTopic);
  auto* w = p.writer(topic, "samples_writer");
  const auto wait_start = Clock::now();
  for (fdds::PublicationMatchedStatus st;;) {
    w->get_publication_matched_status(st);
    if (st.current_count > 0) break;
    if (services::stop_requested() || seconds(Clock::now() - wait_start) > o.match_timeout) {
      std::cerr << "bench_dds_throughput --pub: no subscriber matched\n";
      p.remove(w);
      return 5;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  // Let the reliable reader settle its first heartbeat/acknack exchange.
  std::this_thread::sleep_for(std::chrono::milliseconds(200));

  msg::SampleBlock b;
  b.run_id("bench");
  b.source("bench_dds_throughput");
  b.channel_count(o.channels);
  b.sample_count(o.samples);
  b.sample_rate_hz(51200);
  b.samples().resize(size_t(o.channels) * o.samples);
  for (size_t i = 0; i < b.samples().size(); ++i) b.samples()[i] = float(i % 1000) * 1e-3f;
  const double block_bytes = double(b.samples().size()) * sizeof(float);

  uint64_t seq = 0, write_refused = 0;
  const double cpu0 = cpu_seconds();
  const auto t0 = Clock::now();
  const auto until =
      t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.seconds));
  double max_behind_s = 0;
  while (!services::stop_requested()) {
    auto now = Clock::now();
    if (now >= until) break;
    if (o.rate > 0) {
      const auto due = t0 + std::chrono::duration_cast<Clock::duration>(
                                std::chrono::duration<double>(double(seq) / o.rate));
      if (now < due) {
        std::this_thread::sleep_until(due);
        now = Clock::now();
      }
      max_behind_s = std::max(max_behind_s, seconds(now - due));
    }
    b.sequence_number(seq);
    b.first_sample(seq * o.samples);
    b.sent_time_ns(services::now_ns());
    if (!w->write(&b)) {  // history full for max_blocking_time (1 s): try the same block again
      ++write_refused;
      continue;
    }
    ++seq;
  }
  const auto t_written = Clock::now();
  msg::SampleBlock end;
  end.run_id("bench");
  end.source("bench_dds_throughput");
  end.sequence_number(kEndMarker);
  end.sent_time_ns(services::now_ns());
  while (!w->write(&end) && !services::stop_requested()) {
  }
  const bool acked = w->wait_for_acknowledgments(eprosima::fastrtps::Duration_t(
                         int32_t(o.timeout), 0)) == ReturnCode_t::RETCODE_OK;
  const auto t_acked = Clock::now();
  const double cpu = cpu_seconds() - cpu0;
  const double wall = seconds(t_acked - t0);
  json j{{"side", "pub"},
         {"label", o.label},
         {"channels", o.channels},
         {"samples", o.samples},
         {"block_kib", block_bytes / 1024},
         {"blocks", seq},
         {"megabytes", double(seq) * block_bytes / 1e6},
         {"write_seconds", seconds(t_written - t0)},
         {"seconds", wall},
         {"mb_per_s", double(seq) * block_bytes / 1e6 / wall},
         {"blocks_per_s", double(seq) / wall},
         {"write_refused", write_refused},
         {"all_acknowledged", acked},
         {"rate", o.rate},
         {"max_behind_s", max_behind_s},
         {"cpu_s", cpu},
         {"cpu_pct", 100 * cpu / wall}};
  std::cout << j.dump() << std::endl;
  p.remove(w);
  return acked ? 0 : 1;
}

int run_sub(services::Participant& p, const Options& o) {
  auto* topic = p.topic<msg::SampleBlockPubSubType>(services::kSamplesTopic);
  auto* r = p.reader(topic, "samples_reader");
  msg::SampleBlock b;
  fdds::SampleInfo info;
  std::vector<float> latency_ms;
  latency_ms.reserve(1 << 20);
  uint64_t expected = 0, blocks = 0, missing = 0, out_of_order = 0, bytes = 0;
  uint32_t channels = 0, samples = 0;
  bool ended = false, started = false;
  Clock::time_point t_first{}, t_last{};
  double cpu0 = 0;
  auto last_data = Clock::now();
  while (!services::stop_requested()) {
    if (r->take_next_sample(&b, &info) != ReturnCode_t::RETCODE_OK) {
      if (seconds(Clock::now() - last_data) > o.timeout) break;
      r->wait_for_unread_message(eprosima::fastrtps::Duration_t(0, 100000000));
      continue;
    }
    if (!info.valid_data) continue;
    const auto now = Clock::now();
    last_data = now;
    if (b.sequence_number() == kEndMarker) {
      ended = true;
      break;
    }
    if (!started) {
      started = true;
      t_first = now;
      cpu0 = cpu_seconds();
      channels = b.channel_count();
      samples = b.sample_count();
    }
    t_last = now;
    latency_ms.push_back(float(double(services::now_ns() - b.sent_time_ns()) / 1e6));
    const uint64_t s = b.sequence_number();
    if (s == expected)
      ++expected;
    else if (s > expected) {
      missing += s - expected;
      expected = s + 1;
    } else
      ++out_of_order;  // a duplicate or a late block: reliable KEEP_ALL should never
    ++blocks;
    bytes += b.samples().size() * sizeof(float);
  }
  const double cpu = started ? cpu_seconds() - cpu0 : 0;
  // The first block starts the clock: count the blocks after it over the time they took.
  const double wall = started ? seconds(t_last - t_first) : 0;
  const double per_block = blocks ? double(bytes) / double(blocks) : 0;
  const double mbps = wall > 0 ? double(blocks - 1) * per_block / 1e6 / wall : 0;
  json j{{"side", "sub"},
         {"label", o.label},
         {"channels", channels},
         {"samples", samples},
         {"block_kib", per_block / 1024},
         {"blocks", blocks},
         {"megabytes", double(bytes) / 1e6},
         {"seconds", wall},
         {"mb_per_s", mbps},
         {"blocks_per_s", wall > 0 ? double(blocks - 1) / wall : 0},
         {"missing", missing},
         {"out_of_order", out_of_order},
         {"ended", ended},
         {"complete", ended && missing == 0 && out_of_order == 0 && blocks == expected},
         {"latency_median_ms", quantile(latency_ms, 0.5)},
         {"latency_p99_ms", quantile(latency_ms, 0.99)},
         {"latency_max_ms", quantile(latency_ms, 1.0)},
         {"cpu_s", cpu},
         {"cpu_pct", wall > 0 ? 100 * cpu / wall : 0}};
  std::cout << j.dump() << std::endl;
  p.remove(r);
  return ended && missing == 0 ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "bench_dds_throughput: raw DDS throughput of modalab SampleBlocks, no store.\n"
      "Start --sub first, then --pub on the same --domain/--partition; each prints a JSON\n"
      "line. Transports come from the QoS file (MODALAB_QOS=bench/qos/udp-only.xml ...)."};
  services::CommonFlags flags;
  services::add_dds_flags(app, flags);
  Options o;
  auto* pub = app.add_flag("--pub", o.pub, "publish");
  auto* sub = app.add_flag("--sub", o.sub, "subscribe, count and check");
  pub->excludes(sub);
  app.add_option("--channels", o.channels, "channels per block")->capture_default_str();
  app.add_option("--samples", o.samples, "samples per channel per block")->capture_default_str();
  app.add_option("--seconds", o.seconds, "publish for this long")->capture_default_str();
  app.add_option("--rate", o.rate, "blocks per second (0: as fast as possible)")
      ->capture_default_str();
  app.add_option("--timeout", o.timeout,
                 "sub: give up after this long without data; pub: longest wait for acks")
      ->capture_default_str();
  app.add_option("--label", o.label, "copied into the JSON line");
  if (auto rc = services::parse_command_line(app, argc, argv)) return *rc;
  if (!o.pub && !o.sub) {
    std::cerr << "bench_dds_throughput: --pub or --sub\n";
    return services::kExitUsage;
  }
  services::setup_logging(o.pub ? "bench-pub" : "bench-sub", flags.log_level);
  services::install_stop_handlers();
  try {
    services::Participant participant(services::dds_options(flags));
    return o.pub ? run_pub(participant, o) : run_sub(participant, o);
  } catch (const std::exception& e) {
    std::cerr << "bench_dds_throughput: " << e.what() << "\n";
    return services::kExitBadInput;
  }
}
