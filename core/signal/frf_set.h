// A set of frequency response functions (or cross spectra) on one frequency grid: the
// currency between core/signal (estimation) and core/modal (pLSCF, LSFD, synthesis of FRFs).
#pragma once

#include <string>
#include <vector>

#include <Eigen/Dense>

#include "core/data/dof.h"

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

}  // namespace modalab::core::signal
