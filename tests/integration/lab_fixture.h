// A lab on loopback for one test: its own domain id, partition and temporary store, the
// real binaries started as separate processes (MODALAB_BIN_DIR).
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "../support/test_domain.h"
#include "services/common/child_process.h"

namespace modalab::testing {

class Lab : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    name_ = std::string(info->test_suite_name()) + "." + info->name();
    dir_ = std::filesystem::path(::testing::TempDir()) /
           ("modalab-it-" + std::to_string(getpid()) + "-" + info->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
    // A domain id of 60..159 no other test holds now (tried from the test-name hash and
    // pid), and a partition of its own.
    domain_lock_.emplace(60, 100, unsigned(std::hash<std::string>{}(name_) + unsigned(getpid())));
    domain_ = domain_lock_->id();
    partition_ = "it-" + std::to_string(getpid()) + "-" + info->name();
  }
  void TearDown() override {
    ingest_.reset();
    if (!HasFailure())
      std::filesystem::remove_all(dir_);
    else
      std::cerr << "test files kept in " << dir_ << "\n";
    domain_lock_.reset();
  }

  static std::string bin(const std::string& name) {
    return std::string(MODALAB_BIN_DIR) + "/" + name;
  }
  std::vector<std::string> dds() const {
    return {"--domain", std::to_string(domain_), "--partition", partition_};
  }
  // The store file: lab.db in the test's directory unless a test sets store_file_.
  std::string store() const {
    return store_file_.empty() ? (dir_ / "lab.db").string() : store_file_.string();
  }
  std::string path(const std::string& f) const { return (dir_ / f).string(); }

  void start_ingest(const std::string& log = "ingestd.log") {
    auto a = dds();
    a.insert(a.end(), {"--store", store(), "--log-level", "debug"});
    ingest_.emplace(bin("modalab-ingestd"), a, path(log));
  }
  void kill_ingest() {
    ingest_->signal(SIGKILL);
    ingest_->wait(std::chrono::seconds(10));
    ingest_.reset();
  }
  int stop_ingest() {
    int st = ingest_->terminate();
    ingest_.reset();
    return st;
  }

  // Runs a binary to its end; returns the exit status and fills `out` with its stdout.
  int run(const std::string& program, std::vector<std::string> args, std::string* out = nullptr,
          std::chrono::seconds timeout = std::chrono::seconds(120)) {
    const std::string log = path("run-" + std::to_string(++runs_) + ".log");
    const std::string stdout_file = log + ".out";
    // stdout to its own file via a shell-free redirection: ChildProcess sends both streams
    // to one log, so commands that print JSON are run with --json and parsed from there.
    services::ChildProcess p(bin(program), args, log);
    auto st = p.wait(timeout);
    if (!st) {
      p.terminate();
      ADD_FAILURE() << program << " did not finish in " << timeout.count() << " s";
      return -1;
    }
    if (out) {
      std::ifstream in(log);
      std::stringstream ss;
      ss << in.rdbuf();
      *out = ss.str();
    }
    return *st;
  }
  // The last line of `text` that starts with '{' (a --json document among log lines).
  static std::string last_json_line(const std::string& text) {
    std::istringstream in(text);
    std::string line, last;
    while (std::getline(in, line))
      if (!line.empty() && line[0] == '{') last = line;
    return last;
  }
  std::string log_text(const std::string& f) const {
    std::ifstream in(path(f));
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }

  // Waits up to `timeout` for `text` to appear in the log file `f`.
  bool log_shows(const std::string& f, const std::string& text,
                 std::chrono::seconds timeout) const {
    const auto until = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      if (log_text(f).find(text) != std::string::npos) return true;
      if (std::chrono::steady_clock::now() >= until) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
  }

  std::string name_;
  std::filesystem::path dir_;
  std::filesystem::path store_file_;
  int domain_ = 0;
  std::string partition_;
  std::optional<services::ChildProcess> ingest_;
  std::optional<TestDomain> domain_lock_;
  int runs_ = 0;
};

}  // namespace modalab::testing
