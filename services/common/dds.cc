#include "services/common/dds.h"

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/qos/DataWriterQos.hpp>
#include <fastdds/dds/publisher/qos/PublisherQos.hpp>
#include <fastdds/dds/subscriber/qos/DataReaderQos.hpp>
#include <fastdds/dds/subscriber/qos/SubscriberQos.hpp>
#include <stdexcept>

#ifndef MODALAB_SOURCE_DIR
#define MODALAB_SOURCE_DIR ""
#endif

namespace modalab::services {
namespace dds = eprosima::fastdds::dds;
namespace fs = std::filesystem;

std::string request_topic(const std::string& s) { return "modalab/" + s + "/request"; }
std::string progress_topic(const std::string& s) { return "modalab/" + s + "/progress"; }
std::string reply_topic(const std::string& s) { return "modalab/" + s + "/reply"; }
std::string data_topic(const std::string& s) { return "modalab/" + s + "/data"; }

int default_domain() {
  const char* d = std::getenv("MODALAB_DOMAIN");
  if (!d || !*d) return 0;
  char* end = nullptr;
  long v = std::strtol(d, &end, 10);
  if (*end || v < 0 || v > 232)
    throw std::invalid_argument(std::string("MODALAB_DOMAIN='") + d +
                                "' is not a domain id 0..232");
  return int(v);
}

std::string default_partition() {
  const char* p = std::getenv("MODALAB_PARTITION");
  return p ? p : "";
}

std::string find_qos_file() {
  std::vector<std::string> tried;
  for (const char* var : {"MODALAB_QOS", "FASTRTPS_DEFAULT_PROFILES_FILE"}) {
    const char* v = std::getenv(var);
    if (v && *v) {
      if (fs::exists(v)) return v;
      throw std::runtime_error(std::string(var) + "=" + v + ": no such QoS profile file");
    }
  }
  std::error_code ec;
  fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    fs::path installed = exe.parent_path().parent_path() / "share/modalab/qos/modalab.xml";
    if (fs::exists(installed)) return installed;
    tried.push_back(installed);
  }
  fs::path source = fs::path(MODALAB_SOURCE_DIR) / "deploy/qos/modalab.xml";
  if (fs::exists(source)) return source;
  tried.push_back(source);
  std::string msg = "no modalab QoS profile file: set MODALAB_QOS; looked in";
  for (auto& t : tried) msg += " " + t;
  throw std::runtime_error(msg);
}

namespace {
std::once_flag g_profiles_once;
std::string g_loaded_profiles;
}  // namespace

Participant::Participant(const DdsOptions& options) : options_(options) {
  auto* factory = dds::DomainParticipantFactory::get_instance();
  std::string file = options.qos_file.empty() ? find_qos_file() : options.qos_file;
  std::call_once(g_profiles_once, [&] {
    if (factory->load_XML_profiles_file(file) != ReturnCode_t::RETCODE_OK)
      throw std::runtime_error("Fast DDS could not load the QoS profiles in " + file);
    g_loaded_profiles = file;
  });
  if (options.domain < 0 || options.domain > 232)
    throw std::invalid_argument("domain id " + std::to_string(options.domain) +
                                " outside 0..232");
  participant_ =
      factory->create_participant_with_profile(uint32_t(options.domain), "modalab_participant");
  if (!participant_)
    throw std::runtime_error("Fast DDS could not create a participant on domain " +
                             std::to_string(options.domain) + " with profile " +
                             "modalab_participant of " + g_loaded_profiles);
  dds::PublisherQos pq = dds::PUBLISHER_QOS_DEFAULT;
  dds::SubscriberQos sq = dds::SUBSCRIBER_QOS_DEFAULT;
  if (!options.partition.empty()) {
    pq.partition().push_back(options.partition.c_str());
    sq.partition().push_back(options.partition.c_str());
  }
  publisher_ = participant_->create_publisher(pq);
  subscriber_ = participant_->create_subscriber(sq);
  if (!publisher_ || !subscriber_) throw std::runtime_error("Fast DDS: no publisher/subscriber");
}

Participant::~Participant() {
  if (!participant_) return;
  participant_->delete_contained_entities();
  dds::DomainParticipantFactory::get_instance()->delete_participant(participant_);
}

dds::Topic* Participant::topic_impl(const std::string& name,
                                    const std::function<dds::TypeSupport()>& make) {
  std::lock_guard lock(mutex_);
  auto it = topics_.find(name);
  if (it != topics_.end()) return it->second;
  dds::TypeSupport type = make();
  type.register_type(participant_);  // same type twice is fine
  dds::Topic* t = participant_->create_topic(name, type.get_type_name(), dds::TOPIC_QOS_DEFAULT);
  if (!t) throw std::runtime_error("Fast DDS could not create topic " + name);
  topics_[name] = t;
  return t;
}

dds::DataWriter* Participant::writer(dds::Topic* topic, const std::string& profile,
                                     dds::DataWriterListener* l) {
  dds::DataWriter* w = publisher_->create_datawriter_with_profile(topic, profile, l);
  if (!w)
    throw std::runtime_error("Fast DDS could not create a writer on " + topic->get_name() +
                             " with profile " + profile);
  return w;
}

dds::DataReader* Participant::reader(dds::Topic* topic, const std::string& profile,
                                     dds::DataReaderListener* l) {
  dds::DataReader* r = subscriber_->create_datareader_with_profile(topic, profile, l);
  if (!r)
    throw std::runtime_error("Fast DDS could not create a reader on " + topic->get_name() +
                             " with profile " + profile);
  return r;
}

void Participant::remove(dds::DataWriter* w) {
  if (w) publisher_->delete_datawriter(w);
}
void Participant::remove(dds::DataReader* r) {
  if (r) subscriber_->delete_datareader(r);
}

}  // namespace modalab::services
