#include "core/signal/frf_set.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <complex>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>

#include "core/detail/format.h"
#include "core/io/json_matrix.h"

namespace modalab::core::signal {

namespace {
// The FRF type of an ordinate axis: its specific data type (8, 11, 12), or for 0 (unknown)
// and 1 (general), as exporters such as Test.Lab write them, its unit label, which must be
// an SI response per newton: "(1/N)*(m/s²)", "m/s^2/N", "(m/s)/N", "m/N" (² in UTF-8 or
// Latin-1). Values are taken as written, so a label in other units (g/N, in/lbf) is no
// type: it would be read as SI and scale every residue and modal mass wrongly.
std::optional<FrfType> frf_type_of(const io::UffAxis& axis) {
  switch (axis.spec_data_type) {
    case 8:
      return FrfType::kReceptance;
    case 11:
      return FrfType::kMobility;
    case 12:
      return FrfType::kAccelerance;
    case 0:
    case 1:
      break;
    default:
      return std::nullopt;
  }
  std::string u;
  for (size_t k = 0; k < axis.unit_label.size(); ++k) {
    const unsigned char c = static_cast<unsigned char>(axis.unit_label[k]);
    if (c == 0xc2 && k + 1 < axis.unit_label.size() &&
        static_cast<unsigned char>(axis.unit_label[k + 1]) == 0xb2) {
      u += '2';
      ++k;
    } else if (c == 0xb2) {
      u += '2';
    } else if (c != ' ' && c != '^' && c != '(' && c != ')') {
      u += char(std::tolower(c));
    }
  }
  bool per_newton = false;
  if (u.rfind("1/n*", 0) == 0) {
    u.erase(0, 4);
    per_newton = true;
  }
  for (const std::string p : {"*1/n", "/n"})
    if (!per_newton && u.size() > p.size() && u.compare(u.size() - p.size(), p.size(), p) == 0) {
      u.erase(u.size() - p.size());
      per_newton = true;
    }
  if (!per_newton) return std::nullopt;
  if (u == "m/s2") return FrfType::kAccelerance;
  if (u == "m/s") return FrfType::kMobility;
  if (u == "m") return FrfType::kReceptance;
  return std::nullopt;
}
}  // namespace

FrfSet frf_set_from_uff(const io::UffFile& uff, const std::filesystem::path& file_for_errors) {
  const std::string file = file_for_errors.string();
  std::vector<const io::UffFunction*> frfs;
  for (const io::UffFunction& f : uff.functions)
    if (f.function_type == 4) frfs.push_back(&f);
  if (frfs.empty()) {
    std::string types;
    for (const io::UffFunction& f : uff.functions) types += " " + std::to_string(f.function_type);
    throw std::invalid_argument(
        file + ": no FRF (dataset 58 with function type 4)" +
        (types.empty() ? std::string(" and no dataset 58 at all") : "; function types:" + types));
  }
  const auto where = [&](const io::UffFunction& f) {
    return file + ": dataset #" + std::to_string(f.dataset_ordinal) + " (FRF " +
           std::to_string(f.response_node) + ":" + std::to_string(f.response_direction) + " / " +
           std::to_string(f.reference_node) + ":" + std::to_string(f.reference_direction) + ")";
  };
  const io::UffFunction& first = *frfs.front();
  const size_t lines = first.size();
  if (lines < 3) throw std::invalid_argument(where(first) + ": fewer than 3 frequency lines");
  FrfSet out;
  out.frequency_hz.resize(Eigen::Index(lines));
  for (size_t k = 0; k < lines; ++k)
    out.frequency_hz(Eigen::Index(k)) =
        first.even ? first.x_start + double(k) * first.dx : first.x.at(k);
  const std::optional<FrfType> type = frf_type_of(first.ordinate);
  if (!type)
    throw std::invalid_argument(
        where(first) + ": ordinate specific data type (record 9) " +
        std::to_string(first.ordinate.spec_data_type) +
        (first.ordinate.spec_data_type == 0 || first.ordinate.spec_data_type == 1
             ? " (unknown/general) with unit label '" + first.ordinate.unit_label +
                   "', which is no SI displacement, velocity or acceleration per newton (m/N, "
                   "(m/s)/N, (m/s^2)/N; the values are read as SI)"
             : " is not displacement (8), velocity (11) or acceleration (12)"));
  out.type = *type;
  auto index_of = [](std::vector<data::Dof>& v, data::Dof d) {
    for (size_t k = 0; k < v.size(); ++k)
      if (v[k] == d) return k;
    v.push_back(d);
    return v.size() - 1;
  };
  std::vector<std::pair<size_t, size_t>> pairs;
  for (const io::UffFunction* f : frfs) {
    if (!f->is_complex())
      throw std::invalid_argument(where(*f) + ": real ordinates; an FRF must be complex");
    if (f->size() != lines)
      throw std::invalid_argument(where(*f) + ": " + std::to_string(f->size()) +
                                  " lines, the first FRF has " + std::to_string(lines));
    for (size_t k = 0; k < lines; ++k) {
      const double x = f->even ? f->x_start + double(k) * f->dx : f->x.at(k);
      const double ref = out.frequency_hz(Eigen::Index(k));
      if (std::abs(x - ref) >
          1e-9 * std::max(std::abs(ref), std::abs(out.frequency_hz(Eigen::Index(lines - 1)))))
        throw std::invalid_argument(where(*f) +
                                    ": frequency grid differs from the first FRF's at line " +
                                    std::to_string(k + 1) + " (" + detail::number(x) + " vs " +
                                    detail::number(ref) + " Hz)");
    }
    if (f->ordinate.spec_data_type != first.ordinate.spec_data_type)
      throw std::invalid_argument(
          where(*f) + ": ordinate type " + std::to_string(f->ordinate.spec_data_type) +
          " differs from the first FRF's " + std::to_string(first.ordinate.spec_data_type));
    if (frf_type_of(f->ordinate) != type)
      throw std::invalid_argument(where(*f) + ": unit label '" + f->ordinate.unit_label +
                                  "' is another response quantity than the first FRF's '" +
                                  first.ordinate.unit_label + "'");
    const size_t o = index_of(out.outputs, {f->response_node, f->response_direction});
    const size_t i = index_of(out.inputs, {f->reference_node, f->reference_direction});
    for (const auto& p : pairs)
      if (p == std::make_pair(o, i))
        throw std::invalid_argument(where(*f) + ": this response/reference pair appears twice");
    pairs.emplace_back(o, i);
  }
  for (Eigen::Index k = 1; k < out.frequency_hz.size(); ++k)
    if (!(out.frequency_hz(k) > out.frequency_hz(k - 1)))
      throw std::invalid_argument(where(first) + ": frequencies are not ascending at line " +
                                  std::to_string(k + 1));
  const size_t no = out.outputs.size(), ni = out.inputs.size();
  if (pairs.size() != no * ni) {
    for (size_t i = 0; i < ni; ++i)
      for (size_t o = 0; o < no; ++o)
        if (std::find(pairs.begin(), pairs.end(), std::make_pair(o, i)) == pairs.end())
          throw std::invalid_argument(file + ": the FRF matrix is incomplete: no FRF of response " +
                                      data::dof_string(out.outputs[o]) + " to reference " +
                                      data::dof_string(out.inputs[i]));
  }
  out.data.resize(Eigen::Index(lines), Eigen::Index(no * ni));
  for (size_t c = 0; c < frfs.size(); ++c) {
    const io::UffFunction& f = *frfs[c];
    const Eigen::Index col =
        out.column(Eigen::Index(pairs[c].first), Eigen::Index(pairs[c].second));
    for (size_t k = 0; k < lines; ++k) {
      const std::complex<double> v(f.re[k], f.im[k]);
      if (!std::isfinite(v.real()) || !std::isfinite(v.imag()))
        throw std::invalid_argument(where(f) + ": value at line " + std::to_string(k + 1) +
                                    " is not finite");
      out.data(Eigen::Index(k), col) = v;
    }
  }
  return out;
}

nlohmann::json frf_set_to_json(const FrfSet& frfs) {
  nlohmann::json outs = nlohmann::json::array(), ins = nlohmann::json::array(),
                 re = nlohmann::json::array(), im = nlohmann::json::array();
  for (const auto& d : frfs.outputs) outs.push_back(data::dof_to_json(d));
  for (const auto& d : frfs.inputs) ins.push_back(data::dof_to_json(d));
  for (Eigen::Index c = 0; c < frfs.data.cols(); ++c) {
    std::vector<double> r(size_t(frfs.lines())), i(size_t(frfs.lines()));
    for (Eigen::Index k = 0; k < frfs.lines(); ++k)
      r[size_t(k)] = frfs.data(k, c).real(), i[size_t(k)] = frfs.data(k, c).imag();
    re.push_back(r);
    im.push_back(i);
  }
  const char* type = frfs.type == FrfType::kReceptance ? "receptance"
                     : frfs.type == FrfType::kMobility ? "mobility"
                                                       : "accelerance";
  return {{"type", type},
          {"frequency_hz",
           std::vector<double>(frfs.frequency_hz.data(), frfs.frequency_hz.data() + frfs.lines())},
          {"outputs", outs},
          {"inputs", ins},
          {"re", re},
          {"im", im}};
}

FrfSet frf_set_from_json(const nlohmann::json& j, const std::string& where) {
  FrfSet s;
  const nlohmann::json& type = io::json_member(j, "type", where);
  const std::string t = type.is_string() ? type.get<std::string>() : "";
  if (t == "receptance")
    s.type = FrfType::kReceptance;
  else if (t == "mobility")
    s.type = FrfType::kMobility;
  else if (t == "accelerance")
    s.type = FrfType::kAccelerance;
  else
    throw std::invalid_argument(where + ": 'type' must be receptance, mobility or accelerance");
  const std::vector<double> f =
      io::json_numbers(io::json_member(j, "frequency_hz", where), where + ": frequency_hz");
  s.frequency_hz = Eigen::Map<const Eigen::VectorXd>(f.data(), Eigen::Index(f.size()));
  for (const char* key : {"outputs", "inputs"}) {
    const nlohmann::json& v = io::json_member(j, key, where);
    if (!v.is_array() || v.empty())
      throw std::invalid_argument(where + ": '" + key + "' must be a non-empty array");
    for (size_t k = 0; k < v.size(); ++k)
      (std::string(key) == "outputs" ? s.outputs : s.inputs)
          .push_back(data::dof_from_json(v[k], where + ": " + key + "[" + std::to_string(k) + "]"));
  }
  const nlohmann::json &re = io::json_member(j, "re", where), &im = io::json_member(j, "im", where);
  const size_t cols = s.outputs.size() * s.inputs.size();
  if (!re.is_array() || !im.is_array() || re.size() != cols || im.size() != cols)
    throw std::invalid_argument(where + ": 're' and 'im' need " + std::to_string(cols) +
                                " columns (outputs x inputs)");
  s.data.resize(Eigen::Index(f.size()), Eigen::Index(cols));
  for (size_t c = 0; c < cols; ++c) {
    const std::vector<double> r =
        io::json_numbers(re[c], where + ": re[" + std::to_string(c) + "]");
    const std::vector<double> i =
        io::json_numbers(im[c], where + ": im[" + std::to_string(c) + "]");
    for (const auto& [v, key] : {std::pair{&r, "re"}, std::pair{&i, "im"}})
      if (v->size() != f.size())
        throw std::invalid_argument(where + ": " + key + "[" + std::to_string(c) + "] has " +
                                    std::to_string(v->size()) + " lines, the grid " +
                                    std::to_string(f.size()));
    for (size_t k = 0; k < f.size(); ++k) s.data(Eigen::Index(k), Eigen::Index(c)) = {r[k], i[k]};
  }
  return s;
}

}  // namespace modalab::core::signal
