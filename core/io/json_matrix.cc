#include "core/io/json_matrix.h"

#include <stdexcept>

namespace modalab::core::io {
namespace {
using json = nlohmann::json;
[[noreturn]] void fail(const std::string& where, const std::string& what) {
  throw std::invalid_argument(where + ": " + what);
}
}  // namespace

Eigen::MatrixXd matrix_from_json(const nlohmann::json& j, const std::string& where,
                                 const char* name) {
  if (!j.contains(name))
    fail(where, std::string("needs a matrix \"") + name + "\" (a list of rows)");
  const json& m = j[name];
  if (!m.is_array()) fail(where, std::string("\"") + name + "\" must be an array of rows");
  const size_t rows = m.size(), cols = rows ? (m[0].is_array() ? m[0].size() : 0) : 0;
  Eigen::MatrixXd M(static_cast<Eigen::Index>(rows), static_cast<Eigen::Index>(cols));
  for (size_t i = 0; i < rows; ++i) {
    if (!m[i].is_array() || m[i].size() != cols)
      fail(where, std::string("\"") + name + "\" row " + std::to_string(i) + " has " +
                      std::to_string(m[i].is_array() ? m[i].size() : 0) + " entries, row 0 has " +
                      std::to_string(cols));
    for (size_t k = 0; k < cols; ++k) {
      if (!m[i][k].is_number())
        fail(where, std::string("\"") + name + "\"[" + std::to_string(i) + "][" +
                        std::to_string(k) + "] is not a number");
      M(Eigen::Index(i), Eigen::Index(k)) = m[i][k].get<double>();
    }
  }
  return M;
}

nlohmann::ordered_json matrix_to_json(const Eigen::MatrixXd& M) {
  nlohmann::ordered_json rows = nlohmann::ordered_json::array();
  for (Eigen::Index i = 0; i < M.rows(); ++i) {
    nlohmann::ordered_json row = nlohmann::ordered_json::array();
    for (Eigen::Index k = 0; k < M.cols(); ++k) row.push_back(M(i, k));
    rows.push_back(std::move(row));
  }
  return rows;
}

const nlohmann::json& json_member(const nlohmann::json& j, const char* key,
                                  const std::string& where) {
  if (!j.is_object() || !j.contains(key))
    throw std::invalid_argument(where + ": '" + key + "' is missing");
  return j[key];
}
double json_number(const nlohmann::json& j, const char* key, const std::string& where) {
  const nlohmann::json& v = json_member(j, key, where);
  if (!v.is_number()) throw std::invalid_argument(where + ": '" + key + "' is not a number");
  return v.get<double>();
}
std::vector<double> json_numbers(const nlohmann::json& v, const std::string& where) {
  if (!v.is_array()) throw std::invalid_argument(where + " is not an array of numbers");
  std::vector<double> out;
  for (size_t k = 0; k < v.size(); ++k) {
    if (!v[k].is_number())
      throw std::invalid_argument(where + "[" + std::to_string(k) + "] is not a number");
    out.push_back(v[k].get<double>());
  }
  return out;
}

}  // namespace modalab::core::io
