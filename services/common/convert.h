// Mapping between core::data types and the generated DDS types of idl/modalab.idl.
#pragma once

#include <vector>

#include "core/data/run.h"
#include "idl/modalab.h"

namespace modalab::services {

msg::RunSpec to_msg(const core::data::RunSpec& run);
msg::ChannelSpec to_msg(const std::string& run_id, const core::data::ChannelSpec& ch);
core::data::ChannelSpec from_msg(const msg::ChannelSpec& ch);
// A run from its RunSpec and all of its ChannelSpecs (any order); throws
// std::invalid_argument when a channel is missing or the run is not valid.
core::data::RunSpec from_msg(const msg::RunSpec& run,
                             const std::vector<msg::ChannelSpec>& channels);
// A peer's declared channel_count against core/data/limits.h, before anything is
// allocated or waited for: throws std::invalid_argument naming the run and the limit.
void check_declared_channels(const msg::RunSpec& run);

void to_msg(const core::data::SampleBlock& b, msg::SampleBlock& out);
core::data::SampleBlock from_msg(const msg::SampleBlock& b);
// The same, taking the samples out of `b` without a copy (b.samples() is left empty): the
// ingest path, where a copy of every block cost 2.7 ms/MiB (docs/benchmarks.md).
core::data::SampleBlock take_from_msg(msg::SampleBlock& b);

}  // namespace modalab::services
