// Fault-injecting SQLite VFS: a pass-through shim over the default VFS (see
// https://www.sqlite.org/vfs.html) whose xWrite and xSync can be made to fail.
#include "storage/fault_vfs.h"

#include <sqlite3.h>

#include <map>
#include <memory>
#include <mutex>
#include <stdexcept>

namespace modalab::storage {

int64_t FaultVfs::admit_write(int64_t amount, int& rc) {
  rc = SQLITE_OK;
  if (fail_all_writes_.load()) {
    ++faults_;
    rc = SQLITE_IOERR_WRITE;
    return 0;
  }
  int64_t budget = write_budget_.load();
  while (budget >= 0) {
    const int64_t pass = amount <= budget ? amount : budget;
    if (write_budget_.compare_exchange_weak(budget, budget - pass)) {
      if (pass < amount) {
        ++faults_;
        rc = SQLITE_FULL;
      }
      bytes_written_ += uint64_t(pass);
      return pass;
    }
  }
  bytes_written_ += uint64_t(amount);
  return amount;
}

int FaultVfs::admit_sync() {
  ++syncs_;
  if (fail_sync_.load()) {
    ++faults_;
    return SQLITE_IOERR_FSYNC;
  }
  return SQLITE_OK;
}

namespace {

struct Registered {
  std::unique_ptr<FaultVfs> control;
  std::string name;  // owns the C string sqlite3_vfs::zName points to
  sqlite3_vfs vfs{};
  sqlite3_vfs* real = nullptr;
};

// The shim's file: our sqlite3_file header, then the real VFS's file object.
struct FaultFile {
  sqlite3_file base;
  FaultVfs* control;
  sqlite3_file* real;
};

Registered* reg(sqlite3_vfs* vfs) { return static_cast<Registered*>(vfs->pAppData); }
sqlite3_file* real(sqlite3_file* f) { return reinterpret_cast<FaultFile*>(f)->real; }
const sqlite3_io_methods* rm(sqlite3_file* f) { return real(f)->pMethods; }

int x_close(sqlite3_file* f) { return rm(f)->xClose(real(f)); }
int x_read(sqlite3_file* f, void* buf, int amount, sqlite3_int64 offset) {
  return rm(f)->xRead(real(f), buf, amount, offset);
}
int x_write(sqlite3_file* f, const void* buf, int amount, sqlite3_int64 offset) {
  int rc = SQLITE_OK;
  const int64_t pass = reinterpret_cast<FaultFile*>(f)->control->admit_write(amount, rc);
  if (pass > 0) {
    const int wrc = rm(f)->xWrite(real(f), buf, int(pass), offset);
    if (wrc != SQLITE_OK) return wrc;
  }
  return rc;
}
int x_truncate(sqlite3_file* f, sqlite3_int64 size) { return rm(f)->xTruncate(real(f), size); }
int x_sync(sqlite3_file* f, int flags) {
  const int rc = reinterpret_cast<FaultFile*>(f)->control->admit_sync();
  if (rc != SQLITE_OK) return rc;
  return rm(f)->xSync(real(f), flags);
}
int x_file_size(sqlite3_file* f, sqlite3_int64* size) { return rm(f)->xFileSize(real(f), size); }
int x_lock(sqlite3_file* f, int level) { return rm(f)->xLock(real(f), level); }
int x_unlock(sqlite3_file* f, int level) { return rm(f)->xUnlock(real(f), level); }
int x_check_reserved_lock(sqlite3_file* f, int* out) {
  return rm(f)->xCheckReservedLock(real(f), out);
}
int x_file_control(sqlite3_file* f, int op, void* arg) {
  return rm(f)->xFileControl(real(f), op, arg);
}
int x_sector_size(sqlite3_file* f) { return rm(f)->xSectorSize(real(f)); }
int x_device_characteristics(sqlite3_file* f) { return rm(f)->xDeviceCharacteristics(real(f)); }
int x_shm_map(sqlite3_file* f, int page, int size, int extend, void volatile** out) {
  if (rm(f)->iVersion < 2 || !rm(f)->xShmMap) return SQLITE_IOERR_SHMMAP;
  return rm(f)->xShmMap(real(f), page, size, extend, out);
}
int x_shm_lock(sqlite3_file* f, int offset, int n, int flags) {
  if (rm(f)->iVersion < 2 || !rm(f)->xShmLock) return SQLITE_IOERR_SHMLOCK;
  return rm(f)->xShmLock(real(f), offset, n, flags);
}
void x_shm_barrier(sqlite3_file* f) {
  if (rm(f)->iVersion >= 2 && rm(f)->xShmBarrier) rm(f)->xShmBarrier(real(f));
}
int x_shm_unmap(sqlite3_file* f, int delete_flag) {
  if (rm(f)->iVersion < 2 || !rm(f)->xShmUnmap) return SQLITE_OK;
  return rm(f)->xShmUnmap(real(f), delete_flag);
}
int x_fetch(sqlite3_file* f, sqlite3_int64 offset, int amount, void** out) {
  if (rm(f)->iVersion < 3 || !rm(f)->xFetch) {
    *out = nullptr;
    return SQLITE_OK;
  }
  return rm(f)->xFetch(real(f), offset, amount, out);
}
int x_unfetch(sqlite3_file* f, sqlite3_int64 offset, void* p) {
  if (rm(f)->iVersion < 3 || !rm(f)->xUnfetch) return SQLITE_OK;
  return rm(f)->xUnfetch(real(f), offset, p);
}

const sqlite3_io_methods kMethods = {
    3,
    x_close,
    x_read,
    x_write,
    x_truncate,
    x_sync,
    x_file_size,
    x_lock,
    x_unlock,
    x_check_reserved_lock,
    x_file_control,
    x_sector_size,
    x_device_characteristics,
    x_shm_map,
    x_shm_lock,
    x_shm_barrier,
    x_shm_unmap,
    x_fetch,
    x_unfetch,
};

int v_open(sqlite3_vfs* vfs, const char* name, sqlite3_file* file, int flags, int* out_flags) {
  Registered* r = reg(vfs);
  auto* ff = reinterpret_cast<FaultFile*>(file);
  ff->control = r->control.get();
  ff->real = reinterpret_cast<sqlite3_file*>(ff + 1);
  ff->real->pMethods = nullptr;
  const int rc = r->real->xOpen(r->real, name, ff->real, flags, out_flags);
  // SQLite calls xClose only when pMethods is set; mirror what the real VFS did.
  ff->base.pMethods = ff->real->pMethods ? &kMethods : nullptr;
  return rc;
}
int v_delete(sqlite3_vfs* vfs, const char* name, int sync_dir) {
  return reg(vfs)->real->xDelete(reg(vfs)->real, name, sync_dir);
}
int v_access(sqlite3_vfs* vfs, const char* name, int flags, int* out) {
  return reg(vfs)->real->xAccess(reg(vfs)->real, name, flags, out);
}
int v_full_pathname(sqlite3_vfs* vfs, const char* name, int n, char* out) {
  return reg(vfs)->real->xFullPathname(reg(vfs)->real, name, n, out);
}
void* v_dl_open(sqlite3_vfs* vfs, const char* name) {
  return reg(vfs)->real->xDlOpen(reg(vfs)->real, name);
}
void v_dl_error(sqlite3_vfs* vfs, int n, char* out) {
  reg(vfs)->real->xDlError(reg(vfs)->real, n, out);
}
void (*v_dl_sym(sqlite3_vfs* vfs, void* handle, const char* sym))(void) {
  return reg(vfs)->real->xDlSym(reg(vfs)->real, handle, sym);
}
void v_dl_close(sqlite3_vfs* vfs, void* handle) {
  reg(vfs)->real->xDlClose(reg(vfs)->real, handle);
}
int v_randomness(sqlite3_vfs* vfs, int n, char* out) {
  return reg(vfs)->real->xRandomness(reg(vfs)->real, n, out);
}
int v_sleep(sqlite3_vfs* vfs, int us) { return reg(vfs)->real->xSleep(reg(vfs)->real, us); }
int v_current_time(sqlite3_vfs* vfs, double* out) {
  return reg(vfs)->real->xCurrentTime(reg(vfs)->real, out);
}
int v_get_last_error(sqlite3_vfs* vfs, int n, char* out) {
  return reg(vfs)->real->xGetLastError(reg(vfs)->real, n, out);
}
int v_current_time_int64(sqlite3_vfs* vfs, sqlite3_int64* out) {
  return reg(vfs)->real->xCurrentTimeInt64(reg(vfs)->real, out);
}
int v_set_system_call(sqlite3_vfs* vfs, const char* name, sqlite3_syscall_ptr p) {
  return reg(vfs)->real->xSetSystemCall(reg(vfs)->real, name, p);
}
sqlite3_syscall_ptr v_get_system_call(sqlite3_vfs* vfs, const char* name) {
  return reg(vfs)->real->xGetSystemCall(reg(vfs)->real, name);
}
const char* v_next_system_call(sqlite3_vfs* vfs, const char* name) {
  return reg(vfs)->real->xNextSystemCall(reg(vfs)->real, name);
}

}  // namespace

FaultVfs& register_fault_vfs(const std::string& name) {
  static std::mutex mutex;
  static std::map<std::string, std::unique_ptr<Registered>> registry;
  std::lock_guard lock(mutex);
  if (auto it = registry.find(name); it != registry.end()) return *it->second->control;

  if (sqlite3_initialize() != SQLITE_OK) throw std::runtime_error("sqlite3_initialize failed");
  sqlite3_vfs* real = sqlite3_vfs_find(nullptr);
  if (!real) throw std::runtime_error("no default SQLite VFS to wrap");
  if (real->iVersion < 3)
    throw std::runtime_error("the default SQLite VFS is older than version 3");

  auto r = std::make_unique<Registered>();
  r->control = std::make_unique<FaultVfs>(name);
  r->name = name;
  r->real = real;
  sqlite3_vfs& v = r->vfs;
  v.iVersion = 3;
  v.szOsFile = int(sizeof(FaultFile)) + real->szOsFile;
  v.mxPathname = real->mxPathname;
  v.zName = r->name.c_str();
  v.pAppData = r.get();
  v.xOpen = v_open;
  v.xDelete = v_delete;
  v.xAccess = v_access;
  v.xFullPathname = v_full_pathname;
  v.xDlOpen = v_dl_open;
  v.xDlError = v_dl_error;
  v.xDlSym = v_dl_sym;
  v.xDlClose = v_dl_close;
  v.xRandomness = v_randomness;
  v.xSleep = v_sleep;
  v.xCurrentTime = v_current_time;
  v.xGetLastError = v_get_last_error;
  v.xCurrentTimeInt64 = v_current_time_int64;
  v.xSetSystemCall = v_set_system_call;
  v.xGetSystemCall = v_get_system_call;
  v.xNextSystemCall = v_next_system_call;
  if (sqlite3_vfs_register(&v, 0) != SQLITE_OK)
    throw std::runtime_error("cannot register SQLite VFS '" + name + "'");
  FaultVfs& control = *r->control;
  registry.emplace(name, std::move(r));
  return control;
}

}  // namespace modalab::storage
