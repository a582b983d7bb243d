// modalab-synthd: a synth request's body checked and carried to core::synthesis's driver
// (core/synthesis/spec_synthesis.h).
#include "services/synthd/synthesis_service.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "core/synthesis/spec_synthesis.h"
#include "services/common/rpc.h"

namespace modalab::services {
using json = nlohmann::json;
namespace syn = core::synthesis;

SynthesisService::SynthesisService(Participant& p) {
  server_ = std::make_unique<RequestServer>(
      p, "synth",
      [](RequestContext& ctx) {
        const auto& req = ctx.request();
        if (req.kind() != "synth")
          throw std::invalid_argument("synth: unknown request kind '" + req.kind() + "' (synth)");
        const json body = json::parse(req.body_json(), nullptr, false);
        if (body.is_discarded() || !body.is_object() || !body.contains("spec") ||
            !body["spec"].is_object())
          throw std::invalid_argument(
              "synth request needs {\"spec\": {...}, \"base_dir\": \"...\"}");
        if (body.contains("base_dir") && !body["base_dir"].is_string())
          throw std::invalid_argument("synth request: \"base_dir\" is not a string");
        const std::string base = body.value("base_dir", std::string("."));
        const std::string where = body.contains("where") && body["where"].is_string()
                                      ? body["where"].get<std::string>()
                                      : "synth request " + req.request_id();
        HandlerResult r;
        if (body.contains("fbs") && !body["fbs"].is_boolean())
          throw std::invalid_argument("synth request: \"fbs\" is not true or false");
        syn::SpecSynthesisOptions options;
        options.fbs = body.value("fbs", false);
        r.result_json = syn::spec_synthesis_json(
                            syn::synthesize_spec_text(
                                body["spec"].dump(), base, where, options,
                                [&](float f, const std::string& s) { ctx.progress(f, s); }))
                            .dump();
        spdlog::info("served {} from {}", req.request_id(), req.client_id());
        return r;
      },
      ServeMode::kOneInstance);
}

SynthesisService::~SynthesisService() = default;
uint64_t SynthesisService::served() const { return server_->served(); }
std::string SynthesisService::status_json() const { return server_->status_json(); }

}  // namespace modalab::services
