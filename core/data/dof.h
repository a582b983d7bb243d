// A measurement degree of freedom: a node and a direction, UFF's convention (1..3 X, Y, Z,
// 4..6 RX, RY, RZ; a negative direction the opposite sense; 0 a scalar). Here, below every
// layer that names DOFs (signal's FRF sets, modal models, synthesis, reduction), so that
// core/signal need not include core/modal for it.
#pragma once

#include <cstdint>
#include <nlohmann/json_fwd.hpp>
#include <string>

namespace modalab::core::data {

struct Dof {
  int32_t node = 0;
  int32_t direction = 0;
  bool operator==(const Dof&) const = default;
};

// A DOF written "NODE:DIR": DIR is 1..6, X, Y, Z, RX, RY, RZ, optionally signed ("-Z",
// "+3"). `field` names the option in errors ("--actuator '12' is not NODE:DIR ...").
// Throws std::invalid_argument.
Dof parse_dof(const std::string& text, const std::string& field);
std::string dof_string(const Dof& dof);  // "12:+Z"; a direction outside 1..6 as its number

// {"node": N, "direction": D} (CONTRACT.md's shapes and FRF sets). Throws
// std::invalid_argument "<where>: ..." for a missing key or a non-integer.
Dof dof_from_json(const nlohmann::json& j, const std::string& where);
nlohmann::json dof_to_json(const Dof& dof);

}  // namespace modalab::core::data
