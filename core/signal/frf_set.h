// A set of frequency response functions (or cross spectra) on one frequency grid: the
// currency between core/signal (estimation) and core/modal (pLSCF, LSFD, synthesis of FRFs).
#pragma once

#include <Eigen/Dense>
#include <filesystem>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "core/data/dof.h"
#include "core/io/uff.h"

namespace modalab::core::signal {

// What the response quantity of an FRF is per unit force.
enum class FrfType {
  kReceptance,   // displacement / force, m/N
  kMobility,     // velocity / force, m/(s·N)
  kAccelerance,  // acceleration / force, m/(s²·N)
};

struct FrfSet {
  Eigen::VectorXd frequency_hz;          // ascending, lines
  std::vector<core::data::Dof> outputs;  // response DOFs
  std::vector<core::data::Dof> inputs;   // reference (force) DOFs
  FrfType type = FrfType::kAccelerance;
  // H(line, o + outputs.size() * i): response o per unit force at input i.
  Eigen::MatrixXcd data;
  // Ordinary coherence per column (same layout as data; empty when unknown) and multiple
  // coherence per output (lines × outputs; empty when unknown).
  Eigen::MatrixXd coherence;
  Eigen::MatrixXd multiple_coherence;
  int averages = 0;  // segments averaged (0: not an estimate, e.g. synthesized)

  Eigen::Index lines() const { return frequency_hz.size(); }
  Eigen::Index column(Eigen::Index output, Eigen::Index input) const {
    return output + Eigen::Index(outputs.size()) * input;
  }
};

// Measured FRFs from a universal file: every dataset 58/58b with function type 4. Outputs
// are the response DOFs (record 6) in first-seen order, inputs the reference DOFs; every
// (output, input) pair must be present exactly once. The FRF type comes from the ordinate
// specific data type (record 9): 8 displacement → receptance, 11 velocity → mobility,
// 12 acceleration → accelerance; for 0 (unknown) and 1 (general), as Test.Lab and other
// exporters write them, from the ordinate's unit label, an SI response per newton
// ("(1/N)*(m/s²)", "m/s^2/N", "(m/s)/N", "m/N"; other units are refused, since the values
// are read as SI). Values are taken as written (the file's units, SI assumed;
// dataset 164 factors are not applied). averages = 0, no coherence.
// Throws std::invalid_argument naming `file_for_errors` and the dataset (1-based ordinal)
// when: there is no function type 4; an FRF is real (needs complex ordinates); its
// abscissa grid differs from the first FRF's (size, start, spacing to 1e-9 relative);
// its ordinate type is none of 8, 11, 12 (nor 0/1 with a unit label above) or differs from
// the first's; a pair is duplicated
// or missing; a value is not finite.
FrfSet frf_set_from_uff(const io::UffFile& uff, const std::filesystem::path& file_for_errors);

// An FRF set as JSON: {"type": "receptance"|"mobility"|"accelerance", "frequency_hz": [...],
// "outputs": [{"node", "direction"}], "inputs": [...], "re": [[column]...], "im": [...]}
// with one column per (output, input) pair in FrfSet::column order. Exact for doubles.
nlohmann::json frf_set_to_json(const FrfSet& frfs);
// Throws std::invalid_argument "<where>: ..." naming the key: a missing key, an unknown
// type, a column count other than outputs × inputs, a column length other than the grid's,
// a non-number.
FrfSet frf_set_from_json(const nlohmann::json& j, const std::string& where);

}  // namespace modalab::core::signal
