// ModalModel <-> UFF dataset 55 (and nodes). Record layout: SDRC/I-DEAS universal file
// dataset 55 (data at nodes), as read and written by core/io/uff.cc.
#include "core/modal/uff_modes.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>
#include <stdexcept>
#include <string>

namespace modalab::core::modal {
namespace {

[[noreturn]] void fail(const std::filesystem::path& file, size_t mode, const std::string& what) {
  throw std::invalid_argument(file.filename().string() + ": mode " + std::to_string(mode) +
                              " (dataset 55 #" + std::to_string(mode) + "): " + what);
}

}  // namespace

ModalModel modal_model_from_uff(const io::UffFile& uff,
                                const std::filesystem::path& file_for_errors) {
  if (uff.modes.empty())
    throw std::invalid_argument(file_for_errors.filename().string() +
                                ": no mode shapes (dataset 55) in the file");
  ModalModel model;
  model.method = "uff55";
  const io::UffModeShape& first = uff.modes.front();
  std::vector<int> node_order;
  for (const io::UffNodeValues& nv : first.shape) node_order.push_back(nv.node);
  const int ndv = first.values_per_node;
  if (ndv != 3 && ndv != 6)
    fail(file_for_errors, 1, "values per node " + std::to_string(ndv) + " is not 3 or 6");
  for (int node : node_order)
    for (int d = 1; d <= ndv; ++d) model.dofs.push_back({node, d});

  for (size_t k = 0; k < uff.modes.size(); ++k) {
    const io::UffModeShape& m = uff.modes[k];
    const size_t ordinal = k + 1;
    if (m.analysis_type != 2 && m.analysis_type != 3 && m.analysis_type != 7)
      fail(file_for_errors, ordinal,
           "analysis type " + std::to_string(m.analysis_type) +
               " is not a mode (2 normal, 3/7 complex eigenvalue)");
    if (m.values_per_node != ndv)
      fail(file_for_errors, ordinal, "values per node differ from the first mode's");
    if (m.shape.size() != node_order.size())
      fail(file_for_errors, ordinal,
           "holds " + std::to_string(m.shape.size()) + " nodes, the first mode " +
               std::to_string(node_order.size()));
    if (!std::isfinite(m.frequency_hz) || m.frequency_hz < 0)
      fail(file_for_errors, ordinal, "frequency is negative or not finite");
    Mode mode;
    mode.shape = Eigen::VectorXcd::Zero(static_cast<Eigen::Index>(model.dofs.size()));
    for (size_t n = 0; n < m.shape.size(); ++n) {
      const io::UffNodeValues& nv = m.shape[n];
      if (nv.node != node_order[n])
        fail(file_for_errors, ordinal,
             "node " + std::to_string(nv.node) + " where the first mode has node " +
                 std::to_string(node_order[n]));
      for (int d = 0; d < ndv; ++d)
        mode.shape[static_cast<Eigen::Index>(n * ndv + d)] = {nv.re[d],
                                                              nv.im.empty() ? 0.0 : nv.im[d]};
    }
    if (m.analysis_type == 2) {
      mode.frequency_hz = m.frequency_hz;
      mode.damping_ratio = m.damping;
      mode.pole = pole_from(m.frequency_hz, std::clamp(m.damping, 0.0, 0.999999));
      if (m.modal_mass > 0) {
        mode.modal_mass = m.modal_mass;
        mode.mass_normalised = std::abs(m.modal_mass - 1.0) <= 1e-6;
      }
    } else {
      std::complex<double> p = m.eigenvalue;
      if (p.imag() < 0) p = std::conj(p);
      mode.pole = p;
      mode.frequency_hz = natural_frequency_hz(p);
      mode.damping_ratio = damping_ratio(p);
    }
    // A zero shape (a mode not seen at any DOF) has no phase: count it as real.
    mode.mpc = mode.shape.norm() > 0 ? mpc(mode.shape) : 1.0;
    mode.mpd = mode.shape.norm() > 0 ? mpd(mode.shape) : 0.0;
    if (m.id[3] != "NONE" && !m.id[3].empty()) mode.name = m.id[3];
    model.modes.push_back(std::move(mode));
  }
  std::stable_sort(model.modes.begin(), model.modes.end(),
                   [](const Mode& a, const Mode& b) { return a.frequency_hz < b.frequency_hz; });
  return model;
}

io::UffFile uff_from_modal_model(const ModalModel& model, const std::vector<io::UffNode>& nodes) {
  io::UffFile uff;
  uff.nodes = nodes;
  int ndv = 3;
  std::vector<int> node_order;
  std::map<int, size_t> node_index;
  std::map<std::pair<int, int>, bool> seen;
  for (const Dof& d : model.dofs) {
    const int a = std::abs(d.direction);
    if (a < 1 || a > 6)
      throw std::invalid_argument("uff_from_modal_model: DOF of node " + std::to_string(d.node) +
                                  " has direction " + std::to_string(d.direction) +
                                  " (must be ±1..±6)");
    if (seen[{d.node, a}])
      throw std::invalid_argument("uff_from_modal_model: DOF node " + std::to_string(d.node) +
                                  " direction " + std::to_string(a) + " appears twice");
    seen[{d.node, a}] = true;
    if (a > 3) ndv = 6;
    if (!node_index.count(d.node)) {
      node_index[d.node] = node_order.size();
      node_order.push_back(d.node);
    }
  }
  for (size_t k = 0; k < model.modes.size(); ++k) {
    const Mode& mode = model.modes[k];
    if (mode.shape.size() != static_cast<Eigen::Index>(model.dofs.size()))
      throw std::invalid_argument("uff_from_modal_model: mode " + std::to_string(k + 1) + " has " +
                                  std::to_string(mode.shape.size()) + " shape values for " +
                                  std::to_string(model.dofs.size()) + " DOFs");
    const bool real = mode.shape.imag().cwiseAbs().maxCoeff() == 0.0 || mode.shape.size() == 0;
    io::UffModeShape m;
    m.id = {model.method.empty() ? "modalab" : model.method, "NONE", "NONE",
            mode.name.empty() ? "NONE" : mode.name, "NONE"};
    m.analysis_type = real ? 2 : 3;
    m.data_characteristic = ndv == 6 ? 3 : 2;
    m.data_type = real ? 2 : 5;
    m.values_per_node = ndv;
    m.mode_number = static_cast<int>(k + 1);
    m.frequency_hz = mode.frequency_hz;
    m.damping = mode.damping_ratio;
    m.modal_mass = mode.modal_mass.value_or(mode.mass_normalised ? 1.0 : 0.0);
    m.eigenvalue = mode.pole;
    if (!real && m.eigenvalue == std::complex<double>(0, 0))
      m.eigenvalue = pole_from(mode.frequency_hz, mode.damping_ratio);
    m.shape.resize(node_order.size());
    for (size_t n = 0; n < node_order.size(); ++n) {
      m.shape[n].node = node_order[n];
      m.shape[n].re.assign(ndv, 0.0);
      if (!real) m.shape[n].im.assign(ndv, 0.0);
    }
    for (size_t i = 0; i < model.dofs.size(); ++i) {
      const Dof& d = model.dofs[i];
      const double sign = d.direction < 0 ? -1.0 : 1.0;
      io::UffNodeValues& nv = m.shape[node_index[d.node]];
      const std::complex<double> v = sign * mode.shape[static_cast<Eigen::Index>(i)];
      nv.re[std::abs(d.direction) - 1] = v.real();
      if (!real) nv.im[std::abs(d.direction) - 1] = v.imag();
    }
    uff.modes.push_back(std::move(m));
  }
  return uff;
}

}  // namespace modalab::core::modal
