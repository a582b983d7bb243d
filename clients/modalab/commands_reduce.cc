// modalab reduce MODEL: Hankel singular values, component costs, the note's test-data
// indices and a reduced model, in this process or by modalab-reduced (--remote).
#include <spdlog/spdlog.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "clients/modalab/commands.h"
#include "services/common/dds.h"
#include "services/common/process.h"
#include "services/common/rpc.h"
#include "services/reduced/reduction_service.h"

namespace modalab::clients {
using nlohmann::json;
using namespace services;

namespace {
void print_reduction(const json& r) {
  std::printf("Model: %d states, %d inputs, %d outputs; method %s\n", r["states"].get<int>(),
              r["inputs"].get<int>(), r["outputs"].get<int>(), r["method"].get<std::string>().c_str());
  const auto& hsv = r["hankel_singular_values"];
  const auto& res = r["resonance_indices"];
  std::printf("\nHankel singular values, exact (square-root method), %zu stable states:\n", hsv.size());
  for (size_t i = 0; i < hsv.size(); ++i)
    std::printf("%s%11.5g%s", i % 7 == 0 ? "  " : " ", hsv[i].get<double>(),
                (i % 7 == 6 || i + 1 == hsv.size()) ? "\n" : "");
  std::printf("\nFrom the resonances, as journal note 3 reads them off test data (one index per\n"
              "mode; gamma = 0.5 |H(jw)| (Eq. 2), cost = gamma sqrt(2 zeta w) (Eq. 4)):\n");
  std::printf("  %4s %10s %9s %14s %14s %14s\n", "MODE", "Hz", "ZETA", "|H(jw)|", "GAMMA", "COST");
  for (size_t i = 0; i < res.size(); ++i)
    std::printf("  %4zu %10.4f %9.5f %14.6g %14.6g %14.6g\n", i + 1, res[i]["frequency_hz"].get<double>(),
                res[i]["damping_ratio"].get<double>(), res[i]["peak_norm"].get<double>(),
                res[i]["hsv"].get<double>(), res[i]["cost"].get<double>());
  if (r["unstable_states_kept"].get<int>() > 0)
    std::printf("  (%d rigid-body/unstable states kept unreduced)\n", r["unstable_states_kept"].get<int>());
  auto show = [](const json& v) { return v.is_null() ? std::string("-") : std::to_string(v.get<double>()); };
  std::printf("\nReduced to %d states: a-priori bound %s, H-infinity error on the grid %s",
              r["order"].get<int>(), show(r["error_bound"]).c_str(), show(r["hinf_error"]).c_str());
  if (!r["hinf_frequency_hz"].is_null()) std::printf(" (at %.4g Hz)", r["hinf_frequency_hz"].get<double>());
  std::printf("\n");
}
}  // namespace

void add_reduce_command(CLI::App& app, CommonFlags& f, std::function<int()>& fn, CLI::App*& sub) {
  sub = app.add_subcommand(
      "reduce", "reduce a state-space model (JSON per CONTRACT.md): Hankel singular values, component\n"
                "costs, the test-data indices of journal note 3, and a truncated model");
  struct Args {
    std::string model;
    ReduceRequest q;
    bool json = false, remote = false;
    double timeout = 60;
  };
  auto a = std::make_shared<Args>();
  sub->add_option("MODEL", a->model, "state-space model JSON file {\"A\", \"B\", \"C\", \"D\"}")->required();
  auto* order = sub->add_option("--order", a->q.order, "states to keep");
  sub->add_option("--tolerance", a->q.tolerance, "keep the fewest states with a-priori H-infinity bound <= E")
      ->excludes(order);
  sub->add_option("--method", a->q.method, "balanced, balancing-free, cost (modal, by component cost) or modal (by HSV)")
      ->check(CLI::IsMember({"balanced", "balancing-free", "cost", "modal"}))
      ->capture_default_str();
  sub->add_flag("--json", a->json, "one JSON document on stdout");
  sub->add_flag("--remote", a->remote, "ask modalab-reduced instead of computing here");
  sub->add_option("--timeout", a->timeout, "seconds of silence from modalab-reduced")->capture_default_str();
  fn = [&f, a] {
    return guarded([&] {
      std::ifstream in(a->model);
      if (!in) throw std::invalid_argument(a->model + ": cannot read the model");
      std::stringstream ss;
      ss << in.rdbuf();
      a->q.model_json = ss.str();
      std::string result;
      if (a->remote) {
        a->q.validate();
        Participant p({f.domain, f.partition, ""});
        RequestClient client(p, "reduce", instance_id("modalab"));
        const auto ms = std::chrono::milliseconds(int64_t(a->timeout * 1000));
        if (!client.wait_for_service(ms))
          throw TimeoutError("no reduction service answered within " + std::to_string(int(a->timeout)) + " s");
        json model = json::parse(a->q.model_json, nullptr, false);
        if (model.is_discarded()) throw std::invalid_argument(a->model + ": not JSON");
        json body{{"model", model}, {"order", a->q.order}, {"tolerance", a->q.tolerance}, {"method", a->q.method}};
        msg::Reply r = client.call("reduce", body.dump(), ms);
        if (r.status() == msg::REPLY_BAD_REQUEST) throw std::invalid_argument(r.message());
        if (r.status() != msg::REPLY_OK) throw std::runtime_error("reduction service: " + r.message());
        result = r.result_json();
      } else {
        result = reduce_model(a->q, a->model);
      }
      const json report = json::parse(result);
      if (a->json) std::cout << report.dump() << std::endl;
      else print_reduction(report);
      return int(kExitOk);
    });
  };
}

}  // namespace modalab::clients
