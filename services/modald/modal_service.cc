#include "services/modald/modal_service.h"

#include <spdlog/spdlog.h>

#include <filesystem>
#include <mutex>

#include "services/common/rpc.h"
#include "services/common/run_reader.h"
#include "storage/sqlite_store.h"

namespace modalab::services {
using json = nlohmann::json;
namespace modal = core::modal;

core::modal::FitOptions fit_options_from_json(const json& b) {
  modal::FitOptions o;
  auto get = [&](const char* key, auto& into) {
    if (!b.contains(key) || b[key].is_null()) return;
    try {
      b[key].get_to(into);
    } catch (const json::exception&) {
      throw std::invalid_argument(std::string("fit request: '") + key + "' has the wrong type (" +
                                  b[key].dump() + ")");
    }
  };
  std::string method = "polymax";
  get("method", method);
  o.method = modal::fit_method_from_string(method);
  std::vector<double> band;
  get("band_hz", band);
  if (!band.empty()) {
    if (band.size() != 2) throw std::invalid_argument("fit request: 'band_hz' must be [F1, F2]");
    o.band_hz = {band[0], band[1]};
  }
  std::vector<int> orders;
  get("orders", orders);
  if (!orders.empty()) {
    if (orders.size() != 2) throw std::invalid_argument("fit request: 'orders' must be [N1, N2]");
    o.min_order = orders[0];
    o.max_order = orders[1];
  }
  get("channels", o.channels);
  get("start_s", o.start_s);
  get("duration_s", o.duration_s);
  get("segment_length", o.segment_length);
  get("block_rows", o.block_rows);
  get("frequencies_hz", o.frequencies_hz);
  get("test_kind", o.test_kind);
  o.validate();
  return o;
}

json fit_request(core::io::SampleSource& samples, const modal::FitOptions& options,
                 const std::string& run, bool include_frfs, const modal::FitProgress& progress) {
  const modal::FitResult r = modal::fit_modes(samples, options, run, progress);
  json out = modal::fit_result_json(r, include_frfs);
  if (!run.empty()) out["run_id"] = run;
  return out;
}

struct ModalService::State {
  State(Participant& p, const ModalServiceOptions& o) : runs(p, o) {}
  AnalysisRunSource runs;  // runs read from its store or the ingest service; results stored
};

ModalService::ModalService(Participant& p, const ModalServiceOptions& o)
    : state_(std::make_unique<State>(p, o)) {
  server_ = std::make_unique<RequestServer>(
      p, "modal",
      [this](RequestContext& ctx) {
        const auto& req = ctx.request();
        if (req.kind() != "fit")
          throw std::invalid_argument("modal: unknown request kind '" + req.kind() + "' (fit)");
        json body = json::parse(req.body_json(), nullptr, false);
        if (body.is_discarded() || !body.is_object())
          throw std::invalid_argument("fit request: the body is not a JSON object");
        const std::string run = body.value("run_id", "");
        if (run.empty()) throw std::invalid_argument("fit request: 'run_id' is missing");
        const modal::FitOptions options = fit_options_from_json(body);
        ctx.progress(0, "finding run " + run);
        // Streamed piece by piece from the store or the ingest shard: a run larger than this
        // host's memory fits too.
        const auto samples = state_->runs.open(run);
        json result = fit_request(*samples, options, run, body.value("include_frfs", false),
                                  [&](double f, const std::string& stage) {
                                    ctx.progress(float(0.05 + 0.9 * f), stage);
                                  });
        storage::StoredResult stored;
        stored.kind = "fit";
        stored.source = "run:" + run;
        json kept = result;
        kept.erase("frfs");  // the FRFs are a plot's input, not the result
        stored.json = kept.dump();
        result["result_id"] = state_->runs.store().put_result(stored);
        spdlog::info("{}: {} fit of run {}: {} modes, stored as {}", req.request_id(),
                     body.value("method", "polymax"), run, result["modes"].size(),
                     result["result_id"].get<std::string>());
        HandlerResult hr;
        hr.result_json = result.dump();
        return hr;
      },
      ServeMode::kOneInstance);
}

ModalService::~ModalService() = default;
uint64_t ModalService::served() const { return server_->served(); }
std::string ModalService::status_json() const { return server_->status_json(); }

}  // namespace modalab::services
