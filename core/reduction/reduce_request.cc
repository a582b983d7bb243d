#include "core/reduction/reduce_request.h"

#include <nlohmann/json.hpp>

#include "core/modal/modal_model.h"
#include "core/reduction/channel_dynamics.h"
#include "core/signal/frf_set.h"

namespace modalab::core::reduction {

void ReduceRequest::validate() const {
  if (model_json.empty() && model_file.empty() && modes_json.empty() && frfs_json.empty() &&
      fit_result.empty())
    throw std::invalid_argument("no model given (MODEL)");
  reduction_options(*this);
}

ReductionOptions reduction_options(const ReduceRequest& q) {
  ReductionOptions o;
  o.order = q.order;
  o.tolerance = q.tolerance;
  o.include_response = q.include_response;
  o.response_points = q.response_points;
  o.validate();
  o.method = reduction_method_from_string(q.method);
  o.actuator = q.actuator;
  o.sensor = q.sensor;
  o.output = output_quantity_from_string(q.output);
  o.band_hz = {q.band_hz[0], q.band_hz[1]};
  if (!q.actuator_model_json.empty())
    o.actuator_model = channel_dynamics_from_json(q.actuator_model_json, q.actuator_model_name);
  if (!q.sensor_model_json.empty())
    o.sensor_model = channel_dynamics_from_json(q.sensor_model_json, q.sensor_model_name);
  return o;
}

ReductionInput reduction_input(const ReduceRequest& q, const std::string& where) {
  if (!q.fit_result.empty() && q.modes_json.empty())
    throw std::invalid_argument(where + ": a stored result (" + q.fit_result +
                                ") is read by modalab-reduced from its "
                                "store; send the request with --remote");
  ReductionInput in;
  if (!q.frfs_json.empty()) {
    in.kind = ReductionInput::Kind::kFrfs;
    in.name = q.frfs_source.empty() ? "frfs" : q.frfs_source;
    in.frfs = core::signal::frf_set_from_json(nlohmann::json::parse(q.frfs_json), in.name);
  } else if (!q.modes_json.empty()) {
    in.kind = ReductionInput::Kind::kModes;
    in.name = q.modes_source.empty() ? "modes" : q.modes_source;
    in.modes = core::modal::modal_model_from_json(nlohmann::json::parse(q.modes_json), in.name);
    in.fit_result = q.fit_result;
  } else if (!q.model_json.empty()) {
    in.kind = ReductionInput::Kind::kStateSpace;
    in.name = where;
    in.system = state_space_from_json_text(q.model_json, where);
  } else {
    in = read_reduction_input(q.model_file);
  }
  return in;
}

nlohmann::json reduce_request_body(const ReduceRequest& q) {
  using json = nlohmann::json;
  json b;
  auto object = [](const std::string& text, const std::string& name) {
    json j = json::parse(text, nullptr, false);
    if (j.is_discarded()) throw std::invalid_argument(name + ": not JSON");
    return j;
  };
  if (!q.model_json.empty()) b["model"] = object(q.model_json, "the model");
  if (!q.modes_json.empty())
    b["modes"] = object(q.modes_json, q.modes_source), b["modes_source"] = q.modes_source;
  if (!q.frfs_json.empty())
    b["frfs"] = object(q.frfs_json, q.frfs_source), b["frfs_source"] = q.frfs_source;
  if (!q.fit_result.empty()) b["fit"] = q.fit_result;
  b["order"] = q.order;
  b["tolerance"] = q.tolerance;
  b["method"] = q.method;
  b["include_response"] = q.include_response;
  b["response_points"] = q.response_points;
  if (!q.actuator.empty()) b["actuator"] = q.actuator;
  if (!q.sensor.empty()) b["sensor"] = q.sensor;
  b["output"] = q.output;
  b["band_hz"] = {q.band_hz[0], q.band_hz[1]};
  if (!q.actuator_model_json.empty())
    b["actuator_model"] = object(q.actuator_model_json, q.actuator_model_name),
    b["actuator_model_name"] = q.actuator_model_name;
  if (!q.sensor_model_json.empty())
    b["sensor_model"] = object(q.sensor_model_json, q.sensor_model_name),
    b["sensor_model_name"] = q.sensor_model_name;
  return b;
}

ReduceRequest reduce_request_from_body(const nlohmann::json& b, const std::string& where) {
  using json = nlohmann::json;
  if (!b.is_object()) throw std::invalid_argument(where + ": the body is not a JSON object");
  // "fit" beside "modes": the modes of that stored fit, carried by the client that found it
  // in another host's store (services/common/result_finder.h).
  const int given = int(b.contains("model")) + int(b.contains("modes")) + int(b.contains("frfs")) +
                    int(b.contains("fit") && !b.contains("modes"));
  if (given != 1)
    throw std::invalid_argument(
        where +
        ": needs exactly one of \"model\" (state-space JSON), \"modes\", \"frfs\" or "
        "\"fit\" (a stored result id)");
  ReduceRequest q;
  auto get = [&](const char* key, auto& dst) {
    if (!b.contains(key)) return;
    try {
      dst = b[key].get<std::decay_t<decltype(dst)>>();
    } catch (const json::exception&) {
      throw std::invalid_argument(where + ": '" + key + "' has the wrong type");
    }
  };
  if (b.contains("model")) q.model_json = b["model"].dump();
  if (b.contains("modes")) q.modes_json = b["modes"].dump(), q.modes_source = "modes";
  if (b.contains("frfs")) q.frfs_json = b["frfs"].dump(), q.frfs_source = "frfs";
  get("modes_source", q.modes_source);
  get("frfs_source", q.frfs_source);
  get("fit", q.fit_result);
  get("order", q.order);
  get("tolerance", q.tolerance);
  get("method", q.method);
  get("include_response", q.include_response);
  get("response_points", q.response_points);
  get("actuator", q.actuator);
  get("sensor", q.sensor);
  get("output", q.output);
  if (b.contains("band_hz")) {
    std::vector<double> band;
    get("band_hz", band);
    if (band.size() != 2) throw std::invalid_argument(where + ": 'band_hz' must be [F1, F2]");
    q.band_hz[0] = band[0], q.band_hz[1] = band[1];
  }
  if (b.contains("actuator_model")) q.actuator_model_json = b["actuator_model"].dump();
  if (b.contains("sensor_model")) q.sensor_model_json = b["sensor_model"].dump();
  get("actuator_model_name", q.actuator_model_name);
  get("sensor_model_name", q.sensor_model_name);
  return q;
}

std::string reduce_model(const ReduceRequest& q, const std::string& where) {
  q.validate();
  const ReductionOptions options = reduction_options(q);
  return reduction_report_json(reduce(reduction_input(q, where), options)).dump();
}

}  // namespace modalab::core::reduction
