// Stored results lab-wide: each analysis service keeps the results it computes in its own
// store, and a lab with analysis hosts of their own has several stores, each numbering its
// results ("fit-1", "fit-2", ...) by itself. A result is found wherever it is stored by the
// lookup "read_result", which every instance of the service answers for its store
// (RequestServer's lookups: at once, never behind an analysis), and a result id that two
// stores hold with different documents is refused unless the client names the host.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "services/common/run_json.h"

namespace modalab::services {
class Participant;

// The lookup's request kind; its body is {"result_id": "fit-3"}.
inline constexpr const char* kReadResultKind = "read_result";

// One stored copy of a result and where it is stored.
struct FoundResult {
  std::string result_id, kind, source;
  std::string document;  // the result document as stored (JSON text)
  int64_t created_ns = 0;
  Shard stored_by;  // partition, instance, host, store file
};

// The reply of kReadResultKind for the store file `store` of the instance `here`:
// {"result_id", "kind", "source", "created_ns", "document", "stored_by"}. Read-only: a store
// file that does not exist yet holds nothing. Throws std::invalid_argument naming the id and
// the store when it holds no such result, or when the body has no "result_id".
std::string read_result_reply(const std::string& store, const std::string& body_json,
                              const Shard& here);
FoundResult found_result_from_json(const nlohmann::json& reply);  // throws std::invalid_argument

// Every stored copy of `result_id` held by the instances of `service` ("modal") that the
// lab's partitions reach (Participant::lab_scopes), in arrival order. Waits until the
// participant's discovery horizon; when no instance of `service` has announced itself
// (DdsOptions::service) by then, returns at once with none. Takes at most timeout_s after
// that in all. `answered` gets how many instances answered, whether or not they hold it; a
// reply that is not a stored result is logged and skipped. Throws services::TimeoutError
// when instances were announced but none answered within timeout_s.
std::vector<FoundResult> find_result_lab(Participant& participant, const std::string& service,
                                         const std::string& result_id, double timeout_s,
                                         size_t* answered = nullptr);

// The copy of `found` to use: when `where` is not empty, of those whose host, instance or
// store file it names (one host may run several stores); else of those stored in
// `own_partition` when there are such (as a run of the reader's own stand is preferred),
// else of all. Copies with the same document are one (instances sharing a store answer
// alike). Returns nullptr when there is none and `where` is empty. Throws std::invalid_argument
// naming the stores when they hold different documents under that id ("choose one with " +
// selector_hint), and when `where` is named but holds no copy (naming the hosts that do).
const FoundResult* choose_result(const std::vector<FoundResult>& found,
                                 const std::string& result_id, const std::string& where,
                                 const std::string& selector_hint,
                                 const std::string& own_partition = "");

}  // namespace modalab::services
