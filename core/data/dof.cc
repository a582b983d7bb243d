#include "core/data/dof.h"

#include <cctype>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <stdexcept>

namespace modalab::core::data {

Dof parse_dof(const std::string& text, const std::string& field) {
  const auto bad = [&](const std::string& why) {
    return std::invalid_argument(field + " '" + text + "' is not NODE:DIR (" + why +
                                 "; DIR 1..6, X, Y, Z, RX, RY, RZ, optionally signed, e.g. 12:+Z)");
  };
  const size_t colon = text.find(':');
  if (colon == std::string::npos) throw bad("no ':'");
  Dof dof;
  try {
    size_t used = 0;
    const long node = std::stol(text.substr(0, colon), &used);
    if (used != colon || node < 0 || node > 2147483647L) throw bad("bad node number");
    dof.node = int32_t(node);
  } catch (const std::logic_error&) {
    throw bad("bad node number");
  }
  std::string d = text.substr(colon + 1);
  int sign = 1;
  if (!d.empty() && (d[0] == '+' || d[0] == '-')) {
    sign = d[0] == '-' ? -1 : 1;
    d.erase(0, 1);
  }
  for (char& c : d) c = char(std::toupper(static_cast<unsigned char>(c)));
  static const char* names[] = {"X", "Y", "Z", "RX", "RY", "RZ"};
  int dir = 0;
  for (int k = 0; k < 6; ++k)
    if (d == names[k] || d == std::to_string(k + 1)) dir = k + 1;
  if (dir == 0) throw bad("bad direction");
  dof.direction = sign * dir;
  return dof;
}

std::string dof_string(const Dof& dof) {
  static const char* names[] = {"X", "Y", "Z", "RX", "RY", "RZ"};
  const int a = std::abs(dof.direction);
  std::string s = std::to_string(dof.node) + ":";
  if (a >= 1 && a <= 6) return s + (dof.direction < 0 ? "-" : "+") + names[a - 1];
  return s + std::to_string(dof.direction);
}

Dof dof_from_json(const nlohmann::json& j, const std::string& where) {
  for (const char* key : {"node", "direction"})
    if (!j.is_object() || !j.contains(key))
      throw std::invalid_argument(where + ": '" + key + "' is missing");
  const nlohmann::json &n = j["node"], &d = j["direction"];
  if (!n.is_number_integer() || !d.is_number_integer())
    throw std::invalid_argument(where + ": 'node' and 'direction' must be integers");
  return {n.get<int32_t>(), d.get<int32_t>()};
}

nlohmann::json dof_to_json(const Dof& d) { return {{"node", d.node}, {"direction", d.direction}}; }

}  // namespace modalab::core::data
