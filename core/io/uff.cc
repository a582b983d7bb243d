// Universal file reader and writer. Record layouts: the SDRC/I-DEAS universal file
// definitions (datasets 15, 55, 58, 58b, 82, 151, 164, 2411) as published by the
// Structural Dynamics Research Lab, University of Cincinnati. Quirks of files written by
// Test.Lab, catman, ARTeMIS, VibControl and pyuff are handled as docs/formats.md says.
#include "core/io/uff.h"

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstdarg>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string_view>

#include "core/data/limits.h"
#include "core/detail/format.h"
#include "core/io/text_file.h"

namespace modalab::core::io {

namespace {

// ---------------------------------------------------------------------------------------
// Text helpers

std::string_view trim(std::string_view s) {
  size_t b = 0, e = s.size();
  while (b < e && (s[b] == ' ' || s[b] == '\t' || s[b] == '\r' || s[b] == '\n')) ++b;
  while (e > b && (s[e - 1] == ' ' || s[e - 1] == '\t' || s[e - 1] == '\r' || s[e - 1] == '\n'))
    --e;
  return s.substr(b, e - b);
}

std::string_view rtrim(std::string_view s) {
  size_t e = s.size();
  while (e > 0 && (s[e - 1] == ' ' || s[e - 1] == '\t' || s[e - 1] == '\r' || s[e - 1] == '\n'))
    --e;
  return s.substr(0, e);
}

bool valid_utf8(std::string_view s) {
  size_t i = 0;
  while (i < s.size()) {
    unsigned char c = static_cast<unsigned char>(s[i]);
    int n = 0;
    if (c < 0x80) {
      n = 0;
    } else if ((c & 0xE0) == 0xC0 && c >= 0xC2) {
      n = 1;
    } else if ((c & 0xF0) == 0xE0) {
      n = 2;
    } else if ((c & 0xF8) == 0xF0 && c <= 0xF4) {
      n = 3;
    } else {
      return false;
    }
    for (int k = 1; k <= n; ++k) {
      if (i + k >= s.size()) return false;
      if ((static_cast<unsigned char>(s[i + k]) & 0xC0) != 0x80) return false;
    }
    i += n + 1;
  }
  return true;
}

// Text of a record as UTF-8: kept when it is valid UTF-8, else read as Latin-1.
std::string to_utf8(std::string_view s) {
  if (valid_utf8(s)) return std::string(s);
  std::string out;
  out.reserve(s.size() + 8);
  for (char ch : s) {
    unsigned char c = static_cast<unsigned char>(ch);
    if (c < 0x80) {
      out.push_back(ch);
    } else {
      out.push_back(static_cast<char>(0xC0 | (c >> 6)));
      out.push_back(static_cast<char>(0x80 | (c & 0x3F)));
    }
  }
  return out;
}

// Number of code points of a UTF-8 string.
size_t utf8_length(std::string_view s) {
  size_t n = 0;
  for (char ch : s)
    if ((static_cast<unsigned char>(ch) & 0xC0) != 0x80) ++n;
  return n;
}

// Byte offset of code point `col` (clipped to the end).
size_t utf8_offset(std::string_view s, size_t col) {
  size_t i = 0, n = 0;
  while (i < s.size()) {
    if ((static_cast<unsigned char>(s[i]) & 0xC0) != 0x80) {
      if (n == col) return i;
      ++n;
    }
    ++i;
  }
  return s.size();
}

// Columns [begin, begin + len) of a UTF-8 line, counted in code points (Fortran columns).
std::string_view columns(std::string_view s, size_t begin, size_t len) {
  size_t b = utf8_offset(s, begin);
  size_t e = len == std::string_view::npos ? s.size() : utf8_offset(s, begin + len);
  if (e < b) e = b;
  return s.substr(b, e - b);
}

// Left-justified, blank-padded to `width` code points.
std::string pad(std::string_view s, size_t width) {
  std::string out(s);
  size_t n = utf8_length(s);
  if (n < width) out.append(width - n, ' ');
  return out;
}

bool parse_int(std::string_view t, long long& out) {
  t = trim(t);
  if (!t.empty() && t[0] == '+') t.remove_prefix(1);
  if (t.empty()) return false;
  auto [p, ec] = std::from_chars(t.data(), t.data() + t.size(), out);
  return ec == std::errc() && p == t.data() + t.size();
}

bool parse_double(std::string_view t, double& out) {
  t = trim(t);
  if (!t.empty() && t[0] == '+') t.remove_prefix(1);
  if (t.empty()) return false;
  char buf[64];
  if (t.size() < sizeof(buf) &&
      t.find_first_of("dD") != std::string_view::npos) {  // Fortran D exponent
    std::memcpy(buf, t.data(), t.size());
    for (size_t i = 0; i < t.size(); ++i)
      if (buf[i] == 'd' || buf[i] == 'D') buf[i] = 'E';
    auto [p, ec] = std::from_chars(buf, buf + t.size(), out);
    return ec == std::errc() && p == buf + t.size();
  }
  auto [p, ec] = std::from_chars(t.data(), t.data() + t.size(), out);
  if (ec == std::errc::result_out_of_range) {  // denormal or overflow: accept strtod's value
    std::string s(t);
    out = std::strtod(s.c_str(), nullptr);
    return true;
  }
  return ec == std::errc() && p == t.data() + t.size();
}

// Splits a line of numbers: at blanks, and where a sign follows a digit or point (fused
// fixed-width fields such as "4.1E+03-3.1E+03").
void split_numbers(std::string_view s, std::vector<std::string_view>& out) {
  size_t i = 0;
  const size_t n = s.size();
  while (i < n) {
    while (i < n && (s[i] == ' ' || s[i] == '\t' || s[i] == '\r')) ++i;
    if (i >= n) break;
    size_t b = i++;
    while (i < n && s[i] != ' ' && s[i] != '\t' && s[i] != '\r') {
      if ((s[i] == '-' || s[i] == '+') && ((s[i - 1] >= '0' && s[i - 1] <= '9') || s[i - 1] == '.'))
        break;
      ++i;
    }
    out.push_back(s.substr(b, i - b));
  }
}

std::vector<std::string_view> split_blanks(std::string_view s) {
  std::vector<std::string_view> out;
  size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && (s[i] == ' ' || s[i] == '\t' || s[i] == '\r')) ++i;
    if (i >= s.size()) break;
    size_t b = i;
    while (i < s.size() && s[i] != ' ' && s[i] != '\t' && s[i] != '\r') ++i;
    out.push_back(s.substr(b, i - b));
  }
  return out;
}

std::string quote_text(std::string_view s) {
  std::string t(s.substr(0, 40));
  return "'" + t + (s.size() > 40 ? "...'" : "'");
}

// ---------------------------------------------------------------------------------------
// Reading

struct Line {
  std::string_view text;  // without the line end
  long number = 0;        // 1-based
};

// Walks through the file buffer line by line (and byte by byte for 58b data).
class Scanner {
 public:
  explicit Scanner(std::string_view data) : data_(data) {}

  bool next_line(Line& line) {
    if (pos_ >= data_.size()) return false;
    size_t e = data_.find('\n', pos_);
    size_t end = e == std::string_view::npos ? data_.size() : e;
    std::string_view t = data_.substr(pos_, end - pos_);
    if (!t.empty() && t.back() == '\r') t.remove_suffix(1);
    line.text = t;
    line.number = line_;
    pos_ = e == std::string_view::npos ? data_.size() : e + 1;
    ++line_;
    return true;
  }

  // Takes `n` raw bytes; false when fewer remain.
  bool take_bytes(size_t n, std::string_view& out) {
    if (data_.size() - pos_ < n) return false;
    out = data_.substr(pos_, n);
    line_ += std::count(out.begin(), out.end(), '\n');
    pos_ += n;
    return true;
  }

  size_t remaining() const { return data_.size() - pos_; }
  long line_number() const { return line_; }

 private:
  std::string_view data_;
  size_t pos_ = 0;
  long line_ = 1;
};

struct Ctx {
  std::string file;
  int ordinal = 0;
  int type = 0;
  long start_line = 0;
  UffFile* out = nullptr;

  [[noreturn]] void fail(long line, const std::string& field, const std::string& problem) const {
    throw UffError(file, ordinal, type, line, field, problem);
  }
  void warn(long line, const std::string& what) const {
    std::ostringstream os;
    os << file << ": dataset #" << ordinal << " (type " << type << "), line " << line << ": "
       << what;
    out->warnings.push_back(os.str());
  }
};

int get_int(const Ctx& c, const Line& l, std::string_view t, const std::string& field) {
  long long v = 0;
  if (!parse_int(t, v) || v < INT32_MIN || v > INT32_MAX)
    c.fail(l.number, field, quote_text(trim(t)) + " is not an integer");
  return static_cast<int>(v);
}

// An integer in fixed columns; blank means 0.
int get_int_or_zero(const Ctx& c, const Line& l, std::string_view t, const std::string& field) {
  if (trim(t).empty()) return 0;
  return get_int(c, l, t, field);
}

double get_double(const Ctx& c, const Line& l, std::string_view t, const std::string& field) {
  double v = 0;
  if (!parse_double(t, v)) c.fail(l.number, field, quote_text(trim(t)) + " is not a number");
  return v;
}

const Line& record(const Ctx& c, const std::vector<Line>& lines, size_t i, const char* name) {
  if (i >= lines.size()) {
    long at = lines.empty() ? c.start_line : lines.back().number + 1;
    c.fail(at, name, "missing (dataset ends early)");
  }
  return lines[i];
}

// A stream of numeric tokens over lines [first, lines.size()), remembering their lines.
class Tokens {
 public:
  Tokens(const Ctx& c, const std::vector<Line>& lines, size_t first)
      : c_(c), lines_(lines), next_line_(first) {}

  bool at_end() {
    fill();
    return idx_ >= toks_.size();
  }
  // Next token; fails naming `field` when the dataset ends.
  std::string_view next(const std::string& field) {
    fill();
    if (idx_ >= toks_.size()) {
      long at = lines_.empty() ? c_.start_line : lines_.back().number + 1;
      c_.fail(at, field, "missing (dataset ends early)");
    }
    return toks_[idx_++];
  }
  int next_int(const std::string& field) {
    std::string_view t = next(field);
    return get_int(c_, cur_, t, field);
  }
  double next_double(const std::string& field) {
    std::string_view t = next(field);
    return get_double(c_, cur_, t, field);
  }
  // Skips the rest of the current line (records that end early).
  void end_line() { idx_ = toks_.size(); }
  const Line& line() const { return cur_; }
  size_t next_line_index() const { return next_line_; }

 private:
  void fill() {
    while (idx_ >= toks_.size() && next_line_ < lines_.size()) {
      toks_.clear();
      idx_ = 0;
      cur_ = lines_[next_line_++];
      split_numbers(cur_.text, toks_);
    }
  }
  const Ctx& c_;
  const std::vector<Line>& lines_;
  size_t next_line_;
  std::vector<std::string_view> toks_;
  size_t idx_ = 0;
  Line cur_;
};

std::string id_text(std::string_view s) { return std::string(rtrim(to_utf8(s))); }

void parse_axis(const Ctx& c, const Line& l, int rec, UffAxis& a) {
  std::string u = to_utf8(l.text);
  std::string f = "record " + std::to_string(rec) + " field ";
  std::string_view sv = u;
  std::array<std::string_view, 4> f4{columns(sv, 0, 10), columns(sv, 10, 5), columns(sv, 15, 5),
                                     columns(sv, 20, 5)};
  long long tmp = 0;
  bool fixed_ok = true;
  for (auto t : f4)
    if (!trim(t).empty() && !parse_int(t, tmp)) fixed_ok = false;
  if (fixed_ok) {
    a.spec_data_type = get_int_or_zero(c, l, f4[0], f + "1 (specific data type)");
    a.length_exp = get_int_or_zero(c, l, f4[1], f + "2 (length exponent)");
    a.force_exp = get_int_or_zero(c, l, f4[2], f + "3 (force exponent)");
    a.temp_exp = get_int_or_zero(c, l, f4[3], f + "4 (temperature exponent)");
    a.label = std::string(trim(columns(sv, 26, 20)));
    a.unit_label = std::string(trim(columns(sv, 47, std::string_view::npos)));
    return;
  }
  // Free format: four integers, then label and unit separated by blanks.
  auto toks = split_blanks(sv);
  if (toks.size() < 4)
    c.fail(l.number, f + "1 (specific data type)", quote_text(sv) + " is not an axis record");
  a.spec_data_type = get_int(c, l, toks[0], f + "1 (specific data type)");
  a.length_exp = get_int(c, l, toks[1], f + "2 (length exponent)");
  a.force_exp = get_int(c, l, toks[2], f + "3 (force exponent)");
  a.temp_exp = get_int(c, l, toks[3], f + "4 (temperature exponent)");
  a.label = toks.size() > 4 ? std::string(toks[4]) : "";
  a.unit_label = toks.size() > 5 ? std::string(toks[5]) : "";
}

// Records 1-11 of a dataset 58 (lines[0..10]); returns the declared number of points.
size_t parse_58_header(const Ctx& c, const std::vector<Line>& lines, UffFunction& fn) {
  for (size_t i = 0; i < 5; ++i) {
    std::string name =
        "record " + std::to_string(i + 1) + " (ID line " + std::to_string(i + 1) + ")";
    fn.id[i] = id_text(record(c, lines, i, name.c_str()).text);
  }
  // Record 6: Format(2(I5,I10),2(1X,10A1,I10,I4))
  {
    const Line& l = record(c, lines, 5, "record 6");
    std::string u = to_utf8(l.text);
    std::string_view sv = u;
    struct F {
      size_t b, n;
      const char* name;
    };
    static const F ints[] = {{0, 5, "record 6 field 1 (function type)"},
                             {5, 10, "record 6 field 2 (function id)"},
                             {15, 5, "record 6 field 3 (version)"},
                             {20, 10, "record 6 field 4 (load case)"},
                             {41, 10, "record 6 field 6 (response node)"},
                             {51, 4, "record 6 field 7 (response direction)"},
                             {66, 10, "record 6 field 9 (reference node)"},
                             {76, 4, "record 6 field 10 (reference direction)"}};
    bool fixed_ok = true;
    long long tmp = 0;
    for (const F& f : ints) {
      auto t = columns(sv, f.b, f.n);
      if (!trim(t).empty() && !parse_int(t, tmp)) fixed_ok = false;
    }
    if (trim(columns(sv, 0, 5)).empty()) fixed_ok = false;
    int v[8];
    if (fixed_ok) {
      for (int i = 0; i < 8; ++i)
        v[i] = get_int_or_zero(c, l, columns(sv, ints[i].b, ints[i].n), ints[i].name);
      fn.response_entity = std::string(trim(columns(sv, 31, 10)));
      fn.reference_entity = std::string(trim(columns(sv, 56, 10)));
    } else {
      auto toks = split_blanks(sv);
      if (toks.size() != 10) {
        // Report the first fixed-column field that does not parse.
        for (const F& f : ints) get_int_or_zero(c, l, columns(sv, f.b, f.n), f.name);
        get_int(c, l, columns(sv, 0, 5), ints[0].name);
      }
      static const int pos[8] = {0, 1, 2, 3, 5, 6, 8, 9};
      for (int i = 0; i < 8; ++i) v[i] = get_int(c, l, toks[pos[i]], ints[i].name);
      fn.response_entity = std::string(toks[4]);
      fn.reference_entity = std::string(toks[7]);
    }
    fn.function_type = v[0];
    fn.function_id = v[1];
    fn.version = v[2];
    fn.load_case = v[3];
    fn.response_node = v[4];
    fn.response_direction = v[5];
    fn.reference_node = v[6];
    fn.reference_direction = v[7];
  }
  // Record 7: Format(3I10,3E13.5)
  size_t n_points = 0;
  {
    const Line& l = record(c, lines, 6, "record 7");
    std::vector<std::string_view> toks;
    split_numbers(l.text, toks);
    std::array<std::string_view, 6> f;
    if (toks.size() >= 5 && toks.size() <= 6) {
      for (size_t i = 0; i < toks.size(); ++i) f[i] = toks[i];
    } else {
      std::string_view sv = l.text;
      for (size_t i = 0; i < 3; ++i) f[i] = sv.substr(std::min(sv.size(), 10 * i), 10);
      for (size_t i = 0; i < 3; ++i) f[3 + i] = sv.substr(std::min(sv.size(), 30 + 13 * i), 13);
    }
    fn.ordinate_precision = get_int(c, l, f[0], "record 7 field 1 (ordinate data type)");
    if (fn.ordinate_precision != 2 && fn.ordinate_precision != 4 && fn.ordinate_precision != 5 &&
        fn.ordinate_precision != 6)
      c.fail(l.number, "record 7 field 1 (ordinate data type)",
             std::to_string(fn.ordinate_precision) + " is not 2, 4, 5 or 6");
    int n = get_int(c, l, f[1], "record 7 field 2 (number of points)");
    if (n < 0) c.fail(l.number, "record 7 field 2 (number of points)", "negative");
    if (size_t(n) > core::data::kMaxPointsPerChannel)
      c.fail(l.number, "record 7 field 2 (number of points)",
             core::data::over_limit(size_t(n), core::data::kMaxPointsPerChannel));
    n_points = static_cast<size_t>(n);
    int even = get_int(c, l, f[2], "record 7 field 3 (abscissa spacing)");
    fn.even = even != 0;
    fn.x_start = get_double(c, l, f[3], "record 7 field 4 (abscissa minimum)");
    fn.dx = get_double(c, l, f[4], "record 7 field 5 (abscissa increment)");
    fn.z_value =
        trim(f[5]).empty() ? 0.0 : get_double(c, l, f[5], "record 7 field 6 (z-axis value)");
  }
  parse_axis(c, record(c, lines, 7, "record 8"), 8, fn.abscissa);
  parse_axis(c, record(c, lines, 8, "record 9"), 9, fn.ordinate);
  parse_axis(c, record(c, lines, 9, "record 10"), 10, fn.ordinate_denominator);
  parse_axis(c, record(c, lines, 10, "record 11"), 11, fn.z_axis);
  return n_points;
}

// Values per point in record 12: ordinate (1 or 2) plus abscissa when uneven.
size_t values_per_point(const UffFunction& fn) {
  return (fn.is_complex() ? 2 : 1) + (fn.even ? 0 : 1);
}

void assign_58_values(const Ctx& c, long line, UffFunction& fn, const std::vector<double>& v,
                      size_t declared) {
  const size_t per = values_per_point(fn);
  size_t n = v.size() / per;
  if (n < declared) {
    c.warn(line, "record 7 declares " + std::to_string(declared) + " points but the data holds " +
                     std::to_string(n) + "; kept " + std::to_string(n));
  } else if (n > declared || v.size() % per != 0) {
    if (v.size() != declared * per)
      c.warn(line, "data holds " + std::to_string(v.size()) + " values, more than the " +
                       std::to_string(declared * per) + " record 7 declares; ignored the rest");
    n = declared;
  }
  fn.re.resize(n);
  if (fn.is_complex()) fn.im.resize(n);
  if (!fn.even) fn.x.resize(n);
  for (size_t i = 0; i < n; ++i) {
    size_t k = i * per;
    if (!fn.even) fn.x[i] = v[k++];
    fn.re[i] = v[k++];
    if (fn.is_complex()) fn.im[i] = v[k];
  }
}

void read_58_ascii(const Ctx& c, const std::vector<Line>& lines) {
  UffFunction fn;
  fn.dataset_ordinal = c.ordinal;
  fn.line = c.start_line;
  size_t declared = parse_58_header(c, lines, fn);
  // Reserved for what the header declares, but never more than the lines that follow can
  // hold (6 values of 13 characters on an 80-column line): a header is not trusted.
  std::vector<double> v;
  v.reserve(
      std::min(declared * values_per_point(fn), (lines.size() > 11 ? lines.size() - 11 : 0) * 6));
  std::vector<std::string_view> toks;
  long last = lines.size() > 11 ? lines.back().number : lines[10].number;
  for (size_t i = 11; i < lines.size(); ++i) {
    toks.clear();
    split_numbers(lines[i].text, toks);
    for (auto t : toks) {
      double d;
      if (!parse_double(t, d))
        c.fail(lines[i].number, "record 12 value " + std::to_string(v.size() + 1),
               quote_text(t) + " is not a number");
      v.push_back(d);
    }
  }
  assign_58_values(c, last, fn, v, declared);
  c.out->functions.push_back(std::move(fn));
}

template <typename T>
T load(const char* p, bool swap) {
  T v;
  if constexpr (sizeof(T) == 4) {
    uint32_t u;
    std::memcpy(&u, p, 4);
    if (swap) u = __builtin_bswap32(u);
    std::memcpy(&v, &u, 4);
  } else {
    uint64_t u;
    std::memcpy(&u, p, 8);
    if (swap) u = __builtin_bswap64(u);
    std::memcpy(&v, &u, 8);
  }
  return v;
}

struct BinaryHeader {
  int byte_order = 1;  // 1 little-endian, 2 big-endian
  int fp_format = 2;   // 2 IEEE 754
  int ascii_lines = 11;
  long long bytes = 0;
};

BinaryHeader parse_binary_header(const Ctx& c, const Line& l) {
  // Format(I6,1A1,I6,I6,I12,I12,I6,I6,I12,I12) after the dataset number and 'b'.
  BinaryHeader h;
  auto toks = split_blanks(l.text);
  // toks[0] is "58b"
  auto get = [&](size_t i, const char* field, auto& dst) {
    if (toks.size() > i) {
      long long v = 0;
      if (!parse_int(toks[i], v))
        c.fail(l.number, field, quote_text(toks[i]) + " is not an integer");
      dst = static_cast<std::remove_reference_t<decltype(dst)>>(v);
    }
  };
  get(1, "binary header field 3 (byte ordering)", h.byte_order);
  get(2, "binary header field 4 (floating-point format)", h.fp_format);
  get(3, "binary header field 5 (number of ASCII lines)", h.ascii_lines);
  get(4, "binary header field 6 (number of bytes)", h.bytes);
  if (h.ascii_lines < 0 || h.ascii_lines > 1000)
    c.fail(l.number, "binary header field 5 (number of ASCII lines)",
           std::to_string(h.ascii_lines) + " is out of range");
  if (h.bytes < 0) c.fail(l.number, "binary header field 6 (number of bytes)", "negative");
  return h;
}

// After a binary block: the rest of its last line, then the "-1" that ends the dataset.
void finish_binary(const Ctx& c, Scanner& sc) {
  Line l;
  bool junk = false;
  long junk_line = 0;
  while (sc.next_line(l)) {
    if (trim(l.text) == "-1") {
      if (junk) c.warn(junk_line, "bytes after the declared binary data ignored");
      return;
    }
    if (!trim(l.text).empty() && !junk) {
      junk = true;
      junk_line = l.number;
    }
  }
  c.warn(sc.line_number(), "binary dataset not terminated by -1");
}

void read_binary(const Ctx& c, Scanner& sc, const Line& type_line) {
  BinaryHeader h = parse_binary_header(c, type_line);
  std::vector<Line> lines;
  for (int i = 0; i < h.ascii_lines; ++i) {
    Line l;
    if (!sc.next_line(l))
      c.fail(sc.line_number(), "record " + std::to_string(i + 1), "missing (file ends early)");
    lines.push_back(l);
  }
  if (c.type != 58) {
    std::string_view skip;
    if (!sc.take_bytes(static_cast<size_t>(h.bytes), skip))
      c.fail(sc.line_number(), "binary data",
             "file ends " + std::to_string(h.bytes - static_cast<long long>(sc.remaining())) +
                 " bytes early (truncated file?)");
    c.out->skipped_datasets.push_back(c.type);
    finish_binary(c, sc);
    return;
  }
  UffFunction fn;
  fn.binary = true;
  fn.dataset_ordinal = c.ordinal;
  fn.line = c.start_line;
  if (lines.size() < 11)
    c.fail(type_line.number, "binary header field 5 (number of ASCII lines)",
           std::to_string(h.ascii_lines) + " lines cannot hold records 1-11");
  size_t declared = parse_58_header(c, lines, fn);
  const size_t width = (fn.ordinate_precision == 2 || fn.ordinate_precision == 5) ? 4 : 8;
  const size_t per = values_per_point(fn);
  size_t bytes = h.bytes > 0 ? static_cast<size_t>(h.bytes) : declared * per * width;
  if (h.fp_format != 2)
    c.fail(type_line.number, "binary header field 4 (floating-point format)",
           std::to_string(h.fp_format) + " is not 2 (IEEE 754)");
  if (h.byte_order != 1 && h.byte_order != 2)
    c.fail(type_line.number, "binary header field 3 (byte ordering)",
           std::to_string(h.byte_order) + " is not 1 (little-endian) or 2 (big-endian)");
  long data_line = sc.line_number();
  std::string_view raw;
  if (!sc.take_bytes(bytes, raw))
    c.fail(data_line, "record 12 (binary data)",
           "declares " + std::to_string(bytes) + " bytes but the file ends after " +
               std::to_string(sc.remaining()) + " (truncated file?)");
  const bool swap = (h.byte_order == 2) != (std::endian::native == std::endian::big);
  std::vector<double> v(bytes / width);
  for (size_t i = 0; i < v.size(); ++i) {
    const char* p = raw.data() + i * width;
    v[i] = width == 4 ? static_cast<double>(load<float>(p, swap)) : load<double>(p, swap);
  }
  assign_58_values(c, data_line, fn, v, declared);
  c.out->functions.push_back(std::move(fn));
  finish_binary(c, sc);
}

// Datasets 15 and 2411: groups of 4 integers and 3 coordinates.
void read_nodes(const Ctx& c, const std::vector<Line>& lines) {
  Tokens t(c, lines, 0);
  const std::string r = c.type == 15 ? "record 1 field " : "record ";
  while (!t.at_end()) {
    UffNode n;
    n.id = t.next_int(c.type == 15 ? "record 1 field 1 (node label)"
                                   : "record 1 field 1 (node label)");
    n.coord_system = t.next_int("record 1 field 2 (definition coordinate system)");
    n.disp_system = t.next_int("record 1 field 3 (displacement coordinate system)");
    n.color = t.next_int("record 1 field 4 (color)");
    const char* xyz[3] = {"x", "y", "z"};
    for (int k = 0; k < 3; ++k)
      n.xyz[k] = t.next_double(
          c.type == 15
              ? std::string("record 1 field ") + std::to_string(5 + k) + " (" + xyz[k] + ")"
              : std::string("record 2 field ") + std::to_string(1 + k) + " (" + xyz[k] + ")");
    c.out->nodes.push_back(n);
  }
}

void read_55(const Ctx& c, const std::vector<Line>& lines) {
  UffModeShape m;
  for (size_t i = 0; i < 5; ++i) {
    std::string name =
        "record " + std::to_string(i + 1) + " (ID line " + std::to_string(i + 1) + ")";
    m.id[i] = id_text(record(c, lines, i, name.c_str()).text);
  }
  record(c, lines, 5, "record 6");
  Tokens t(c, lines, 5);
  m.model_type = t.next_int("record 6 field 1 (model type)");
  m.analysis_type = t.next_int("record 6 field 2 (analysis type)");
  m.data_characteristic = t.next_int("record 6 field 3 (data characteristic)");
  m.spec_data_type = t.next_int("record 6 field 4 (specific data type)");
  m.data_type = t.next_int("record 6 field 5 (data type)");
  m.values_per_node = t.next_int("record 6 field 6 (values per node)");
  t.end_line();
  if (m.data_type != 2 && m.data_type != 5)
    c.fail(t.line().number, "record 6 field 5 (data type)",
           std::to_string(m.data_type) + " is not 2 (real) or 5 (complex)");
  if (m.values_per_node < 1 || m.values_per_node > 9)
    c.fail(t.line().number, "record 6 field 6 (values per node)",
           std::to_string(m.values_per_node) + " is out of range 1..9");
  int nint = t.next_int("record 7 field 1 (number of integer values)");
  int nrv = t.next_int("record 7 field 2 (number of real values)");
  if (nint < 0 || nint > 100 || nrv < 0 || nrv > 100)
    c.fail(t.line().number, "record 7 field 1", "integer/real value counts out of range");
  std::vector<int> ints;
  for (int i = 0; i < nint; ++i)
    ints.push_back(t.next_int("record 7 field " + std::to_string(3 + i)));
  t.end_line();
  std::vector<double> reals;
  for (int i = 0; i < nrv; ++i)
    reals.push_back(t.next_double("record 8 field " + std::to_string(1 + i)));
  t.end_line();
  if (nint >= 1) m.load_case = ints[0];
  if (nint >= 2) m.mode_number = ints[1];
  auto r = [&](size_t i) { return i < reals.size() ? reals[i] : 0.0; };
  switch (m.analysis_type) {
    case 2:
      m.frequency_hz = r(0);
      m.modal_mass = r(1);
      m.damping = r(2);
      m.hysteretic_damping = r(3);
      break;
    case 3:
    case 7: {
      m.eigenvalue = {r(0), r(1)};
      m.modal_a = {r(2), r(3)};
      m.modal_b = {r(4), r(5)};
      double wn = std::abs(m.eigenvalue);
      m.frequency_hz = wn / (2 * std::numbers::pi);
      m.damping = wn > 0 ? -m.eigenvalue.real() / wn : 0.0;
      break;
    }
    case 5:
      m.frequency_hz = r(0);
      break;
    default:
      break;
  }
  const int ndv = m.values_per_node;
  while (!t.at_end()) {
    UffNodeValues nv;
    nv.node = t.next_int("record 9 field 1 (node number)");
    t.end_line();
    nv.re.resize(ndv);
    if (m.is_complex()) nv.im.resize(ndv);
    std::string f = "record 10 (values of node " + std::to_string(nv.node) + ") value ";
    for (int k = 0; k < ndv; ++k) {
      nv.re[k] = t.next_double(f + std::to_string(m.is_complex() ? 2 * k + 1 : k + 1));
      if (m.is_complex()) nv.im[k] = t.next_double(f + std::to_string(2 * k + 2));
    }
    t.end_line();
    m.shape.push_back(std::move(nv));
  }
  c.out->modes.push_back(std::move(m));
}

void read_82(const Ctx& c, const std::vector<Line>& lines) {
  UffTraceLine tl;
  record(c, lines, 0, "record 1");
  Tokens t(c, lines, 0);
  tl.id = t.next_int("record 1 field 1 (trace line number)");
  int n = t.next_int("record 1 field 2 (number of nodes)");
  tl.color = t.next_int("record 1 field 3 (color)");
  t.end_line();
  if (n < 0) c.fail(t.line().number, "record 1 field 2 (number of nodes)", "negative");
  tl.name = id_text(record(c, lines, 1, "record 2 (identification line)").text);
  Tokens nodes(c, lines, 2);
  for (int i = 0; i < n; ++i)
    tl.nodes.push_back(nodes.next_int("record 3 node " + std::to_string(i + 1)));
  c.out->traces.push_back(std::move(tl));
}

void read_151(const Ctx& c, const std::vector<Line>& lines) {
  for (const Line& l : lines) c.out->header_lines.push_back(id_text(l.text));
}

void read_164(const Ctx& c, const std::vector<Line>& lines) {
  UffUnits u;
  const Line& l = record(c, lines, 0, "record 1");
  std::string s = to_utf8(l.text);
  std::string_view sv = s;
  u.code = get_int(c, l, columns(sv, 0, 10), "record 1 field 1 (units code)");
  u.description = std::string(trim(columns(sv, 10, 20)));
  auto tm = columns(sv, 30, 10);
  if (!trim(tm).empty())
    u.temperature_mode = get_int(c, l, tm, "record 1 field 3 (temperature mode)");
  Tokens t(c, lines, 1);
  u.length_factor = t.next_double("record 2 field 1 (length factor)");
  u.force_factor = t.next_double("record 2 field 2 (force factor)");
  u.temperature_factor = t.next_double("record 2 field 3 (temperature factor)");
  u.temperature_offset = t.next_double("record 3 field 1 (temperature offset)");
  c.out->units = u;
}

// ---------------------------------------------------------------------------------------
// Writing

class Writer {
 public:
  explicit Writer(std::string file) : file_(std::move(file)) {}
  std::string& buf() { return buf_; }
  const std::string& file() const { return file_; }
  void printf(const char* fmt, ...) __attribute__((format(printf, 2, 3))) {
    char tmp[512];
    va_list ap;
    va_start(ap, fmt);
    int n = std::vsnprintf(tmp, sizeof(tmp), fmt, ap);
    va_end(ap);
    if (n >= static_cast<int>(sizeof(tmp))) {
      std::string big(static_cast<size_t>(n) + 1, '\0');
      va_start(ap, fmt);
      std::vsnprintf(big.data(), big.size(), fmt, ap);
      va_end(ap);
      big.pop_back();
      buf_ += big;
    } else {
      buf_.append(tmp, static_cast<size_t>(n));
    }
  }
  void start(int type, const char* suffix = "") { printf("%6d\n%6d%s", -1, type, suffix); }
  void end() { buf_ += "    -1\n"; }

  // A text field of at most `width` code points, blank-padded.
  void text(int ordinal, int type, const std::string& s, size_t width, const char* field) {
    if (utf8_length(s) > width)
      throw UffError(file_, ordinal, type, 0, field,
                     quote_text(s) + " is longer than " + std::to_string(width) + " characters");
    buf_ += pad(s, width);
  }

 private:
  std::string file_;
  std::string buf_;
};

// E13.5 with one more digit where the sign leaves room: always 13 columns with a leading
// blank, so fixed-column and blank-splitting readers both parse it.
void e13(Writer& w, double v) {
  if (std::signbit(v) && v != 0)
    w.printf("%13.5E", v);
  else
    w.printf("%13.6E", v == 0 ? 0.0 : v);
}

void write_axis(Writer& w, int ordinal, const UffAxis& a, const char* field) {
  w.printf("%10d%5d%5d%5d ", a.spec_data_type, a.length_exp, a.force_exp, a.temp_exp);
  w.text(ordinal, 58, a.label, 20, field);
  w.buf() += ' ';
  w.text(ordinal, 58, a.unit_label, 20, field);
  w.buf() += '\n';
}

void write_ids(Writer& w, int ordinal, int type, const std::array<std::string, 5>& id) {
  for (int i = 0; i < 5; ++i) {
    std::string f = "record " + std::to_string(i + 1) + " (ID line " + std::to_string(i + 1) + ")";
    if (id[i].find('\n') != std::string::npos)
      throw UffError(w.file(), ordinal, type, 0, f, "contains a line break");
    w.text(ordinal, type, id[i], 80, f.c_str());
    std::string& b = w.buf();
    while (!b.empty() && b.back() == ' ') b.pop_back();  // no trailing blanks
    b += '\n';
  }
}

void write_58(Writer& w, int ordinal, const UffFunction& fn, bool binary, const std::string& file) {
  const size_t n = fn.re.size();
  const bool cplx = fn.is_complex();
  if (cplx && fn.im.size() != n)
    throw UffError(file, ordinal, 58, 0, "record 12",
                   "complex data with " + std::to_string(fn.im.size()) + " imaginary and " +
                       std::to_string(n) + " real values");
  if (!cplx && !fn.im.empty())
    throw UffError(
        file, ordinal, 58, 0, "record 7 field 1 (ordinate data type)",
        "real precision " + std::to_string(fn.ordinate_precision) + " with imaginary values");
  if (!fn.even && fn.x.size() != n)
    throw UffError(file, ordinal, 58, 0, "record 12",
                   "uneven abscissa with " + std::to_string(fn.x.size()) + " values for " +
                       std::to_string(n) + " points");
  int precision = fn.ordinate_precision;
  if (precision != 2 && precision != 4 && precision != 5 && precision != 6)
    throw UffError(file, ordinal, 58, 0, "record 7 field 1 (ordinate data type)",
                   std::to_string(precision) + " is not 2, 4, 5 or 6");
  if (!binary) precision = cplx ? 6 : 4;  // ASCII: always double precision
  const size_t width = (precision == 2 || precision == 5) ? 4 : 8;
  const size_t per = (cplx ? 2 : 1) + (fn.even ? 0 : 1);
  const size_t bytes = n * per * width;
  if (binary) {
    w.printf("%6d\n%6db%6d%6d%12d%12zu%6d%6d%12d%12d\n", -1, 58, 1, 2, 11, bytes, 0, 0, 0, 0);
  } else {
    w.printf("%6d\n%6d\n", -1, 58);
  }
  write_ids(w, ordinal, 58, fn.id);
  w.printf("%5d%10d%5d%10d ", fn.function_type, fn.function_id, fn.version, fn.load_case);
  w.text(ordinal, 58, fn.response_entity, 10, "record 6 field 5 (response entity)");
  w.printf("%10d%4d ", fn.response_node, fn.response_direction);
  w.text(ordinal, 58, fn.reference_entity, 10, "record 6 field 8 (reference entity)");
  w.printf("%10d%4d\n", fn.reference_node, fn.reference_direction);
  w.printf("%10d%10zu%10d", precision, n, fn.even ? 1 : 0);
  e13(w, fn.even ? fn.x_start : 0.0);
  e13(w, fn.even ? fn.dx : 0.0);
  e13(w, fn.z_value);
  w.buf() += '\n';
  write_axis(w, ordinal, fn.abscissa, "record 8 (abscissa)");
  write_axis(w, ordinal, fn.ordinate, "record 9 (ordinate)");
  write_axis(w, ordinal, fn.ordinate_denominator, "record 10 (ordinate denominator)");
  write_axis(w, ordinal, fn.z_axis, "record 11 (z axis)");
  if (binary) {
    std::string& b = w.buf();
    size_t at = b.size();
    b.resize(at + bytes);
    char* p = b.data() + at;
    auto put = [&](double v) {
      if (width == 4) {
        float f = static_cast<float>(v);
        uint32_t u = std::bit_cast<uint32_t>(f);
        if constexpr (std::endian::native == std::endian::big) u = __builtin_bswap32(u);
        std::memcpy(p, &u, 4);
      } else {
        uint64_t u = std::bit_cast<uint64_t>(v);
        if constexpr (std::endian::native == std::endian::big) u = __builtin_bswap64(u);
        std::memcpy(p, &u, 8);
      }
      p += width;
    };
    for (size_t i = 0; i < n; ++i) {
      if (!fn.even) put(fn.x[i]);
      put(fn.re[i]);
      if (cplx) put(fn.im[i]);
    }
    // "    -1" follows the last byte directly, as Test.Lab and pyuff write it.
  } else if (fn.even) {
    // 4E20.12
    size_t k = 0;
    for (size_t i = 0; i < n; ++i) {
      double v[2] = {fn.re[i], cplx ? fn.im[i] : 0.0};
      for (size_t j = 0; j < (cplx ? 2u : 1u); ++j) {
        w.printf("%20.12E", v[j]);
        if (++k % 4 == 0) w.buf() += '\n';
      }
    }
    if (k % 4 != 0) w.buf() += '\n';
  } else if (!cplx) {
    // 2(E13.5,E20.12)
    for (size_t i = 0; i < n; ++i) {
      e13(w, fn.x[i]);
      w.printf("%20.12E", fn.re[i]);
      if (i % 2 == 1 || i + 1 == n) w.buf() += '\n';
    }
  } else {
    // E13.5,2E20.12
    for (size_t i = 0; i < n; ++i) {
      e13(w, fn.x[i]);
      w.printf("%20.12E%20.12E\n", fn.re[i], fn.im[i]);
    }
  }
  w.end();
}

void write_55(Writer& w, int ordinal, const UffModeShape& m, const std::string& file) {
  w.start(55);
  w.buf() += '\n';
  write_ids(w, ordinal, 55, m.id);
  const bool cplx = m.is_complex();
  if (m.data_type != 2 && m.data_type != 5)
    throw UffError(file, ordinal, 55, 0, "record 6 field 5 (data type)",
                   std::to_string(m.data_type) + " is not 2 (real) or 5 (complex)");
  w.printf("%10d%10d%10d%10d%10d%10d\n", m.model_type, m.analysis_type, m.data_characteristic,
           m.spec_data_type, m.data_type, m.values_per_node);
  std::vector<double> reals;
  switch (m.analysis_type) {
    case 2:
      reals = {m.frequency_hz, m.modal_mass, m.damping, m.hysteretic_damping};
      break;
    case 3:
    case 7: {
      std::complex<double> lambda = m.eigenvalue;
      if (lambda == std::complex<double>(0, 0) && m.frequency_hz > 0) {
        double wn = 2 * std::numbers::pi * m.frequency_hz;
        lambda = {-m.damping * wn, wn * std::sqrt(std::max(0.0, 1 - m.damping * m.damping))};
      }
      reals = {lambda.real(),    lambda.imag(),    m.modal_a.real(),
               m.modal_a.imag(), m.modal_b.real(), m.modal_b.imag()};
      break;
    }
    case 5:
      reals = {m.frequency_hz};
      break;
    default:
      reals = {};
      break;
  }
  w.printf("%10d%10zu%10d%10d\n", 2, reals.size(), m.load_case, m.mode_number);
  for (size_t i = 0; i < reals.size(); ++i) {
    w.printf("%13.5E", reals[i]);
    if (i % 6 == 5 || i + 1 == reals.size()) w.buf() += '\n';
  }
  for (const UffNodeValues& nv : m.shape) {
    if (nv.re.size() != static_cast<size_t>(m.values_per_node) ||
        (cplx && nv.im.size() != nv.re.size()))
      throw UffError(
          file, ordinal, 55, 0, "record 10 (values of node " + std::to_string(nv.node) + ")",
          "holds " + std::to_string(nv.re.size()) + " real and " + std::to_string(nv.im.size()) +
              " imaginary values for " + std::to_string(m.values_per_node) + " values per node");
    w.printf("%10d\n", nv.node);
    size_t k = 0;
    for (size_t j = 0; j < nv.re.size(); ++j) {
      w.printf("%13.5E", nv.re[j]);
      if (++k % 6 == 0) w.buf() += '\n';
      if (cplx) {
        w.printf("%13.5E", nv.im[j]);
        if (++k % 6 == 0) w.buf() += '\n';
      }
    }
    if (k % 6 != 0) w.buf() += '\n';
  }
  w.end();
}

}  // namespace

// ---------------------------------------------------------------------------------------

UffError::UffError(std::string file, int dataset_ordinal, int dataset_type, long line,
                   std::string field, const std::string& problem)
    : std::invalid_argument([&] {
        std::ostringstream os;
        os << (file.empty() ? std::string("<uff>") : file);
        if (dataset_ordinal > 0) {
          os << ": dataset #" << dataset_ordinal;
          if (dataset_type > 0) os << " (type " << dataset_type << ")";
        }
        if (line > 0) os << ", line " << line;
        os << ": ";
        if (!field.empty()) os << field << ": ";
        os << problem;
        return os.str();
      }()),
      file_(std::move(file)),
      dataset_ordinal_(dataset_ordinal),
      dataset_type_(dataset_type),
      line_(line),
      field_(std::move(field)) {}

double sample_rate_hz(const UffFunction& function) {
  if (!function.even)
    throw std::invalid_argument("sample_rate_hz: function '" + function.id[0] +
                                "' has uneven abscissa spacing");
  if (!(function.dx > 0) || !std::isfinite(function.dx))
    throw std::invalid_argument("sample_rate_hz: function '" + function.id[0] +
                                "' has abscissa increment " + detail::number(function.dx));
  const double fs = 1.0 / function.dx;
  const double nearest = std::round(fs);
  if (nearest >= 1 && std::abs(fs - nearest) <= 5e-6 * fs) return nearest;
  return fs;
}

UffFile read_uff(const std::filesystem::path& file) {
  const std::string name = file.string();
  std::string buf, reason;
  if (!read_file_bytes(file, buf, reason))
    throw UffError(name, 0, 0, 0, "", "cannot open file: " + reason);

  UffFile out;
  Scanner sc(buf);
  Ctx c;
  c.file = name;
  c.out = &out;
  Line l;
  bool stray_reported = false;
  while (true) {
    bool found = false;
    while (sc.next_line(l)) {
      if (trim(l.text) == "-1") {
        found = true;
        break;
      }
      if (!trim(l.text).empty() && !stray_reported) {
        std::ostringstream os;
        os << name << ": line " << l.number << ": text outside a dataset ignored";
        out.warnings.push_back(os.str());
        stray_reported = true;
      }
    }
    if (!found) break;
    stray_reported = false;
    ++c.ordinal;
    c.type = 0;
    c.start_line = l.number;
    Line tl;
    if (!sc.next_line(tl))
      c.fail(l.number + 1, "dataset number", "missing (file ends after -1; truncated file?)");
    auto toks = split_blanks(tl.text);
    if (toks.empty()) c.fail(tl.number, "dataset number", "blank line after -1");
    std::string_view tt = toks[0];
    bool binary = false;
    if (!tt.empty() && (tt.back() == 'b' || tt.back() == 'B')) {
      binary = true;
      tt.remove_suffix(1);
    }
    long long type = 0;
    if (!parse_int(tt, type) || type <= 0 || type > 1000000)
      c.fail(tl.number, "dataset number", quote_text(toks[0]) + " is not a dataset number");
    c.type = static_cast<int>(type);
    if (binary) {
      read_binary(c, sc, tl);
      continue;
    }
    std::vector<Line> lines;
    bool ended = false;
    while (sc.next_line(l)) {
      if (trim(l.text) == "-1") {
        ended = true;
        break;
      }
      lines.push_back(l);
    }
    if (!ended)
      c.fail(lines.empty() ? tl.number : lines.back().number, "",
             "dataset starting at line " + std::to_string(c.start_line) +
                 " is not terminated by -1 (file ends here; truncated?)");
    switch (c.type) {
      case 58:
        read_58_ascii(c, lines);
        break;
      case 15:
      case 2411:
        read_nodes(c, lines);
        break;
      case 55:
        read_55(c, lines);
        break;
      case 82:
        read_82(c, lines);
        break;
      case 151:
        read_151(c, lines);
        break;
      case 164:
        read_164(c, lines);
        break;
      default:
        out.skipped_datasets.push_back(c.type);
        break;
    }
  }
  return out;
}

void write_uff(const std::filesystem::path& file, const UffFile& uff,
               const UffWriteOptions& options) {
  const std::string name = file.string();
  Writer w(name);
  int ordinal = 0;
  {
    if (!uff.header_lines.empty()) {
      ++ordinal;
      w.start(151);
      w.buf() += '\n';
      for (const std::string& h : uff.header_lines) {
        if (h.find('\n') != std::string::npos)
          throw UffError(name, ordinal, 151, 0, "header line", "contains a line break");
        if (trim(h) == "-1")
          throw UffError(name, ordinal, 151, 0, "header line", "'-1' would end the dataset");
        w.buf() += h;
        w.buf() += '\n';
      }
      w.end();
    }
    if (uff.units) {
      ++ordinal;
      const UffUnits& u = *uff.units;
      w.start(164);
      w.buf() += '\n';
      w.printf("%10d", u.code);
      w.text(ordinal, 164, u.description, 20, "record 1 field 2 (units description)");
      w.printf("%10d\n", u.temperature_mode);
      w.printf("%25.16E%25.16E%25.16E\n%25.16E\n", u.length_factor, u.force_factor,
               u.temperature_factor, u.temperature_offset);
      w.end();
    }
    if (!uff.nodes.empty()) {
      ++ordinal;
      if (options.nodes_as_2411) {
        w.start(2411);
        w.buf() += '\n';
        for (const UffNode& n : uff.nodes)
          w.printf("%10d%10d%10d%10d\n%25.16E%25.16E%25.16E\n", n.id, n.coord_system, n.disp_system,
                   n.color, n.xyz[0], n.xyz[1], n.xyz[2]);
      } else {
        w.start(15);
        w.buf() += '\n';
        for (const UffNode& n : uff.nodes)
          w.printf("%10d%10d%10d%10d%13.5E%13.5E%13.5E\n", n.id, n.coord_system, n.disp_system,
                   n.color, n.xyz[0], n.xyz[1], n.xyz[2]);
      }
      w.end();
    }
    for (const UffTraceLine& t : uff.traces) {
      ++ordinal;
      w.start(82);
      w.buf() += '\n';
      w.printf("%10d%10zu%10d\n", t.id, t.nodes.size(), t.color);
      w.text(ordinal, 82, t.name.empty() ? std::string("NONE") : t.name, 80,
             "record 2 (identification line)");
      std::string& b = w.buf();
      while (!b.empty() && b.back() == ' ') b.pop_back();
      b += '\n';
      for (size_t i = 0; i < t.nodes.size(); ++i) {
        w.printf("%10d", t.nodes[i]);
        if (i % 8 == 7 || i + 1 == t.nodes.size()) w.buf() += '\n';
      }
      w.end();
    }
    for (const UffModeShape& m : uff.modes) write_55(w, ++ordinal, m, name);
    for (const UffFunction& f : uff.functions) write_58(w, ++ordinal, f, options.binary58, name);
  }
  std::ofstream out(file, std::ios::binary | std::ios::trunc);
  if (!out) throw UffError(name, 0, 0, 0, "", "cannot open file for writing");
  out.write(w.buf().data(), static_cast<std::streamsize>(w.buf().size()));
  out.close();
  if (!out) throw UffError(name, 0, 0, 0, "", "write error");
}

void require_si_units(const UffFile& uff, const std::filesystem::path& file) {
  if (!uff.units) return;
  const UffUnits& u = *uff.units;
  auto is_one = [](double f) { return std::abs(f - 1) <= 1e-9; };
  if (is_one(u.length_factor) && is_one(u.force_factor)) return;
  static const char* kCodes[] = {"SI",
                                 "BG (foot, pound-force)",
                                 "MG (metre, kilogram-force)",
                                 "BA (foot, poundal)",
                                 "MM (mm, millinewton)",
                                 "CM (cm, centinewton)",
                                 "IN (inch, pound-force)",
                                 "GM (mm, kilogram-force)",
                                 "user defined"};
  const std::string name = u.code >= 1 && u.code <= 9 ? kCodes[u.code - 1] : "of code ?";
  const size_t first = u.description.find_first_not_of(' ');
  const std::string said =
      first == std::string::npos ? "" : " '" + u.description.substr(first) + "'";
  throw std::invalid_argument(
      file.string() + ": dataset 164 says its units are " + name + said + " (code " +
      std::to_string(u.code) + ": length factor " + detail::number(u.length_factor, 10) +
      ", force factor " + detail::number(u.force_factor, 10) +
      "); modalab reads universal files in SI units only (export the file in SI, metre and "
      "newton)");
}

}  // namespace modalab::core::io
