// services/common/run_reader.h: AnalysisRunSource::store_result, in one process with a
// real SQLite store. The reply is what is stored: the same request stored again (an
// instance taking over a request whose first server stored the result and died before
// replying) gets the stored result and its id, not its own recomputation of it.
#include "services/common/run_reader.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "../../support/test_domain.h"
#include "services/common/dds.h"
#include "storage/sqlite_store.h"

using namespace modalab;
using namespace modalab::services;
using nlohmann::json;

namespace {

TEST(AnalysisRunSource, TheReplyIsWhatIsStoredOncePerRequest) {
  const modalab::testing::TestDomain domain(160, 40, unsigned(::getpid()));
  DdsOptions o;
  o.domain = domain.id();
  Participant p(o);
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("modalab-run-reader-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  struct Remove {
    std::filesystem::path d;
    ~Remove() { std::filesystem::remove_all(d); }
  } cleanup{dir};
  AnalysisServiceOptions ao;
  ao.store = (dir / "results.db").string();
  AnalysisRunSource source(p, ao);

  const storage::StoredResult first{"", "fit",      "run:r1", R"({"method":"ssi","modes":[12.5]})",
                                    0,  "cli#1@100"};
  json reply = json::parse(first.json);
  reply["frfs"] = {1, 2};
  EXPECT_EQ(source.store_result(first, reply), "fit-1");
  EXPECT_EQ(reply["result_id"], "fit-1");
  EXPECT_EQ(reply["modes"], json::array({12.5}));
  // The takeover's own computation differs in the last digits; it replies with the stored.
  storage::StoredResult again = first;
  again.json = R"({"method":"ssi","modes":[12.500000000001]})";
  json retaken = json::parse(again.json);
  retaken["frfs"] = {3};
  EXPECT_EQ(source.store_result(again, retaken), "fit-1");
  EXPECT_EQ(retaken["modes"], json::array({12.5})) << retaken.dump();
  EXPECT_EQ(retaken["frfs"], json::array({3})) << "keys the store lacks are the reply's own";
  EXPECT_EQ(retaken["result_id"], "fit-1");
  EXPECT_EQ(source.store().list_results("fit").size(), 1u);
  // Another request is another result.
  storage::StoredResult other = first;
  other.request_id = "cli#2@200";
  json next = json::parse(other.json);
  EXPECT_EQ(source.store_result(other, next), "fit-2");
}

}  // namespace
