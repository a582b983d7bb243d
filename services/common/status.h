// Every modalab process announces itself on modalab/status once a second (name, role,
// version, host, pid, state and a JSON detail), which `modalab status` lists.
#pragma once

#include <atomic>
#include <functional>
#include <mutex>
#include <string>
#include <thread>

namespace eprosima::fastdds::dds {
class DataWriter;
}  // namespace eprosima::fastdds::dds

namespace modalab::services {

class Participant;  // services/common/dds.h

class StatusPublisher {
 public:
  // detail() is called from the publisher's thread and returns a JSON object text.
  StatusPublisher(Participant& participant, const std::string& name, const std::string& role,
                  std::function<std::string()> detail = {});
  ~StatusPublisher();  // publishes "stopping" and disposes the instance
  void set_state(const std::string& state);
  const std::string& instance() const { return instance_; }

 private:
  void publish();
  Participant& participant_;
  std::string name_, role_, instance_;
  std::function<std::string()> detail_;
  std::mutex mutex_;
  std::string state_ = "starting";
  int64_t start_ns_;
  eprosima::fastdds::dds::DataWriter* writer_ = nullptr;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

std::string version();  // MODALAB_VERSION

}  // namespace modalab::services
