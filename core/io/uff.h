// Universal file (UFF) reading and writing: datasets 15 and 2411 (nodes), 55 (data at
// nodes: mode shapes), 58 and 58b (functions at nodal DOFs: time histories, FRFs, spectra),
// 82 (trace lines), 151 (header) and 164 (units). Every other dataset is skipped and its
// type recorded. The record layouts follow the SDRC/I-DEAS universal file definitions;
// docs/formats.md ("UFF support") says what is read, what is written and which quirks of
// other tools' files are tolerated.
#pragma once

#include <array>
#include <complex>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace modalab::core::io {

// Thrown for a universal file that cannot be read (or written). what() names the file,
// the dataset ordinal (1-based position in the file) and type, the line number (1-based)
// and the record/field, e.g.
//   "run7.uff: dataset #3 (type 58), line 41: record 7 field 2 (number of points):
//    'x12' is not an integer".
// Members that do not apply are 0 / empty. A std::invalid_argument: a file that cannot be
// read is bad input (exit 3 in every binary, a bad request in every service).
class UffError : public std::invalid_argument {
 public:
  UffError(std::string file, int dataset_ordinal, int dataset_type, long line, std::string field,
           const std::string& problem);

  const std::string& file() const { return file_; }
  int dataset_ordinal() const { return dataset_ordinal_; }
  int dataset_type() const { return dataset_type_; }
  long line() const { return line_; }
  const std::string& field() const { return field_; }

 private:
  std::string file_;
  int dataset_ordinal_ = 0;
  int dataset_type_ = 0;
  long line_ = 0;
  std::string field_;
};

// One axis of a dataset 58 (records 8-11). spec_data_type: 0 unknown, 1 general,
// 8 displacement, 9 reaction force, 11 velocity, 12 acceleration, 13 excitation force,
// 15 pressure, 17 time, 18 frequency, 19 rpm, 21 sound pressure, ... Exponents give the
// unit as length^l force^f temperature^t. Labels are UTF-8 (Latin-1 input is converted).
struct UffAxis {
  int spec_data_type = 0;
  int length_exp = 0, force_exp = 0, temp_exp = 0;
  std::string label = "NONE", unit_label = "NONE";

  bool operator==(const UffAxis&) const = default;
};

// Dataset 58 / 58b: a function at a nodal DOF.
struct UffFunction {
  std::array<std::string, 5> id{"NONE", "NONE", "NONE", "NONE", "NONE"};  // records 1-5
  // Record 6 field 1: 0 general, 1 time response, 2 auto spectrum, 3 cross spectrum,
  // 4 frequency response function, 5 transmissibility, 6 coherence, 9 PSD, ...
  int function_type = 1;
  int function_id = 0, version = 0, load_case = 0;
  std::string response_entity = "NONE";
  int response_node = 0;
  int response_direction = 0;  // 0 scalar, 1..3 +X..+Z, 4..6 +RX..+RZ, negative: opposite
  std::string reference_entity = "NONE";
  int reference_node = 0;
  int reference_direction = 0;
  // Record 7 field 1: 2 real single, 4 real double, 5 complex single, 6 complex double.
  // The writer keeps it for 58b (4-byte or 8-byte values); ASCII 58 is always written in
  // double precision (4 or 6) so that float32 samples survive (see write_uff).
  int ordinate_precision = 2;
  bool even = true;       // record 7 field 3: even abscissa spacing
  double x_start = 0;     // abscissa of the first point (s for time, Hz for frequency)
  double dx = 0;          // abscissa increment, as written in the file (not snapped)
  double z_value = 0;     // record 7 field 6: z-axis value
  std::vector<double> x;  // abscissa values, only when !even
  UffAxis abscissa, ordinate, ordinate_denominator, z_axis;
  std::vector<double> re, im;  // ordinate; im is empty for real data, else re.size()
  bool binary = false;         // read from a 58b dataset
  // Where the reader found it (1-based dataset ordinal and line of its "-1"); 0 otherwise.
  int dataset_ordinal = 0;
  long line = 0;

  bool is_complex() const { return ordinate_precision == 5 || ordinate_precision == 6; }
  size_t size() const { return re.size(); }
};

// 1/dx in Hz, snapped to the nearest integer when it lies within the relative precision of
// the E13.5 field that carries dx (5e-6): a written 1.95312E-05 gives exactly 51200 Hz and
// 1.52588E-05 exactly 65536 Hz. Throws std::invalid_argument when the function is not
// evenly spaced or dx <= 0.
double sample_rate_hz(const UffFunction& function);

// Datasets 15 (single precision) and 2411 (double precision): a node and its coordinates
// in its definition coordinate system (length unit of the file, usually m).
struct UffNode {
  int id = 0;
  int coord_system = 0, disp_system = 0, color = 0;
  std::array<double, 3> xyz{0, 0, 0};

  bool operator==(const UffNode&) const = default;
};

// The values of one node in a dataset 55.
struct UffNodeValues {
  int node = 0;
  std::vector<double> re;  // values_per_node values (3: X Y Z, 6: X Y Z RX RY RZ)
  std::vector<double> im;  // empty for real data, else re.size()

  bool operator==(const UffNodeValues&) const = default;
};

// Dataset 55: data at nodes, here a mode shape.
struct UffModeShape {
  std::array<std::string, 5> id{"NONE", "NONE", "NONE", "NONE", "NONE"};  // records 1-5
  int model_type = 1;  // 0 unknown, 1 structural, 2 heat transfer, 3 fluid flow
  // 1 static, 2 normal mode, 3 complex eigenvalue first order, 5 frequency response,
  // 7 complex eigenvalue second order
  int analysis_type = 2;
  int data_characteristic = 2;  // 1 scalar, 2 3-DOF translation, 3 6-DOF translation+rotation
  int spec_data_type = 8;       // 8 displacement, 11 velocity, 12 acceleration, ...
  int data_type = 2;            // 2 real, 5 complex
  int values_per_node = 3;      // NDV: 3 or 6 (1 for scalar data)
  int load_case = 0;
  int mode_number = 0;            // mode (or frequency) number
  double frequency_hz = 0;        // natural frequency; for analysis 3/7 |eigenvalue| / 2 pi
  double modal_mass = 0;          // analysis 2
  double damping = 0;             // viscous damping ratio; for 3/7 -Re(eigenvalue) / |eigenvalue|
  double hysteretic_damping = 0;  // analysis 2
  std::complex<double> eigenvalue{0, 0};              // analysis 3/7, rad/s
  std::complex<double> modal_a{0, 0}, modal_b{0, 0};  // analysis 3/7
  std::vector<UffNodeValues> shape;

  bool is_complex() const { return data_type == 5; }
};

// Dataset 82: a trace line; node 0 in `nodes` lifts the pen.
struct UffTraceLine {
  int id = 0;
  int color = 0;
  std::string name;
  std::vector<int> nodes;

  bool operator==(const UffTraceLine&) const = default;
};

// Dataset 164: the file's units. To convert a value in file units to SI, divide it by the
// factor (mm: length 1000). Read and written back as given; values are never converted
// (require_si_units refuses a test file in other units).
struct UffUnits {
  int code = 1;  // 1 SI, 2 BG, 3 MG, 4 BA, 5 MM, 6 CM, 7 IN, 8 GM, 9 user defined
  std::string description = "SI";
  int temperature_mode = 2;  // 1 absolute, 2 relative
  double length_factor = 1, force_factor = 1, temperature_factor = 1;
  double temperature_offset = 273.15;

  bool operator==(const UffUnits&) const = default;
};

// The datasets of one file, each kind in file order.
struct UffFile {
  std::vector<UffFunction> functions;
  std::vector<UffNode> nodes;
  std::vector<UffModeShape> modes;
  std::vector<UffTraceLine> traces;
  std::vector<std::string> header_lines;  // dataset 151, one string per record line
  std::optional<UffUnits> units;          // dataset 164
  std::vector<int> skipped_datasets;      // types of datasets that were not read, in order
  // What the reader tolerated: a 58 with fewer values than record 7 declares, data after
  // a 58b's byte count, ... each naming dataset and line.
  std::vector<std::string> warnings;
};

// Reads every dataset of `file`. Tolerates CRLF line ends, Latin-1 or UTF-8 text, short last
// data lines, free-format numbers (fused fields such as "1.0E+00-2.0E+00", Fortran D
// exponents) and a 58 whose data stops before the declared number of points (kept, with a
// warning). Throws UffError when the file cannot be opened, a dataset is not terminated by
// "-1" (truncated file), a 58b has fewer bytes than it declares, or a number field of a
// supported dataset cannot be parsed.
UffFile read_uff(const std::filesystem::path& file);

// Throws std::invalid_argument naming `file` when its dataset 164 gives units other than
// SI (a length or force factor other than 1: mm, inch, foot, ...): the values of its other
// datasets would be read as SI, 1000 times off for a file in mm. The readers of test
// files call it before they use any value.
void require_si_units(const UffFile& uff, const std::filesystem::path& file);

struct UffWriteOptions {
  // Write functions as binary 58b (little-endian IEEE; 4-byte values for ordinate precision
  // 2 and 5, 8-byte for 4 and 6) instead of ASCII 58 (always double precision, E20.12).
  bool binary58 = false;
  // Write nodes as dataset 2411 (double precision) instead of 15 (E13.5).
  bool nodes_as_2411 = false;
};

// Writes the datasets of `uff` in the order 151, 164, nodes, 82, 55, 58 (the same order
// the reader groups them in). dx and x_start are written as E13.6 in the 13-column E13.5
// field (still blank-separated, so fixed-column and blank-splitting readers parse them).
// Throws UffError (naming file and dataset) when the file cannot be written or a dataset
// is inconsistent (im size differs from re, uneven without x of the right size, ...).
void write_uff(const std::filesystem::path& file, const UffFile& uff,
               const UffWriteOptions& options = {});

}  // namespace modalab::core::io
