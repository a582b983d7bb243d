// The JSON form of a run description, used in replies, `modalab runs --json` and echo.
// Keys: docs/dds.md "run JSON".
#pragma once

#include <nlohmann/json.hpp>

#include "core/data/run.h"

namespace modalab::services {

nlohmann::json channel_to_json(const core::data::ChannelSpec& c);
nlohmann::json run_to_json(const core::data::RunSpec& r);
// Throws std::invalid_argument naming the missing or bad key.
core::data::RunSpec run_from_json(const nlohmann::json& j);

}  // namespace modalab::services
