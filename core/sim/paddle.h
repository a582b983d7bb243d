// The reference structure of the synthesis (journal note 1's solar paddle, in spirit):
// three rectangular panels in the plane z = 0, A clamped at its root x = 0, B and C free,
// joined in a row by four massless beam hinges (two per gap). Panels are Kirchhoff plates
// of Bogner-Fox-Schmit elements (16-DOF conforming rectangles: w, w_x, w_y, w_xy per node;
// exact rigid-body motions and monotone convergence from above, which a Ritz model with
// beam functions would not give as simply for free edges). Panels are rigid in their own
// plane: a free panel adds three in-plane rigid DOFs (u, v at its centre, θz). The
// assembly solved directly is the ground truth; each panel's modes "measured" at a grid of
// points along Z (optionally with noise, only below a band limit) are what a lab would
// bring to a synthesis.
#pragma once

#include <array>
#include <filesystem>
#include <string>
#include <vector>

#include "core/io/uff.h"
#include "core/modal/modal_model.h"
#include "core/synthesis/synthesis.h"

namespace modalab::core::sim {

struct PaddleOptions {
  double panel_length_m = 1.2;  // along x (the paddle's length)
  double panel_width_m = 1.0;   // along y
  double gap_m = 0.15;          // between panels: the hinge beam (arm) length
  // An equivalent isotropic plate of a honeycomb panel: 3 kg/m², D ≈ 11 kN·m.
  double thickness_m = 0.012;
  double youngs_modulus_pa = 70e9;
  double poisson_ratio = 0.3;
  double density_kg_m3 = 250;
  int elements_x = 8, elements_y = 6;          // plate elements per panel
  int measure_x = 7, measure_y = 5;            // measuring grid per panel, edges included
  std::array<double, 2> hinge_y_m{-0.3, 0.3};  // hinge positions across the width
  // Every hinge: a 150 mm beam; bending stiffness out of the plane (EIy, local y = global
  // Y) sets the low hinge modes near 1 Hz as in the note's Table 2.
  synthesis::BeamProperties hinge{2e6, 20, 200, 20, Eigen::Vector3d::UnitY()};
  // Side (m) of the square fitting through which each hinge end is attached to its plate
  // in the ground truth (0: a single point; see paddle.cc for why a fitting).
  double fitting_size_m = 0.2;
  // Throws std::invalid_argument naming the field: a dimension or material value <= 0,
  // Poisson not in (-1, 0.5), fewer than 1 element or 3 measuring points per direction, a
  // hinge outside the width, a negative hinge stiffness.
  void validate() const;
};

// The paddle measured as a lab with few accelerometers would: out of plane only, on a
// coarse 6 × 4 grid per panel (24 points, edges included). Four rows across the width
// cannot resolve y⁴ in a surface fit; six along the length resolve x⁴.
PaddleOptions coarse_grid_paddle();

struct MeasureOptions {
  double max_frequency_hz = 1000;  // band limit of the "test": modes above are not kept
  // Gaussian noise added to each shape value, as a fraction of the shape's largest value.
  double noise = 0;
  unsigned seed = 1;
  // Also "fit" the upper residual: ModalModel::upper_residual (m/N) at every measured DOF
  // as response and reference (references = dofs, as a complete roving test), the exact
  // Σ ψψᵀ/ω² of the elastic modes above the band at the measuring points.
  bool upper_residual = false;
  // Throws std::invalid_argument when max_frequency_hz <= 0 or noise < 0.
  void validate() const;
};

// Panel names "A", "B", "C" (index 0, 1, 2); hinge names "J1".."J4" (J1, J2: A-B).
std::string paddle_panel_name(int panel);

// The measuring nodes of a panel: ids (panel+1)·1000 + 1..., row by row (x fastest), in m.
// Throws std::invalid_argument for a panel index outside 0..2.
std::vector<io::UffNode> paddle_measurement_nodes(const PaddleOptions& options, int panel);

// Mass properties of a panel as a thin plate (no rotary inertia through the thickness,
// as in the Kirchhoff model): m = ρhLW, Ixx = mW²/12, Iyy = mL²/12, Izz = m(L²+W²)/12.
synthesis::RigidBodyProperties paddle_panel_rigid_body(const PaddleOptions& options, int panel);

// The hinges joining consecutive panels of `panels` (ascending, e.g. {0, 1} or {0, 1, 2}).
std::vector<synthesis::Joint> paddle_hinges(const PaddleOptions& options,
                                            const std::vector<int>& panels);

// Modes of the panels in `panels` (ascending indices, a panel alone or consecutive panels
// with their hinges) solved directly, at the measuring nodes along +Z: real shapes scaled
// to a largest value of 1 with their modal mass (kg), names "1st bending", "2nd torsion",
// ... (symmetric / antisymmetric about the centre line y = 0). Rigid-body modes (of a
// free panel alone) and modes invisible along Z (in-plane) are not "measured". Method
// "paddle-fe". Throws std::invalid_argument for bad options or panels.
modal::ModalModel paddle_modes(const PaddleOptions& options, const std::vector<int>& panels,
                               const MeasureOptions& measure = {});

// The synthesis inputs for `panels` from measured panel modes: components (A constrained,
// B and C free with their rigid bodies) and the hinges between them.
std::vector<synthesis::Component> paddle_components(const PaddleOptions& options,
                                                    const std::vector<int>& panels,
                                                    const MeasureOptions& measure = {});

// The hinge end points on panel `panel` (global, m), in hinge order (J1a, J2a, ... as in
// paddle_hinges of all three panels). Throws std::invalid_argument for a bad panel.
std::vector<Eigen::Vector3d> paddle_hinge_points(const PaddleOptions& options, int panel);

// The exact residual flexibility of panel `panel` tested alone (A clamped, B and C free)
// with band limit `max_frequency_hz`, at `points` of it: Σ over its elastic modes above
// the limit of (T ψ)(T ψ)ᵀ/ω² with T the 6-DOF map of a hinge fitting at the point (the
// attachment the ground truth uses), global [ux uy uz rx ry rz]; in-plane and drilling
// rows are zero (panels are rigid in their plane). Source "fe". Throws
// std::invalid_argument for bad options, panel, a point off the panel or a limit <= 0.
synthesis::ResidualFlexibility paddle_residual_flexibility(
    const PaddleOptions& options, int panel, const std::vector<Eigen::Vector3d>& points,
    double max_frequency_hz);

// The static compliance of panel `loaded`'s centre of mass in the assembly of `panels`
// (which must include A, panel 0, so it is constrained): centre motion [t (m); θ (rad)]
// per load [F (N); M (N·m)] at the centre, the load distributed like the panel's
// rigid-body inertia (M R M_rb⁻¹ F, R the panel's rigid motions) and the motion the
// mass-weighted mean (M_rb⁻¹ Rᵀ M u). Symmetric 6 × 6; what a synthesis gives through the
// panel's rigid coordinates alone. Throws std::invalid_argument for bad options or panels,
// `loaded` not a free panel of `panels`.
Eigen::Matrix<double, 6, 6> paddle_rigid_body_compliance(const PaddleOptions& options,
                                                         const std::vector<int>& panels,
                                                         int loaded);

// Receptance FRFs of the assembly of `panels` (one panel alone: a component's FRFs),
// solved directly by modal superposition of all its modes with modal damping ζ (rigid
// modes: -1/ω²): outputs and inputs are the Z DOFs of the measuring nodes of the panels
// (ids as paddle_measurement_nodes) followed by 6 DOFs [ux uy uz rx ry rz] of a hinge
// fitting at each of `points` (global, m; on one of the panels). receptance[line] is
// square, m/N, rad/N, rad/(N·m). Throws std::invalid_argument for bad options, panels, a
// point on none of the panels, a frequency <= 0 or ζ not in [0, 1).
struct PaddleReceptance {
  std::vector<modal::Dof> node_dofs;  // the measuring DOFs (node, +Z), first rows
  std::vector<Eigen::MatrixXcd> receptance;
};
PaddleReceptance paddle_receptance(const PaddleOptions& options, const std::vector<int>& panels,
                                   const std::vector<Eigen::Vector3d>& points,
                                   const std::vector<double>& frequencies_hz, double damping_ratio);

struct PaddleCaseOptions {
  MeasureOptions component_test;             // each panel's own test
  MeasureOptions structure_test{100, 0, 2};  // the complete-structure and two-panel tests
  // Factor on the hinges' stiffness written into spec_ab.json (1: the true values); a
  // factor ≠ 1 leaves something for joint identification to find.
  double spec_ab_hinge_factor = 1;
  // Write each component's exact residual flexibility at its hinge points (for
  // component_test's band, paddle_residual_flexibility) into spec.json and spec_ab.json
  // ("residual_flexibility": points and a 6p × 6p matrix, docs/formats.md).
  bool residual_flexibility = false;
};

struct PaddleCase {
  std::filesystem::path spec;     // spec.json: A, B, C, four hinges, complete test
  std::filesystem::path spec_ab;  // spec_ab.json: A, B, two hinges, the A+B test
  // spec_ab_identify.json: spec_ab.json with the hinges' EIy stated twice too stiff and
  // "identify" asking for the factor on EIy(J1, J2) from the A+B test.
  std::filesystem::path spec_ab_identify;
};

// Writes a complete demo case into `folder` (created): {A,B,C}_geometry.uff (nodes 15 and
// an outline 82), {A,B,C}_modes.uff (nodes and modes 55), complete_structure_modes.uff,
// ab_test_modes.uff, spec.json, spec_ab.json and spec_ab_identify.json (CONTRACT.md
// synthesis spec, relative paths; "identify" is docs/formats.md's extension). Throws
// std::invalid_argument for bad options, io::UffError or std::runtime_error when a file cannot be
// written.
PaddleCase write_paddle_case(const std::filesystem::path& folder, const PaddleOptions& options = {},
                             const PaddleCaseOptions& case_options = {});

}  // namespace modalab::core::sim
