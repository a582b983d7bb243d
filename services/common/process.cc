#include "services/common/process.h"

#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <condition_variable>
#include <mutex>

namespace modalab::services {
namespace {
std::atomic<int> g_signals{0};
std::mutex g_mutex;
std::condition_variable g_cv;

void on_signal(int) {
  if (g_signals.fetch_add(1) >= 1) _exit(130);
  // Only async-signal-safe work here; waiters poll with a short timeout.
}
}  // namespace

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

bool wait_for_stop(std::chrono::milliseconds d) {
  const auto end = std::chrono::steady_clock::now() + d;
  std::unique_lock lock(g_mutex);
  while (!stop_requested()) {
    auto now = std::chrono::steady_clock::now();
    if (now >= end) return false;
    g_cv.wait_for(lock, std::min<std::chrono::steady_clock::duration>(end - now,
                                                                      std::chrono::milliseconds(50)));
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
