#include "services/common/process.h"

#include <malloc.h>
#include <signal.h>
#include <time.h>
#include <unistd.h>

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <mutex>

namespace modalab::services {
namespace {
constexpr int64_t kRepeatedStopWindowNs = 1000000000;  // 1 s
std::atomic<int> g_signals{0};
std::mutex g_mutex;
std::condition_variable g_cv;

std::atomic<int64_t> g_first_signal_ns{0};

int64_t monotonic_ns() {  // clock_gettime is async-signal-safe
  timespec t{};
  clock_gettime(CLOCK_MONOTONIC, &t);
  return int64_t(t.tv_sec) * 1000000000 + t.tv_nsec;
}

void on_signal(int) {
  // Only async-signal-safe work here; waiters poll with a short timeout.
  const int64_t now = monotonic_ns();
  int64_t first = 0;
  if (g_first_signal_ns.compare_exchange_strong(first, now)) {
    g_signals.fetch_add(1);
    return;
  }
  // One stop often arrives twice: `timeout` passes a signal to its command and then to its
  // whole process group, systemd signals every process of the unit's cgroup. Only a signal
  // a second or more after the first is a user's "stop now".
  if (now - first >= kRepeatedStopWindowNs) _exit(130);
}
}  // namespace

void keep_freed_memory_for_reuse() {
  mallopt(M_MMAP_THRESHOLD, 32 << 20);  // glibc's largest: blocks come from the heap
  mallopt(M_TRIM_THRESHOLD, 1 << 30);   // and stay there when freed
}

void install_stop_handlers() {
  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  signal(SIGPIPE, SIG_IGN);
}

bool stop_requested() { return g_signals.load() > 0; }

void request_stop() {
  g_signals.fetch_add(1);
  g_cv.notify_all();
}

namespace {
int64_t steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}
}  // namespace

Watchdog::Watchdog(std::chrono::milliseconds limit, std::chrono::milliseconds grace, int exit_code,
                   std::string what)
    : limit_(limit),
      grace_(grace),
      exit_code_(exit_code),
      what_(std::move(what)),
      last_kick_ns_(steady_ns()) {
  thread_ = std::thread([this] { watch(); });
}

Watchdog::~Watchdog() {
  {
    std::lock_guard lock(mutex_);
    done_ = true;
  }
  cv_.notify_all();
  thread_.join();
}

void Watchdog::kick() { last_kick_ns_.store(steady_ns()); }

void Watchdog::finishing(int exit_code) {
  exit_code_ = exit_code;
  finishing_since_ns_.store(steady_ns());
}

void Watchdog::watch() {
  int64_t stop_seen_ns = 0;
  std::unique_lock lock(mutex_);
  while (!cv_.wait_for(lock, std::chrono::milliseconds(100), [&] { return done_; })) {
    const int64_t now = steady_ns();
    if (stop_requested() && stop_seen_ns == 0) stop_seen_ns = now;
    const int64_t finishing = finishing_since_ns_.load();
    std::string why;
    if (finishing && now - finishing > std::chrono::nanoseconds(grace_).count())
      why = "shutdown did not finish within " + std::to_string(grace_.count()) + " ms";
    else if (stop_seen_ns && now - stop_seen_ns > std::chrono::nanoseconds(grace_).count())
      why = "did not stop within " + std::to_string(grace_.count()) + " ms of the stop request";
    else if (!finishing && now - last_kick_ns_.load() > std::chrono::nanoseconds(limit_).count())
      why = "no progress for " + std::to_string(limit_.count()) + " ms";
    if (why.empty()) continue;
    const std::string line = "watchdog: " + what_ + ": " + why + "; exiting with status " +
                             std::to_string(exit_code_.load()) + "\n";
    (void)!::write(2, line.data(), line.size());
    ::_exit(exit_code_.load());
  }
}

bool wait_for_stop(std::chrono::milliseconds d) {
  const auto end = std::chrono::steady_clock::now() + d;
  std::unique_lock lock(g_mutex);
  while (!stop_requested()) {
    auto now = std::chrono::steady_clock::now();
    if (now >= end) return false;
    g_cv.wait_for(lock, std::min<std::chrono::steady_clock::duration>(
                            end - now, std::chrono::milliseconds(50)));
  }
  return true;
}

std::string host_name() {
  char buf[256] = {};
  gethostname(buf, sizeof buf - 1);
  return buf;
}

std::string instance_id(const std::string& name) {
  return name + "@" + host_name() + ":" + std::to_string(getpid());
}

int64_t now_ns() {
  timespec ts;
  clock_gettime(CLOCK_REALTIME, &ts);
  return int64_t(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

}  // namespace modalab::services
