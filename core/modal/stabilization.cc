// Stabilization diagram and automatic mode selection. The criteria are the classical ones
// (Peeters & De Roeck 2001, MSSP; pyOMA2's defaults 1 % / 5 % / MAC 0.98); the clustering
// follows Magalhães, Cunha & Caetano, "Online automatic identification of the modal
// parameters of a long span arch bridge", MSSP 23(2), 2009: hierarchical single linkage
// on d = Δf/f + w_ζ Δζ/ζ + (1-MAC), cut at a threshold, small clusters discarded, one
// representative per cluster. Single linkage cut at a threshold is the connected
// components of the graph "d ≤ threshold"; since d ≥ Δf/f, only neighbours within the
// threshold in frequency need a distance, found from a frequency-sorted list.
#include "core/modal/stabilization.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <string>

#include "core/detail/format.h"

namespace modalab::core::modal {
namespace {

using detail::num;

const Eigen::VectorXcd& vector_of(const PoleEstimate& p) {
  return p.shape.size() ? p.shape : p.participation;
}

double shape_mac(const PoleEstimate& a, const PoleEstimate& b, bool* available) {
  const Eigen::VectorXcd& va = vector_of(a);
  const Eigen::VectorXcd& vb = vector_of(b);
  if (va.size() == 0 || va.size() != vb.size() || va.squaredNorm() == 0 || vb.squaredNorm() == 0) {
    *available = false;
    return 1;
  }
  *available = true;
  return mac(va, vb);
}

double relative(double a, double b) {
  const double m = std::max(std::abs(a), std::abs(b));
  return m > 0 ? std::abs(a - b) / m : 0;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double sample_std(const std::vector<double>& v) {
  if (v.size() < 2) return 0;
  const double m = std::accumulate(v.begin(), v.end(), 0.0) / double(v.size());
  double s = 0;
  for (double x : v) s += (x - m) * (x - m);
  return std::sqrt(s / double(v.size() - 1));
}

struct UnionFind {
  std::vector<int> parent;
  explicit UnionFind(int n) : parent(size_t(n)) { std::iota(parent.begin(), parent.end(), 0); }
  int find(int a) {
    while (parent[size_t(a)] != a) a = parent[size_t(a)] = parent[size_t(parent[size_t(a)])];
    return a;
  }
  void unite(int a, int b) { parent[size_t(find(a))] = find(b); }
};

Mode mode_from(const PoleEstimate& pe) {
  Mode m;
  m.pole = pe.pole;
  m.frequency_hz = natural_frequency_hz(pe.pole);
  m.damping_ratio = damping_ratio(pe.pole);
  if (pe.shape.size() && pe.shape.squaredNorm() > 0) {
    m.shape = normalize_shape(pe.shape);
    m.mpc = mpc(m.shape);
    m.mpd = mpd(m.shape);
  } else if (pe.participation.size() && pe.participation.squaredNorm() > 0) {
    m.mpc = mpc(pe.participation);
    m.mpd = mpd(pe.participation);
  }
  m.participation = pe.participation;
  return m;
}

ModalModel empty_model(const SelectionOptions& s, const StabilizationDiagram& d) {
  ModalModel model;
  model.method = s.method;
  model.dofs = s.dofs;
  model.references = s.references;
  model.band_hz[0] = d.band_hz[0];
  model.band_hz[1] = d.band_hz[1];
  return model;
}

void sort_modes(ModalModel& model) {
  std::sort(model.modes.begin(), model.modes.end(),
            [](const Mode& a, const Mode& b) { return a.frequency_hz < b.frequency_hz; });
}

}  // namespace

const char* to_string(PoleStatus status) {
  switch (status) {
    case PoleStatus::kNew:
      return "new";
    case PoleStatus::kStableFrequency:
      return "stable frequency";
    case PoleStatus::kStableFrequencyDamping:
      return "stable frequency+damping";
    case PoleStatus::kStable:
      return "stable";
  }
  return "?";
}

void StabilizationOptions::validate(double fs) const {
  auto fail = [](const std::string& m) { throw std::invalid_argument("stabilization: " + m); };
  if (!(frequency_tolerance > 0))
    fail("frequency_tolerance must be > 0, is " + num(frequency_tolerance));
  if (!(damping_tolerance > 0)) fail("damping_tolerance must be > 0, is " + num(damping_tolerance));
  if (!(mac_min >= 0 && mac_min <= 1)) fail("mac_min must be in 0..1, is " + num(mac_min));
  if (previous_orders < 1)
    fail("previous_orders must be >= 1, is " + std::to_string(previous_orders));
  if (!(damping_min < damping_max))
    fail("damping_min " + num(damping_min) + " must be below damping_max " + num(damping_max));
  if (!(mpc_min >= 0 && mpc_min <= 1)) fail("mpc_min must be in 0..1, is " + num(mpc_min));
  if (!(mpd_max_deg >= 0)) fail("mpd_max_deg must be >= 0, is " + num(mpd_max_deg));
  if (max_physical_order < 0)
    fail("max_physical_order must be >= 0, is " + std::to_string(max_physical_order));
  if (!(band_min_hz >= 0) || !(band_max_hz > band_min_hz))
    fail("band " + num(band_min_hz) + "-" + num(band_max_hz) + " Hz must satisfy 0 <= min < max");
  if (fs > 0) {
    const double nyquist = fs / 2;
    if (std::isfinite(band_max_hz) && band_max_hz > nyquist)
      fail("band " + num(band_min_hz) + "-" + num(band_max_hz) + " Hz exceeds Nyquist " +
           num(nyquist) + " Hz (sample rate " + num(fs) + " Hz)");
    if (band_min_hz >= nyquist)
      fail("band_min_hz " + num(band_min_hz) + " Hz is at or above Nyquist " + num(nyquist) +
           " Hz");
  }
}

void SelectionOptions::validate() const {
  auto fail = [](const std::string& m) { throw std::invalid_argument("mode selection: " + m); };
  if (!(distance_threshold > 0))
    fail("distance_threshold must be > 0, is " + num(distance_threshold));
  if (!(damping_weight >= 0)) fail("damping_weight must be >= 0, is " + num(damping_weight));
  if (!(mac_weight >= 0)) fail("mac_weight must be >= 0, is " + num(mac_weight));
  if (!(min_cluster_fraction >= 0 && min_cluster_fraction <= 1))
    fail("min_cluster_fraction must be in 0..1, is " + num(min_cluster_fraction));
}

int StabilizationDiagram::count(PoleStatus status, bool physical_only) const {
  return int(std::count_if(poles.begin(), poles.end(), [&](const DiagramPole& p) {
    return p.status == status && (p.physical || !physical_only);
  }));
}

StabilizationDiagram stabilization_diagram(const PoleSweep& sweep, const StabilizationOptions& o,
                                           double fs) {
  o.validate(fs);
  StabilizationDiagram d;
  d.band_hz[0] = o.band_min_hz;
  d.band_hz[1] = std::isfinite(o.band_max_hz) ? o.band_max_hz : (fs > 0 ? fs / 2 : o.band_max_hz);
  for (size_t oi = 0; oi < sweep.size(); ++oi) {
    if (oi > 0 && sweep[oi].order <= sweep[oi - 1].order)
      throw std::invalid_argument("stabilization: orders must ascend, order " +
                                  std::to_string(sweep[oi].order) + " follows " +
                                  std::to_string(sweep[oi - 1].order));
    d.orders.push_back(sweep[oi].order);
    for (size_t k = 0; k < sweep[oi].poles.size(); ++k) {
      const PoleEstimate& pe = sweep[oi].poles[k];
      DiagramPole dp;
      dp.order = sweep[oi].order;
      dp.order_index = int(oi);
      dp.pole_index = int(k);
      dp.frequency_hz = natural_frequency_hz(pe.pole);
      dp.damping_ratio = damping_ratio(pe.pole);
      const Eigen::VectorXcd& v = vector_of(pe);
      const bool has_vector = v.size() > 0 && v.squaredNorm() > 0;
      if (has_vector) {
        dp.mpc = mpc(v);
        dp.mpd = mpd(v);
      }
      if (o.max_physical_order > 0 && dp.order > o.max_physical_order)
        dp.rejected_by = "rank";
      else if (dp.frequency_hz < o.band_min_hz || dp.frequency_hz > o.band_max_hz)
        dp.rejected_by = "band";
      else if (!(dp.damping_ratio > o.damping_min && dp.damping_ratio < o.damping_max))
        dp.rejected_by = "damping";
      else if (has_vector && dp.mpc < o.mpc_min)
        dp.rejected_by = "mpc";
      else if (has_vector && dp.mpd > o.mpd_max_deg)
        dp.rejected_by = "mpd";
      dp.physical = dp.rejected_by.empty();
      // Best status against the poles of the previous orders.
      for (int back = 1; back <= o.previous_orders && int(oi) - back >= 0; ++back) {
        for (const PoleEstimate& prev : sweep[oi - size_t(back)].poles) {
          const double fp = natural_frequency_hz(prev.pole);
          if (!(fp > 0) || std::abs(dp.frequency_hz - fp) / fp > o.frequency_tolerance) continue;
          PoleStatus s = PoleStatus::kStableFrequency;
          const double zp = damping_ratio(prev.pole);
          if (zp != 0 && std::abs(dp.damping_ratio - zp) / std::abs(zp) <= o.damping_tolerance) {
            s = PoleStatus::kStableFrequencyDamping;
            bool available = false;
            const double m = shape_mac(pe, prev, &available);
            if (!available || m >= o.mac_min) s = PoleStatus::kStable;
          }
          if (s > dp.status) dp.status = s;
        }
      }
      d.poles.push_back(std::move(dp));
    }
  }
  return d;
}

SelectionResult select_modes(const PoleSweep& sweep, const StabilizationOptions& so,
                             const SelectionOptions& sel, double fs) {
  sel.validate();
  if (sweep.empty()) throw std::invalid_argument("mode selection: the pole sweep is empty");
  SelectionResult out;
  out.diagram = stabilization_diagram(sweep, so, fs);
  StabilizationDiagram& d = out.diagram;
  auto estimate = [&](int idx) -> const PoleEstimate& {
    const DiagramPole& p = d.poles[size_t(idx)];
    return sweep[size_t(p.order_index)].poles[size_t(p.pole_index)];
  };
  std::vector<int> candidates;
  for (int k = 0; k < int(d.poles.size()); ++k)
    if (d.poles[size_t(k)].physical && d.poles[size_t(k)].status >= sel.min_status)
      candidates.push_back(k);
  std::sort(candidates.begin(), candidates.end(), [&](int a, int b) {
    return d.poles[size_t(a)].frequency_hz < d.poles[size_t(b)].frequency_hz;
  });
  const int nc = int(candidates.size());
  UnionFind uf(nc);
  for (int a = 0; a < nc; ++a) {
    const DiagramPole& pa = d.poles[size_t(candidates[size_t(a)])];
    for (int b = a + 1; b < nc; ++b) {
      const DiagramPole& pb = d.poles[size_t(candidates[size_t(b)])];
      const double df = relative(pa.frequency_hz, pb.frequency_hz);
      if (df > sel.distance_threshold) break;  // sorted: every later pole is farther
      double dist = df + sel.damping_weight * relative(pa.damping_ratio, pb.damping_ratio);
      if (dist > sel.distance_threshold) continue;
      bool available = false;
      const double m =
          shape_mac(estimate(candidates[size_t(a)]), estimate(candidates[size_t(b)]), &available);
      if (available) dist += sel.mac_weight * (1 - m);
      if (dist <= sel.distance_threshold) uf.unite(a, b);
    }
  }
  std::vector<int> root_to_cluster(size_t(nc), -1);
  for (int a = 0; a < nc; ++a) {
    const int root = uf.find(a);
    if (root_to_cluster[size_t(root)] < 0) {
      root_to_cluster[size_t(root)] = int(out.clusters.size());
      out.clusters.emplace_back();
    }
    out.clusters[size_t(root_to_cluster[size_t(root)])].members.push_back(candidates[size_t(a)]);
  }
  const long usable_orders = std::count_if(sweep.begin(), sweep.end(), [&](const auto& entry) {
    return so.max_physical_order <= 0 || entry.order <= so.max_physical_order;
  });
  const double min_size = sel.min_cluster_fraction * double(usable_orders);
  out.model = empty_model(sel, d);
  for (size_t c = 0; c < out.clusters.size(); ++c) {
    PoleCluster& cl = out.clusters[c];
    std::vector<double> f, z;
    for (int m : cl.members) {
      f.push_back(d.poles[size_t(m)].frequency_hz);
      z.push_back(d.poles[size_t(m)].damping_ratio);
      d.poles[size_t(m)].cluster = int(c);
    }
    const double fm = median(f), zm = median(z);
    double best = std::numeric_limits<double>::infinity();
    for (int m : cl.members) {
      const DiagramPole& p = d.poles[size_t(m)];
      const double dist = std::abs(p.frequency_hz - fm) / fm +
                          std::abs(p.damping_ratio - zm) / std::max(std::abs(zm), 1e-12);
      if (dist < best) {
        best = dist;
        cl.representative = m;
      }
    }
    cl.frequency_hz = d.poles[size_t(cl.representative)].frequency_hz;
    cl.damping_ratio = d.poles[size_t(cl.representative)].damping_ratio;
    cl.frequency_std_hz = sample_std(f);
    cl.damping_std = sample_std(z);
    cl.kept = double(cl.members.size()) >= min_size;
    if (!cl.kept) continue;
    d.poles[size_t(cl.representative)].selected = true;
    Mode mode = mode_from(estimate(cl.representative));
    mode.frequency_std_hz = cl.frequency_std_hz;
    mode.damping_std = cl.damping_std;
    mode.cluster_size = int(cl.members.size());
    out.model.modes.push_back(std::move(mode));
  }
  // Clusters are numbered in frequency order already (candidates were sorted and every
  // cluster is first met at its lowest member); modes follow.
  sort_modes(out.model);
  return out;
}

ModalModel select_modes_at(const PoleSweep& sweep, const StabilizationDiagram& d,
                           const std::vector<double>& frequencies_hz, double tolerance,
                           const SelectionOptions& fields) {
  if (!(tolerance > 0))
    throw std::invalid_argument("manual selection: tolerance must be > 0, is " + num(tolerance));
  ModalModel model = empty_model(fields, d);
  for (double target : frequencies_hz) {
    if (!(target > 0))
      throw std::invalid_argument("manual selection: frequency " + num(target) + " Hz must be > 0");
    int best = -1;
    for (int k = 0; k < int(d.poles.size()); ++k) {
      const DiagramPole& p = d.poles[size_t(k)];
      if (!p.physical || p.status != PoleStatus::kStable) continue;
      if (std::abs(p.frequency_hz - target) / target > tolerance) continue;
      if (best < 0) {
        best = k;
        continue;
      }
      const DiagramPole& b = d.poles[size_t(best)];
      if (p.order > b.order || (p.order == b.order && std::abs(p.frequency_hz - target) <
                                                          std::abs(b.frequency_hz - target)))
        best = k;
    }
    if (best < 0)
      throw std::invalid_argument("manual selection: no stable physical pole within " +
                                  num(100 * tolerance) + " % of " + num(target) + " Hz");
    const DiagramPole& p = d.poles[size_t(best)];
    if (size_t(p.order_index) >= sweep.size() ||
        size_t(p.pole_index) >= sweep[size_t(p.order_index)].poles.size())
      throw std::invalid_argument("manual selection: the diagram was not drawn from this sweep");
    model.modes.push_back(mode_from(sweep[size_t(p.order_index)].poles[size_t(p.pole_index)]));
  }
  sort_modes(model);
  return model;
}

}  // namespace modalab::core::modal
