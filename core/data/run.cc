#include "core/data/run.h"

#include <algorithm>
#include <bit>
#include <cctype>
#include <cmath>
#include <set>
#include <sstream>
#include <stdexcept>

#include "core/data/limits.h"
#include "core/detail/format.h"

namespace modalab::core::data {
namespace {

constexpr std::string_view kKindNames[] = {
    "acceleration", "force", "encoder_angle", "tacho_speed", "torque", "displacement", "velocity"};
constexpr std::string_view kAxisNames[] = {"X", "Y", "Z", "RX", "RY", "RZ"};

std::string upper(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = char(std::toupper(static_cast<unsigned char>(c)));
  return out;
}

bool valid_run_id(const std::string& id) {
  if (id.empty() || id.size() > 64) return false;
  for (char c : id)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-'))
      return false;
  return true;
}

}  // namespace

std::string_view to_string(ChannelKind kind) {
  auto i = static_cast<size_t>(kind);
  if (i >= std::size(kKindNames)) return "unknown";
  return kKindNames[i];
}

ChannelKind channel_kind_from_string(std::string_view text) {
  for (size_t i = 0; i < std::size(kKindNames); ++i)
    if (text == kKindNames[i]) return static_cast<ChannelKind>(i);
  std::ostringstream msg;
  msg << "unknown channel kind '" << text << "' (expected one of:";
  for (auto n : kKindNames) msg << ' ' << n;
  msg << ')';
  throw std::invalid_argument(msg.str());
}

std::string direction_to_string(int direction) {
  if (direction == 0) return "scalar";
  int a = std::abs(direction);
  if (a > 6) return "dir" + std::to_string(direction);
  return std::string(direction < 0 ? "-" : "+") + std::string(kAxisNames[a - 1]);
}

int direction_from_string(std::string_view text) {
  std::string t = upper(text);
  if (t == "SCALAR" || t == "0") return 0;
  int sign = 1;
  std::string_view body = t;
  if (!body.empty() && (body[0] == '+' || body[0] == '-')) {
    sign = body[0] == '-' ? -1 : 1;
    body.remove_prefix(1);
  }
  if (body.size() == 1 && body[0] >= '1' && body[0] <= '6') return sign * (body[0] - '0');
  for (size_t i = 0; i < std::size(kAxisNames); ++i)
    if (body == kAxisNames[i]) return sign * int(i + 1);
  throw std::invalid_argument("unknown direction '" + std::string(text) +
                              "' (expected +X, -Y, +RZ, ..., a UFF code -6..6, or scalar)");
}

const std::vector<std::string>& known_test_kinds() {
  static const std::vector<std::string> kinds{"random", "impact", "free_decay", "ambient",
                                              "sine",   "servo",  "replay",     "synthetic"};
  return kinds;
}

void validate_test_kind(const std::string& kind, const std::string& field) {
  const auto& k = known_test_kinds();
  if (std::find(k.begin(), k.end(), kind) != k.end()) return;
  std::string list;
  for (const auto& x : k) list += (list.empty() ? "" : ", ") + x;
  throw std::invalid_argument(field + " '" + kind + "' is not a test kind (" + list + ")");
}

void validate_run(const RunSpec& run) {
  if (!valid_run_id(run.run_id))
    throw std::invalid_argument("run id '" + run.run_id +
                                "' is not 1-64 characters of letters, digits, '.', '_' or '-'");
  const std::string where = "run " + run.run_id + ": ";
  if (run.channels.empty()) throw std::invalid_argument(where + "has no channels");
  check_limit(where + "the number of channels", run.channels.size(), kMaxChannels);
  for (const auto& [field, text] :
       {std::pair{"source", &run.source}, std::pair{"rig", &run.rig},
        std::pair{"component", &run.component}, std::pair{"test_kind", &run.test_kind}})
    check_limit(where + field + " length in bytes", text->size(), kMaxNameBytes);
  std::set<std::string> names;
  const double fs = run.channels[0].sample_rate_hz;
  for (size_t i = 0; i < run.channels.size(); ++i) {
    const ChannelSpec& ch = run.channels[i];
    const std::string cw = where + "channel " + std::to_string(i) + " ('" + ch.name + "'): ";
    if (ch.index != i)
      throw std::invalid_argument(cw + "index is " + std::to_string(ch.index) + ", expected " +
                                  std::to_string(i));
    if (!(ch.sample_rate_hz > 0) || !std::isfinite(ch.sample_rate_hz))
      throw std::invalid_argument(cw + "sample_rate_hz must be positive, is " +
                                  detail::precise(ch.sample_rate_hz));
    if (ch.sample_rate_hz != fs)
      throw std::invalid_argument(cw + "sample_rate_hz " + detail::precise(ch.sample_rate_hz) +
                                  " differs from channel 0's " + detail::precise(fs) +
                                  " (one rate per run)");
    if (ch.kind == ChannelKind::kEncoderAngle && ch.counts_per_rev == 0)
      throw std::invalid_argument(cw + "encoder channel needs counts_per_rev > 0");
    if (std::abs(ch.direction) > 6)
      throw std::invalid_argument(cw + "direction " + std::to_string(ch.direction) +
                                  " outside -6..6");
    if (!std::isfinite(ch.sensitivity) || ch.sensitivity == 0)
      throw std::invalid_argument(cw + "sensitivity must be finite and non-zero");
    check_limit(cw + "name length in bytes", ch.name.size(), kMaxNameBytes);
    check_limit(cw + "unit length in bytes", ch.unit.size(), kMaxNameBytes);
    if (!ch.name.empty() && !names.insert(ch.name).second)
      throw std::invalid_argument(cw + "duplicate channel name");
  }
}

std::string check_block(const RunSpec& run, const SampleBlock& block) {
  std::ostringstream msg;
  const std::string where = "block " + std::to_string(block.sequence) + " of run " + block.run_id +
                            " from " + block.source + ": ";
  if (block.run_id != run.run_id) return where + "belongs to run " + run.run_id + " instead";
  if (block.channel_count != run.channels.size())
    return where + "has " + std::to_string(block.channel_count) + " channels, the run has " +
           std::to_string(run.channels.size());
  if (block.sample_count == 0) return where + "has no samples";
  if (size_t(block.channel_count) * block.sample_count > kMaxBlockValues)
    return where + "declares " + std::to_string(block.channel_count) + " x " +
           std::to_string(block.sample_count) + " values, " +
           over_limit(size_t(block.channel_count) * block.sample_count, kMaxBlockValues);
  if (block.samples.size() != size_t(block.channel_count) * block.sample_count)
    return where + "carries " + std::to_string(block.samples.size()) + " values, expected " +
           std::to_string(size_t(block.channel_count) * block.sample_count) +
           " (channels x samples)";
  if (block.sample_rate_hz != run.sample_rate_hz()) {
    msg << where << "sample rate " << block.sample_rate_hz << " Hz differs from the run's "
        << run.sample_rate_hz() << " Hz";
    return msg.str();
  }
  // Inf and NaN have the all-ones exponent: one branch-free pass over the bits (the ingest
  // path checks every sample it receives), then the search that names the sample.
  uint32_t non_finite = 0;
  for (float v : block.samples)
    non_finite |= uint32_t((std::bit_cast<uint32_t>(v) & 0x7F800000u) == 0x7F800000u);
  if (non_finite == 0) return {};
  for (uint32_t c = 0; c < block.channel_count; ++c)
    for (uint32_t i = 0; i < block.sample_count; ++i)
      if (!std::isfinite(block.at(c, i))) {
        msg << where << "channel " << c << " ('" << run.channels[c].name << "') sample "
            << block.first_sample + i << " is " << block.at(c, i);
        return msg.str();
      }
  return {};
}

}  // namespace modalab::core::data
