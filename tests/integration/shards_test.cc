// Ingest shards (issue 17): one modalab-ingestd per stand partition. `modalab runs --all`
// lists every shard's runs with the shard; export and `fit run:ID` read a run from
// whichever shard holds it (the own partition's first), and refuse, naming the
// partitions, a run id that two other partitions both hold.
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include "lab_fixture.h"

namespace modalab::testing {
namespace {
using nlohmann::json;

class Shards : public Lab {
 protected:
  // Stand partitions of this test: <partition>-a, -b; a client's own: -c (no shard).
  std::string stand(char s) const { return partition_ + "-" + s; }
  std::vector<std::string> in(char s) const {
    return {"--domain", std::to_string(domain_), "--partition", stand(s)};
  }
  std::string shard_store(char s) const { return path(std::string("stand-") + s + ".db"); }
  void start_shard(char s) {
    auto a = in(s);
    a.insert(a.end(), {"--store", shard_store(s), "--log-level", "debug"});
    shards_.emplace_back(bin("modalab-ingestd"), a, path(std::string("ingestd-") + s + ".log"));
  }
  void acquire(char s, const std::string& run_id, const std::string& seconds) {
    auto a = in(s);
    a.insert(a.end(), {"simulate", "lumped3", "--run", run_id, "--seconds", seconds, "--fs", "1024",
                       "--quiet"});
    ASSERT_EQ(run("modalab-acquire", a), 0) << run_id << " into " << stand(s);
  }
  // The JSON document a `--json` command printed over several lines (json.dump(2)).
  static json document(const std::string& text) {
    const size_t start = text.find("{\n");
    const size_t end = text.rfind("\n}");
    if (start == std::string::npos || end == std::string::npos || end < start) return json();
    return json::parse(text.substr(start, end + 2 - start), nullptr, false);
  }
  // Data rows of a CSV export (comment and header lines skipped).
  size_t csv_rows(const std::string& file) const {
    std::ifstream f(file);
    std::string line;
    size_t rows = 0;
    bool header = false;
    while (std::getline(f, line)) {
      if (line.empty() || line[0] == '#') continue;
      if (!header) {
        header = true;
        continue;
      }
      ++rows;
    }
    return rows;
  }
  void TearDown() override {
    for (auto& s : shards_) s.terminate();
    shards_.clear();
    Lab::TearDown();
  }
  std::vector<services::ChildProcess> shards_;
};

TEST_F(Shards, RunsAllListsEveryShardAndARunIsReadFromTheShardThatHoldsIt) {
  start_shard('a');
  start_shard('b');
  ASSERT_NO_FATAL_FAILURE(acquire('a', "only-a", "2"));
  ASSERT_NO_FATAL_FAILURE(acquire('b', "only-b", "3"));
  ASSERT_NO_FATAL_FAILURE(acquire('a', "both", "1"));
  ASSERT_NO_FATAL_FAILURE(acquire('b', "both", "2"));

  // Lab-wide, from a partition with no shard of its own.
  std::string out;
  auto a = in('c');
  a.insert(a.end(), {"runs", "--all", "--json"});
  ASSERT_EQ(run("modalab", a, &out), 0) << out;
  const json doc = document(out);
  ASSERT_TRUE(doc.is_object()) << out;
  // Shards of other tests on the same domain id may show too: only this test's count.
  std::set<std::string> shard_partitions;
  for (const auto& s : doc.at("shards"))
    if (s.at("partition").get<std::string>().rfind(partition_, 0) == 0)
      shard_partitions.insert(s.at("partition").get<std::string>());
  EXPECT_EQ(shard_partitions, (std::set<std::string>{stand('a'), stand('b')})) << out;
  EXPECT_EQ(doc.at("unanswered_shards"), 0);
  std::multimap<std::string, std::pair<std::string, uint64_t>>
      where;  // run -> (partition, samples)
  for (const auto& r : doc.at("runs")) {
    const std::string p = r.at("shard").at("partition");
    if (p.rfind(partition_, 0) != 0) continue;
    EXPECT_EQ(r.at("shard").at("store"), shard_store(p.back())) << r.dump();
    EXPECT_FALSE(r.at("shard").at("instance").get<std::string>().empty());
    where.emplace(r.at("run_id").get<std::string>(), std::pair{p, r.at("samples").get<uint64_t>()});
  }
  ASSERT_EQ(where.size(), 4u) << out;
  EXPECT_EQ(where.find("only-a")->second, (std::pair{stand('a'), uint64_t(2048)}));
  EXPECT_EQ(where.find("only-b")->second, (std::pair{stand('b'), uint64_t(3072)}));
  EXPECT_EQ(where.count("both"), 2u);

  // Without --all: the own partition's shard only, as before.
  a = in('a');
  a.insert(a.end(), {"runs", "--json"});
  ASSERT_EQ(run("modalab", a, &out), 0) << out;
  std::set<std::string> own;
  const json own_doc = document(out);
  for (const auto& r : own_doc.at("runs")) {
    own.insert(r.at("run_id").get<std::string>());
    EXPECT_FALSE(r.contains("shard"));
  }
  EXPECT_EQ(own, (std::set<std::string>{"only-a", "both"}));

  // A run of stand b exported from stand a's partition: the whole run, the same samples
  // as read straight from b's store file.
  a = in('a');
  a.insert(a.end(), {"export", "only-b", "--format", "csv", "-o", path("over-dds.csv")});
  ASSERT_EQ(run("modalab", a, &out), 0) << out;
  ASSERT_EQ(run("modalab",
                {"export", "only-b", "--store", shard_store('b'), "--format", "csv", "-o",
                 path("from-file.csv")},
                &out),
            0)
      << out;
  EXPECT_EQ(csv_rows(path("over-dds.csv")), 3072u);
  EXPECT_EQ(log_text("over-dds.csv"), log_text("from-file.csv"));

  // "both" from stand b: b's own (2 s); from c, which holds neither: refused, naming both.
  a = in('b');
  a.insert(a.end(), {"export", "both", "--format", "csv", "-o", path("both-b.csv")});
  ASSERT_EQ(run("modalab", a, &out), 0) << out;
  EXPECT_EQ(csv_rows(path("both-b.csv")), 2048u);
  a = in('c');
  a.insert(a.end(), {"export", "both", "--format", "csv", "-o", path("both-c.csv")});
  EXPECT_EQ(run("modalab", a, &out), 3) << out;
  EXPECT_NE(out.find("run 'both' is stored in 2 partitions ('" + stand('a') + "', '" + stand('b') +
                     "'): choose one with --partition"),
            std::string::npos)
      << out;
  EXPECT_FALSE(std::filesystem::exists(path("both-c.csv")));

  // A run no shard holds: exit 3, saying how many shards answered.
  a = in('c');
  a.insert(a.end(), {"export", "nowhere", "--format", "csv", "-o", path("nowhere.csv")});
  EXPECT_EQ(run("modalab", a, &out), 3) << out;
  EXPECT_NE(out.find("no run 'nowhere' in the store of any ingest shard"), std::string::npos)
      << out;
}

TEST_F(Shards, AnAnalysisServiceFitsARunStoredOnAnotherStandsShard) {
  start_shard('b');
  ASSERT_NO_FATAL_FAILURE(acquire('b', "far", "10"));
  // modald in stand a's partition, whose own store and shard (none) lack the run.
  auto m = in('a');
  m.insert(m.end(), {"--store", store(), "--log-level", "debug"});
  services::ChildProcess modald(bin("modalab-modald"), m, path("modald.log"));
  std::string out;
  auto a = in('a');
  a.insert(a.end(),
           {"fit", "run:far", "--method", "ssi", "--band", "10:400", "--json", "--timeout", "60"});
  ASSERT_EQ(run("modalab", a, &out), 0) << out;
  const json fit = json::parse(last_json_line(out));
  // lumped3: three modes in the band (core/sim rig, docs/demo.md); the fit is stored in
  // modald's store, the run stays where it was.
  EXPECT_EQ(fit.at("modes").size(), 3u) << fit.dump();
  EXPECT_EQ(fit.at("result_id"), "fit-1");
  ASSERT_EQ(run("modalab", {"runs", "--store", store(), "--json"}, &out), 0) << out;
  EXPECT_TRUE(document(out).at("runs").empty()) << out;
  modald.terminate();
}

}  // namespace
}  // namespace modalab::testing
