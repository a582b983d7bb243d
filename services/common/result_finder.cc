#include "services/common/result_finder.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <thread>

#include "services/common/dds.h"
#include "services/common/process.h"
#include "services/common/rpc.h"
#include "storage/sqlite_store.h"

namespace modalab::services {
using nlohmann::json;

std::string read_result_reply(const std::string& store, const std::string& body_json,
                              const Shard& here) {
  const json body = json::parse(body_json, nullptr, false);
  if (!body.is_object() || !body.contains("result_id") || !body["result_id"].is_string())
    throw std::invalid_argument("read_result: the body has no \"result_id\" (text)");
  const std::string id = body["result_id"].get<std::string>();
  // Read-only and never created: a lookup must not make an empty store where none was.
  std::unique_ptr<storage::Store> s;
  if (std::filesystem::exists(store)) s = storage::open_sqlite_store_read_only(store);
  const auto r = s ? s->find_result(id) : std::nullopt;
  if (!r) throw std::invalid_argument("no result '" + id + "' in the store " + store);
  return json{{"result_id", r->result_id}, {"kind", r->kind},
              {"source", r->source},       {"created_ns", r->created_ns},
              {"document", r->json},       {"stored_by", shard_to_json(here)}}
      .dump();
}

FoundResult found_result_from_json(const json& j) {
  try {
    FoundResult f;
    f.result_id = j.at("result_id").get<std::string>();
    f.kind = j.at("kind").get<std::string>();
    f.source = j.at("source").get<std::string>();
    f.document = j.at("document").get<std::string>();
    f.created_ns = j.at("created_ns").get<int64_t>();
    f.stored_by = shard_from_json(j.at("stored_by"));
    return f;
  } catch (const json::exception& e) {
    throw std::invalid_argument(std::string("read_result reply: ") + e.what());
  }
}

std::vector<FoundResult> find_result_lab(Participant& p, const std::string& service,
                                         const std::string& result_id, double timeout_s,
                                         size_t* answered) {
  if (answered) *answered = 0;
  auto announced = [&] { return p.announced_in_lab(service); };
  // Nobody to ask is known only once every participant alive has announced itself.
  while (std::chrono::steady_clock::now() < p.discovery_horizon() && !stop_requested())
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  if (announced() == 0) return {};
  const auto owned = RequestClient::for_lab(p, service, instance_id("modalab"));
  std::vector<RequestClient*> clients;
  for (const auto& c : owned) clients.push_back(c.get());
  const auto ms = std::chrono::milliseconds(int64_t(timeout_s * 1000));
  const std::vector<msg::Reply> replies = RequestClient::call_each(
      clients, kReadResultKind, json{{"result_id", result_id}}.dump(), ms,
      std::chrono::milliseconds(100), announced, nullptr, std::chrono::steady_clock::now() + ms);
  if (answered) *answered = replies.size();
  std::vector<FoundResult> out;
  for (const auto& r : replies) {
    if (r.status() == msg::REPLY_OK) {
      try {  // one instance's bad reply (another version's) spoils only itself
        out.push_back(found_result_from_json(json::parse(r.result_json())));
      } catch (const std::exception& e) {
        spdlog::warn("{}: a {} replied what is not a stored result ({}): ignored", result_id,
                     service, e.what());
      }
    } else if (r.status() != msg::REPLY_BAD_REQUEST) {  // a bad request: not stored there
      spdlog::warn("{}: a {} could not look in its store: {}", result_id, service, r.message());
    }
  }
  return out;
}

namespace {
std::string where(const FoundResult& f) {
  return f.stored_by.host + " (" + f.stored_by.instance + ", store " + f.stored_by.store + ")";
}
}  // namespace

const FoundResult* choose_result(const std::vector<FoundResult>& found,
                                 const std::string& result_id, const std::string& host,
                                 const std::string& selector_hint,
                                 const std::string& own_partition) {
  const bool own_has = std::any_of(found.begin(), found.end(), [&](const FoundResult& f) {
    return f.stored_by.partition == own_partition;
  });
  std::vector<const FoundResult*> distinct;
  for (const auto& f : found) {
    if (!host.empty() && f.stored_by.host != host && f.stored_by.instance != host &&
        f.stored_by.store != host)
      continue;
    if (host.empty() && own_has && f.stored_by.partition != own_partition) continue;
    const bool same = std::any_of(distinct.begin(), distinct.end(),
                                  [&](const FoundResult* d) { return d->document == f.document; });
    if (!same) distinct.push_back(&f);
  }
  if (distinct.empty()) {
    if (host.empty()) return nullptr;
    std::string holders;
    std::vector<std::string> hosts;
    for (const auto& f : found)
      if (std::find(hosts.begin(), hosts.end(), f.stored_by.host) == hosts.end()) {
        hosts.push_back(f.stored_by.host);
        holders += (holders.empty() ? "" : ", ") + f.stored_by.host;
      }
    throw std::invalid_argument(
        "no store on or of '" + host + "' holds result '" + result_id + "' (" +
        (holders.empty() ? std::string("no store of the lab holds it") : "stored on " + holders) +
        ")");
  }
  if (distinct.size() > 1) {
    std::string names;
    for (const auto* d : distinct) names += (names.empty() ? "" : "; ") + where(*d);
    throw std::invalid_argument("result '" + result_id + "' is a different result in " +
                                std::to_string(distinct.size()) + " stores (" + names +
                                "): choose one with " + selector_hint);
  }
  return distinct.front();
}

}  // namespace modalab::services
