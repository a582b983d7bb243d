// Multi-channel time histories (what an acquisition client streams) and their files:
// UFF 58/58b (one dataset per channel) and the modalab CSV time-history format. Formats
// are described in docs/formats.md ("UFF support", "CSV time history").
#pragma once

#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/data/run.h"
#include "core/io/uff.h"

namespace modalab::core::io {

// A run's channels and all their samples. spec.channels[c] describes samples[c]; every
// channel has the same number of samples and the same sample_rate_hz. Samples are in the
// engineering unit of the channel (ChannelSpec::unit). spec.run_id may be empty.
struct TimeHistory {
  core::data::RunSpec spec;
  std::vector<std::vector<float>> samples;

  size_t sample_count() const { return samples.empty() ? 0 : samples[0].size(); }
};

// Thrown for a CSV time history that cannot be read or written. what() names the file and,
// where they apply, the 1-based line and column, e.g.
//   "run7.csv: line 12, column 3 ('acc2'): 'x' is not a number".
// A std::invalid_argument: bad input (exit 3, a bad request), like UffError.
class CsvError : public std::invalid_argument {
 public:
  CsvError(std::string file, long line, long column, const std::string& problem);
  const std::string& file() const { return file_; }
  long line() const { return line_; }
  long column() const { return column_; }

 private:
  std::string file_;
  long line_ = 0;
  long column_ = 0;
};

// Every function-type-1 (time response) dataset of `uff` becomes a channel, in file order.
// A dataset written by uff_from_time_history carries modalab metadata in ID records 4-5
// and gives back its ChannelSpec exactly. For other files: index = position, name = ID
// record 1 (else response entity / node and direction), kind from the ordinate specific
// data type (12 acceleration, 13 or 9 force, 8 displacement, 11 velocity, 19 tacho speed;
// 13/9 on a rotational direction 4-6 is torque, 8 on a rotational direction encoder angle;
// other types are guessed from the unit label, else acceleration), node and direction from
// record 6, unit from the ordinate unit label, sensitivity 1, sample rate from
// sample_rate_hz(), counts_per_rev 0, run_id empty.
// Throws UffError (naming `file_for_errors` and the dataset) when there is no time
// response, one is complex or unevenly spaced, or they differ in dx or length.
TimeHistory time_history_from_uff(const UffFile& uff, const std::filesystem::path& file_for_errors);

// One real, evenly spaced, float32 (ordinate precision 2) function-type-1 dataset per
// channel, in channel order: name in ID record 1, run id in ID record 2 ("NONE" when
// empty), modalab metadata in ID record 4 (continued in 5 when longer than 80 columns):
//   "modalab index=0 kind=encoder_angle unit=rad sensitivity=1 counts_per_rev=4096 fs=51200"
// (values percent-encoded: %20 blank, %25 '%', %3D '=', %XX every non-ASCII byte),
// response node and direction in record 6, dx = 1 / sample_rate_hz, ordinate specific
// data type and unit label from kind and unit.
// Throws std::invalid_argument when samples and channels do not match, channels differ
// in length or sample rate, a rate is not positive, or a name does not fit ID record 1
// (80 characters, no line break).
UffFile uff_from_time_history(const TimeHistory& history);

// read_uff + time_history_from_uff. Throws UffError.
TimeHistory read_uff_time_history(const std::filesystem::path& file);
// uff_from_time_history + write_uff (binary 58b float32 when `binary58`, else ASCII 58).
// Throws std::invalid_argument or UffError.
void write_uff_time_history(const std::filesystem::path& file, const TimeHistory& history,
                            bool binary58 = false);

// Reads a CSV time history (docs/formats.md "CSV time history"):
//   # modalab time history
//   # run_id: r17                      (also rig, component, test_kind, source,
//   #                                   description, start_time_ns; all optional)
//   # channel: 0,acc1,acceleration,12,+Z,m/s^2,1.02,51200,0
//   #          (index,name,kind,node,direction,unit,sensitivity,sample_rate_hz,counts_per_rev)
//   time_s,acc1,...
//   0,0.125,...
// The "# channel:" lines are optional; without them every column is a channel with
// index = column - 2, kind guessed from the name (force, torque, disp, vel, speed/tacho/rpm,
// else acceleration), unit the SI unit of the kind, node 0, direction 0, sensitivity 1,
// counts_per_rev 0 and the rate from the time column. The time column must be uniform
// (every t_i within 0.1 sample of t_0 + i / fs). Fields may be double-quoted; CRLF is
// accepted. Throws CsvError naming file, line and column.
TimeHistory read_csv_time_history(const std::filesystem::path& file);

// Writes `history` in the format above with every "# channel:" line, times as i / fs and
// samples in the shortest form that reads back to the same float (bit-exact round trip).
// Throws std::invalid_argument when samples and channels do not match or rates differ,
// CsvError when the file cannot be written.
void write_csv_time_history(const std::filesystem::path& file, const TimeHistory& history);

}  // namespace modalab::core::io
