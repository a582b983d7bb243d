#include "services/common/run_json.h"

#include <stdexcept>

namespace modalab::services {
using nlohmann::json;

json channel_to_json(const core::data::ChannelSpec& c) {
  return {{"index", c.index},
          {"name", c.name},
          {"kind", core::data::to_string(c.kind)},
          {"node", c.node},
          {"direction", core::data::direction_to_string(c.direction)},
          {"unit", c.unit},
          {"sensitivity", c.sensitivity},
          {"sample_rate_hz", c.sample_rate_hz},
          {"counts_per_rev", c.counts_per_rev}};
}

json run_to_json(const core::data::RunSpec& r) {
  json ch = json::array();
  for (const auto& c : r.channels) ch.push_back(channel_to_json(c));
  return {{"run_id", r.run_id},
          {"rig", r.rig},
          {"component", r.component},
          {"test_kind", r.test_kind},
          {"source", r.source},
          {"description", r.description},
          {"start_time_ns", r.start_time_ns},
          {"sample_rate_hz", r.sample_rate_hz()},
          {"channels", ch}};
}

core::data::RunSpec run_from_json(const json& j) {
  try {
    core::data::RunSpec r;
    r.run_id = j.at("run_id").get<std::string>();
    r.rig = j.value("rig", "");
    r.component = j.value("component", "");
    r.test_kind = j.value("test_kind", "");
    r.source = j.value("source", "");
    r.description = j.value("description", "");
    r.start_time_ns = j.value("start_time_ns", int64_t(0));
    for (const auto& c : j.at("channels")) {
      core::data::ChannelSpec ch;
      ch.index = c.at("index").get<uint32_t>();
      ch.name = c.value("name", "");
      ch.kind = core::data::channel_kind_from_string(c.at("kind").get<std::string>());
      ch.node = c.value("node", 0);
      ch.direction = core::data::direction_from_string(c.value("direction", "scalar"));
      ch.unit = c.value("unit", "");
      ch.sensitivity = c.value("sensitivity", 1.0);
      ch.sample_rate_hz = c.at("sample_rate_hz").get<double>();
      ch.counts_per_rev = c.value("counts_per_rev", 0u);
      r.channels.push_back(ch);
    }
    return r;
  } catch (const json::exception& e) {
    throw std::invalid_argument(std::string("run JSON: ") + e.what());
  }
}

json shard_to_json(const Shard& s) {
  return json{
      {"partition", s.partition}, {"instance", s.instance}, {"host", s.host}, {"store", s.store}};
}

Shard shard_from_json(const json& j) {
  if (!j.is_object()) throw std::invalid_argument("run listing: \"shard\" is not an object");
  return {j.value("partition", ""), j.value("instance", ""), j.value("host", ""),
          j.value("store", "")};
}

json listing_to_json(const RunListing& l) {
  json j = run_to_json(l.spec);
  j["samples"] = l.samples;
  j["blocks"] = l.blocks;
  j["described_by"] = l.described_by;
  j["written_by"] = l.written_by;
  if (!l.shard.instance.empty()) j["shard"] = shard_to_json(l.shard);
  return j;
}

RunListing listing_from_json(const json& j) {
  RunListing l;
  l.spec = run_from_json(j);
  l.samples = j.value("samples", uint64_t(0));
  l.blocks = j.value("blocks", uint64_t(0));
  l.described_by = j.value("described_by", std::vector<std::string>{});
  l.written_by = j.value("written_by", std::vector<std::string>{});
  if (j.contains("shard")) l.shard = shard_from_json(j.at("shard"));
  return l;
}

}  // namespace modalab::services
