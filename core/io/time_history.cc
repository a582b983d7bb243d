// Time histories to and from UFF 58/58b: one function-type-1 dataset per channel, with
// the ChannelSpec fields that UFF has no record for kept as "modalab key=value" metadata
// in ID records 4-5 (docs/formats.md, "UFF support").
#include "core/io/time_history.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <map>
#include <set>
#include <stdexcept>

#include "core/detail/format.h"
#include "core/io/time_history_internal.h"

namespace modalab::core::io {

namespace {

using core::data::ChannelKind;
using core::data::ChannelSpec;

constexpr std::string_view kMetaPrefix = "modalab";

std::string percent_encode(std::string_view s) {
  static const char* hex = "0123456789ABCDEF";
  std::string out;
  for (char ch : s) {
    unsigned char c = static_cast<unsigned char>(ch);
    if (c <= 0x20 || c >= 0x7F || c == '%' || c == '=') {
      out += '%';
      out += hex[c >> 4];
      out += hex[c & 15];
    } else {
      out += ch;
    }
  }
  return out;
}

bool percent_decode(std::string_view s, std::string& out) {
  out.clear();
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i] != '%') {
      out += s[i];
      continue;
    }
    if (i + 2 >= s.size()) return false;
    int v = 0;
    auto [p, ec] = std::from_chars(s.data() + i + 1, s.data() + i + 3, v, 16);
    if (ec != std::errc() || p != s.data() + i + 3) return false;
    out += static_cast<char>(v);
    i += 2;
  }
  return true;
}

bool rotational(int direction) {
  int a = std::abs(direction);
  return a >= 4 && a <= 6;
}

using detail::lower;

ChannelKind kind_from_unit(std::string_view unit_label, int direction) {
  std::string u = lower(unit_label);
  u.erase(std::remove(u.begin(), u.end(), ' '), u.end());
  static const std::set<std::string> acc = {"g",      "m/s^2", "m/s2",   "m/s\xc2\xb2",
                                            "mm/s^2", "mm/s2", "in/s^2", "ft/s^2"};
  static const std::set<std::string> force = {"n", "kn", "lbf", "lb"};
  static const std::set<std::string> torque = {"n*m", "nm", "n.m", "n-m", "n\xc2\xb7m", "lbf*in"};
  static const std::set<std::string> disp = {"m", "mm", "um", "\xc2\xb5m", "in"};
  static const std::set<std::string> vel = {"m/s", "mm/s", "in/s"};
  static const std::set<std::string> speed = {"rpm", "rad/s", "1/min"};
  static const std::set<std::string> angle = {"rad", "deg", "\xc2\xb0"};
  if (acc.count(u)) return ChannelKind::kAcceleration;
  if (force.count(u)) return rotational(direction) ? ChannelKind::kTorque : ChannelKind::kForce;
  if (torque.count(u)) return ChannelKind::kTorque;
  if (disp.count(u)) return ChannelKind::kDisplacement;
  if (vel.count(u)) return ChannelKind::kVelocity;
  if (speed.count(u)) return ChannelKind::kTachoSpeed;
  if (angle.count(u)) return ChannelKind::kEncoderAngle;
  return ChannelKind::kAcceleration;
}

ChannelKind kind_from_uff(const UffFunction& fn) {
  const bool rot = rotational(fn.response_direction);
  switch (fn.ordinate.spec_data_type) {
    case 12:
      return ChannelKind::kAcceleration;
    case 9:
    case 13:
      return rot ? ChannelKind::kTorque : ChannelKind::kForce;
    case 8:
      return rot ? ChannelKind::kEncoderAngle : ChannelKind::kDisplacement;
    case 11:
      return ChannelKind::kVelocity;
    case 19:
      return ChannelKind::kTachoSpeed;
    default:
      return kind_from_unit(fn.ordinate.unit_label, fn.response_direction);
  }
}

int spec_data_type(ChannelKind kind) {
  switch (kind) {
    case ChannelKind::kAcceleration:
      return 12;
    case ChannelKind::kForce:
      return 13;
    case ChannelKind::kEncoderAngle:
      return 8;
    case ChannelKind::kTachoSpeed:
      return 19;
    case ChannelKind::kTorque:
      return 13;
    case ChannelKind::kDisplacement:
      return 8;
    case ChannelKind::kVelocity:
      return 11;
  }
  return 0;
}

bool is_none(std::string_view s) { return s.empty() || s == "NONE"; }

// key=value pairs of the modalab metadata in ID records 4 and 5; empty when there is none.
std::map<std::string, std::string> metadata(const UffFunction& fn, const std::string& file) {
  std::map<std::string, std::string> out;
  for (int r = 3; r < 5; ++r) {
    std::string_view s = fn.id[r];
    if (s.substr(0, kMetaPrefix.size()) != kMetaPrefix ||
        (s.size() > kMetaPrefix.size() && s[kMetaPrefix.size()] != ' '))
      continue;
    s.remove_prefix(kMetaPrefix.size());
    size_t i = 0;
    while (i < s.size()) {
      while (i < s.size() && s[i] == ' ') ++i;
      if (i >= s.size()) break;
      size_t e = s.find(' ', i);
      if (e == std::string_view::npos) e = s.size();
      std::string_view tok = s.substr(i, e - i);
      i = e;
      size_t eq = tok.find('=');
      std::string value;
      if (eq == std::string_view::npos || !percent_decode(tok.substr(eq + 1), value))
        throw UffError(file, fn.dataset_ordinal, 58, fn.line,
                       "record " + std::to_string(r + 1) + " (modalab metadata)",
                       "'" + std::string(tok) + "' is not key=value");
      out[std::string(tok.substr(0, eq))] = value;
    }
  }
  return out;
}

template <typename T>
T meta_number(const std::map<std::string, std::string>& m, const std::string& key, T fallback,
              const UffFunction& fn, const std::string& file) {
  auto it = m.find(key);
  if (it == m.end()) return fallback;
  T v{};
  const std::string& s = it->second;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || p != s.data() + s.size())
    throw UffError(file, fn.dataset_ordinal, 58, fn.line, "record 4 (modalab metadata) " + key,
                   "'" + s + "' is not a number");
  return v;
}

}  // namespace

TimeHistory time_history_from_uff(const UffFile& uff,
                                  const std::filesystem::path& file_for_errors) {
  const std::string file = file_for_errors.string();
  TimeHistory th;
  const UffFunction* first = nullptr;
  double first_rate = 0;
  std::set<std::string> names;
  for (const UffFunction& fn : uff.functions) {
    if (fn.function_type != 1) continue;
    auto fail = [&](const std::string& field, const std::string& problem) {
      throw UffError(file, fn.dataset_ordinal, 58, fn.line, field, problem);
    };
    if (fn.is_complex())
      fail("record 7 field 1 (ordinate data type)", "a time history must be real");
    if (!fn.even)
      fail("record 7 field 3 (abscissa spacing)", "a time history must be evenly spaced");
    if (!(fn.dx > 0) || !std::isfinite(fn.dx))
      fail("record 7 field 5 (abscissa increment)",
           "dx " + detail::number(fn.dx) + " is not positive");
    const double rate = sample_rate_hz(fn);
    if (first == nullptr) {
      first = &fn;
      first_rate = rate;
    } else {
      if (std::abs(rate - first_rate) > 1e-9 * first_rate)
        fail("record 7 field 5 (abscissa increment)",
             "dx " + internal::shortest(fn.dx) + " (" + internal::shortest(rate) +
                 " Hz) differs from dx " + internal::shortest(first->dx) + " (" +
                 internal::shortest(first_rate) + " Hz) of dataset #" +
                 std::to_string(first->dataset_ordinal));
      if (fn.re.size() != first->re.size())
        fail("record 7 field 2 (number of points)",
             std::to_string(fn.re.size()) + " points differ from " +
                 std::to_string(first->re.size()) + " of dataset #" +
                 std::to_string(first->dataset_ordinal));
    }
    const auto meta = metadata(fn, file);
    ChannelSpec ch;
    ch.index = static_cast<uint32_t>(th.spec.channels.size());
    ch.node = fn.response_node;
    ch.direction = fn.response_direction;
    ch.sample_rate_hz = rate;
    if (!meta.empty()) {
      ch.index = meta_number<uint32_t>(meta, "index", ch.index, fn, file);
      ch.name = fn.id[0];
      if (auto it = meta.find("kind"); it != meta.end()) {
        try {
          ch.kind = core::data::channel_kind_from_string(it->second);
        } catch (const std::invalid_argument& e) {
          fail("record 4 (modalab metadata) kind", e.what());
        }
      } else {
        ch.kind = kind_from_uff(fn);
      }
      auto unit = meta.find("unit");
      ch.unit = unit != meta.end()
                    ? unit->second
                    : (is_none(fn.ordinate.unit_label) ? internal::default_unit(ch.kind)
                                                       : fn.ordinate.unit_label);
      ch.sensitivity = meta_number<double>(meta, "sensitivity", 1.0, fn, file);
      ch.counts_per_rev = meta_number<uint32_t>(meta, "counts_per_rev", 0, fn, file);
      double fs = meta_number<double>(meta, "fs", rate, fn, file);
      // The exact rate from the metadata, unless the file was edited so that dx disagrees.
      if (std::abs(fs - rate) <= 1e-5 * rate) ch.sample_rate_hz = fs;
      if (th.spec.run_id.empty() && !is_none(fn.id[1])) th.spec.run_id = fn.id[1];
    } else {
      ch.kind = kind_from_uff(fn);
      ch.unit = is_none(fn.ordinate.unit_label) ? internal::default_unit(ch.kind)
                                                : fn.ordinate.unit_label;
      if (!is_none(fn.id[0])) {
        ch.name = fn.id[0];
      } else if (!is_none(fn.response_entity)) {
        ch.name = fn.response_entity;
      } else {
        ch.name = std::to_string(fn.response_node) +
                  core::data::direction_to_string(fn.response_direction);
      }
      if (names.count(ch.name)) ch.name += " #" + std::to_string(ch.index);
    }
    names.insert(ch.name);
    th.spec.channels.push_back(ch);
    std::vector<float> s(fn.re.size());
    for (size_t i = 0; i < s.size(); ++i) s[i] = static_cast<float>(fn.re[i]);
    th.samples.push_back(std::move(s));
  }
  if (first == nullptr) {
    std::string types;
    for (const UffFunction& fn : uff.functions) types += " " + std::to_string(fn.function_type);
    throw UffError(file, 0, 0, 0, "",
                   "no time-history dataset (58 with function type 1)" +
                       (types.empty() ? std::string(" and no dataset 58 at all")
                                      : "; function types present:" + types));
  }
  return th;
}

UffFile uff_from_time_history(const TimeHistory& history) {
  const auto& channels = history.spec.channels;
  if (history.samples.size() != channels.size())
    throw std::invalid_argument("time history has " + std::to_string(channels.size()) +
                                " channels but " + std::to_string(history.samples.size()) +
                                " sample vectors");
  UffFile uff;
  for (size_t c = 0; c < channels.size(); ++c) {
    const ChannelSpec& ch = channels[c];
    const std::string what = "channel " + std::to_string(c) + " ('" + ch.name + "')";
    if (history.samples[c].size() != history.samples[0].size())
      throw std::invalid_argument(what + " has " + std::to_string(history.samples[c].size()) +
                                  " samples, channel 0 has " +
                                  std::to_string(history.samples[0].size()));
    if (!(ch.sample_rate_hz > 0) || !std::isfinite(ch.sample_rate_hz))
      throw std::invalid_argument(what + ": sample rate " + detail::number(ch.sample_rate_hz) +
                                  " Hz is not positive");
    if (ch.sample_rate_hz != channels[0].sample_rate_hz)
      throw std::invalid_argument(what + ": sample rate " + internal::shortest(ch.sample_rate_hz) +
                                  " Hz differs from channel 0");
    if (ch.name.find_first_of("\r\n") != std::string::npos || ch.name.size() > 80 ||
        ch.name != std::string(ch.name.c_str()))
      throw std::invalid_argument(what + ": name does not fit UFF ID record 1 (80 characters)");
    if (!ch.name.empty() && (ch.name.front() == ' ' || ch.name.back() == ' '))
      throw std::invalid_argument(what + ": name has leading or trailing blanks");
    UffFunction fn;
    fn.id[0] = ch.name.empty() ? "NONE" : ch.name;
    fn.id[1] = history.spec.run_id.empty() ? "NONE" : history.spec.run_id;
    std::vector<std::string> tokens = {"index=" + std::to_string(ch.index),
                                       "kind=" + std::string(core::data::to_string(ch.kind)),
                                       "unit=" + percent_encode(ch.unit),
                                       "sensitivity=" + internal::shortest(ch.sensitivity),
                                       "counts_per_rev=" + std::to_string(ch.counts_per_rev),
                                       "fs=" + internal::shortest(ch.sample_rate_hz)};
    std::string rec[2] = {std::string(kMetaPrefix), std::string(kMetaPrefix)};
    int r = 0;
    for (const std::string& t : tokens) {
      if (rec[r].size() + 1 + t.size() > 80) ++r;
      if (r > 1) throw std::invalid_argument(what + ": unit too long for the UFF metadata records");
      rec[r] += " " + t;
    }
    fn.id[3] = rec[0];
    fn.id[4] = r == 1 ? rec[1] : "NONE";
    fn.function_type = 1;
    fn.response_node = ch.node;
    fn.response_direction = ch.direction;
    fn.ordinate_precision = 2;
    fn.even = true;
    fn.x_start = 0;
    fn.dx = 1.0 / ch.sample_rate_hz;
    fn.abscissa = UffAxis{17, 0, 0, 0, "Time", "s"};
    // The ordinate unit label holds 20 characters; the metadata keeps the whole unit.
    std::string unit_label = ch.unit.empty() ? "NONE" : ch.unit;
    {
      size_t cps = 0, i = 0;
      for (; i < unit_label.size(); ++i) {
        if ((static_cast<unsigned char>(unit_label[i]) & 0xC0) != 0x80 && cps++ == 20) break;
      }
      unit_label.resize(i);
      for (char& u : unit_label)
        if (static_cast<unsigned char>(u) < 0x20) u = '?';
    }
    fn.ordinate = UffAxis{spec_data_type(ch.kind),
                          0,
                          0,
                          0,
                          std::string(core::data::to_string(ch.kind)).substr(0, 20),
                          unit_label};
    fn.re.assign(history.samples[c].begin(), history.samples[c].end());
    uff.functions.push_back(std::move(fn));
  }
  return uff;
}

TimeHistory read_uff_time_history(const std::filesystem::path& file) {
  const UffFile uff = read_uff(file);
  require_si_units(uff, file);
  return time_history_from_uff(uff, file);
}

void write_uff_time_history(const std::filesystem::path& file, const TimeHistory& history,
                            bool binary58) {
  UffWriteOptions options;
  options.binary58 = binary58;
  write_uff(file, uff_from_time_history(history), options);
}

}  // namespace modalab::core::io
