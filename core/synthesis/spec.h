// The synthesis spec of CONTRACT.md ("Synthesis spec (JSON)") and the `synth` JSON result.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/modal/modal_model.h"
#include "core/synthesis/joint_stiffness_identification.h"
#include "core/synthesis/synthesis.h"

namespace modalab::core::synthesis {

struct SynthesisSpec {
  std::vector<Component> components;
  std::vector<Joint> joints;
  std::optional<modal::ModalModel> test;  // the "test" file's modes, when named
  std::filesystem::path test_file;
  // "identify": the joint stiffness factors to identify from the test (journal note 1:
  // the joints' stiffness "may be experimentally determined"); empty: none.
  std::vector<JointParameter> identify;
};

// Parses the JSON text of a synthesis spec and reads the UFF files it names (relative
// paths against `base_dir`). `where` names the source in messages (a file name).
// Accepted beyond CONTRACT.md: "rigid_body": {"motions": ["tx", ..., "rz"]} (default all
// six), "geometry" may be omitted when the "modes" file also holds the nodes, and per
// component "residual_flexibility": {"points": [[x, y, z], ...], "matrix": 6p × 6p rows
// | "blocks": [6 × 6 per point]} (docs/formats.md; m/N, rad/N, rad/(N·m), global
// [ux uy uz rx ry rz] per point).
// Throws std::invalid_argument naming the component or joint and the key at fault: not
// JSON or not an object; no components; a missing name, boundary not
// "constrained"|"free", polynomial_order not 1..6, a free component without rigid_body, a
// non-numeric or wrong-sized mass/center/inertia/point/y_axis, a joint without "a"/"b",
// with both or neither of "beam" and "springs", or a missing or negative stiffness; a file
// that does not read (the UFF error's message, prefixed with the component); a modes file
// without datasets 55. Content checks that need the modes (modal mass, too few points,
// joint points far from the nodes) are prepare_synthesis's. A residual_flexibility with
// missing or non-numeric points, the wrong number of rows or columns, both or neither of
// "matrix" and "blocks", or a matrix that is not symmetric positive semi-definite is an
// error naming the component. "identify": [{"joints": ["J1", ...], "quantity": "EIy" (the
// quantities of JointParameter), "label"?}, ...] needs a "test"; an entry that is not an
// object, names no joint or an unknown one, or an unknown quantity is an error naming
// "identify[i]".
SynthesisSpec parse_synthesis_spec(const std::string& json_text,
                                   const std::filesystem::path& base_dir, const std::string& where);

// Reads `spec_file` and parses it with its folder as base. Throws std::invalid_argument as
// parse_synthesis_spec, and when the file cannot be read.
SynthesisSpec read_synthesis_spec(const std::filesystem::path& spec_file);

// The `synth` JSON of CONTRACT.md: {"modes": [{"frequency_hz", "shape": [{"component",
// "node", "direction", "re", "im"}]}], "comparison": [{"synthesis_hz", "test_hz",
// "error_percent", "mac", "name", "synthesis_mode", "test_mode"}] (when compared),
// "components": [{"name", "boundary", "elastic_modes", "rigid_modes", "measured_axis",
// "plane": {...}, "fits": [{"joint", "end", "order", "degree_x", "degree_y", "order_reason",
// "condition_number", "max_relative_residual"}], "residual_flexibility"?: {"source",
// "max_translation_m_per_n", "max_rotation_rad_per_nm"}}], "coordinates", "warnings",
// "residual_flexibility_applied"}. Unpaired comparison rows have
// "synthesis_hz": null. Frequencies in Hz.
nlohmann::json synthesis_result_to_json(const SynthesisResult& result);

}  // namespace modalab::core::synthesis
