// A DDS domain id that no other test process holds while this object lives, so tests run
// side by side (ctest -j) never share a domain: a lab-wide lookup (which crosses
// partitions by design, IngestClient::list_runs_lab) cannot find another test's services,
// and no test's discovery traffic adds to another's. Held with flock on
// $TMPDIR/modalab-test-domain-ID.lock; released when the object or the process ends.
#pragma once

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cstdlib>
#include <string>

namespace modalab::testing {

class TestDomain {
 public:
  // The first free id of first..first+count-1, tried from first + start % count; when all
  // are held (more tests at once than ids), the one at start, unlocked.
  TestDomain(int first, int count, unsigned start) {
    const char* tmp = std::getenv("TMPDIR");
    const std::string dir = tmp && *tmp ? tmp : "/tmp";
    for (int k = 0; k < count; ++k) {
      const int d = first + int((start + unsigned(k)) % unsigned(count));
      const std::string lock = dir + "/modalab-test-domain-" + std::to_string(d) + ".lock";
      const int fd = ::open(lock.c_str(), O_CREAT | O_RDWR | O_CLOEXEC, 0666);
      if (fd < 0) continue;
      if (::flock(fd, LOCK_EX | LOCK_NB) == 0) {
        id_ = d;
        fd_ = fd;
        return;
      }
      ::close(fd);
    }
    id_ = first + int(start % unsigned(count));
  }
  ~TestDomain() {
    if (fd_ >= 0) ::close(fd_);
  }
  TestDomain(const TestDomain&) = delete;
  TestDomain& operator=(const TestDomain&) = delete;
  int id() const { return id_; }

 private:
  int id_ = 0;
  int fd_ = -1;
};

}  // namespace modalab::testing
