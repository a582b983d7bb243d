// Stabilization diagrams and mode selection for any PoleSweep (SSI-COV, ERA, pLSCF):
// every pole of order n is compared with the poles of the previous order(s); hard criteria
// reject non-physical poles; stable poles are clustered (single linkage) and one mode per
// large-enough cluster becomes a Mode of the ModalModel, with the cluster's spread as its
// uncertainty. Or the user names approximate frequencies (manual selection).
#pragma once

#include <limits>
#include <string>
#include <vector>

#include "core/modal/modal_model.h"

namespace modalab::core::modal {

// How a pole compares with the poles of the previous order(s). Ordered: each status
// implies the ones before it.
enum class PoleStatus : int {
  kNew = 0,                     // no earlier pole within the frequency tolerance
  kStableFrequency = 1,         // frequency within tolerance
  kStableFrequencyDamping = 2,  // frequency and damping within tolerance
  kStable = 3,                  // frequency, damping and shape (MAC) within tolerance
};
const char* to_string(
    PoleStatus status);  // "new", "stable frequency", "stable frequency+damping", "stable"

struct StabilizationOptions {
  double frequency_tolerance = 0.01;  // relative |f - f'|/f', > 0
  double damping_tolerance = 0.05;    // relative |ζ - ζ'|/ζ', > 0
  double mac_min = 0.98;              // shape criterion, 0..1 (shape, else participation)
  int previous_orders = 1;            // compare with up to this many preceding orders, >= 1
  // Hard criteria: a pole is physical when damping_min < ζ < damping_max, MPC >= mpc_min,
  // MPD <= mpd_max_deg (both skipped for a pole without a shape or participation vector)
  // and band_min_hz <= f <= band_max_hz.
  double damping_min = 0;
  double damping_max = 0.2;
  double mpc_min = 0;
  double mpd_max_deg = 90;
  double band_min_hz = 0;
  double band_max_hz = std::numeric_limits<double>::infinity();
  // Highest order whose poles can be physical, 0: no limit. Subspace methods set it to the
  // numerical rank of their data matrix: the extra poles of higher orders fit round-off
  // (rejected_by "rank"), and the selection counts only orders up to it.
  int max_physical_order = 0;

  // Throws std::invalid_argument naming the field and value; with sample_rate_hz > 0 also
  // when band_max_hz (finite) exceeds the Nyquist frequency fs/2 or band_min_hz >= fs/2.
  void validate(double sample_rate_hz = 0) const;
};

struct DiagramPole {
  int order = 0;        // the sweep's order parameter
  int order_index = 0;  // index into the PoleSweep
  int pole_index = 0;   // index into that order's poles
  double frequency_hz = 0, damping_ratio = 0;
  double mpc = 0, mpd = 0;  // of the shape (else participation); 0 when there is none
  PoleStatus status = PoleStatus::kNew;
  bool physical = false;    // passes every hard criterion
  std::string rejected_by;  // "" when physical, else "rank", "band", "damping", "mpc" or "mpd"
  int cluster = -1;         // index into SelectionResult::clusters, -1: none
  bool selected = false;    // the pole chosen as a mode
};

// Everything a plot needs: one entry per pole, by order then frequency.
struct StabilizationDiagram {
  std::vector<DiagramPole> poles;
  std::vector<int> orders;  // the sweep's orders, ascending
  double band_hz[2] = {0, std::numeric_limits<double>::infinity()};
  int count(PoleStatus status, bool physical_only = true) const;
};

// Classifies every pole of `sweep` (orders ascending). Precondition: options valid for
// sample_rate_hz (0: unknown, no Nyquist check). Throws std::invalid_argument from
// validate() or when the sweep's orders are not ascending.
StabilizationDiagram stabilization_diagram(const PoleSweep& sweep,
                                           const StabilizationOptions& options,
                                           double sample_rate_hz = 0);

struct SelectionOptions {
  // Distance between two poles: |Δf|/max(f) + damping_weight·|Δζ|/max(ζ) + mac_weight·(1-MAC)
  // (MAC term 0 when either pole lacks a vector). Single linkage: poles closer than
  // distance_threshold belong to one cluster.
  double distance_threshold = 0.02;
  double damping_weight = 0.1;
  double mac_weight = 1.0;
  // Clusters with fewer poles than min_cluster_fraction × (number of orders, up to the
  // stabilization's max_physical_order) are dropped.
  double min_cluster_fraction = 0.4;
  // Poles taking part: physical ones with at least this status.
  PoleStatus min_status = PoleStatus::kStable;
  // Copied into the ModalModel.
  std::string method;
  std::vector<Dof> dofs;        // one per shape component, or empty
  std::vector<Dof> references;  // one per participation component, or empty

  void validate() const;  // throws std::invalid_argument naming the field and value
};

struct PoleCluster {
  std::vector<int> members;  // indices into StabilizationDiagram::poles
  int representative = -1;   // the member nearest the cluster's median frequency and damping
  double frequency_hz = 0, damping_ratio = 0;    // the representative's
  double frequency_std_hz = 0, damping_std = 0;  // sample standard deviation over members
  bool kept = false;                             // large enough to become a mode
};

struct SelectionResult {
  ModalModel model;  // modes ascending in frequency, one per kept cluster
  StabilizationDiagram diagram;
  std::vector<PoleCluster> clusters;  // ascending frequency, kept or not
};

// Automatic selection: stabilization_diagram, then clustering of the stable physical
// poles and one mode per large-enough cluster (the pole nearest the cluster median).
// Mode shape = the pole's shape (normalised), participation as estimated; mpc/mpd of the
// shape; frequency_std_hz, damping_std and cluster_size from the cluster.
// Throws std::invalid_argument from the options' validate() or for an empty sweep.
SelectionResult select_modes(const PoleSweep& sweep, const StabilizationOptions& stabilization,
                             const SelectionOptions& selection, double sample_rate_hz = 0);

// Manual selection: for each approximate frequency (Hz), the stable (PoleStatus::kStable)
// physical pole within relative `tolerance` of it at the highest order having one, the
// nearest in frequency there. Modes ascending, cluster_size 0 and zero spread.
// Throws std::invalid_argument naming the frequency when no stable pole is near it, for a
// non-positive frequency or tolerance, or when diagram and sweep do not match.
ModalModel select_modes_at(const PoleSweep& sweep, const StabilizationDiagram& diagram,
                           const std::vector<double>& frequencies_hz, double tolerance = 0.05,
                           const SelectionOptions& model_fields = {});

}  // namespace modalab::core::modal
