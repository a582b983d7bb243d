// Values read from JSON with errors that name the key. A dense matrix from JSON rows ([[...],
// [...]]), as the rig file, the servo spec and the state-space model JSON of CONTRACT.md write it.
#pragma once

#include <Eigen/Dense>
#include <cmath>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace modalab::core::io {

// Throws std::invalid_argument "<where>: ..." naming the key, the row or the entry at
// fault: a missing key, rows of unequal length, a non-number.
Eigen::MatrixXd matrix_from_json(const nlohmann::json& object, const std::string& where,
                                 const char* key);

// The member `key` of object `j`; throws std::invalid_argument "<where>: 'key' is missing".
const nlohmann::json& json_member(const nlohmann::json& j, const char* key,
                                  const std::string& where);
// The number `key` of object `j`; throws "<where>: 'key' is missing" / "... is not a number".
double json_number(const nlohmann::json& j, const char* key, const std::string& where);
// An array of numbers; throws "<where> is not an array of numbers" / "<where>[k] is not a number".
std::vector<double> json_numbers(const nlohmann::json& v, const std::string& where);

// v as a JSON number, or null when it is NaN or infinite (JSON has neither: a rise time
// that never came, a cost of an unstable mode).
template <class Json = nlohmann::json>
Json finite_or_null(double v) {
  return std::isfinite(v) ? Json(v) : Json(nullptr);
}

// Complex values (eigenvalues, 1/s) as JSON: [{"re", "im"}, ...].
template <class Json = nlohmann::json>
Json complex_values_json(const Eigen::VectorXcd& v) {
  Json a = Json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i)
    a.push_back({{"re", v(i).real()}, {"im", v(i).imag()}});
  return a;
}

// The rows of M as JSON ([[...], [...]]), the inverse of matrix_from_json.
nlohmann::ordered_json matrix_to_json(const Eigen::MatrixXd& M);

}  // namespace modalab::core::io
