// Starting and stopping the other modalab binaries (`modalab up`, `modalab demo`, the
// multi-process tests): fork/exec with arguments, SIGTERM then SIGKILL.
#pragma once

#include <sys/types.h>

#include <chrono>
#include <optional>
#include <string>
#include <vector>

namespace modalab::services {

class ChildProcess {
 public:
  ChildProcess() = default;
  // Starts `program` with `args`; stdout/stderr go to `log_file` when given (appended),
  // else are inherited. Throws std::runtime_error when it cannot start.
  ChildProcess(const std::string& program, const std::vector<std::string>& args,
               const std::string& log_file = "");
  ChildProcess(ChildProcess&& o) noexcept;
  ChildProcess& operator=(ChildProcess&& o) noexcept;
  ~ChildProcess();  // terminates a child still running

  pid_t pid() const { return pid_; }
  bool running();
  // Exit status (0-255, or 128+signal) once it has ended, within `timeout`.
  std::optional<int> wait(std::chrono::milliseconds timeout);
  void signal(int sig);
  // SIGTERM, then SIGKILL after `grace`; returns the exit status.
  int terminate(std::chrono::milliseconds grace = std::chrono::milliseconds(5000));

 private:
  pid_t pid_ = -1;
  std::optional<int> status_;
};

// The directory of the running executable (to find sibling binaries).
std::string executable_dir();

}  // namespace modalab::services
