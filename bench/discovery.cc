// bench_discovery: how long N participants, one per process as in a lab, take to discover
// each other (secured: to authenticate each other too), and what it costs in CPU.
//
//   bench_discovery --participants 20 [--secure] [--domain 211] [--timeout 120] [--json]
//
// The parent forks N processes at once; each creates one participant with the lab's
// profile (services::Participant, deploy/qos/modalab.xml or MODALAB_QOS) and reports when
// it was created and when it had discovered all N - 1 others (the discovery of the profile:
// SIMPLE, or a Discovery Server's CLIENT with MODALAB_QOS, bench/discovery_scale.sh; secured,
// Fast DDS reports a participant only after the PKI-DH handshake and the permissions
// check). With --secure the parent first makes a keystore in a temporary folder with N
// identities (modalab security init/add, the same code), each process joining as its own.
// Prints a table (or one JSON line): the medians and maxima over the processes, from the
// moment of the fork, and the CPU time all of them used. A benchmark: it prints figures,
// it never fails on them (exit 1 only when a process did not finish in --timeout).
#include <poll.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "idl/modalabPubSubTypes.h"
#include "services/common/dds.h"
#include "services/common/keystore.h"

namespace services = modalab::services;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

std::string identity_name(int i) {
  char b[16];
  std::snprintf(b, sizeof b, "bench-%02d", i);
  return b;
}

// One process: its participant, then "CREATED_MS DISCOVERED_MS\n" on `report` (-1 when
// not all were found in time), then it stays until the parent closes `hold`.
[[noreturn]] void participant_process(const services::DdsOptions& o, int others,
                                      Clock::time_point t0, double timeout_s, int report,
                                      int hold) {
  double created = -1, discovered = -1;
  try {
    services::Participant p(o);
    // A status writer and reader, as every modalab process has: a Discovery Server tells
    // a client only of the participants it shares a topic with.
    auto* topic = p.topic<modalab::msg::ServiceStatusPubSubType>(services::kStatusTopic);
    p.writer(topic, "state_writer");
    p.reader(topic, "state_reader");
    created = ms_since(t0);
    const auto end = Clock::now() + std::chrono::milliseconds(int64_t(timeout_s * 1000));
    while (Clock::now() < end) {
      // The others by their announcement: a Discovery Server is a participant too, and
      // must not count as one of them.
      if (p.discovered_service_partitions("bench-discovery").size() >= size_t(others)) {
        discovered = ms_since(t0);
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    const std::string line = std::to_string(created) + " " + std::to_string(discovered) + "\n";
    if (::write(report, line.data(), line.size()) < 0) _exit(2);
    char c;
    while (::read(hold, &c, 1) > 0) {
    }  // the others still count this one until every process has reported
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_discovery: %s\n", e.what());
    const std::string line = "-1 -1\n";
    if (::write(report, line.data(), line.size()) < 0) _exit(2);
  }
  _exit(0);
}

double median(std::vector<double> v) {
  if (v.empty()) return -1;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "bench_discovery: time for N participants (one per process) to discover, and secured to "
      "authenticate, each other"};
  int n = 20, domain = 211;
  bool secure = false, json_out = false;
  double timeout_s = 120;
  std::string partition = "bench-discovery";
  app.add_option("--participants", n, "processes, one participant each")->check(CLI::Range(2, 200));
  app.add_flag("--secure", secure,
               "DDS Security: a keystore of N identities, each process its own");
  app.add_option("--domain", domain, "DDS domain id")->check(CLI::Range(0, 230));
  app.add_option("--partition", partition, "partition");
  app.add_option("--timeout", timeout_s, "seconds each process waits for the others")
      ->check(CLI::PositiveNumber);
  app.add_flag("--json", json_out, "one JSON line instead of the table");
  CLI11_PARSE(app, argc, argv);

  services::DdsOptions o;
  o.domain = domain;
  o.partition = partition;
  o.service = "bench-discovery";
  fs::path keystore;
  double keystore_s = 0;
  if (secure) {
    char tmpl[] = "/tmp/modalab-bench-discovery-XXXXXX";
    if (!::mkdtemp(tmpl)) {
      std::perror("mkdtemp");
      return 2;
    }
    keystore = fs::path(tmpl) / "keystore";
    const auto t = Clock::now();
    services::security::KeystoreOptions ko;
    ko.lab = "bench-lab";
    services::security::init_keystore(keystore, ko);
    for (int i = 0; i < n; ++i)
      services::security::add_identity(keystore, identity_name(i),
                                       services::security::Role::kOperator, {});
    keystore_s = ms_since(t) / 1000;
    o.keystore = keystore.string();
  }

  int report[2], hold[2];
  if (::pipe(report) != 0 || ::pipe(hold) != 0) {
    std::perror("pipe");
    return 2;
  }
  const Clock::time_point t0 = Clock::now();
  std::vector<pid_t> children;
  for (int i = 0; i < n; ++i) {
    const pid_t pid = ::fork();
    if (pid < 0) {
      std::perror("fork");
      return 2;
    }
    if (pid == 0) {
      ::close(report[0]);
      ::close(hold[1]);
      services::DdsOptions mine = o;
      if (secure) mine.identity = identity_name(i);
      participant_process(mine, n - 1, t0, timeout_s, report[1], hold[0]);
    }
    children.push_back(pid);
  }
  ::close(report[1]);
  ::close(hold[0]);

  std::vector<double> created, discovered;
  int missing = 0;
  std::string buffer;
  char chunk[256];
  while (int(created.size()) < n) {
    const ssize_t got = ::read(report[0], chunk, sizeof chunk);
    if (got <= 0) break;
    buffer.append(chunk, size_t(got));
    size_t nl;
    while ((nl = buffer.find('\n')) != std::string::npos) {
      double c = -1, d = -1;
      std::sscanf(buffer.substr(0, nl).c_str(), "%lf %lf", &c, &d);
      buffer.erase(0, nl + 1);
      created.push_back(c);
      if (d >= 0)
        discovered.push_back(d);
      else
        ++missing;
    }
  }
  const double all_ms = ms_since(t0);
  ::close(hold[1]);  // every process may go now
  double cpu_s = 0;
  for (pid_t pid : children) {
    int status = 0;
    rusage ru{};
    ::wait4(pid, &status, 0, &ru);
    cpu_s += double(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
             double(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec) / 1e6;
  }
  if (secure) fs::remove_all(keystore.parent_path());

  const double max_discovered =
      discovered.empty() ? -1 : *std::max_element(discovered.begin(), discovered.end());
  const double max_created =
      created.empty() ? -1 : *std::max_element(created.begin(), created.end());
  if (json_out) {
    std::cout << nlohmann::json{{"participants", n},
                                {"secured", secure},
                                {"keystore_s", keystore_s},
                                {"created_ms", {{"median", median(created)}, {"max", max_created}}},
                                {"discovered_all_ms",
                                 {{"median", median(discovered)}, {"max", max_discovered}}},
                                {"incomplete", missing},
                                {"cpu_s", cpu_s},
                                {"wall_ms", all_ms}}
                     .dump()
              << std::endl;
  } else {
    std::printf("%d participants, %s, one per process, on domain %d\n", n,
                secure ? "secured (PKI-DH, permissions, AES-GCM)" : "unsecured", domain);
    if (secure) std::printf("  keystore of %d identities made in %.1f s\n", n, keystore_s);
    std::printf("  participant created         median %8.1f ms   max %8.1f ms\n", median(created),
                max_created);
    std::printf("  all %2d others discovered    median %8.1f ms   max %8.1f ms%s\n", n - 1,
                median(discovered), max_discovered, missing ? "   (some never)" : "");
    if (missing)
      std::printf("  %d of %d processes did not discover all others in %.0f s\n", missing, n,
                  timeout_s);
    std::printf("  CPU of all processes        %.2f s\n", cpu_s);
  }
  return missing ? 1 : 0;
}
