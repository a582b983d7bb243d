// The reference paddle: Kirchhoff plates of Bogner-Fox-Schmit rectangles (F. K. Bogner,
// R. L. Fox, L. A. Schmit 1965; the element of Zienkiewicz & Taylor, The Finite Element
// Method, vol. 2, "conforming rectangle"): bicubic Hermite w with nodal w, w_x, w_y, w_xy,
// stiffness D ∫ [w_xx² + w_yy² + 2ν w_xx w_yy + 2(1-ν) w_xy²], consistent mass ρh ∫ w²,
// both by 4 × 4 Gauss points (exact for these polynomials). Hinges are the synthesis's
// beam element, attached through the plate interpolation at the hinge points, so the
// ground truth and the synthesis describe the same structure; only what the synthesis
// does (modal truncation, polynomial fits, theoretical rigid modes) differs.
#include "core/sim/paddle.h"

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numbers>
#include <random>
#include <stdexcept>

#include "core/modal/uff_modes.h"
#include "core/synthesis/joint_element.h"

namespace modalab::core::sim {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

void require(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument("PaddleOptions: " + what);
}

void check_panel(int panel) {
  if (panel < 0 || panel > 2)
    throw std::invalid_argument("paddle panel " + std::to_string(panel) + " is not 0..2 (A, B, C)");
}

double panel_x0(const PaddleOptions& o, int panel) { return panel * (o.panel_length_m + o.gap_m); }

// 1-D cubic Hermite on an element of length h, local s in [0, 1]: for the 4 functions
// (value at 0, slope at 0, value at 1, slope at 1) their value, d/dx and d²/dx².
struct Hermite {
  double f[4], d1[4], d2[4];
};
Hermite hermite(double s, double h) {
  Hermite r;
  const double s2 = s * s, s3 = s2 * s;
  r.f[0] = 1 - 3 * s2 + 2 * s3;
  r.f[1] = h * (s - 2 * s2 + s3);
  r.f[2] = 3 * s2 - 2 * s3;
  r.f[3] = h * (-s2 + s3);
  r.d1[0] = (-6 * s + 6 * s2) / h;
  r.d1[1] = 1 - 4 * s + 3 * s2;
  r.d1[2] = (6 * s - 6 * s2) / h;
  r.d1[3] = -2 * s + 3 * s2;
  r.d2[0] = (-6 + 12 * s) / (h * h);
  r.d2[1] = (-4 + 6 * s) / h;
  r.d2[2] = (6 - 12 * s) / (h * h);
  r.d2[3] = (-2 + 6 * s) / h;
  return r;
}

// The 16 element functions (corners (0,0), (1,0), (0,1), (1,1); per corner w, w_x, w_y,
// w_xy) and their derivatives at local (sx, sy).
struct PlateFunctions {
  Eigen::Matrix<double, 16, 1> n, nx, ny, nxx, nyy, nxy;
};
PlateFunctions plate_functions(double sx, double sy, double a, double b) {
  const Hermite hx = hermite(sx, a), hy = hermite(sy, b);
  PlateFunctions p;
  int k = 0;
  for (int cy = 0; cy < 2; ++cy)
    for (int cx = 0; cx < 2; ++cx)
      for (int dof = 0; dof < 4; ++dof, ++k) {
        const int ix = 2 * cx + ((dof == 1 || dof == 3) ? 1 : 0);  // slope in x?
        const int iy = 2 * cy + ((dof == 2 || dof == 3) ? 1 : 0);  // slope in y?
        p.n(k) = hx.f[ix] * hy.f[iy];
        p.nx(k) = hx.d1[ix] * hy.f[iy];
        p.ny(k) = hx.f[ix] * hy.d1[iy];
        p.nxx(k) = hx.d2[ix] * hy.f[iy];
        p.nyy(k) = hx.f[ix] * hy.d2[iy];
        p.nxy(k) = hx.d1[ix] * hy.d1[iy];
      }
  return p;
}

// One assembled model of consecutive panels.
class PlateAssembly {
 public:
  PlateAssembly(const PaddleOptions& o, const std::vector<int>& panels, bool in_plane)
      : o_(o), panels_(panels) {
    const int nx = o.elements_x, ny = o.elements_y;
    int next = 0;
    for (int p : panels) {
      check_panel(p);
      std::vector<int> map(4 * (nx + 1) * (ny + 1), -1);
      for (int j = 0; j <= ny; ++j)
        for (int i = 0; i <= nx; ++i)
          for (int k = 0; k < 4; ++k)
            if (!(p == 0 && i == 0)) map[4 * (j * (nx + 1) + i) + k] = next++;  // A clamped
      dof_map_.push_back(std::move(map));
    }
    for (int p : panels) {
      in_plane_.push_back(in_plane && p != 0 ? next : -1);
      if (in_plane && p != 0) next += 3;
    }
    n_ = next;
    K_ = MatrixXd::Zero(n_, n_);
    M_ = MatrixXd::Zero(n_, n_);
    for (size_t q = 0; q < panels.size(); ++q) add_plate(static_cast<int>(q));
  }

  int size() const { return n_; }
  MatrixXd& K() { return K_; }
  const MatrixXd& M() const { return M_; }

  // 6 × n map to [ux uy uz rx ry rz] at a point of the q-th panel (global x, y in m).
  MatrixXd point_map(int q, double x, double y) const {
    const int p = panels_[q];
    const double a = o_.panel_length_m / o_.elements_x, b = o_.panel_width_m / o_.elements_y;
    const double lx = x - panel_x0(o_, p), ly = y + 0.5 * o_.panel_width_m;
    const int ex = std::clamp(static_cast<int>(std::floor(lx / a)), 0, o_.elements_x - 1);
    const int ey = std::clamp(static_cast<int>(std::floor(ly / b)), 0, o_.elements_y - 1);
    const PlateFunctions f = plate_functions(lx / a - ex, ly / b - ey, a, b);
    const auto dofs = element_dofs(q, ex, ey);
    MatrixXd T = MatrixXd::Zero(6, n_);
    for (int k = 0; k < 16; ++k) {
      if (dofs[k] < 0) continue;
      T(2, dofs[k]) += f.n(k);
      T(3, dofs[k]) += f.ny(k);  // θx = ∂w/∂y
      T(4, dofs[k]) -= f.nx(k);  // θy = -∂w/∂x
    }
    if (in_plane_[q] >= 0) {
      const int u = in_plane_[q];
      const double xc = panel_x0(o_, p) + 0.5 * o_.panel_length_m, yc = 0;
      T(0, u) = 1, T(0, u + 2) = -(y - yc);
      T(1, u + 1) = 1, T(1, u + 2) = (x - xc);
      T(5, u + 2) = 1;
    }
    return T;
  }

  // The hinge fitting: a square of side `size` around the point, clipped to the panel; the
  // point moves with the least-squares plane of the plate over the fitting (5 × 5 samples),
  // like a distributing coupling (RBE3). A beam on a single plate point would load it with
  // point moments, whose local rotation is singular in Kirchhoff theory (mesh dependent in
  // the model) and which no truncated mode set can represent; a fitting is also how real
  // hinges are attached.
  MatrixXd fitting_map(int q, double x, double y, double size) const {
    if (size <= 0) return point_map(q, x, y);
    const int p = panels_[q];
    const double x0 = panel_x0(o_, p), x1 = x0 + o_.panel_length_m;
    const double y0 = -0.5 * o_.panel_width_m, y1 = -y0;
    const double xa = std::max(x0, x - size / 2), xb = std::min(x1, x + size / 2);
    const double ya = std::max(y0, y - size / 2), yb = std::min(y1, y + size / 2);
    Eigen::Matrix<double, 25, 3> A;
    MatrixXd W(25, n_);
    int k = 0;
    for (int j = 0; j < 5; ++j)
      for (int i = 0; i < 5; ++i, ++k) {
        const double xs = xa + (xb - xa) * i / 4, ys = ya + (yb - ya) * j / 4;
        A.row(k) << 1, xs - x, ys - y;
        W.row(k) = point_map(q, xs, ys).row(2);
      }
    const Eigen::Matrix<double, 3, 25> pinv = (A.transpose() * A).inverse() * A.transpose();
    const MatrixXd plane = pinv * W;  // w at the point, ∂w/∂x, ∂w/∂y
    MatrixXd T = point_map(q, x, y);  // in-plane rows (rigid) as at the point
    T.row(2) = plane.row(0);
    T.row(3) = plane.row(2);
    T.row(4) = -plane.row(1);
    return T;
  }

  // n × 6 rigid motions of the q-th panel, [t; θ] of its centre (x0 + L/2, 0, 0): the
  // Hermite DOFs of a plane w = tz + θx y − θy (x − xc) and the in-plane DOFs when present.
  MatrixXd rigid_modes(int q) const {
    const int p = panels_[q], nx = o_.elements_x, ny = o_.elements_y;
    const double a = o_.panel_length_m / nx, b = o_.panel_width_m / ny;
    const double xc = panel_x0(o_, p) + 0.5 * o_.panel_length_m;
    MatrixXd R = MatrixXd::Zero(n_, 6);
    for (int j = 0; j <= ny; ++j)
      for (int i = 0; i <= nx; ++i) {
        const double x = panel_x0(o_, p) + i * a, y = -0.5 * o_.panel_width_m + j * b;
        const int* d = &dof_map_[q][4 * (j * (nx + 1) + i)];
        if (d[0] < 0) continue;
        R(d[0], 2) = 1, R(d[0], 3) = y, R(d[0], 4) = -(x - xc);  // w
        R(d[1], 4) = -1;                                         // w_x = -θy
        R(d[2], 3) = 1;                                          // w_y = θx
      }
    if (in_plane_[q] >= 0) {
      const int u = in_plane_[q];
      R(u, 0) = 1, R(u + 1, 1) = 1, R(u + 2, 5) = 1;
    }
    return R;
  }

  // Index of the panel (in this assembly) whose extent along x holds x, -1 when none.
  int panel_at(double x, double y) const {
    for (size_t q = 0; q < panels_.size(); ++q) {
      const double x0 = panel_x0(o_, panels_[q]);
      if (x >= x0 - 1e-9 && x <= x0 + o_.panel_length_m + 1e-9 &&
          std::abs(y) <= 0.5 * o_.panel_width_m + 1e-9)
        return static_cast<int>(q);
    }
    return -1;
  }

  void add_hinge(const synthesis::Joint& j, int qa, int qb) {
    MatrixXd T(12, n_);
    T.topRows(6) = fitting_map(qa, j.a.point.x(), j.a.point.y(), o_.fitting_size_m);
    T.bottomRows(6) = fitting_map(qb, j.b.point.x(), j.b.point.y(), o_.fitting_size_m);
    K_ += T.transpose() * synthesis::joint_stiffness(j) * T;
  }

 private:
  std::array<int, 16> element_dofs(int q, int ex, int ey) const {
    const int nx = o_.elements_x;
    std::array<int, 16> d;
    int k = 0;
    for (int cy = 0; cy < 2; ++cy)
      for (int cx = 0; cx < 2; ++cx)
        for (int dof = 0; dof < 4; ++dof)
          d[k++] = dof_map_[q][4 * ((ey + cy) * (nx + 1) + ex + cx) + dof];
    return d;
  }

  void add_plate(int q) {
    const double a = o_.panel_length_m / o_.elements_x, b = o_.panel_width_m / o_.elements_y;
    const double h = o_.thickness_m, nu = o_.poisson_ratio;
    const double D = o_.youngs_modulus_pa * h * h * h / (12 * (1 - nu * nu));
    const double rho_h = o_.density_kg_m3 * h;
    static const double gp[4] = {0.0694318442029737, 0.3300094782075719, 0.6699905217924281,
                                 0.9305681557970263};
    static const double gw[4] = {0.1739274225687269, 0.3260725774312731, 0.3260725774312731,
                                 0.1739274225687269};
    Eigen::Matrix<double, 16, 16> ke = Eigen::Matrix<double, 16, 16>::Zero(), me = ke;
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) {
        const PlateFunctions f = plate_functions(gp[i], gp[j], a, b);
        const double w = gw[i] * gw[j] * a * b;
        ke += w * D *
              (f.nxx * f.nxx.transpose() + f.nyy * f.nyy.transpose() +
               nu * (f.nxx * f.nyy.transpose() + f.nyy * f.nxx.transpose()) +
               2 * (1 - nu) * f.nxy * f.nxy.transpose());
        me += w * rho_h * f.n * f.n.transpose();
      }
    for (int ey = 0; ey < o_.elements_y; ++ey)
      for (int ex = 0; ex < o_.elements_x; ++ex) {
        const auto d = element_dofs(q, ex, ey);
        for (int r = 0; r < 16; ++r) {
          if (d[r] < 0) continue;
          for (int c = 0; c < 16; ++c) {
            if (d[c] < 0) continue;
            K_(d[r], d[c]) += ke(r, c);
            M_(d[r], d[c]) += me(r, c);
          }
        }
      }
    if (in_plane_[q] >= 0) {
      const double m = rho_h * o_.panel_length_m * o_.panel_width_m;
      const int u = in_plane_[q];
      M_(u, u) += m;
      M_(u + 1, u + 1) += m;
      M_(u + 2, u + 2) +=
          m * (o_.panel_length_m * o_.panel_length_m + o_.panel_width_m * o_.panel_width_m) / 12;
    }
  }

  const PaddleOptions& o_;
  std::vector<int> panels_;
  std::vector<std::vector<int>> dof_map_;
  std::vector<int> in_plane_;
  int n_ = 0;
  MatrixXd K_, M_;
};

std::string ordinal(int k) {
  const char* suffix = (k % 100 >= 11 && k % 100 <= 13) ? "th"
                       : k % 10 == 1                    ? "st"
                       : k % 10 == 2                    ? "nd"
                       : k % 10 == 3                    ? "rd"
                                                        : "th";
  return std::to_string(k) + suffix;
}

void check_panels(const std::vector<int>& panels) {
  if (panels.empty()) throw std::invalid_argument("paddle: no panels selected");
  for (size_t i = 0; i < panels.size(); ++i) {
    check_panel(panels[i]);
    if (i > 0 && panels[i] != panels[i - 1] + 1)
      throw std::invalid_argument("paddle: panels must be consecutive and ascending");
  }
}

}  // namespace

PaddleOptions coarse_grid_paddle() {
  PaddleOptions o;
  o.measure_x = 6;
  o.measure_y = 4;
  return o;
}

void PaddleOptions::validate() const {
  require(panel_length_m > 0 && panel_width_m > 0 && gap_m > 0 && thickness_m > 0,
          "dimensions must be > 0");
  require(youngs_modulus_pa > 0 && density_kg_m3 > 0, "youngs_modulus_pa and density must be > 0");
  require(poisson_ratio > -1 && poisson_ratio < 0.5, "poisson_ratio must be in (-1, 0.5)");
  require(elements_x >= 1 && elements_y >= 1, "elements_x, elements_y must be >= 1");
  require(measure_x >= 3 && measure_y >= 3, "measure_x, measure_y must be >= 3");
  for (double y : hinge_y_m)
    require(std::abs(y) <= 0.5 * panel_width_m, "hinge_y_m outside the panel width");
  require(fitting_size_m >= 0, "fitting_size_m must be >= 0");
  require(hinge.EA >= 0 && hinge.EIy >= 0 && hinge.EIz >= 0 && hinge.GJ >= 0,
          "hinge stiffness must be >= 0");
}

void MeasureOptions::validate() const {
  if (!(max_frequency_hz > 0))
    throw std::invalid_argument("MeasureOptions: max_frequency_hz must be > 0");
  if (!(noise >= 0)) throw std::invalid_argument("MeasureOptions: noise must be >= 0");
}

std::string paddle_panel_name(int panel) {
  check_panel(panel);
  return std::string(1, static_cast<char>('A' + panel));
}

std::vector<io::UffNode> paddle_measurement_nodes(const PaddleOptions& o, int panel) {
  o.validate();
  check_panel(panel);
  std::vector<io::UffNode> nodes;
  for (int j = 0; j < o.measure_y; ++j)
    for (int i = 0; i < o.measure_x; ++i) {
      io::UffNode n;
      n.id = (panel + 1) * 1000 + j * o.measure_x + i + 1;
      n.xyz = {panel_x0(o, panel) + o.panel_length_m * i / (o.measure_x - 1),
               -0.5 * o.panel_width_m + o.panel_width_m * j / (o.measure_y - 1), 0.0};
      nodes.push_back(n);
    }
  return nodes;
}

synthesis::RigidBodyProperties paddle_panel_rigid_body(const PaddleOptions& o, int panel) {
  o.validate();
  check_panel(panel);
  synthesis::RigidBodyProperties rb;
  const double L = o.panel_length_m, W = o.panel_width_m;
  rb.mass_kg = o.density_kg_m3 * o.thickness_m * L * W;
  rb.center_m = {panel_x0(o, panel) + 0.5 * L, 0, 0};
  rb.inertia_kg_m2 = Eigen::Vector3d(rb.mass_kg * W * W / 12, rb.mass_kg * L * L / 12,
                                     rb.mass_kg * (L * L + W * W) / 12)
                         .asDiagonal();
  return rb;
}

std::vector<synthesis::Joint> paddle_hinges(const PaddleOptions& o,
                                            const std::vector<int>& panels) {
  o.validate();
  check_panels(panels);
  std::vector<synthesis::Joint> joints;
  for (size_t q = 0; q + 1 < panels.size(); ++q) {
    const int p = panels[q];
    for (int h = 0; h < 2; ++h) {
      synthesis::Joint j;
      j.name = "J" + std::to_string(2 * p + h + 1);
      j.a = {paddle_panel_name(p), {panel_x0(o, p) + o.panel_length_m, o.hinge_y_m[h], 0}};
      j.b = {paddle_panel_name(p + 1), {panel_x0(o, p + 1), o.hinge_y_m[h], 0}};
      j.beam = o.hinge;
      joints.push_back(j);
    }
  }
  return joints;
}

modal::ModalModel paddle_modes(const PaddleOptions& o, const std::vector<int>& panels,
                               const MeasureOptions& measure) {
  o.validate();
  measure.validate();
  check_panels(panels);
  const bool alone = panels.size() == 1;
  PlateAssembly model(o, panels, !alone);
  const auto hinges = paddle_hinges(o, panels);
  for (const auto& j : hinges) {
    const int qa = j.a.component[0] - 'A' - panels[0], qb = j.b.component[0] - 'A' - panels[0];
    model.add_hinge(j, qa, qb);
  }
  Eigen::GeneralizedSelfAdjointEigenSolver<MatrixXd> ges(model.K(), model.M());
  if (ges.info() != Eigen::Success) throw std::runtime_error("paddle eigenproblem failed");

  // The measuring DOFs: Z at every grid node of the panels.
  modal::ModalModel mm;
  mm.method = "paddle-fe";
  MatrixXd W;                               // measured DOFs × FE DOFs
  std::vector<std::pair<int, int>> mirror;  // (row, mirrored row)
  {
    std::vector<MatrixXd> rows;
    int offset = 0;
    for (size_t q = 0; q < panels.size(); ++q) {
      const auto nodes = paddle_measurement_nodes(o, panels[q]);
      for (size_t i = 0; i < nodes.size(); ++i) {
        mm.dofs.push_back({nodes[i].id, 3});
        rows.push_back(
            model.point_map(static_cast<int>(q), nodes[i].xyz[0], nodes[i].xyz[1]).row(2));
        const int ix = static_cast<int>(i) % o.measure_x, iy = static_cast<int>(i) / o.measure_x;
        mirror.emplace_back(offset + static_cast<int>(i),
                            offset + (o.measure_y - 1 - iy) * o.measure_x + ix);
      }
      offset += static_cast<int>(nodes.size());
    }
    W.resize(static_cast<Eigen::Index>(rows.size()), model.size());
    for (size_t r = 0; r < rows.size(); ++r) W.row(r) = rows[r];
  }
  const bool free = panels.front() != 0;
  const int rigid = alone && free ? 3 : (free ? 6 : 0);  // zero modes not "measured"
  std::mt19937 rng(measure.seed);
  std::normal_distribution<double> gauss;
  int bending = 0, torsion = 0;
  for (Eigen::Index k = rigid; k < ges.eigenvalues().size(); ++k) {
    const double f = std::sqrt(std::max(0.0, ges.eigenvalues()(k))) / (2 * std::numbers::pi);
    if (f > measure.max_frequency_hz) break;
    const VectorXd psi = W * ges.eigenvectors().col(k);  // mass-normalised, 1/√kg
    const double peak = psi.cwiseAbs().maxCoeff();
    // In-plane modes have no Z motion at the mid-surface: a lateral test does not see them.
    if (peak < 1e-8 * ges.eigenvectors().col(k).cwiseAbs().maxCoeff()) continue;
    VectorXd phi = psi / peak;
    double sym = 0, anti = 0;
    for (auto [r, m] : mirror)
      sym += std::pow(phi(r) + phi(m), 2), anti += std::pow(phi(r) - phi(m), 2);
    if (measure.noise > 0)
      for (Eigen::Index i = 0; i < phi.size(); ++i) phi(i) += measure.noise * gauss(rng);
    modal::Mode mode;
    mode.frequency_hz = f;
    mode.pole = modal::pole_from(f, 0.0);
    mode.shape = phi.cast<std::complex<double>>();
    mode.modal_mass = 1.0 / (peak * peak);  // φ = ψ/peak, so φᵀMφ = 1/peak²
    mode.mpc = 1;
    mode.name = sym >= anti ? ordinal(++bending) + " bending" : ordinal(++torsion) + " torsion";
    mm.modes.push_back(std::move(mode));
  }
  if (measure.upper_residual) {
    // The elastic modes above the band at the measuring points, as a fit's upper residual.
    MatrixXd ur = MatrixXd::Zero(W.rows(), W.rows());
    for (Eigen::Index k = rigid; k < ges.eigenvalues().size(); ++k) {
      const double lambda = ges.eigenvalues()(k);
      if (std::sqrt(std::max(0.0, lambda)) / (2 * std::numbers::pi) <= measure.max_frequency_hz)
        continue;
      const VectorXd psi = W * ges.eigenvectors().col(k);
      ur += psi * psi.transpose() / lambda;
    }
    mm.references = mm.dofs;
    mm.upper_residual = ur.cast<std::complex<double>>();
  }
  mm.band_hz[1] = measure.max_frequency_hz;
  return mm;
}

std::vector<Eigen::Vector3d> paddle_hinge_points(const PaddleOptions& o, int panel) {
  check_panel(panel);
  std::vector<Eigen::Vector3d> points;
  for (const auto& j : paddle_hinges(o, {0, 1, 2})) {
    if (j.a.component == paddle_panel_name(panel)) points.push_back(j.a.point);
    if (j.b.component == paddle_panel_name(panel)) points.push_back(j.b.point);
  }
  return points;
}

synthesis::ResidualFlexibility paddle_residual_flexibility(
    const PaddleOptions& o, int panel, const std::vector<Eigen::Vector3d>& points,
    double max_frequency_hz) {
  o.validate();
  check_panel(panel);
  if (!(max_frequency_hz > 0))
    throw std::invalid_argument("paddle_residual_flexibility: max_frequency_hz must be > 0");
  PlateAssembly model(o, {panel}, false);
  const Eigen::Index p = static_cast<Eigen::Index>(points.size());
  MatrixXd T(6 * p, model.size());
  for (Eigen::Index k = 0; k < p; ++k) {
    if (model.panel_at(points[k].x(), points[k].y()) != 0)
      throw std::invalid_argument("paddle_residual_flexibility: point " + std::to_string(k + 1) +
                                  " is not on panel " + paddle_panel_name(panel));
    T.middleRows(6 * k, 6) = model.fitting_map(0, points[k].x(), points[k].y(), o.fitting_size_m);
  }
  Eigen::GeneralizedSelfAdjointEigenSolver<MatrixXd> ges(model.K(), model.M());
  if (ges.info() != Eigen::Success) throw std::runtime_error("paddle eigenproblem failed");
  const int rigid = panel == 0 ? 0 : 3;
  synthesis::ResidualFlexibility r;
  r.points = points;
  r.source = "fe";
  r.matrix = MatrixXd::Zero(6 * p, 6 * p);
  for (Eigen::Index k = rigid; k < ges.eigenvalues().size(); ++k) {
    const double lambda = ges.eigenvalues()(k);
    if (std::sqrt(std::max(0.0, lambda)) / (2 * std::numbers::pi) <= max_frequency_hz) continue;
    const VectorXd t = T * ges.eigenvectors().col(k);
    r.matrix += t * t.transpose() / lambda;
  }
  r.matrix = 0.5 * (r.matrix + r.matrix.transpose());
  return r;
}

Eigen::Matrix<double, 6, 6> paddle_rigid_body_compliance(const PaddleOptions& o,
                                                         const std::vector<int>& panels,
                                                         int loaded) {
  o.validate();
  check_panels(panels);
  if (panels.front() != 0)
    throw std::invalid_argument("paddle_rigid_body_compliance: the panels must include A (0)");
  int q = -1;
  for (size_t i = 0; i < panels.size(); ++i)
    if (panels[i] == loaded) q = static_cast<int>(i);
  if (q <= 0)
    throw std::invalid_argument("paddle_rigid_body_compliance: loaded panel " +
                                std::to_string(loaded) + " is not a free panel of the assembly");
  PlateAssembly model(o, panels, true);
  for (const auto& j : paddle_hinges(o, panels))
    model.add_hinge(j, j.a.component[0] - 'A', j.b.component[0] - 'A');
  const MatrixXd R = model.rigid_modes(q);
  const MatrixXd MR = model.M() * R;
  const Eigen::Matrix<double, 6, 6> Mrb = R.transpose() * MR;
  const MatrixXd load = MR * Mrb.inverse();  // n × 6: distributed loads of unit centre loads
  const MatrixXd u = model.K().ldlt().solve(load);
  Eigen::Matrix<double, 6, 6> X = load.transpose() * u;  // = M_rb⁻¹ Rᵀ M K⁻¹ M R M_rb⁻¹
  return 0.5 * (X + X.transpose());
}

PaddleReceptance paddle_receptance(const PaddleOptions& o, const std::vector<int>& panels,
                                   const std::vector<Eigen::Vector3d>& points,
                                   const std::vector<double>& frequencies_hz,
                                   double damping_ratio) {
  o.validate();
  check_panels(panels);
  if (!(damping_ratio >= 0 && damping_ratio < 1))
    throw std::invalid_argument("paddle_receptance: damping_ratio must be in [0, 1)");
  for (double f : frequencies_hz)
    if (!(f > 0)) throw std::invalid_argument("paddle_receptance: frequencies must be > 0");
  // A free panel alone gets its in-plane rigid DOFs too, so its joint points' in-plane
  // receptance is its rigid-body one (FBS couples them).
  PlateAssembly model(o, panels, true);
  for (const auto& j : paddle_hinges(o, panels))
    model.add_hinge(j, j.a.component[0] - 'A' - panels[0], j.b.component[0] - 'A' - panels[0]);
  PaddleReceptance out;
  std::vector<MatrixXd> rows;
  for (size_t q = 0; q < panels.size(); ++q)
    for (const auto& n : paddle_measurement_nodes(o, panels[q])) {
      out.node_dofs.push_back({n.id, 3});
      rows.push_back(model.point_map(static_cast<int>(q), n.xyz[0], n.xyz[1]).row(2));
    }
  for (size_t k = 0; k < points.size(); ++k) {
    const int q = model.panel_at(points[k].x(), points[k].y());
    if (q < 0)
      throw std::invalid_argument("paddle_receptance: point " + std::to_string(k + 1) +
                                  " is on none of the panels");
    rows.push_back(model.fitting_map(q, points[k].x(), points[k].y(), o.fitting_size_m));
  }
  Eigen::Index nout = 0;
  for (const auto& r : rows) nout += r.rows();
  MatrixXd T(nout, model.size());
  for (Eigen::Index r = 0, i = 0; i < static_cast<Eigen::Index>(rows.size());
       r += rows[i].rows(), ++i)
    T.middleRows(r, rows[i].rows()) = rows[i];
  Eigen::GeneralizedSelfAdjointEigenSolver<MatrixXd> ges(model.K(), model.M());
  if (ges.info() != Eigen::Success) throw std::runtime_error("paddle eigenproblem failed");
  const MatrixXd psi = T * ges.eigenvectors();  // outputs × modes, mass-normalised
  const double scale = ges.eigenvalues().cwiseAbs().maxCoeff();
  for (double f : frequencies_hz) {
    const double w = 2 * std::numbers::pi * f;
    Eigen::VectorXcd h(ges.eigenvalues().size());
    for (Eigen::Index k = 0; k < h.size(); ++k) {
      const double lambda = ges.eigenvalues()(k);
      // Rigid modes (rounding ~ ε·scale) as 0; the assembly's first mode (0.58 Hz,
      // λ ≈ 13) is far above 1e-12·scale ≈ 0.4.
      const double wk = lambda > 1e-12 * scale ? std::sqrt(lambda) : 0.0;
      h(k) = 1.0 / std::complex<double>(wk * wk - w * w, 2 * damping_ratio * w * wk);
    }
    out.receptance.push_back(psi.cast<std::complex<double>>() * h.asDiagonal() *
                             psi.transpose().cast<std::complex<double>>());
  }
  return out;
}

std::vector<synthesis::Component> paddle_components(const PaddleOptions& o,
                                                    const std::vector<int>& panels,
                                                    const MeasureOptions& measure) {
  check_panels(panels);
  std::vector<synthesis::Component> comps;
  for (int p : panels) {
    synthesis::Component c;
    c.name = paddle_panel_name(p);
    for (const auto& n : paddle_measurement_nodes(o, p))
      c.nodes[n.id] = {n.xyz[0], n.xyz[1], n.xyz[2]};
    MeasureOptions m = measure;
    m.seed = measure.seed + 17 * p;
    c.modes = paddle_modes(o, {p}, m);
    c.boundary = p == 0 ? synthesis::Boundary::kConstrained : synthesis::Boundary::kFree;
    if (p != 0) c.rigid_body = paddle_panel_rigid_body(o, p);
    comps.push_back(std::move(c));
  }
  return comps;
}

PaddleCase write_paddle_case(const std::filesystem::path& folder, const PaddleOptions& o,
                             const PaddleCaseOptions& co) {
  o.validate();
  co.component_test.validate();
  co.structure_test.validate();
  std::filesystem::create_directories(folder);
  using nlohmann::json;
  auto beam_json = [](const synthesis::BeamProperties& b, double f) {
    return json{{"EA", b.EA * f},
                {"EIy", b.EIy * f},
                {"EIz", b.EIz * f},
                {"GJ", b.GJ * f},
                {"y_axis", {b.y_axis.x(), b.y_axis.y(), b.y_axis.z()}}};
  };
  json components = json::array();
  for (int p = 0; p < 3; ++p) {
    const std::string name = paddle_panel_name(p);
    const auto nodes = paddle_measurement_nodes(o, p);
    io::UffFile geometry;
    geometry.nodes = nodes;
    io::UffTraceLine outline;
    outline.id = 1;
    outline.name = "panel " + name;
    const int mx = o.measure_x, my = o.measure_y;
    for (int j = 0; j < my; ++j) {
      for (int i = 0; i < mx; ++i) outline.nodes.push_back(nodes[j * mx + i].id);
      outline.nodes.push_back(0);
    }
    for (int i = 0; i < mx; ++i) {
      for (int j = 0; j < my; ++j) outline.nodes.push_back(nodes[j * mx + i].id);
      outline.nodes.push_back(0);
    }
    geometry.traces.push_back(outline);
    io::write_uff(folder / (name + "_geometry.uff"), geometry);
    MeasureOptions m = co.component_test;
    m.seed = co.component_test.seed + 17 * p;
    io::write_uff(folder / (name + "_modes.uff"),
                  modal::uff_from_modal_model(paddle_modes(o, {p}, m), nodes));
    json c{{"name", name},
           {"geometry", name + "_geometry.uff"},
           {"modes", name + "_modes.uff"},
           {"boundary", p == 0 ? "constrained" : "free"},
           {"polynomial_order", 4}};
    if (co.residual_flexibility) {
      const auto points = paddle_hinge_points(o, p);
      const auto r = paddle_residual_flexibility(o, p, points, co.component_test.max_frequency_hz);
      json pts = json::array(), matrix = json::array();
      for (const auto& q : points) pts.push_back({q.x(), q.y(), q.z()});
      for (Eigen::Index i = 0; i < r.matrix.rows(); ++i) {
        json row = json::array();
        for (Eigen::Index k = 0; k < r.matrix.cols(); ++k) row.push_back(r.matrix(i, k));
        matrix.push_back(row);
      }
      c["residual_flexibility"] = {{"points", pts}, {"matrix", matrix}};
    }
    if (p != 0) {
      const auto rb = paddle_panel_rigid_body(o, p);
      json inertia = json::array();
      for (int r = 0; r < 3; ++r)
        inertia.push_back({rb.inertia_kg_m2(r, 0), rb.inertia_kg_m2(r, 1), rb.inertia_kg_m2(r, 2)});
      c["rigid_body"] = {{"mass", rb.mass_kg},
                         {"center", {rb.center_m.x(), rb.center_m.y(), rb.center_m.z()}},
                         {"inertia", inertia}};
    }
    components.push_back(c);
  }
  auto joints_json = [&](const std::vector<int>& panels, double factor) {
    json js = json::array();
    for (const auto& j : paddle_hinges(o, panels))
      js.push_back({{"name", j.name},
                    {"a",
                     {{"component", j.a.component},
                      {"point", {j.a.point.x(), j.a.point.y(), j.a.point.z()}}}},
                    {"b",
                     {{"component", j.b.component},
                      {"point", {j.b.point.x(), j.b.point.y(), j.b.point.z()}}}},
                    {"beam", beam_json(*j.beam, factor)}});
    return js;
  };
  std::vector<io::UffNode> all_nodes, ab_nodes;
  for (int p = 0; p < 3; ++p)
    for (const auto& n : paddle_measurement_nodes(o, p)) {
      all_nodes.push_back(n);
      if (p < 2) ab_nodes.push_back(n);
    }
  io::write_uff(
      folder / "complete_structure_modes.uff",
      modal::uff_from_modal_model(paddle_modes(o, {0, 1, 2}, co.structure_test), all_nodes));
  io::write_uff(folder / "ab_test_modes.uff",
                modal::uff_from_modal_model(paddle_modes(o, {0, 1}, co.structure_test), ab_nodes));
  PaddleCase out{folder / "spec.json", folder / "spec_ab.json", folder / "spec_ab_identify.json"};
  auto write_json = [](const std::filesystem::path& path, const json& j) {
    std::ofstream f(path);
    f << j.dump(2) << "\n";
    if (!f) throw std::runtime_error("cannot write " + path.string());
  };
  write_json(out.spec, json{{"components", components},
                            {"joints", joints_json({0, 1, 2}, 1.0)},
                            {"test", "complete_structure_modes.uff"}});
  const json spec_ab{{"components", json::array({components[0], components[1]})},
                     {"joints", joints_json({0, 1}, co.spec_ab_hinge_factor)},
                     {"test", "ab_test_modes.uff"}};
  write_json(out.spec_ab, spec_ab);
  json identify = spec_ab;
  for (json& j : identify["joints"]) j["beam"]["EIy"] = 2 * j["beam"]["EIy"].get<double>();
  identify["identify"] =
      json::array({{{"joints", {"J1", "J2"}}, {"quantity", "EIy"}, {"label", "hinge EIy"}}});
  write_json(out.spec_ab_identify, identify);
  return out;
}

}  // namespace modalab::core::sim
