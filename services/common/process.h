// Process life: SIGINT/SIGTERM turn into a stop request that every loop polls; the
// process identity every status message carries.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <string>
#include <thread>

namespace modalab::services {

// Installs SIGINT/SIGTERM handlers (SIGPIPE ignored). The first signal asks to stop; a
// second one while stopping exits at once with status 130, unless it comes within 1 s of
// the first: then it is the same stop delivered twice (`timeout` signals its command and
// then its process group; systemd every process of the cgroup), and it is ignored.
void install_stop_handlers();
bool stop_requested();
void request_stop();
// Sleeps up to `d`, returning early (true) when a stop is requested.
bool wait_for_stop(std::chrono::milliseconds d);

// For modalab-ingestd and modalab-reduced: keep freed heap memory for reuse instead of giving it
// back to the kernel. Every block passes through several buffers of its size (1-8 MiB: the DDS
// payload, the taken sample, the store's encoded blob), allocated in one thread and freed
// in another. With glibc's defaults these come from mmap or are trimmed when freed, and
// every reuse page-faults again: ~10 us per 4 KiB page on the lab VMs, the largest CPU
// cost of ingestd when it is behind (docs/benchmarks.md, run 6). Memory stays bounded by
// the pipeline's peak (the DDS history, the pending bytes). Not for modalab-acquire: the
// same settings there let 1 of 6 runs at 1024 channels pass, against 6 of 6 without
// (docs/benchmarks.md, run 7). Also modalab-reduced, whose requests allocate and free
// n×n matrices: HSVs of a modal n = 400 system in 22-26 ms instead of 48-63 ms
// (docs/reduction.md). Call once at the start of main().
void keep_freed_memory_for_reuse();

// Ends the process when its work stops making progress: kick() must be called at least
// every `limit`, and once stop_requested() (or finishing()) the process must be gone within
// `grace`; otherwise it logs `what` and calls _exit(exit_code). Why: Fast DDS 2.9 can block
// forever in DataWriter::write() or in deleting a writer when the matched reader vanishes
// mid-transfer (fixed upstream in 2.10+), and a client that ignores SIGINT and its own
// --timeout is worse than one that exits 5 without cleaning up.
class Watchdog {
 public:
  Watchdog(std::chrono::milliseconds limit, std::chrono::milliseconds grace, int exit_code,
           std::string what);
  ~Watchdog();  // disarms
  void kick();
  // The work is done; only shutdown remains. It must end within `grace`, else
  // _exit(exit_code) with the code given here (the work's own result).
  void finishing(int exit_code);

 private:
  void watch();
  const std::chrono::milliseconds limit_, grace_;
  std::atomic<int> exit_code_;
  std::string what_;
  std::atomic<int64_t> last_kick_ns_;
  std::atomic<int64_t> finishing_since_ns_{0};
  std::mutex mutex_;
  std::condition_variable cv_;
  bool done_ = false;
  std::thread thread_;
};

std::string host_name();
// "<name>@<host>:<pid>"
std::string instance_id(const std::string& name);
int64_t now_ns();  // CLOCK_REALTIME, ns since the Unix epoch

}  // namespace modalab::services
