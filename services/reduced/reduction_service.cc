// modalab-reduced: a reduce request parsed once (core/reduction/reduce_request.h) and answered
// by core::reduction::reduce; a stored fit's modes read from the service's store.
#include "services/reduced/reduction_service.h"

#include <spdlog/spdlog.h>

#include <nlohmann/json.hpp>

#include "core/reduction/reduce_request.h"
#include "services/common/rpc.h"
#include "storage/sqlite_store.h"

namespace modalab::services {
namespace red = core::reduction;

namespace {
// The stored fit `id` of the service's store as the `fit` JSON text. Throws
// std::invalid_argument naming the id: no store, an unknown id, a result of another kind.
std::string stored_fit(const std::string& store_file, const std::string& id) {
  if (store_file.empty())
    throw std::invalid_argument(id + ": modalab-reduced was started without --store");
  std::unique_ptr<storage::Store> st;
  try {
    st = storage::open_sqlite_store_read_only(store_file);
  } catch (const storage::StoreError& e) {
    throw std::invalid_argument(id +
                                ": cannot read modalab-reduced's store: " + std::string(e.what()));
  }
  const auto r = st->find_result(id);
  if (!r) {
    std::string some;
    const auto fits = st->list_results("fit");
    for (size_t k = 0; k < fits.size() && k < 8; ++k) some += (k ? ", " : "") + fits[k].result_id;
    throw std::invalid_argument(
        "result '" + id + "' is not in the store " + store_file + " (fit results: " +
        (some.empty() ? std::string("none") : some + (fits.size() > 8 ? ", ..." : "")) + ")");
  }
  if (r->kind != "fit")
    throw std::invalid_argument("result '" + id + "' is a '" + r->kind +
                                "' result, not a fit (modal modes)");
  return r->json;
}
}  // namespace

ReductionService::ReductionService(Participant& p, const ReductionServiceOptions& options) {
  server_ = std::make_unique<RequestServer>(
      p, "reduce",
      [store = options.store](RequestContext& ctx) {
        const auto& req = ctx.request();
        if (req.kind() != "reduce")
          throw std::invalid_argument("reduce: unknown request kind '" + req.kind() + "' (reduce)");
        const std::string where = "reduce request " + req.request_id();
        const nlohmann::json body = nlohmann::json::parse(req.body_json(), nullptr, false);
        if (body.is_discarded()) throw std::invalid_argument(where + ": the body is not JSON");
        red::ReduceRequest q = red::reduce_request_from_body(body, where);
        if (!q.fit_result.empty() && q.modes_json.empty()) {
          // A stored fit's modes, as for UFF 55 input: "fit-N" (the CLI's fit:N), from this
          // service's store; a client that found it in another store sends its modes.
          q.modes_json = stored_fit(store, q.fit_result);
          q.modes_source = q.fit_result;
        }
        ctx.progress(0, "reducing");
        HandlerResult r;
        r.result_json = red::reduce_model(q, where);
        spdlog::info("served {} from {}", req.request_id(), req.client_id());
        return r;
      },
      ServeMode::kOneInstance);
}

ReductionService::~ReductionService() = default;
uint64_t ReductionService::served() const { return server_->served(); }
std::string ReductionService::status_json() const { return server_->status_json(); }

}  // namespace modalab::services
