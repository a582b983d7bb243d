#include "services/common/status.h"

#include <unistd.h>

#include <chrono>

#include "idl/modalabPubSubTypes.h"
#include "services/common/dds.h"
#include "services/common/process.h"

#ifndef MODALAB_VERSION
#define MODALAB_VERSION "0.0.0"
#endif

namespace modalab::services {

std::string version() { return MODALAB_VERSION; }

StatusPublisher::StatusPublisher(Participant& p, const std::string& name, const std::string& role,
                                 std::function<std::string()> detail)
    : participant_(p),
      name_(name),
      role_(role),
      instance_(instance_id(name)),
      detail_(std::move(detail)),
      start_ns_(now_ns()) {
  writer_ = p.writer(p.topic<msg::ServiceStatusPubSubType>(kStatusTopic), "state_writer");
  publish();
  thread_ = std::thread([this] {
    while (!stop_) {
      for (int i = 0; i < 20 && !stop_; ++i)
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      if (!stop_) publish();
    }
  });
}

StatusPublisher::~StatusPublisher() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  set_state("stopping");
  msg::ServiceStatus s;
  s.instance(instance_);
  writer_->dispose(&s, eprosima::fastrtps::rtps::c_InstanceHandle_Unknown);
  participant_.remove(writer_);
}

void StatusPublisher::set_state(const std::string& state) {
  {
    std::lock_guard lock(mutex_);
    state_ = state;
  }
  publish();
}

void StatusPublisher::publish() {
  msg::ServiceStatus s;
  s.instance(instance_);
  s.name(name_);
  s.role(role_);
  s.version(version());
  s.host(host_name());
  s.pid(int32_t(getpid()));
  {
    std::lock_guard lock(mutex_);
    s.state(state_);
  }
  s.uptime_ms((now_ns() - start_ns_) / 1000000);
  s.detail(detail_ ? detail_() : "{}");
  writer_->write(&s);
}

}  // namespace modalab::services
