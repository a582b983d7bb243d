// The JSON form of a run description, used in replies, `modalab runs --json` and echo.
// Keys: docs/dds.md "run JSON".
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/data/run.h"

namespace modalab::services {

nlohmann::json channel_to_json(const core::data::ChannelSpec& c);
nlohmann::json run_to_json(const core::data::RunSpec& r);
// Throws std::invalid_argument naming the missing or bad key.
core::data::RunSpec run_from_json(const nlohmann::json& j);

// Where a run is stored: the ingest service (one per stand partition) that holds it.
struct Shard {
  std::string partition;  // "" : the default partition
  std::string instance;   // its RequestServer instance ("ingest@host:pid"), to address it
  std::string host, store;
};

// A stored run as listed by `list_runs` and `modalab runs --json`: the run JSON plus
// "samples", "blocks", "described_by", "written_by" (certificate subjects, secured labs)
// and, when listed lab-wide, "shard": {"partition", "instance", "host", "store"}.
struct RunListing {
  core::data::RunSpec spec;
  uint64_t samples = 0, blocks = 0;
  std::vector<std::string> described_by, written_by;
  Shard shard;  // empty when read from a store file or the own partition's service
};
nlohmann::json listing_to_json(const RunListing& l);
// Throws std::invalid_argument naming the missing or bad key.
RunListing listing_from_json(const nlohmann::json& j);
nlohmann::json shard_to_json(const Shard& s);
Shard shard_from_json(const nlohmann::json& j);

}  // namespace modalab::services
