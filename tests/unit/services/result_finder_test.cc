// services/common/result_finder.h: the lookup's reply from a real SQLite store (read-only,
// never creating one), and the choice among the copies a lab's stores hold. The lookup over
// DDS between processes: tests/integration/reduce_test.cc
// (StoredFitFoundInAnotherAnalysisHostsStore).
#include "services/common/result_finder.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "storage/sqlite_store.h"

using namespace modalab;
using namespace modalab::services;
using nlohmann::json;

namespace {

struct TempDir {
  std::filesystem::path d = std::filesystem::temp_directory_path() /
                            ("modalab-result-finder-" + std::to_string(::getpid()));
  TempDir() { std::filesystem::create_directories(d); }
  ~TempDir() { std::filesystem::remove_all(d); }
};

TEST(ReadResultReply, AStoredResultWithWhereItIsStoredAndClearErrorsOtherwise) {
  TempDir dir;
  const std::string store = (dir.d / "results.db").string();
  {
    auto st = storage::open_sqlite_store(store);
    storage::StoredResult r;
    r.kind = "fit";
    r.source = "run:r1";
    r.json = R"({"modes":[{"frequency_hz":12.5}]})";
    ASSERT_EQ(st->put_result(r), "fit-1");
  }
  const Shard here{"stand1", "modalab-modal@a:1", "a", store};
  const FoundResult f = found_result_from_json(
      json::parse(read_result_reply(store, R"({"result_id": "fit-1"})", here)));
  EXPECT_EQ(f.result_id, "fit-1");
  EXPECT_EQ(f.kind, "fit");
  EXPECT_EQ(f.source, "run:r1");
  EXPECT_EQ(f.document, R"({"modes":[{"frequency_hz":12.5}]})");  // byte for byte
  EXPECT_GT(f.created_ns, 0);
  EXPECT_EQ(f.stored_by.partition, "stand1");
  EXPECT_EQ(f.stored_by.instance, "modalab-modal@a:1");
  EXPECT_EQ(f.stored_by.store, store);

  // Absent: names the id and the store.
  try {
    read_result_reply(store, R"({"result_id": "fit-2"})", here);
    FAIL() << "no throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("no result 'fit-2' in the store " + store),
              std::string::npos)
        << e.what();
  }
  // A store file that does not exist holds nothing, and is not created by a lookup.
  const std::string none = (dir.d / "none.db").string();
  EXPECT_THROW(read_result_reply(none, R"({"result_id": "fit-1"})", here), std::invalid_argument);
  EXPECT_FALSE(std::filesystem::exists(none));
  // Bad bodies.
  for (const char* body : {"", "[]", "{}", R"({"result_id": 3})"})
    EXPECT_THROW(read_result_reply(store, body, here), std::invalid_argument) << body;
  EXPECT_THROW(found_result_from_json(json::parse(R"({"result_id": "fit-1"})")),
               std::invalid_argument);
}

FoundResult copy(const std::string& host, const std::string& store, const std::string& doc,
                 const std::string& partition = "") {
  FoundResult f;
  f.result_id = "fit-1";
  f.kind = "fit";
  f.document = doc;
  f.stored_by = {partition, "modalab-modal@" + host + ":7", host, store};
  return f;
}

TEST(ChooseResult, OneDocumentIsOneResultDifferentOnesAreRefusedUnlessOneIsNamed) {
  const std::string hint = "fit:1@HOST";
  // None found: nullptr (the caller asks elsewhere), unless a place was named.
  EXPECT_EQ(choose_result({}, "fit-1", "", hint), nullptr);
  EXPECT_THROW(choose_result({}, "fit-1", "a", hint), std::invalid_argument);

  // Two instances of one store (and a second store with the same document) are one result.
  const std::vector<FoundResult> same = {copy("a", "/a.db", "{1}"), copy("a", "/a.db", "{1}"),
                                         copy("b", "/b.db", "{1}")};
  const FoundResult* one = choose_result(same, "fit-1", "", hint);
  ASSERT_NE(one, nullptr);
  EXPECT_EQ(one->document, "{1}");

  // Different documents under one id: refused, naming both stores and how to choose.
  const std::vector<FoundResult> two = {copy("a", "/a.db", "{1}"), copy("b", "/b.db", "{2}"),
                                        copy("a", "/a.db", "{1}")};
  try {
    choose_result(two, "fit-1", "", hint);
    FAIL() << "no throw";
  } catch (const std::invalid_argument& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("result 'fit-1' is a different result in 2 stores"), std::string::npos) << m;
    EXPECT_NE(m.find("/a.db"), std::string::npos) << m;
    EXPECT_NE(m.find("/b.db"), std::string::npos) << m;
    EXPECT_NE(m.find("choose one with fit:1@HOST"), std::string::npos) << m;
  }
  // Named by host, instance or store file.
  EXPECT_EQ(choose_result(two, "fit-1", "b", hint)->document, "{2}");
  EXPECT_EQ(choose_result(two, "fit-1", "modalab-modal@a:7", hint)->document, "{1}");
  EXPECT_EQ(choose_result(two, "fit-1", "/b.db", hint)->document, "{2}");
  // Named but holding none: says where it is.
  try {
    choose_result(two, "fit-1", "c", hint);
    FAIL() << "no throw";
  } catch (const std::invalid_argument& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("no store on or of 'c' holds result 'fit-1' (stored on a, b)"),
              std::string::npos)
        << m;
  }
}

TEST(ChooseResult, TheCopyOfTheOwnPartitionIsPreferredAsARunOfTheOwnStandIs) {
  const std::vector<FoundResult> stands = {copy("a", "/a.db", "{1}", "stand1"),
                                           copy("b", "/b.db", "{2}", "stand2")};
  EXPECT_EQ(choose_result(stands, "fit-1", "", "h", "stand2")->document, "{2}");
  EXPECT_EQ(choose_result(stands, "fit-1", "", "h", "stand1")->document, "{1}");
  // From a third partition: both are others', so refused; a named place still wins.
  EXPECT_THROW(choose_result(stands, "fit-1", "", "h", "stand3"), std::invalid_argument);
  EXPECT_EQ(choose_result(stands, "fit-1", "a", "h", "stand2")->document, "{1}");
}

}  // namespace
