#include "services/common/convert.h"

#include <algorithm>
#include <stdexcept>

#include "core/data/limits.h"

namespace modalab::services {

msg::RunSpec to_msg(const core::data::RunSpec& r) {
  msg::RunSpec m;
  m.run_id(r.run_id);
  m.rig(r.rig);
  m.component_name(r.component);
  m.test_kind(r.test_kind);
  m.source(r.source);
  m.description(r.description);
  m.start_time_ns(r.start_time_ns);
  m.channel_count(uint32_t(r.channels.size()));
  return m;
}

msg::ChannelSpec to_msg(const std::string& run_id, const core::data::ChannelSpec& c) {
  msg::ChannelSpec m;
  m.run_id(run_id);
  m.index(c.index);
  m.name(c.name);
  m.kind(static_cast<msg::ChannelKind>(c.kind));
  m.node(c.node);
  m.direction(c.direction);
  m.unit(c.unit);
  m.sensitivity(c.sensitivity);
  m.sample_rate_hz(c.sample_rate_hz);
  m.counts_per_rev(c.counts_per_rev);
  return m;
}

core::data::ChannelSpec from_msg(const msg::ChannelSpec& m) {
  core::data::ChannelSpec c;
  c.index = m.index();
  c.name = m.name();
  c.kind = static_cast<core::data::ChannelKind>(m.kind());
  c.node = m.node();
  c.direction = m.direction();
  c.unit = m.unit();
  c.sensitivity = m.sensitivity();
  c.sample_rate_hz = m.sample_rate_hz();
  c.counts_per_rev = m.counts_per_rev();
  return c;
}

void check_declared_channels(const msg::RunSpec& m) {
  core::data::check_limit("run " + m.run_id().substr(0, 64) + ": channel_count", m.channel_count(),
                          core::data::kMaxChannels);
}

core::data::RunSpec from_msg(const msg::RunSpec& m, const std::vector<msg::ChannelSpec>& channels) {
  core::data::RunSpec r;
  r.run_id = m.run_id();
  r.rig = m.rig();
  r.component = m.component_name();
  r.test_kind = m.test_kind();
  r.source = m.source();
  r.description = m.description();
  r.start_time_ns = m.start_time_ns();
  check_declared_channels(m);
  r.channels.resize(m.channel_count());
  std::vector<bool> seen(m.channel_count(), false);
  for (const auto& c : channels) {
    if (c.run_id() != m.run_id()) continue;
    if (c.index() >= m.channel_count())
      throw std::invalid_argument("run " + m.run_id() + ": channel index " +
                                  std::to_string(c.index()) + " beyond its " +
                                  std::to_string(m.channel_count()) + " channels");
    r.channels[c.index()] = from_msg(c);
    seen[c.index()] = true;
  }
  for (size_t i = 0; i < seen.size(); ++i)
    if (!seen[i])
      throw std::invalid_argument("run " + m.run_id() + ": channel " + std::to_string(i) +
                                  " not received yet");
  core::data::validate_run(r);
  return r;
}

void to_msg(const core::data::SampleBlock& b, msg::SampleBlock& m) {
  m.run_id(b.run_id);
  m.source(b.source);
  m.sequence_number(b.sequence);
  m.first_sample(b.first_sample);
  m.channel_count(b.channel_count);
  m.sample_count(b.sample_count);
  m.sample_rate_hz(b.sample_rate_hz);
  m.samples().assign(b.samples.begin(), b.samples.end());
}

namespace {
// Every field but the samples.
core::data::SampleBlock block_header(const msg::SampleBlock& m) {
  core::data::SampleBlock b;
  b.run_id = m.run_id();
  b.source = m.source();
  b.sequence = m.sequence_number();
  b.first_sample = m.first_sample();
  b.channel_count = m.channel_count();
  b.sample_count = m.sample_count();
  b.sample_rate_hz = m.sample_rate_hz();
  return b;
}
}  // namespace

core::data::SampleBlock take_from_msg(msg::SampleBlock& m) {
  core::data::SampleBlock b = block_header(m);
  b.samples.swap(m.samples());
  return b;
}

core::data::SampleBlock from_msg(const msg::SampleBlock& m) {
  core::data::SampleBlock b = block_header(m);
  b.samples.assign(m.samples().begin(), m.samples().end());
  return b;
}

}  // namespace modalab::services
