// Component mode synthesis from measured modal data (journal note 1, Eqs. 1-4): each
// component contributes its measured (lateral) modes, enlarged by rotations from a
// polynomial surface fit, plus theoretical rigid-body modes when it is free; joints are
// massless beam elements (or springs) between points of two components. The assembled
// M = diag(modal masses), K = diag(ω² m) + Φ_jᵀ K_joint Φ_j give the structure's modes,
// recovered at every measured node and compared with a complete-structure test by MAC.
#pragma once

#include <Eigen/Dense>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "core/modal/modal_model.h"
#include "core/synthesis/joint_element.h"
#include "core/synthesis/residual_flexibility.h"
#include "core/synthesis/rigid_body.h"
#include "core/synthesis/surface_fit.h"

namespace modalab::core::synthesis {

enum class Boundary { kConstrained, kFree };

// One component as tested on its own.
struct Component {
  std::string name;
  // Node coordinates (global, m) by node id: the geometry (UFF 15/2411).
  std::map<int, Eigen::Vector3d> nodes;
  // Trace lines (UFF 82) of its geometry, one polyline of node ids each (split where the
  // dataset lifts the pen): only drawn, for mode shapes on the geometry.
  std::vector<std::vector<int>> trace_lines;
  // The measured modes (UFF 55): every mode needs a modal mass (Mode::modal_mass, or
  // mass_normalised for 1 kg). DOFs that are zero in every mode count as not measured;
  // the measured ones must all be translations along one global axis (signs may differ).
  modal::ModalModel modes;
  Boundary boundary = Boundary::kConstrained;
  std::optional<RigidBodyProperties> rigid_body;  // required when free
  int polynomial_order = 4;                       // highest order of its surface fits
  // Optional residual flexibility at (some of) its joint points; when absent and the modes
  // carry an FRF fit's upper residual, prepare_synthesis may derive it (SynthesisOptions).
  std::optional<ResidualFlexibility> residual_flexibility;
};

struct JointEnd {
  std::string component;
  Eigen::Vector3d point = Eigen::Vector3d::Zero();  // global, m; need not be a node
};

// A beam element (points apart) or springs (points coincident), CONTRACT.md.
struct Joint {
  std::string name;
  JointEnd a, b;
  std::optional<BeamProperties> beam;
  std::optional<SpringProperties> springs;
};

// The 12 × 12 global stiffness of a joint. Throws std::invalid_argument naming the joint
// when it has both or neither of beam and springs, a beam's points coincide, springs join
// points more than 1e-6 m apart (springs between distinct points would resist rigid
// rotation), or a stiffness is negative.
Matrix12d joint_stiffness(const Joint& joint);

struct SynthesisOptions {
  SurfaceFitOptions fit;  // max_order is replaced by each component's polynomial_order
  // A joint point may lie outside the bounding box of its component's measured nodes by at
  // most this fraction of the box diagonal (the fit extrapolates; far outside it is
  // meaningless and usually a typo in the spec).
  double joint_point_margin = 0.1;
  // Keep synthesized modes up to this frequency (Hz); 0 keeps all.
  double max_frequency_hz = 0;
  // A comparison pair needs at least this MAC; weaker test modes are reported unpaired.
  double min_pair_mac = 0.3;
  // Put the components' residual flexibilities in series with the joints (MacNeal's
  // residual-flexibility correction, docs/synthesis.md); false ignores them.
  bool use_residual_flexibility = true;
  // A component without residual_flexibility whose modes carry upper residuals of an FRF
  // fit (ModalModel::upper_residual) gets its residual flexibility from them at its joint
  // points (residual_flexibility_from_upper_residual, translations only unless
  // residual_rotations_from_surface).
  bool residual_from_upper_residual = true;
  // Derive the rotational residuals too, from the polynomial surface of the residual in
  // both indices (needs the upper residual at every measured DOF as response and
  // reference). Off by default: the surface of a point-load deflection is a poor fit.
  bool residual_rotations_from_surface = false;
  // Throws std::invalid_argument when a value is out of range (margin < 0, MAC not 0..1,
  // frequency < 0) or the fit options are invalid.
  void validate() const;
};

// How one joint end's DOFs were obtained from its component's modes.
struct JointEndFit {
  std::string joint;
  char end = 'a';
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  int order = 0;                   // polynomial order used
  int degree_x = 0, degree_y = 0;  // highest power per in-plane axis (SurfaceFit)
  std::string order_reason;
  double condition_number = 0;
  double max_relative_residual = 0;  // worst mode's RMS residual / RMS value
  int worst_mode = -1;               // index into the component's measured modes
  double height_m = 0;               // distance of the point from the measurement plane
};

struct ComponentReport {
  std::string name;
  Boundary boundary = Boundary::kConstrained;
  int elastic_modes = 0;
  int rigid_modes = 0;
  int measured_dofs = 0;
  Eigen::Vector3d measured_axis = Eigen::Vector3d::UnitZ();
  MeasurementPlane plane;
  std::vector<JointEndFit> fits;
  // Residual flexibility used at its joint points: its source ("" when none) and the
  // largest diagonal value at translations (m/N) and rotations (rad/(N·m)).
  std::string residual_source;
  double residual_max_translation = 0;
  double residual_max_rotation = 0;
};

// A synthesized DOF: a measured DOF of one component.
struct SynthesisDof {
  int component = 0;  // index into the components
  modal::Dof dof;
};

struct SynthesizedMode {
  double frequency_hz = 0;
  // Shape at SynthesisResult::dofs, from the M-normalised eigenvector (units of the
  // measured shapes per √kg of generalised mass).
  Eigen::VectorXd shape;
  // The eigenvector in component modal coordinates (SynthesisResult::coordinates).
  Eigen::VectorXd coordinates;
};

// One modal coordinate of the assembly.
struct ModalCoordinate {
  int component = 0;
  bool rigid = false;
  int mode = 0;  // index of the measured mode, or of the rigid mode (0..k-1)
  double frequency_hz = 0;
  double modal_mass = 1;  // kg (rigid modes: mass-normalised, 1)
};

struct ComparisonRow {
  int synthesis_mode = -1;  // index into SynthesisResult::modes, -1 when unpaired
  int test_mode = 0;        // index into the test model's modes
  double synthesis_hz = 0;
  double test_hz = 0;
  double error_percent = 0;  // 100 (synthesis - test) / test
  double mac = 0;            // over the DOFs both share
  std::string name;          // the test mode's name
};

struct SynthesisResult {
  std::vector<SynthesisDof> dofs;
  std::vector<ModalCoordinate> coordinates;
  std::vector<SynthesizedMode> modes;  // ascending frequency
  std::vector<ComponentReport> components;
  std::vector<ComparisonRow> comparison;  // filled by compare_with_test
  std::vector<std::string> warnings;      // ill-conditioned fits, large residuals, ...
  // Largest |λ| of a mode reported with frequency 0 because its eigenvalue was slightly
  // negative (rounding in a structure with rigid-body freedom), rad²/s².
  double clipped_negative_eigenvalue = 0;
  // True when residual flexibility entered the joints (some component had one and
  // options.use_residual_flexibility).
  bool residual_flexibility_applied = false;
};

// The assembly's matrices before joints are added, with every joint end's DOFs in modal
// coordinates: what repeated solves with changed joint stiffness (identification) reuse.
struct PreparedSynthesis {
  std::vector<Component> components;  // as given
  std::vector<Joint> joints;          // as given
  std::vector<SynthesisDof> dofs;
  std::vector<ModalCoordinate> coordinates;
  Eigen::VectorXd modal_mass;       // diagonal of M
  Eigen::VectorXd modal_stiffness;  // diagonal of K before joints, ω² m
  // Per joint: 12 × coordinates map from modal coordinates to [u_a; θ_a; u_b; θ_b].
  std::vector<Eigen::MatrixXd> joint_dofs;
  // The components' residual flexibility at every joint end, joints stacked (12 per joint,
  // [u_a θ_a u_b θ_b]): 12·joints square, coupling the ends that lie on one component;
  // empty when no component has a residual flexibility.
  Eigen::MatrixXd joint_residual;
  Eigen::MatrixXd shapes;  // dofs × coordinates: each coordinate's shape at the DOFs
  std::vector<ComponentReport> reports;
  std::vector<std::string> warnings;
};

// Checks the inputs and builds the component matrices and joint maps. Throws
// std::invalid_argument naming the component, joint or mode at fault: duplicate or empty
// names; a joint naming an unknown component; a free component without rigid_body; a mode
// without modal mass (not mass normalised); no measured DOF, DOFs along more than one axis
// or rotational DOFs in a component's modes; a measured node missing from its geometry;
// too few measuring points for any polynomial (with the component named); a joint point
// far outside its component's nodes (options.joint_point_margin); a bad joint (see
// joint_stiffness); a bad residual flexibility (validate_residual_flexibility, naming the
// component). A joint end with no residual point of its component within 1e-6 m gets no
// residual (warning). Options are validated.
PreparedSynthesis prepare_synthesis(const std::vector<Component>& components,
                                    const std::vector<Joint>& joints,
                                    const SynthesisOptions& options = {});

// Assembles K = diag(ω² m) + Σ Φ_jᵀ K_joint Φ_j with the joints given (same names, order
// and ends as prepared; only stiffness may differ) and solves K z = ω² M z (symmetric
// definite, LAPACK dsyevd). With a residual flexibility R (prepared.joint_residual and
// options.use_residual_flexibility) the joints' stacked stiffness K_J is replaced by the
// series combination K_J (I + R K_J)⁻¹ (docs/synthesis.md). Throws std::invalid_argument
// when the joints do not match the prepared ones.
SynthesisResult solve_synthesis(const PreparedSynthesis& prepared, const std::vector<Joint>& joints,
                                const SynthesisOptions& options = {});

// The assembled stiffness solve_synthesis uses (coordinates × coordinates, N/m per
// coordinate unit²): diag(ω² m) plus the joints, in series with the residual flexibility
// when prepared.joint_residual is not empty and options.use_residual_flexibility
// (`residual_applied` says whether it was). Symmetric. Throws as solve_synthesis.
Eigen::MatrixXd assemble_stiffness(const PreparedSynthesis& prepared,
                                   const std::vector<Joint>& joints,
                                   const SynthesisOptions& options = {},
                                   bool* residual_applied = nullptr);

// prepare_synthesis then solve_synthesis with the same joints.
SynthesisResult synthesize(const std::vector<Component>& components,
                           const std::vector<Joint>& joints, const SynthesisOptions& options = {});

// Pairs each test mode with the synthesized mode of highest MAC over the DOFs the test
// and the synthesis share (node and axis; a negative direction flips the sign), greedily by
// descending MAC, each synthesized mode used once; pairs under options.min_pair_mac are
// reported with synthesis_mode -1. Test shapes that are complex use their real part after
// rotation to their best real line. Rows in test-mode order. Appends to `warnings` when
// a test DOF matches no synthesized DOF or a node id is shared by two components. The DOFs
// and the MAC are those of shared_dofs and mac_at_shared_dofs.
// Throws std::invalid_argument when the test and synthesis share no DOF.
std::vector<ComparisonRow> compare_with_test(const SynthesisResult& result,
                                             const modal::ModalModel& test,
                                             const SynthesisOptions& options = {},
                                             std::vector<std::string>* warnings = nullptr);

// The real shape closest to a complex one: Re(e^{-iθ} φ) with θ maximising its norm.
Eigen::VectorXd real_shape(const Eigen::VectorXcd& shape);

// The DOFs a test and a synthesis share: same node and axis; a direction of opposite sign
// flips the synthesized value. A node id held by two components is ambiguous and left out.
// One mapping serves the comparison table, the MAC matrix and the joint identification.
struct SharedDofs {
  std::vector<int> test_rows;        // into test.dofs
  std::vector<int> synthesis_rows;   // into SynthesisResult::dofs
  std::vector<double> signs;         // +1 or -1 per shared DOF
  int unmatched_measured = 0;        // test DOFs nonzero in some mode with no counterpart
  std::vector<int> ambiguous_nodes;  // node ids of more than one component (left out)

  size_t size() const { return test_rows.size(); }
  // The test's modes at the shared DOFs, one column per mode (complex shapes: real_shape).
  Eigen::MatrixXd test_shapes(const modal::ModalModel& test) const;
  // A synthesized shape (at SynthesisResult::dofs) at the shared DOFs, signs applied.
  Eigen::VectorXd synthesis_shape(const Eigen::VectorXd& shape) const;
  // Every synthesized mode at the shared DOFs, one column per mode.
  Eigen::MatrixXd synthesis_shapes(const std::vector<SynthesizedMode>& modes) const;
};

// Throws std::invalid_argument when the test and the synthesis share no DOF.
SharedDofs shared_dofs(const std::vector<SynthesisDof>& dofs, const modal::ModalModel& test);

// A synthesized shape whose amplitude at the shared DOFs is below this fraction of the
// largest one is invisible to the test (an in-plane mode against a lateral test: its
// values there are rounding noise of order 1e-13), and its MAC is 0 with every test mode.
// A mode a real test could see has an amplitude far above any noise floor, >= 1e-3.
inline constexpr double kInvisibleShapeFraction = 1e-6;

// MAC (test modes × synthesized modes) of the columns of `test` and `synthesis` (shapes at
// the same shared DOFs): (aᵀb)² / (aᵀa · bᵀb), 0 for an invisible synthesized column
// (kInvisibleShapeFraction of the largest column norm) or a zero test column.
Eigen::MatrixXd mac_at_shared_dofs(const Eigen::MatrixXd& test, const Eigen::MatrixXd& synthesis);

}  // namespace modalab::core::synthesis
