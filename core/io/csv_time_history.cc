// The modalab CSV time-history format (docs/formats.md, "CSV time history"): optional
// "# key: value" run lines and "# channel: ..." lines, a header row "time_s,<name>,...",
// then one row per sample instant.
#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <fstream>
#include <sstream>
#include <string_view>

#include "core/data/limits.h"
#include "core/detail/format.h"
#include "core/io/text_file.h"
#include "core/io/time_history.h"
#include "core/io/time_history_internal.h"

namespace modalab::core::io {

namespace {

using core::data::ChannelKind;
using core::data::ChannelSpec;

std::string_view trim(std::string_view s) {
  size_t b = 0, e = s.size();
  while (b < e && (s[b] == ' ' || s[b] == '\t' || s[b] == '\r')) ++b;
  while (e > b && (s[e - 1] == ' ' || s[e - 1] == '\t' || s[e - 1] == '\r')) --e;
  return s.substr(b, e - b);
}

using detail::lower;

struct Field {
  std::string text;
  long column = 0;  // 1-based character column where the field starts
};

// Splits one CSV line (RFC 4180 quoting, no line breaks inside fields). Unquoted fields
// are trimmed of blanks.
bool split_csv(std::string_view line, std::vector<Field>& out, long& bad_column) {
  out.clear();
  size_t i = 0;
  while (true) {
    Field f;
    f.column = static_cast<long>(i) + 1;
    size_t b = i;
    while (b < line.size() && (line[b] == ' ' || line[b] == '\t')) ++b;
    if (b < line.size() && line[b] == '"') {
      size_t j = b + 1;
      bool closed = false;
      while (j < line.size()) {
        if (line[j] == '"') {
          if (j + 1 < line.size() && line[j + 1] == '"') {
            f.text += '"';
            j += 2;
            continue;
          }
          closed = true;
          ++j;
          break;
        }
        f.text += line[j++];
      }
      if (!closed) {
        bad_column = static_cast<long>(b) + 1;
        return false;
      }
      while (j < line.size() && (line[j] == ' ' || line[j] == '\t')) ++j;
      if (j < line.size() && line[j] != ',') {
        bad_column = static_cast<long>(j) + 1;
        return false;
      }
      i = j;
    } else {
      size_t e = line.find(',', i);
      if (e == std::string_view::npos) e = line.size();
      f.text = std::string(trim(line.substr(i, e - i)));
      i = e;
    }
    out.push_back(std::move(f));
    if (i >= line.size()) break;
    ++i;  // the comma
    if (i == line.size()) {
      Field last;
      last.column = static_cast<long>(i) + 1;
      out.push_back(last);
      break;
    }
  }
  return true;
}

std::string csv_quote(std::string_view s) {
  bool need = s.find_first_of(",\"\r\n#") != std::string_view::npos ||
              (!s.empty() &&
               (s.front() == ' ' || s.back() == ' ' || s.front() == '\t' || s.back() == '\t'));
  if (!need) return std::string(s);
  std::string out = "\"";
  for (char c : s) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

template <typename T>
bool parse_number(std::string_view t, T& v) {
  t = trim(t);
  if (!t.empty() && t[0] == '+') t.remove_prefix(1);
  if (t.empty()) return false;
  auto [p, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
  return ec == std::errc() && p == t.data() + t.size();
}

ChannelKind kind_from_name(std::string_view name) {
  std::string n = lower(name);
  auto has = [&](const char* w) { return n.find(w) != std::string::npos; };
  if (has("torque")) return ChannelKind::kTorque;
  if (has("force")) return ChannelKind::kForce;
  if (has("disp")) return ChannelKind::kDisplacement;
  if (has("vel")) return ChannelKind::kVelocity;
  if (has("speed") || has("tacho") || has("rpm")) return ChannelKind::kTachoSpeed;
  return ChannelKind::kAcceleration;
}

// Rates read from a time column: integer Hz when within 1e-4 relative.
double snap_rate(double fs) {
  double n = std::round(fs);
  if (n >= 1 && std::abs(fs - n) <= 1e-4 * fs) return n;
  return fs;
}

}  // namespace

CsvError::CsvError(std::string file, long line, long column, const std::string& problem)
    : std::invalid_argument([&] {
        std::ostringstream os;
        os << file;
        if (line > 0) os << ": line " << line;
        if (column > 0) os << ", column " << column;
        os << ": " << problem;
        return os.str();
      }()),
      file_(std::move(file)),
      line_(line),
      column_(column) {}

TimeHistory read_csv_time_history(const std::filesystem::path& path) {
  const std::string file = path.string();
  errno = 0;
  std::ifstream in(path, std::ios::binary);
  if (!in)
    throw CsvError(file, 0, 0, std::string("cannot open file: ") + system_reason("unknown reason"));
  TimeHistory th;
  std::vector<ChannelSpec> meta;
  std::vector<long> meta_lines;
  std::vector<Field> fields;
  std::vector<std::string> names;
  std::vector<double> times;
  long header_line = 0;
  long line_no = 0;
  long bad = 0;
  std::string raw;
  auto field_label = [&](size_t col) {
    std::string s = "column " + std::to_string(col + 1);
    if (col < names.size() + 1) s += col == 0 ? " (time_s)" : " ('" + names[col - 1] + "')";
    return s;
  };
  while (std::getline(in, raw)) {
    ++line_no;
    std::string_view line = raw;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line_no == 1 && line.substr(0, 3) == "\xEF\xBB\xBF") line.remove_prefix(3);  // BOM
    if (trim(line).empty()) continue;
    if (trim(line).front() == '#') {
      if (header_line != 0) continue;  // comments among the rows
      std::string_view body = trim(trim(line).substr(1));
      size_t colon = body.find(':');
      if (colon == std::string_view::npos) continue;
      std::string key = lower(trim(body.substr(0, colon)));
      std::string_view value = trim(body.substr(colon + 1));
      const long vcol = static_cast<long>(value.data() - line.data()) + 1;
      if (key == "channel") {
        if (!split_csv(value, fields, bad))
          throw CsvError(file, line_no, vcol + bad - 1, "unterminated or misplaced quote");
        if (fields.size() != 9)
          throw CsvError(file, line_no, vcol,
                         "a channel line has 9 fields (index,name,kind,node,direction,unit,"
                         "sensitivity,sample_rate_hz,counts_per_rev), found " +
                             std::to_string(fields.size()));
        ChannelSpec ch;
        auto col = [&](int i) { return vcol + fields[i].column - 1; };
        static const char* what[9] = {"index",       "name",           "kind",
                                      "node",        "direction",      "unit",
                                      "sensitivity", "sample_rate_hz", "counts_per_rev"};
        auto need = [&](bool ok, int i) {
          if (!ok)
            throw CsvError(file, line_no, col(i),
                           std::string(what[i]) + ": '" + fields[i].text + "' is not valid");
        };
        need(parse_number(fields[0].text, ch.index), 0);
        ch.name = fields[1].text;
        try {
          ch.kind = core::data::channel_kind_from_string(fields[2].text);
        } catch (const std::invalid_argument& e) {
          throw CsvError(file, line_no, col(2), std::string("kind: ") + e.what());
        }
        need(parse_number(fields[3].text, ch.node), 3);
        try {
          ch.direction = core::data::direction_from_string(fields[4].text);
        } catch (const std::invalid_argument& e) {
          throw CsvError(file, line_no, col(4), std::string("direction: ") + e.what());
        }
        ch.unit = fields[5].text;
        need(parse_number(fields[6].text, ch.sensitivity), 6);
        need(parse_number(fields[7].text, ch.sample_rate_hz) && ch.sample_rate_hz > 0 &&
                 std::isfinite(ch.sample_rate_hz),
             7);
        need(parse_number(fields[8].text, ch.counts_per_rev), 8);
        meta.push_back(ch);
        meta_lines.push_back(line_no);
      } else if (key == "run_id") {
        th.spec.run_id = value;
      } else if (key == "rig") {
        th.spec.rig = value;
      } else if (key == "component") {
        th.spec.component = value;
      } else if (key == "test_kind") {
        th.spec.test_kind = value;
      } else if (key == "source") {
        th.spec.source = value;
      } else if (key == "description") {
        th.spec.description = value;
      } else if (key == "start_time_ns") {
        if (!parse_number(value, th.spec.start_time_ns))
          throw CsvError(file, line_no, vcol,
                         "start_time_ns: '" + std::string(value) + "' is not an integer");
      }
      continue;
    }
    if (!split_csv(line, fields, bad))
      throw CsvError(file, line_no, bad, "unterminated or misplaced quote");
    if (header_line == 0) {
      header_line = line_no;
      std::string t = lower(fields[0].text);
      if (t != "time_s" && t != "time")
        throw CsvError(file, line_no, 1,
                       "the header row starts with 'time_s', found '" + fields[0].text + "'");
      if (fields.size() < 2) throw CsvError(file, line_no, 0, "the header row names no channel");
      if (fields.size() - 1 > core::data::kMaxChannels)
        throw CsvError(
            file, line_no, 0,
            "the header row names " +
                core::data::over_limit(fields.size() - 1, core::data::kMaxChannels, "channels"));
      for (size_t i = 1; i < fields.size(); ++i) {
        if (fields[i].text.empty())
          throw CsvError(file, line_no, fields[i].column, "empty channel name");
        names.push_back(fields[i].text);
      }
      if (!meta.empty()) {
        if (meta.size() != names.size())
          throw CsvError(file, line_no, 0,
                         std::to_string(meta.size()) + " '# channel:' lines for " +
                             std::to_string(names.size()) + " data columns");
        for (size_t i = 0; i < names.size(); ++i)
          if (meta[i].name != names[i])
            throw CsvError(file, line_no, fields[i + 1].column,
                           "column name '" + names[i] + "' differs from '" + meta[i].name +
                               "' of the channel line on line " + std::to_string(meta_lines[i]));
      }
      th.samples.assign(names.size(), {});
      continue;
    }
    if (fields.size() != names.size() + 1)
      throw CsvError(file, line_no,
                     fields.size() > names.size() + 1 ? fields[names.size() + 1].column : 0,
                     std::to_string(fields.size()) + " fields, the header has " +
                         std::to_string(names.size() + 1));
    double t;
    if (!parse_number(fields[0].text, t) || !std::isfinite(t))
      throw CsvError(file, line_no, fields[0].column,
                     field_label(0) + ": '" + fields[0].text + "' is not a number");
    if (times.size() == core::data::kMaxPointsPerChannel)
      throw CsvError(file, line_no, 0,
                     "more rows than the limit of " +
                         std::to_string(core::data::kMaxPointsPerChannel) +
                         " samples per channel (core/data/limits.h)");
    times.push_back(t);
    for (size_t c = 0; c < names.size(); ++c) {
      float v;
      const std::string& s = fields[c + 1].text;
      bool ok = parse_number(s, v);
      if (!ok) {  // nan/inf spellings and out-of-range values go through strtof
        std::string low = lower(s);
        if (low == "nan" || low == "-nan" || low == "inf" || low == "-inf" || low == "+inf") {
          v = std::strtof(s.c_str(), nullptr);
          ok = true;
        }
      }
      if (!ok)
        throw CsvError(file, line_no, fields[c + 1].column,
                       field_label(c + 1) + ": '" + s + "' is not a number");
      th.samples[c].push_back(v);
    }
  }
  if (header_line == 0)
    throw CsvError(file, line_no, 0, "no header row 'time_s,<name>,...' (empty file?)");

  double fs = 0;
  if (!meta.empty()) {
    fs = meta[0].sample_rate_hz;
    for (size_t i = 1; i < meta.size(); ++i)
      if (meta[i].sample_rate_hz != fs)
        throw CsvError(file, meta_lines[i], 0,
                       "sample_rate_hz " + internal::shortest(meta[i].sample_rate_hz) +
                           " differs from " + internal::shortest(fs) +
                           " of the first channel (one time column serves all channels)");
    th.spec.channels = meta;
  } else {
    if (times.size() < 2)
      throw CsvError(file, header_line, 1,
                     "at least 2 rows are needed to find the sample rate from the time column");
    const double span = times.back() - times.front();
    if (!(span > 0)) throw CsvError(file, line_no, 1, "the time column does not increase");
    fs = snap_rate(static_cast<double>(times.size() - 1) / span);
    for (size_t i = 0; i < names.size(); ++i) {
      ChannelSpec ch;
      ch.index = static_cast<uint32_t>(i);
      ch.name = names[i];
      ch.kind = kind_from_name(names[i]);
      ch.unit = internal::default_unit(ch.kind);
      ch.sample_rate_hz = fs;
      th.spec.channels.push_back(ch);
    }
  }
  // The time column must be uniform: within 0.1 sample of t0 + i / fs. Rows are counted
  // from the header line; blank/comment lines among them are rare and only shift the
  // reported line, which is found again by scanning.
  for (size_t i = 0; i < times.size(); ++i) {
    const double expected = times.front() + static_cast<double>(i) / fs;
    if (std::abs(times[i] - expected) > 0.1 / fs + 1e-12 * std::abs(expected)) {
      // Find the line of row i.
      std::ifstream again(path, std::ios::binary);
      long ln = 0, row = -1;
      std::string r;
      while (std::getline(again, r)) {
        ++ln;
        std::string_view v = trim(r);
        if (ln <= header_line || v.empty() || v.front() == '#') continue;
        if (++row == static_cast<long>(i)) break;
      }
      throw CsvError(file, ln, 1,
                     "time " + internal::shortest(times[i]) + " s is not uniform: expected " +
                         internal::shortest(expected) + " s at " + internal::shortest(fs) +
                         " Hz (gap or jitter in the time column)");
    }
  }
  return th;
}

void write_csv_time_history(const std::filesystem::path& path, const TimeHistory& history) {
  const std::string file = path.string();
  const auto& chans = history.spec.channels;
  if (history.samples.size() != chans.size())
    throw std::invalid_argument(file + ": time history has " + std::to_string(chans.size()) +
                                " channels but " + std::to_string(history.samples.size()) +
                                " sample vectors");
  if (chans.empty()) throw std::invalid_argument(file + ": time history has no channel");
  const double fs = chans[0].sample_rate_hz;
  if (!(fs > 0) || !std::isfinite(fs))
    throw std::invalid_argument(file + ": sample rate " + detail::number(fs) +
                                " Hz is not positive");
  const size_t n = history.samples[0].size();
  for (size_t c = 0; c < chans.size(); ++c) {
    if (chans[c].sample_rate_hz != fs)
      throw std::invalid_argument(file + ": channel " + std::to_string(c) +
                                  " sample rate differs from channel 0");
    if (history.samples[c].size() != n)
      throw std::invalid_argument(file + ": channel " + std::to_string(c) + " has " +
                                  std::to_string(history.samples[c].size()) +
                                  " samples, channel 0 has " + std::to_string(n));
    if (chans[c].name.find_first_of("\r\n") != std::string::npos || chans[c].name.empty())
      throw std::invalid_argument(file + ": channel " + std::to_string(c) +
                                  " name is empty or holds a line break");
  }
  auto one_line = [&](const std::string& key, const std::string& v) {
    if (v.find_first_of("\r\n") != std::string::npos)
      throw std::invalid_argument(file + ": " + key + " holds a line break");
    return "# " + key + ": " + v + "\n";
  };
  std::string out = "# modalab time history\n";
  const auto& s = history.spec;
  if (!s.run_id.empty()) out += one_line("run_id", s.run_id);
  if (!s.rig.empty()) out += one_line("rig", s.rig);
  if (!s.component.empty()) out += one_line("component", s.component);
  if (!s.test_kind.empty()) out += one_line("test_kind", s.test_kind);
  if (!s.source.empty()) out += one_line("source", s.source);
  if (!s.description.empty()) out += one_line("description", s.description);
  if (s.start_time_ns != 0) out += one_line("start_time_ns", std::to_string(s.start_time_ns));
  out +=
      "# channel fields: "
      "index,name,kind,node,direction,unit,sensitivity,sample_rate_hz,counts_per_rev\n";
  for (const ChannelSpec& ch : chans) {
    out += "# channel: " + std::to_string(ch.index) + "," + csv_quote(ch.name) + "," +
           std::string(core::data::to_string(ch.kind)) + "," + std::to_string(ch.node) + "," +
           core::data::direction_to_string(ch.direction) + "," + csv_quote(ch.unit) + "," +
           internal::shortest(ch.sensitivity) + "," + internal::shortest(ch.sample_rate_hz) + "," +
           std::to_string(ch.counts_per_rev) + "\n";
  }
  out += "time_s";
  for (const ChannelSpec& ch : chans) out += "," + csv_quote(ch.name);
  out += "\n";
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) throw CsvError(file, 0, 0, "cannot open file for writing");
  char buf[64];
  for (size_t i = 0; i < n; ++i) {
    auto r = std::to_chars(buf, buf + sizeof(buf), static_cast<double>(i) / fs);
    out.append(buf, r.ptr);
    for (size_t c = 0; c < chans.size(); ++c) {
      out += ',';
      auto q = std::to_chars(buf, buf + sizeof(buf), history.samples[c][i]);
      out.append(buf, q.ptr);
    }
    out += '\n';
    if (out.size() > (1u << 20)) {
      f.write(out.data(), static_cast<std::streamsize>(out.size()));
      out.clear();
    }
  }
  f.write(out.data(), static_cast<std::streamsize>(out.size()));
  f.close();
  if (!f) throw CsvError(file, 0, 0, "write error");
}

}  // namespace modalab::core::io
