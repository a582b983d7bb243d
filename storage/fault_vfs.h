// A fault-injecting SQLite VFS for tests (library modalab_storage_testing).
//
// It wraps the default VFS and passes every call through, except that on request it
//   - fails writes with SQLITE_FULL once a budget of bytes is used up (the write that
//     crosses the budget is written partially, like a real full disk),
//   - fails every fsync with SQLITE_IOERR_FSYNC,
//   - fails every write with SQLITE_IOERR_WRITE.
// Open a store on it with SqliteStoreOptions::vfs_name = the registered name. The controls
// act on every file opened through that VFS and are safe to flip from any thread.
#pragma once

#include <atomic>
#include <cstdint>
#include <string>

namespace modalab::storage {

class FaultVfs {
 public:
  // After `bytes` more bytes are written, every write fails with SQLITE_FULL. -1: never.
  void fail_writes_after(int64_t bytes) { write_budget_.store(bytes); }
  // Every xSync fails with SQLITE_IOERR_FSYNC while on.
  void fail_sync(bool on) { fail_sync_.store(on); }
  // Every xWrite fails with SQLITE_IOERR_WRITE while on.
  void fail_all_writes(bool on) { fail_all_writes_.store(on); }
  // Back to a healthy disk.
  void clear() {
    write_budget_.store(-1);
    fail_sync_.store(false);
    fail_all_writes_.store(false);
  }

  // Counters since registration (for tests that want to aim a fault).
  uint64_t bytes_written() const { return bytes_written_.load(); }
  uint64_t syncs() const { return syncs_.load(); }
  uint64_t faults() const { return faults_.load(); }  // writes/syncs failed on purpose

  const std::string& name() const { return name_; }

  // Used by the VFS shims: what to do with a write of `amount` bytes. Returns the number
  // of bytes to pass through and sets `rc` to the SQLite code to return (SQLITE_OK when
  // the whole write passes).
  int64_t admit_write(int64_t amount, int& rc);
  int admit_sync();

  explicit FaultVfs(std::string name) : name_(std::move(name)) {}

 private:
  std::string name_;
  std::atomic<int64_t> write_budget_{-1};
  std::atomic<bool> fail_sync_{false};
  std::atomic<bool> fail_all_writes_{false};
  std::atomic<uint64_t> bytes_written_{0};
  std::atomic<uint64_t> syncs_{0};
  std::atomic<uint64_t> faults_{0};
};

// Registers (once per name; later calls return the same object) a VFS called `name` that
// wraps the default VFS. It is not made the default. The object lives until the process ends.
FaultVfs& register_fault_vfs(const std::string& name = "fault");

}  // namespace modalab::storage
