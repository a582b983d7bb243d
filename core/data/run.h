// The lab's data model: a run (one component test), its channels and its sample blocks.
// These are the core types that storage, services and clients share; the DDS types in
// idl/ mirror them field by field (services/common/convert.* maps between the two).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace modalab::core::data {

// What a channel measures. The unit of each kind is given by ChannelSpec::unit.
enum class ChannelKind : int32_t {
  kAcceleration = 0,
  kForce = 1,
  kEncoderAngle = 2,  // shaft encoder, quantised to counts_per_rev
  kTachoSpeed = 3,
  kTorque = 4,
  kDisplacement = 5,
  kVelocity = 6,
};

// "acceleration", "force", "encoder_angle", "tacho_speed", "torque", "displacement",
// "velocity".
std::string_view to_string(ChannelKind kind);
// Throws std::invalid_argument naming the text when it is not one of the names above.
ChannelKind channel_kind_from_string(std::string_view text);

// Measurement direction as in UFF records: 0 scalar, 1..3 = X, Y, Z, 4..6 = RX, RY, RZ,
// negative for the opposite sense.
std::string direction_to_string(int direction);  // "+X", "-RZ", "scalar"
// Accepts "+X", "X", "-ry", "scalar" and the numeric codes "3", "-4"; throws
// std::invalid_argument naming the text otherwise.
int direction_from_string(std::string_view text);

struct ChannelSpec {
  uint32_t index = 0;  // 0-based position of the channel in every SampleBlock of the run
  std::string name;    // e.g. "n12+Z acc"
  ChannelKind kind = ChannelKind::kAcceleration;
  int32_t node = 0;        // measurement node id (geometry)
  int32_t direction = 0;   // see direction_to_string
  std::string unit;        // engineering unit of the stored samples, e.g. "m/s^2", "N", "rad"
  double sensitivity = 1;  // sensor sensitivity (e.g. mV/unit) as recorded by the rig; samples
                           // are already in engineering units
  double sample_rate_hz = 0;
  uint32_t counts_per_rev = 0;  // encoder resolution; 0 when not an encoder channel

  bool operator==(const ChannelSpec&) const = default;
};

struct RunSpec {
  std::string run_id;     // unique in a store, [A-Za-z0-9._-]{1,64}
  std::string rig;        // the rig or model that produced it
  std::string component;  // the component under test
  std::string test_kind;  // "random", "impact", "free_decay", "ambient", "servo", "replay", ...
  std::string source;     // the acquisition client that streams it
  std::string description;
  int64_t start_time_ns = 0;  // UTC, ns since the Unix epoch
  std::vector<ChannelSpec> channels;

  double sample_rate_hz() const { return channels.empty() ? 0.0 : channels[0].sample_rate_hz; }
  bool operator==(const RunSpec&) const = default;
};

// A block of 10-100 ms of samples of every channel of a run. Samples are channel-major:
// samples[c * sample_count + i] is sample first_sample + i of channel c.
struct SampleBlock {
  std::string run_id;
  std::string source;
  uint64_t sequence = 0;      // 0, 1, 2, ... per (run, source), without gaps
  uint64_t first_sample = 0;  // index of the block's first sample in the run
  uint32_t channel_count = 0;
  uint32_t sample_count = 0;
  double sample_rate_hz = 0;
  std::vector<float> samples;

  float at(uint32_t channel, uint32_t i) const {
    return samples[size_t(channel) * sample_count + i];
  }
};

// The test kinds analyses act on (RunSpec::test_kind may hold others, e.g. a rig's own):
// random, impact, free_decay, ambient, sine, servo, replay, synthetic. ERA fits a
// free_decay from the release on; pLSCF segments an impact run per hit.
const std::vector<std::string>& known_test_kinds();
// Throws std::invalid_argument naming `field` and listing the known kinds when `kind` is
// not one of them.
void validate_test_kind(const std::string& kind, const std::string& field);

// Throws std::invalid_argument with a message naming the field when the run is not
// usable: bad run id, no channels, indices not 0..n-1, non-positive or differing sample
// rates, encoder without counts_per_rev, duplicate channel names.
void validate_run(const RunSpec& run);

// Why `block` cannot belong to `run`, or an empty string when it can: wrong run id,
// channel count, sample count, sample-size mismatch, sample rate mismatch, NaN/Inf
// (naming channel and sample).
std::string check_block(const RunSpec& run, const SampleBlock& block);

}  // namespace modalab::core::data
