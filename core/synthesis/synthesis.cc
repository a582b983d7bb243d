// Component mode synthesis from measured modal data, journal note 1:
//   Eq. 1-2  component equations in modal coordinates, M = diag(m_r), K = diag(ω_r² m_r);
//   Eq. 3    joint DOFs u_j = Φ_j q, Φ_j enlarged by rotations ∂w/∂x, ∂w/∂y;
//   Eq. 4    the rotations from a least-squares polynomial surface over the measured
//            lateral displacements (surface_fit.cc).
// The joints add Φ_jᵀ K_joint Φ_j to K; damping is neglected as in the note.
//
// What is not measured: a lateral test of a plate gives only the normal translation w.
// Elastic modes therefore contribute w·n and the two rotations about in-plane axes at a
// joint point, and nothing to the in-plane translations or to the drilling rotation (a
// thin plate's elastic modes in the test band are bending modes, whose in-plane motion at
// the mid-surface is zero). In-plane motion comes only from the theoretical rigid-body
// modes of free components, which are complete 3-D kinematics. A joint point off the
// measurement plane by h adds θ × (h n) to its translation.
#include "core/synthesis/synthesis.h"

#include <lapacke.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <set>
#include <sstream>
#include <stdexcept>

#include "core/synthesis/message_format.h"

namespace modalab::core::synthesis {
namespace {

using internal::fmt;

double hz(double omega_squared) {
  return std::sqrt(std::max(0.0, omega_squared)) / (2 * std::numbers::pi);
}

// What prepare_synthesis derives from one component.
struct ComponentData {
  std::vector<int> dof_index;  // indices into the component's modes.dofs that are measured
  std::vector<double> sign;    // +1 / -1 per measured DOF (direction sense vs the axis)
  std::vector<Eigen::Vector3d> points;
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  Eigen::MatrixXd elastic;     // measured DOFs × modes, values along +axis
  Eigen::VectorXd modal_mass;  // kg
  Eigen::VectorXd omega2;      // rad²/s²
  Eigen::MatrixXd rigid;       // 6 × k, motions of the centre (empty when constrained)
  MeasurementPlane plane;
  SurfaceFit fit;
  Eigen::VectorXd residuals;  // per elastic mode
  Eigen::Vector3d box_lo, box_hi;
};

ComponentData analyse_component(const Component& c, const SynthesisOptions& options,
                                std::vector<std::string>& warnings) {
  const std::string who = "component " + c.name;
  ComponentData d;
  const modal::ModalModel& mm = c.modes;
  if (mm.modes.empty() && c.boundary == Boundary::kConstrained)
    throw std::invalid_argument(who + ": no modes (a constrained component needs measured modes)");
  if (c.boundary == Boundary::kFree && !c.rigid_body)
    throw std::invalid_argument(who +
                                " is free but has no rigid_body (mass, center, inertia): "
                                "its rigid-body modes cannot be formed");
  for (size_t k = 0; k < mm.modes.size(); ++k)
    if (mm.modes[k].shape.size() != static_cast<Eigen::Index>(mm.dofs.size()))
      throw std::invalid_argument(who + ": mode " + std::to_string(k + 1) + " has " +
                                  std::to_string(mm.modes[k].shape.size()) + " shape values for " +
                                  std::to_string(mm.dofs.size()) + " DOFs");

  // Measured DOFs: translations that are non-zero in at least one mode.
  int axis = 0;
  std::set<int> nodes_seen;
  bool warned_rotations = false;
  for (size_t i = 0; i < mm.dofs.size(); ++i) {
    bool nonzero = false;
    for (const modal::Mode& m : mm.modes) nonzero = nonzero || std::abs(m.shape[i]) > 0;
    if (!nonzero && !mm.modes.empty()) continue;
    const modal::Dof& dof = mm.dofs[i];
    const int a = std::abs(dof.direction);
    if (a >= 4 && a <= 6) {
      if (!warned_rotations)
        warnings.push_back(who +
                           ": measured rotational DOFs are ignored; rotations come from "
                           "the polynomial surface");
      warned_rotations = true;
      continue;
    }
    if (a < 1 || a > 6)
      throw std::invalid_argument(who + ": DOF of node " + std::to_string(dof.node) +
                                  " has direction " + std::to_string(dof.direction) +
                                  " (scalar DOFs cannot be synthesized)");
    if (axis == 0) axis = a;
    if (a != axis)
      throw std::invalid_argument(who + ": modes are measured along more than one axis (" +
                                  std::to_string(axis) + " and " + std::to_string(a) +
                                  "); lateral modes along one axis are needed");
    if (!nodes_seen.insert(dof.node).second)
      throw std::invalid_argument(who + ": node " + std::to_string(dof.node) +
                                  " is measured twice along the same axis");
    auto it = c.nodes.find(dof.node);
    if (it == c.nodes.end())
      throw std::invalid_argument(who + ": measured node " + std::to_string(dof.node) +
                                  " is not in its geometry");
    d.dof_index.push_back(static_cast<int>(i));
    d.sign.push_back(dof.direction < 0 ? -1.0 : 1.0);
    d.points.push_back(it->second);
  }
  if (d.dof_index.empty() && !mm.modes.empty())
    throw std::invalid_argument(who + ": its modes have no non-zero translational DOF");
  if (axis == 0) {
    // No measured modes (a free component represented by its rigid modes only): the
    // geometry still bounds the joint points.
    for (const auto& [id, p] : c.nodes) d.points.push_back(p);
    axis = 3;
  }
  d.axis = Eigen::Vector3d::Unit(axis - 1);
  if (d.points.empty())
    throw std::invalid_argument(who + ": no nodes (geometry and measured DOFs are empty)");
  d.box_lo = d.box_hi = d.points[0];
  for (const auto& p : d.points) d.box_lo = d.box_lo.cwiseMin(p), d.box_hi = d.box_hi.cwiseMax(p);

  const int n = static_cast<int>(d.dof_index.size());
  const int modes = static_cast<int>(mm.modes.size());
  d.elastic.resize(n, modes);
  d.modal_mass.resize(modes);
  d.omega2.resize(modes);
  for (int k = 0; k < modes; ++k) {
    const modal::Mode& m = mm.modes[k];
    const std::string mode_name = "mode " + std::to_string(k + 1) + " (" + fmt(m.frequency_hz) +
                                  " Hz" + (m.name.empty() ? "" : ", " + m.name) + ")";
    double mass = 0;
    if (m.modal_mass && *m.modal_mass > 0)
      mass = *m.modal_mass;
    else if (m.mass_normalised)
      mass = 1.0;
    else
      throw std::invalid_argument(who + ": " + mode_name +
                                  " has no modal mass (the shape is not mass normalised and no "
                                  "modal mass is given)");
    if (!std::isfinite(m.frequency_hz) || m.frequency_hz < 0)
      throw std::invalid_argument(who + ": " + mode_name + " has a negative frequency");
    if (c.boundary == Boundary::kFree && m.frequency_hz == 0)
      throw std::invalid_argument(who + ": " + mode_name +
                                  " is a rigid-body mode; free components get theirs from "
                                  "rigid_body, remove measured rigid modes");
    Eigen::VectorXd full = real_shape(m.shape);
    if (m.mpc < 0.9 && m.shape.imag().norm() > 1e-12 * m.shape.norm())
      warnings.push_back(who + ": " + mode_name + " is complex (MPC " + fmt(m.mpc, 3) +
                         "); its real part after rotation is used");
    for (int i = 0; i < n; ++i) d.elastic(i, k) = d.sign[i] * full(d.dof_index[i]);
    d.modal_mass(k) = mass;
    const double w = 2 * std::numbers::pi * m.frequency_hz;
    d.omega2(k) = w * w;
  }

  if (c.boundary == Boundary::kFree) {
    d.rigid = rigid_body_modes(*c.rigid_body, who);
  } else if (c.rigid_body) {
    warnings.push_back(who + " is constrained: its rigid_body is not used");
  }

  if (n > 0 && n < 3)
    throw std::invalid_argument(
        who + ": too few measuring points for any polynomial surface: " + std::to_string(n) +
        " measured nodes (a plane needs 3 not on one line)");
  if (n > 0) {
    try {
      d.plane = measurement_plane(d.points, d.axis);
      SurfaceFitOptions fo = options.fit;
      fo.max_order = c.polynomial_order;
      d.fit = fit_surface(
          [&] {
            std::vector<Eigen::Vector2d> local;
            for (const auto& p : d.points) local.push_back(d.plane.local(p));
            return local;
          }(),
          fo);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(who + ": " + e.what());
    }
    d.residuals = d.fit.relative_residuals(d.elastic);
    if (d.plane.tilt_deg > 10)
      warnings.push_back(who + ": the nodes' best-fit plane is " + fmt(d.plane.tilt_deg, 3) +
                         " deg from normal to the measured axis; the fit uses the plane normal "
                         "to the measurement");
    if (d.fit.condition_number > options.fit.warn_condition_number)
      warnings.push_back(who + ": the order-" + std::to_string(d.fit.order) +
                         " surface fit is poorly conditioned (condition number " +
                         fmt(d.fit.condition_number, 3) + "); rotations amplify noise");
    // One warning per component: which modes the surface does not follow (typically the
    // highest, whose wavelength the measuring grid and a quartic cannot resolve).
    int poor = 0;
    Eigen::Index worst = 0;
    if (modes > 0) d.residuals.maxCoeff(&worst);
    for (int k = 0; k < modes; ++k) poor += d.residuals(k) > options.fit.warn_relative_residual;
    if (poor > 0)
      warnings.push_back(who + ": the order-" + std::to_string(d.fit.order) + " surface fits " +
                         std::to_string(poor) + " of " + std::to_string(modes) +
                         " modes with RMS residual above " +
                         fmt(100 * options.fit.warn_relative_residual, 3) + " % (worst: mode " +
                         std::to_string(worst + 1) + ", " + fmt(mm.modes[worst].frequency_hz) +
                         " Hz, " + fmt(100 * d.residuals(worst), 3) +
                         " %); their joint DOFs are uncertain");
  } else {
    d.plane = MeasurementPlane{};
  }
  return d;
}

}  // namespace

namespace {
// The components' residual flexibility at the joint ends (PreparedSynthesis::
// joint_residual): given in the component, or from its fit's upper residuals.
void add_joint_residual(PreparedSynthesis& p, const SynthesisOptions& options) {
  const size_t nc = p.components.size(), nj = p.joints.size();
  std::map<std::string, size_t> index;
  for (size_t c = 0; c < nc; ++c) index[p.components[c].name] = c;
  std::vector<std::optional<ResidualFlexibility>> residual(nc);
  bool any = false;
  for (size_t c = 0; c < nc; ++c) {
    const Component& comp = p.components[c];
    const std::string who = "component " + comp.name;
    if (comp.residual_flexibility) {
      validate_residual_flexibility(*comp.residual_flexibility, who);
      residual[c] = comp.residual_flexibility;
    } else if (options.residual_from_upper_residual && comp.modes.upper_residual.size() > 0) {
      std::vector<Eigen::Vector3d> points;
      for (const Joint& jt : p.joints)
        for (const JointEnd* end : {&jt.a, &jt.b}) {
          if (end->component != comp.name) continue;
          bool seen = false;
          for (const auto& q : points) seen = seen || (q - end->point).norm() <= 1e-6;
          if (!seen) points.push_back(end->point);
        }
      if (points.empty()) continue;
      UpperResidualOptions uo;
      uo.rotations_from_surface = options.residual_rotations_from_surface;
      uo.polynomial_order = comp.polynomial_order;
      residual[c] = residual_flexibility_from_upper_residual(comp.nodes, comp.modes, points, uo,
                                                             who, &p.warnings);
    }
    any = any || residual[c].has_value();
  }
  if (!any) return;
  // Which residual point each joint end is: (component, point index), -1 when none.
  std::vector<std::array<std::pair<int, int>, 2>> at(nj);
  for (size_t j = 0; j < nj; ++j)
    for (int e = 0; e < 2; ++e) {
      const JointEnd& end = e == 0 ? p.joints[j].a : p.joints[j].b;
      const size_t c = index.at(end.component);
      at[j][e] = {static_cast<int>(c), -1};
      if (!residual[c]) continue;
      for (size_t k = 0; k < residual[c]->points.size(); ++k)
        if ((residual[c]->points[k] - end.point).norm() <= 1e-6)
          at[j][e].second = static_cast<int>(k);
      if (at[j][e].second < 0)
        p.warnings.push_back("joint " + p.joints[j].name + ": end " + std::string(1, "ab"[e]) +
                             " " + fmt(end.point) + " is not a point of component " +
                             end.component + "'s residual flexibility; no residual there");
    }
  p.joint_residual =
      Eigen::MatrixXd::Zero(12 * static_cast<Eigen::Index>(nj), 12 * static_cast<Eigen::Index>(nj));
  for (size_t j = 0; j < nj; ++j)
    for (int e = 0; e < 2; ++e)
      for (size_t k = 0; k < nj; ++k)
        for (int f = 0; f < 2; ++f) {
          const auto [c, pa] = at[j][e];
          const auto [c2, pb] = at[k][f];
          if (c != c2 || pa < 0 || pb < 0) continue;
          p.joint_residual.block<6, 6>(12 * j + 6 * e, 12 * k + 6 * f) =
              residual[c]->matrix.block<6, 6>(6 * pa, 6 * pb);
        }
  for (size_t c = 0; c < nc; ++c) {
    if (!residual[c]) continue;
    ComponentReport& rep = p.reports[c];
    rep.residual_source = residual[c]->source.empty() ? "given" : residual[c]->source;
    const Eigen::VectorXd d = residual[c]->matrix.diagonal();
    for (Eigen::Index i = 0; i < d.size(); ++i)
      (i % 6 < 3 ? rep.residual_max_translation : rep.residual_max_rotation) =
          std::max(i % 6 < 3 ? rep.residual_max_translation : rep.residual_max_rotation, d(i));
  }
}

}  // namespace

Matrix12d joint_stiffness(const Joint& joint) {
  const std::string who = "joint " + joint.name;
  if (joint.beam.has_value() == joint.springs.has_value())
    throw std::invalid_argument(who + ": give exactly one of beam and springs");
  const double distance = (joint.b.point - joint.a.point).norm();
  try {
    if (joint.beam) {
      if (distance <= 1e-6)
        throw std::invalid_argument("points a and b coincide: a beam needs a length, use springs");
      return beam_stiffness_global(joint.a.point, joint.b.point, *joint.beam);
    }
    if (distance > 1e-6)
      throw std::invalid_argument("springs need coincident points, a and b are " + fmt(distance) +
                                  " m apart (use a beam)");
    return spring_stiffness(*joint.springs);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(who + ": " + e.what());
  }
}

void SynthesisOptions::validate() const {
  fit.validate();
  if (!(joint_point_margin >= 0))
    throw std::invalid_argument("SynthesisOptions: joint_point_margin must be >= 0");
  if (!(max_frequency_hz >= 0))
    throw std::invalid_argument("SynthesisOptions: max_frequency_hz must be >= 0");
  if (!(min_pair_mac >= 0 && min_pair_mac <= 1))
    throw std::invalid_argument("SynthesisOptions: min_pair_mac must be in 0..1");
}

Eigen::VectorXd real_shape(const Eigen::VectorXcd& shape) {
  const std::complex<double> s2 = (shape.array() * shape.array()).sum();
  const double theta = 0.5 * std::arg(s2);
  return (shape * std::exp(std::complex<double>(0, -theta))).real();
}

PreparedSynthesis prepare_synthesis(const std::vector<Component>& components,
                                    const std::vector<Joint>& joints,
                                    const SynthesisOptions& options) {
  options.validate();
  PreparedSynthesis p;
  p.components = components;
  p.joints = joints;
  std::map<std::string, int> index;
  for (size_t c = 0; c < components.size(); ++c) {
    if (components[c].name.empty())
      throw std::invalid_argument("component #" + std::to_string(c + 1) + " has no name");
    if (!index.emplace(components[c].name, static_cast<int>(c)).second)
      throw std::invalid_argument("component " + components[c].name + " is defined twice");
  }
  if (components.empty()) throw std::invalid_argument("a synthesis needs at least one component");

  std::vector<ComponentData> data;
  std::vector<int> first_coordinate;
  for (size_t c = 0; c < components.size(); ++c) {
    data.push_back(analyse_component(components[c], options, p.warnings));
    const ComponentData& d = data.back();
    first_coordinate.push_back(static_cast<int>(p.coordinates.size()));
    for (Eigen::Index r = 0; r < d.rigid.cols(); ++r)
      p.coordinates.push_back({static_cast<int>(c), true, static_cast<int>(r), 0.0, 1.0});
    for (Eigen::Index k = 0; k < d.elastic.cols(); ++k)
      p.coordinates.push_back({static_cast<int>(c), false, static_cast<int>(k),
                               components[c].modes.modes[k].frequency_hz, d.modal_mass(k)});
    for (size_t i = 0; i < d.dof_index.size(); ++i)
      p.dofs.push_back({static_cast<int>(c), components[c].modes.dofs[d.dof_index[i]]});
  }
  const int N = static_cast<int>(p.coordinates.size());
  p.modal_mass.resize(N);
  p.modal_stiffness.resize(N);
  p.shapes = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(p.dofs.size()), N);
  for (int j = 0, row = 0; j < static_cast<int>(components.size()); ++j) {
    const ComponentData& d = data[j];
    const int c0 = first_coordinate[j];
    const int nr = static_cast<int>(d.rigid.cols());
    const int n = static_cast<int>(d.dof_index.size());
    for (int r = 0; r < nr; ++r) {
      p.modal_mass(c0 + r) = 1.0;
      p.modal_stiffness(c0 + r) = 0.0;
      for (int i = 0; i < n; ++i) {
        const Eigen::Matrix<double, 6, 1> u =
            rigid_transfer(components[j].rigid_body->center_m, d.points[i]) * d.rigid.col(r);
        p.shapes(row + i, c0 + r) = d.sign[i] * d.axis.dot(u.head<3>());
      }
    }
    for (int k = 0; k < d.elastic.cols(); ++k) {
      p.modal_mass(c0 + nr + k) = d.modal_mass(k);
      p.modal_stiffness(c0 + nr + k) = d.omega2(k) * d.modal_mass(k);
      for (int i = 0; i < n; ++i) p.shapes(row + i, c0 + nr + k) = d.sign[i] * d.elastic(i, k);
    }
    ComponentReport rep;
    rep.name = components[j].name;
    rep.boundary = components[j].boundary;
    rep.elastic_modes = static_cast<int>(d.elastic.cols());
    rep.rigid_modes = nr;
    rep.measured_dofs = n;
    rep.measured_axis = d.axis;
    rep.plane = d.plane;
    p.reports.push_back(rep);
    row += n;
  }

  std::set<std::string> joint_names;
  for (const Joint& jt : joints) {
    const std::string who = "joint " + jt.name;
    if (jt.name.empty()) throw std::invalid_argument("a joint has no name");
    if (!joint_names.insert(jt.name).second) throw std::invalid_argument(who + " is defined twice");
    joint_stiffness(jt);  // checks the element
    Eigen::MatrixXd map = Eigen::MatrixXd::Zero(12, N);
    for (int e = 0; e < 2; ++e) {
      const JointEnd& end = e == 0 ? jt.a : jt.b;
      const char end_name = e == 0 ? 'a' : 'b';
      auto it = index.find(end.component);
      if (it == index.end())
        throw std::invalid_argument(who + ": end " + end_name + " names unknown component '" +
                                    end.component + "'");
      if (!end.point.allFinite())
        throw std::invalid_argument(who + ": point " + end_name + " is not finite");
      const int c = it->second;
      const ComponentData& d = data[c];
      const double margin = options.joint_point_margin * (d.box_hi - d.box_lo).norm();
      const Eigen::Vector3d outside =
          (d.box_lo - end.point).cwiseMax(end.point - d.box_hi).cwiseMax(0.0);
      if ((outside.array() > margin + 1e-12).any())
        throw std::invalid_argument(who + ": point " + std::string(1, end_name) + " " +
                                    fmt(end.point) + " m lies " + fmt(outside.norm(), 3) +
                                    " m outside the measured nodes of component " + end.component +
                                    " (box " + fmt(d.box_lo) + " to " + fmt(d.box_hi) + " m)");
      const int c0 = first_coordinate[c];
      const int nr = static_cast<int>(d.rigid.cols());
      if (nr > 0)
        map.block(6 * e, c0, 6, nr) =
            rigid_transfer(components[c].rigid_body->center_m, end.point) * d.rigid;
      JointEndFit jf;
      jf.joint = jt.name;
      jf.end = end_name;
      jf.point = end.point;
      if (d.elastic.cols() > 0) {
        const Eigen::Matrix<double, 3, Eigen::Dynamic> E =
            d.fit.evaluation_operator(d.plane.local(end.point));
        const Eigen::MatrixXd wd = E * d.elastic;  // 3 × modes: w, ∂w/∂x', ∂w/∂y'
        const double h = d.plane.height(end.point);
        for (Eigen::Index k = 0; k < d.elastic.cols(); ++k) {
          const Eigen::Vector3d theta = d.plane.e1 * wd(2, k) - d.plane.e2 * wd(1, k);
          const Eigen::Vector3d u = wd(0, k) * d.plane.normal + theta.cross(h * d.plane.normal);
          map.block<3, 1>(6 * e, c0 + nr + k) = u;
          map.block<3, 1>(6 * e + 3, c0 + nr + k) = theta;
        }
        jf.order = d.fit.order;
        jf.degree_x = d.fit.degree_x;
        jf.degree_y = d.fit.degree_y;
        jf.order_reason = d.fit.order_reason;
        jf.condition_number = d.fit.condition_number;
        Eigen::Index worst = 0;
        jf.max_relative_residual = d.residuals.size() ? d.residuals.maxCoeff(&worst) : 0.0;
        jf.worst_mode = static_cast<int>(worst);
        jf.height_m = h;
      }
      p.reports[c].fits.push_back(jf);
    }
    p.joint_dofs.push_back(std::move(map));
  }
  add_joint_residual(p, options);
  return p;
}

Eigen::MatrixXd assemble_stiffness(const PreparedSynthesis& prepared,
                                   const std::vector<Joint>& joints,
                                   const SynthesisOptions& options, bool* residual_applied) {
  options.validate();
  if (joints.size() != prepared.joints.size())
    throw std::invalid_argument("solve_synthesis: " + std::to_string(joints.size()) +
                                " joints given, " + std::to_string(prepared.joints.size()) +
                                " prepared");
  const Eigen::Index N = prepared.modal_mass.size();
  Eigen::MatrixXd K = prepared.modal_stiffness.asDiagonal();
  for (size_t j = 0; j < joints.size(); ++j) {
    const Joint& jt = joints[j];
    const Joint& pj = prepared.joints[j];
    if (jt.name != pj.name || jt.a.component != pj.a.component ||
        jt.b.component != pj.b.component || jt.a.point != pj.a.point || jt.b.point != pj.b.point)
      throw std::invalid_argument("solve_synthesis: joint " + jt.name +
                                  " differs from the prepared joint " + pj.name +
                                  " in name, components or points");
  }
  const bool residual = options.use_residual_flexibility && prepared.joint_residual.size() > 0;
  if (!residual) {
    for (size_t j = 0; j < joints.size(); ++j) {
      const Eigen::MatrixXd& Pj = prepared.joint_dofs[j];
      K.noalias() += Pj.transpose() * joint_stiffness(joints[j]) * Pj;
    }
  } else {
    // Residual flexibility in series with the joints (docs/synthesis.md): the joint ends'
    // physical motion is the modal motion plus R times the joint forces, u = Φ_J q − R f,
    // f = K_J u, so f = K_J (I + R K_J)⁻¹ Φ_J q. K_eff = K_J (I + R K_J)⁻¹ = (I + K_J R)⁻¹ K_J
    // is symmetric positive semi-definite with the null space of K_J (the residual does
    // not resist rigid motion), and needs no inverse of K_J (a beam's is singular) or of R
    // (zero where unknown). I + K_J R is invertible: K_J R has non-negative eigenvalues.
    const Eigen::Index nJ = 12 * static_cast<Eigen::Index>(joints.size());
    Eigen::MatrixXd KJ = Eigen::MatrixXd::Zero(nJ, nJ), PJ(nJ, N);
    for (size_t j = 0; j < joints.size(); ++j) {
      KJ.block<12, 12>(12 * j, 12 * j) = joint_stiffness(joints[j]);
      PJ.middleRows(12 * static_cast<Eigen::Index>(j), 12) = prepared.joint_dofs[j];
    }
    const Eigen::MatrixXd I_KR = Eigen::MatrixXd::Identity(nJ, nJ) + KJ * prepared.joint_residual;
    Eigen::MatrixXd Keff = I_KR.partialPivLu().solve(KJ);
    Keff = 0.5 * (Keff + Keff.transpose());
    K.noalias() += PJ.transpose() * Keff * PJ;
  }
  K = 0.5 * (K + K.transpose());
  if (residual_applied) *residual_applied = residual;
  return K;
}

SynthesisResult solve_synthesis(const PreparedSynthesis& prepared, const std::vector<Joint>& joints,
                                const SynthesisOptions& options) {
  SynthesisResult r;
  const Eigen::MatrixXd K =
      assemble_stiffness(prepared, joints, options, &r.residual_flexibility_applied);
  const Eigen::Index N = prepared.modal_mass.size();
  r.dofs = prepared.dofs;
  r.coordinates = prepared.coordinates;
  r.components = prepared.reports;
  r.warnings = prepared.warnings;
  if (N == 0) return r;
  // M is diagonal and positive: K z = λ M z becomes the standard symmetric problem
  // (M^-½ K M^-½) v = λ v, z = M^-½ v (M-normalised). LAPACK's divide-and-conquer dsyevd
  // (OpenBLAS) is several times faster than Eigen's QR iteration at a few hundred
  // coordinates (bench/synthesis_bench.cc).
  if (!(prepared.modal_mass.array() > 0).all())
    throw std::runtime_error("synthesis eigenproblem: a modal mass is not positive");
  const Eigen::VectorXd inv_sqrt_m = prepared.modal_mass.cwiseSqrt().cwiseInverse();
  Eigen::MatrixXd A = inv_sqrt_m.asDiagonal() * K * inv_sqrt_m.asDiagonal();
  Eigen::VectorXd eigenvalues(N);
  const lapack_int info = LAPACKE_dsyevd(LAPACK_COL_MAJOR, 'V', 'L', static_cast<lapack_int>(N),
                                         A.data(), static_cast<lapack_int>(N), eigenvalues.data());
  if (info != 0)
    throw std::runtime_error("synthesis eigenproblem failed (LAPACK dsyevd info " +
                             std::to_string(info) + ")");
  const Eigen::MatrixXd eigenvectors = inv_sqrt_m.asDiagonal() * A;
  const double scale = std::max(K.diagonal().cwiseAbs().maxCoeff(), 1e-300);
  Eigen::Index kept = 0;
  for (Eigen::Index k = 0; k < N; ++k) {
    const double lambda = eigenvalues(k);
    if (lambda < 0) {
      r.clipped_negative_eigenvalue = std::max(r.clipped_negative_eigenvalue, -lambda);
      if (-lambda > 1e-8 * scale)
        r.warnings.push_back("synthesized mode " + std::to_string(k + 1) +
                             " has a negative eigenvalue " + fmt(lambda) +
                             " rad²/s²: the joint stiffness is not positive semi-definite?");
    }
    if (options.max_frequency_hz > 0 && hz(lambda) > options.max_frequency_hz) break;
    ++kept;
  }
  // Shapes of all kept modes in one product (GEMM), not one matrix-vector product each.
  const Eigen::MatrixXd shapes = prepared.shapes * eigenvectors.leftCols(kept);
  r.modes.resize(static_cast<size_t>(kept));
  for (Eigen::Index k = 0; k < kept; ++k) {
    SynthesizedMode& m = r.modes[static_cast<size_t>(k)];
    m.frequency_hz = hz(eigenvalues(k));
    m.coordinates = eigenvectors.col(k);
    m.shape = shapes.col(k);
  }
  return r;
}

SynthesisResult synthesize(const std::vector<Component>& components,
                           const std::vector<Joint>& joints, const SynthesisOptions& options) {
  return solve_synthesis(prepare_synthesis(components, joints, options), joints, options);
}

std::vector<ComparisonRow> compare_with_test(const SynthesisResult& result,
                                             const modal::ModalModel& test,
                                             const SynthesisOptions& options,
                                             std::vector<std::string>* warnings) {
  options.validate();
  const SharedDofs shared = shared_dofs(result.dofs, test);
  if (warnings) {
    if (shared.unmatched_measured > 0)
      warnings->push_back(std::to_string(shared.unmatched_measured) +
                          " measured test DOFs have no synthesized counterpart");
    for (int node : shared.ambiguous_nodes)
      warnings->push_back("node " + std::to_string(node) +
                          " belongs to more than one component; its test DOFs are left out of "
                          "the MAC");
  }
  const size_t nt = test.modes.size(), ns = result.modes.size();
  const Eigen::MatrixXd macs =
      mac_at_shared_dofs(shared.test_shapes(test), shared.synthesis_shapes(result.modes));
  std::vector<ComparisonRow> rows(nt);
  for (size_t t = 0; t < nt; ++t) {
    rows[t].test_mode = static_cast<int>(t);
    rows[t].test_hz = test.modes[t].frequency_hz;
    rows[t].name = test.modes[t].name;
  }
  std::vector<bool> used_t(nt, false), used_s(ns, false);
  for (size_t step = 0; step < std::min(nt, ns); ++step) {
    double best = -1;
    size_t bt = 0, bs = 0;
    for (size_t t = 0; t < nt; ++t)
      for (size_t s = 0; s < ns; ++s)
        if (!used_t[t] && !used_s[s] && macs(t, s) > best) best = macs(t, s), bt = t, bs = s;
    if (best < options.min_pair_mac) break;
    used_t[bt] = used_s[bs] = true;
    rows[bt].synthesis_mode = static_cast<int>(bs);
    rows[bt].synthesis_hz = result.modes[bs].frequency_hz;
    rows[bt].mac = best;
    rows[bt].error_percent =
        rows[bt].test_hz > 0 ? 100.0 * (rows[bt].synthesis_hz - rows[bt].test_hz) / rows[bt].test_hz
                             : 0.0;
  }
  for (size_t t = 0; t < nt; ++t)
    if (!used_t[t] && ns > 0) {
      Eigen::Index s;
      rows[t].mac = macs.row(t).maxCoeff(&s);  // the best, though below the pairing threshold
    }
  return rows;
}

SharedDofs shared_dofs(const std::vector<SynthesisDof>& dofs, const modal::ModalModel& test) {
  std::map<std::pair<int, int>, std::vector<int>> by_node_axis;
  for (size_t i = 0; i < dofs.size(); ++i)
    by_node_axis[{dofs[i].dof.node, std::abs(dofs[i].dof.direction)}].push_back(
        static_cast<int>(i));
  std::map<int, std::set<int>> components_of_node;
  for (const SynthesisDof& d : dofs) components_of_node[d.dof.node].insert(d.component);
  SharedDofs out;
  std::set<int> ambiguous;
  for (size_t i = 0; i < test.dofs.size(); ++i) {
    const modal::Dof& d = test.dofs[i];
    auto it = by_node_axis.find({d.node, std::abs(d.direction)});
    if (it == by_node_axis.end()) {
      // Test DOFs zero in every mode are unmeasured directions of a UFF 55 file (X, Y of a
      // lateral test); only count those that matter.
      for (const modal::Mode& m : test.modes)
        if (std::abs(m.shape[static_cast<Eigen::Index>(i)]) > 0) {
          ++out.unmatched_measured;
          break;
        }
      continue;
    }
    if (components_of_node[d.node].size() > 1) {
      ambiguous.insert(d.node);
      continue;
    }
    const int s = it->second.front();
    out.test_rows.push_back(static_cast<int>(i));
    out.synthesis_rows.push_back(s);
    out.signs.push_back((d.direction < 0) == (dofs[s].dof.direction < 0) ? 1.0 : -1.0);
  }
  out.ambiguous_nodes.assign(ambiguous.begin(), ambiguous.end());
  if (out.test_rows.empty())
    throw std::invalid_argument("the test and the synthesis share no DOF (node and direction)");
  return out;
}

Eigen::MatrixXd SharedDofs::test_shapes(const modal::ModalModel& test) const {
  Eigen::MatrixXd a(static_cast<Eigen::Index>(size()),
                    static_cast<Eigen::Index>(test.modes.size()));
  for (size_t t = 0; t < test.modes.size(); ++t) {
    const Eigen::VectorXd full = real_shape(test.modes[t].shape);
    for (size_t i = 0; i < size(); ++i)
      a(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(t)) = full(test_rows[i]);
  }
  return a;
}

Eigen::VectorXd SharedDofs::synthesis_shape(const Eigen::VectorXd& shape) const {
  Eigen::VectorXd b(static_cast<Eigen::Index>(size()));
  for (size_t i = 0; i < size(); ++i)
    b(static_cast<Eigen::Index>(i)) = signs[i] * shape(synthesis_rows[i]);
  return b;
}

Eigen::MatrixXd SharedDofs::synthesis_shapes(const std::vector<SynthesizedMode>& modes) const {
  Eigen::MatrixXd b(static_cast<Eigen::Index>(size()), static_cast<Eigen::Index>(modes.size()));
  for (size_t s = 0; s < modes.size(); ++s)
    b.col(static_cast<Eigen::Index>(s)) = synthesis_shape(modes[s].shape);
  return b;
}

Eigen::MatrixXd mac_at_shared_dofs(const Eigen::MatrixXd& test, const Eigen::MatrixXd& synthesis) {
  if (test.rows() != synthesis.rows())
    throw std::invalid_argument("mac_at_shared_dofs: " + std::to_string(test.rows()) +
                                " test rows but " + std::to_string(synthesis.rows()) +
                                " synthesized rows");
  const Eigen::VectorXd tn = test.colwise().squaredNorm().transpose();
  const Eigen::VectorXd sn = synthesis.colwise().squaredNorm().transpose();
  const double floor = sn.size() > 0 ? std::pow(kInvisibleShapeFraction, 2) * sn.maxCoeff() : 0.0;
  const Eigen::MatrixXd dots = test.transpose() * synthesis;
  Eigen::MatrixXd mac = Eigen::MatrixXd::Zero(test.cols(), synthesis.cols());
  for (Eigen::Index s = 0; s < synthesis.cols(); ++s) {
    if (!(sn(s) > floor)) continue;
    for (Eigen::Index t = 0; t < test.cols(); ++t)
      if (tn(t) > 0) mac(t, s) = dots(t, s) * dots(t, s) / (tn(t) * sn(s));
  }
  return mac;
}

}  // namespace modalab::core::synthesis
