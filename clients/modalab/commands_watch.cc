// modalab echo TOPIC, modalab status: a DDS command-line subscriber and the list of
// processes seen on the domain.
#include <spdlog/spdlog.h>

#include <chrono>
#include <cstdio>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <thread>

#include "clients/modalab/commands.h"
#include "core/data/run.h"
#include "idl/modalabPubSubTypes.h"
#include "services/common/dds.h"
#include "services/common/process.h"
#include "services/common/rpc.h"

namespace modalab::clients {
// Keys in declaration order, so readable lines read like the IDL.
using json = nlohmann::ordered_json;
using namespace services;
namespace dds = eprosima::fastdds::dds;

namespace {

json to_json(const msg::RunSpec& m) {
  return {{"run_id", m.run_id()},
          {"rig", m.rig()},
          {"component", m.component_name()},
          {"test_kind", m.test_kind()},
          {"source", m.source()},
          {"description", m.description()},
          {"start_time_ns", m.start_time_ns()},
          {"channel_count", m.channel_count()}};
}
json to_json(const msg::ChannelSpec& m) {
  return {{"run_id", m.run_id()},
          {"index", m.index()},
          {"name", m.name()},
          {"kind", core::data::to_string(static_cast<core::data::ChannelKind>(m.kind()))},
          {"node", m.node()},
          {"direction", core::data::direction_to_string(m.direction())},
          {"unit", m.unit()},
          {"sensitivity", m.sensitivity()},
          {"sample_rate_hz", m.sample_rate_hz()},
          {"counts_per_rev", m.counts_per_rev()}};
}
bool g_with_samples = false;
json to_json(const msg::SampleBlock& m) {
  json j{{"run_id", m.run_id()},
         {"source", m.source()},
         {"sequence", m.sequence_number()},
         {"first_sample", m.first_sample()},
         {"channel_count", m.channel_count()},
         {"sample_count", m.sample_count()},
         {"sample_rate_hz", m.sample_rate_hz()},
         {"latency_ms", m.sent_time_ns() ? double(now_ns() - m.sent_time_ns()) / 1e6 : 0.0}};
  if (g_with_samples) j["samples"] = m.samples();
  return j;
}
const char* ack_status(msg::AckStatus s) {
  switch (s) {
    case msg::ACK_OK:
      return "ok";
    case msg::ACK_REJECTED:
      return "rejected";
    case msg::ACK_UNKNOWN_RUN:
      return "unknown_run";
    case msg::ACK_STORE_ERROR:
      return "store_error";
  }
  return "?";
}
json to_json(const msg::IngestAck& m) {
  return {{"run_id", m.run_id()},
          {"source", m.source()},
          {"stored_through", m.stored_through()},
          {"blocks_stored", m.blocks_stored()},
          {"duplicates", m.duplicates()},
          {"status", ack_status(m.status())},
          {"rejected_sequence", m.rejected_sequence()},
          {"message", m.message()},
          {"ingest_id", m.ingest_id()}};
}
json parse_or_text(const std::string& s) {
  json j = json::parse(s, nullptr, false);
  return j.is_discarded() ? json(s) : j;
}
json to_json(const msg::ServiceStatus& m) {
  return {{"instance", m.instance()},
          {"name", m.name()},
          {"role", m.role()},
          {"version", m.version()},
          {"host", m.host()},
          {"pid", m.pid()},
          {"state", m.state()},
          {"uptime_ms", m.uptime_ms()},
          {"detail", parse_or_text(m.detail())}};
}
json to_json(const msg::Request& m) {
  return {{"request_id", m.request_id()},
          {"client_id", m.client_id()},
          {"kind", m.kind()},
          {"body", parse_or_text(m.body_json())}};
}
json to_json(const msg::Progress& m) {
  return {{"request_id", m.request_id()}, {"client_id", m.client_id()}, {"service", m.service()},
          {"fraction", m.fraction()},     {"stage", m.stage()},         {"message", m.message()}};
}
json to_json(const msg::Reply& m) {
  return {{"request_id", m.request_id()},  {"client_id", m.client_id()},
          {"service", m.service()},        {"status", to_string(m.status())},
          {"message", m.message()},        {"result", parse_or_text(m.result_json())},
          {"data_chunks", m.data_chunks()}};
}
json to_json(const msg::DataChunk& m) {
  json j = to_json(m.block());
  j["request_id"] = m.request_id();
  j["client_id"] = m.client_id();
  j["chunk"] = m.chunk();
  return j;
}

// A readable line for people: the JSON keys in order, without quotes and braces.
std::string readable(const std::string& topic, const json& j) {
  std::string line = topic + ":";
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (it.key() == "samples") continue;
    std::string v = it->is_string() ? it->get<std::string>() : it->dump();
    if (v.size() > 120) v = v.substr(0, 117) + "...";
    line += " " + it.key() + "=" + v;
  }
  return line;
}

template <class PubSub, class T>
int echo_topic(Participant& p, const std::string& name, const std::string& profile, int count,
               bool as_json, double seconds) {
  auto* r = p.reader(p.topic<PubSub>(name), profile);
  T m;
  dds::SampleInfo info;
  int seen = 0;
  const auto end =
      std::chrono::steady_clock::now() + std::chrono::milliseconds(int64_t(seconds * 1000));
  while (!stop_requested() && (count <= 0 || seen < count)) {
    if (seconds > 0 && std::chrono::steady_clock::now() > end) break;
    if (r->take_next_sample(&m, &info) != ReturnCode_t::RETCODE_OK) {
      r->wait_for_unread_message({0, 100000000});
      continue;
    }
    if (!info.valid_data) continue;
    json j = to_json(m);
    std::cout << (as_json ? j.dump() : readable(name, j)) << std::endl;
    ++seen;
  }
  p.remove(r);
  return kExitOk;
}

}  // namespace

void add_echo_command(CLI::App& app, CommonFlags& f, std::function<int()>& fn, CLI::App*& sub) {
  sub = app.add_subcommand(
      "echo",
      "print the messages of a modalab topic as they arrive: runs, channels, samples, acks,\n"
      "status, or SERVICE/request|progress|reply|data (e.g. ingest/reply)");
  struct Args {
    std::string topic;
    int count = 0;
    bool json = false, samples = false;
    double seconds = 0;
  };
  auto a = std::make_shared<Args>();
  sub->add_option("TOPIC", a->topic, "topic, with or without the modalab/ prefix")->required();
  sub->add_option("--count", a->count, "stop after N messages (0: until Ctrl-C)");
  sub->add_option("--seconds", a->seconds, "stop after S seconds (0: no limit)");
  sub->add_flag("--json", a->json, "JSON lines (one message per line) for scripts");
  sub->add_flag("--samples", a->samples, "include sample values (samples, data topics)");
  fn = [&f, a] {
    return guarded([&] {
      std::string t = a->topic;
      if (t.rfind("modalab/", 0) == 0) t = t.substr(8);
      g_with_samples = a->samples;
      Participant p(dds_options(f));
      const std::string full = "modalab/" + t;
      if (t == "runs")
        return echo_topic<msg::RunSpecPubSubType, msg::RunSpec>(p, full, "state_reader", a->count,
                                                                a->json, a->seconds);
      if (t == "channels")
        return echo_topic<msg::ChannelSpecPubSubType, msg::ChannelSpec>(
            p, full, "state_reader", a->count, a->json, a->seconds);
      if (t == "samples")
        return echo_topic<msg::SampleBlockPubSubType, msg::SampleBlock>(
            p, full, "samples_reader", a->count, a->json, a->seconds);
      if (t == "acks")
        return echo_topic<msg::IngestAckPubSubType, msg::IngestAck>(p, full, "state_reader",
                                                                    a->count, a->json, a->seconds);
      if (t == "status")
        return echo_topic<msg::ServiceStatusPubSubType, msg::ServiceStatus>(
            p, full, "state_reader", a->count, a->json, a->seconds);
      auto slash = t.find('/');
      if (slash != std::string::npos) {
        const std::string kind = t.substr(slash + 1);
        if (kind == "request")
          return echo_topic<msg::RequestPubSubType, msg::Request>(p, full, "request_reader",
                                                                  a->count, a->json, a->seconds);
        if (kind == "progress")
          return echo_topic<msg::ProgressPubSubType, msg::Progress>(p, full, "request_reader",
                                                                    a->count, a->json, a->seconds);
        if (kind == "reply")
          return echo_topic<msg::ReplyPubSubType, msg::Reply>(p, full, "request_reader", a->count,
                                                              a->json, a->seconds);
        if (kind == "data")
          return echo_topic<msg::DataChunkPubSubType, msg::DataChunk>(
              p, full, "bulk_reader", a->count, a->json, a->seconds);
      }
      throw std::invalid_argument("unknown topic '" + a->topic +
                                  "': use runs, channels, samples, acks, status or "
                                  "SERVICE/request|progress|reply|data");
    });
  };
}

void add_status_command(CLI::App& app, CommonFlags& f, std::function<int()>& fn, CLI::App*& sub) {
  sub = app.add_subcommand("status",
                           "services and clients seen on the domain, with versions and hosts");
  auto wait_s = std::make_shared<double>(2.5);
  auto json_out = std::make_shared<bool>(false);
  sub->add_option("--wait", *wait_s, "seconds to listen")->capture_default_str();
  sub->add_flag("--json", *json_out, "one JSON document on stdout");
  fn = [&f, wait_s, json_out] {
    return guarded([&] {
      Participant p(dds_options(f));
      auto* r = p.reader(p.topic<msg::ServiceStatusPubSubType>(kStatusTopic), "state_reader");
      std::map<std::string, msg::ServiceStatus> seen;
      std::map<std::string, std::string> identity;  // by instance: the subject its handshake proved
      const auto end =
          std::chrono::steady_clock::now() + std::chrono::milliseconds(int64_t(*wait_s * 1000));
      msg::ServiceStatus m;
      dds::SampleInfo info;
      while (std::chrono::steady_clock::now() < end && !stop_requested()) {
        while (r->take_next_sample(&m, &info) == ReturnCode_t::RETCODE_OK) {
          if (info.valid_data) {
            seen[m.instance()] = m;
            identity[m.instance()] = p.subject_of(info.publication_handle);
          } else if (info.instance_state != dds::ALIVE_INSTANCE_STATE) {
            // disposed: the process said it stopped
            for (auto it = seen.begin(); it != seen.end(); ++it)
              if (it->second.state() == "stopping") {
                seen.erase(it);
                break;
              }
          }
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      }
      p.remove(r);
      if (*json_out) {
        json a = json::array();
        for (auto& [k, s] : seen) {
          json j = to_json(s);
          j["identity"] = identity[k];  // "" unsecured
          a.push_back(j);
        }
        std::cout << json{{"processes", a}}.dump(2) << std::endl;
        return int(kExitOk);
      }
      // Secured, a column with the certificate subject each process authenticated as.
      const bool secured = p.secured();
      std::printf("%-18s %-8s %-9s %-8s %-16s %7s %9s  ", "NAME", "ROLE", "STATE", "VERSION",
                  "HOST", "PID", "UPTIME s");
      if (secured) std::printf("%-26s ", "IDENTITY");
      std::printf("DETAIL\n");
      for (auto& [k, s] : seen) {
        std::printf("%-18s %-8s %-9s %-8s %-16s %7d %9.1f  ", s.name().c_str(), s.role().c_str(),
                    s.state().c_str(), s.version().c_str(), s.host().substr(0, 16).c_str(), s.pid(),
                    double(s.uptime_ms()) / 1000);
        if (secured) std::printf("%-26s ", identity[k].c_str());
        std::printf("%s\n", s.detail().substr(0, 100).c_str());
      }
      if (seen.empty())
        std::printf("(nothing seen on domain %d partition '%s' in %.1f s)\n", f.domain,
                    f.partition.c_str(), *wait_s);
      return int(kExitOk);
    });
  };
}

}  // namespace modalab::clients
