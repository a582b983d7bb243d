#include "services/modald/modal_service.h"

#include <spdlog/spdlog.h>

#include <filesystem>
#include <mutex>
#include <set>

#include "core/modal/fit.h"
#include "services/common/process.h"
#include "services/common/result_finder.h"
#include "services/common/rpc.h"
#include "services/common/run_reader.h"
#include "storage/sqlite_store.h"

namespace modalab::services {
using json = nlohmann::json;
namespace modal = core::modal;

struct ModalService::State {
  State(Participant& p, const ModalServiceOptions& o)
      : runs(p, o), store(std::filesystem::absolute(o.store).string()) {}
  AnalysisRunSource runs;  // runs read from its store or the ingest service; results stored
  // The store file for the lookups, as an absolute path: the name a user picks it by
  // (fit:N@STORE).
  std::string store;
};

ModalService::ModalService(Participant& p, const ModalServiceOptions& o)
    : state_(std::make_unique<State>(p, o)) {
  server_ = std::make_unique<RequestServer>(
      p, std::string(kService),
      [this, &p](RequestContext& ctx) {
        const auto& req = ctx.request();
        if (req.kind() == kReadResultKind) {
          const Shard here{p.options().partition, ctx.instance(), host_name(), state_->store};
          return HandlerResult{read_result_reply(state_->store, req.body_json(), here), "ok"};
        }
        if (req.kind() != "fit")
          throw std::invalid_argument("modal: unknown request kind '" + req.kind() +
                                      "' (fit, read_result)");
        json body = json::parse(req.body_json(), nullptr, false);
        if (body.is_discarded() || !body.is_object())
          throw std::invalid_argument("fit request: the body is not a JSON object");
        const std::string run = body.value("run_id", "");
        if (run.empty()) throw std::invalid_argument("fit request: 'run_id' is missing");
        const modal::FitOptions options = modal::fit_options_from_json(body);
        ctx.progress(0, "finding run " + run);
        // Streamed piece by piece from the store or the ingest shard: a run larger than this
        // host's memory fits too.
        const auto samples = state_->runs.open(run);
        json result =
            modal::fit_result_json(modal::fit_modes(*samples, options, run,
                                                    [&](double f, const std::string& stage) {
                                                      ctx.progress(float(0.05 + 0.9 * f), stage);
                                                    }),
                                   body.value("include_frfs", false), run);
        storage::StoredResult stored;
        stored.kind = "fit";
        stored.source = "run:" + run;
        json kept = result;
        kept.erase("frfs");  // the FRFs are a plot's input, not the result
        stored.json = kept.dump();
        stored.request_id = req.request_id();  // taken over: stored once
        state_->runs.store_result(stored, result);
        spdlog::info("{}: {} fit of run {}: {} modes, stored as {}", req.request_id(),
                     body.value("method", "polymax"), run, result["modes"].size(),
                     result["result_id"].get<std::string>());
        HandlerResult hr;
        hr.result_json = result.dump();
        return hr;
      },
      ServeMode::kOneInstance, std::set<std::string>{kReadResultKind});
}

ModalService::~ModalService() = default;
uint64_t ModalService::served() const { return server_->served(); }
std::string ModalService::status_json() const { return server_->status_json(); }

}  // namespace modalab::services
