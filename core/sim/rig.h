// Virtual test rigs: exact-in-time simulations (zero-order-hold discretisation) that the
// acquisition client streams like a real lab rig. docs/rigs.md describes the built-in
// rigs and the JSON rig file.
#pragma once

#include <cstdint>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "core/control/state_space.h"
#include "core/data/run.h"
#include "core/io/time_history.h"

namespace modalab::core::sim {

struct RigOptions {
  double sample_rate_hz = 2048;
  double noise_percent = 0;  // sensor noise, % of each channel's noise-free RMS
  uint64_t seed = 1;         // same seed, same samples

  void validate() const;  // throws std::invalid_argument naming the field
};

// A rig produces the channels of one run, block after block, deterministically.
class Rig {
 public:
  virtual ~Rig() = default;
  // The run's description: channels filled, run_id/source left to the caller.
  virtual const data::RunSpec& spec() const = 0;
  // Appends the next `samples` samples of every channel, channel-major
  // (out[c * samples + i]), resizing `out`.
  virtual void generate(uint32_t samples, std::vector<float>& out) = 0;
};

// RIG is a built-in name (builtin_rigs()) or the path of a JSON rig file. Throws
// std::invalid_argument naming the rig, the file and the field at fault.
std::unique_ptr<Rig> make_rig(const std::string& rig, const RigOptions& options);
std::vector<std::string> builtin_rigs();  // "name: description"

// The next `seconds` of `rig` (round(seconds · sample rate) samples of every channel) as
// a time history: the rig's run spec and one sample vector per channel. For tests and
// benchmarks that need a whole recorded run in memory. Throws std::invalid_argument for a
// non-positive or non-finite `seconds`.
io::TimeHistory record_time_history(Rig& rig, double seconds);

// The lumped N-DOF structure behind the "lumped*" rigs: M q'' + C q' + K q = F_sel f,
// outputs the accelerations of every DOF (m/s²) then the force (N).
struct LumpedStructure {
  Eigen::MatrixXd M, C, K;  // kg, N·s/m, N/m; symmetric, M positive definite
  int force_dof = 0;
  std::vector<int32_t> nodes;  // node id per DOF (default 1..N)
  int32_t direction = 3;       // +Z
  // "random" (white, held per sample) | "impact" (half-sine hits) | "free_decay" (held in
  // the static deflection of impact_peak at force_dof, released at 0.1 s)
  std::string excitation = "random";
  double force_rms = 1;      // N, random excitation
  double impact_peak = 100;  // N, half-sine peak; the holding force of a free decay
  double impact_width_s = 0.002;
  double impact_period_s = 2;  // one hit every period, the first at 0.1 s

  void validate() const;
  control::StateSpace state_space() const;  // x = [q; q']
};

// The chain behind the built-in rigs lumped3 (n = 3), lumped5 (5), impact3 and decay3: masses
// 1 + 0.25 i kg joined by springs 4e5 (1 + 0.1 i) N/m and dashpots 8 N·s/m, the first to
// ground, plus a 20 N·s/m dashpot at the free end (damping not proportional); the force at
// the last mass; nodes 1..n in +Z. Its exact modes are the eigenvalues of state_space().A.
LumpedStructure lumped_chain(int n, const std::string& excitation = "random");

}  // namespace modalab::core::sim
