#include "services/common/dds.h"

#include <fnmatch.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/rtps/common/InstanceHandle.h>
#include <fastdds/dds/publisher/qos/DataWriterQos.hpp>
#include <fastdds/dds/publisher/qos/PublisherQos.hpp>
#include <fastdds/dds/subscriber/qos/DataReaderQos.hpp>
#include <fastdds/dds/subscriber/qos/SubscriberQos.hpp>
#include <set>
#include <sstream>
#include <stdexcept>

#include <spdlog/spdlog.h>

#include "services/common/keystore.h"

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
std::string claims_topic(const std::string& s) { return "modalab/" + s + "/claims"; }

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

// The participants discovered, and (secured) the subject in each one's identity token,
// by GUID prefix. Discovery reports a secured participant only once it has
// authenticated, and its GUID prefix is derived from its certificate's subject, so the
// pair is what the handshake proved.
class Participant::Identities : public dds::DomainParticipantListener {
 public:
  void on_participant_discovery(dds::DomainParticipant*, eprosima::fastrtps::rtps::ParticipantDiscoveryInfo&& info) override {
    using Status = eprosima::fastrtps::rtps::ParticipantDiscoveryInfo;
    if (info.status == Status::REMOVED_PARTICIPANT || info.status == Status::DROPPED_PARTICIPANT) {
      std::lock_guard lock(mutex);
      discovered.erase(info.info.m_guid.guidPrefix);
      subjects.erase(info.info.m_guid.guidPrefix);
      return;
    }
    if (info.status != Status::DISCOVERED_PARTICIPANT && info.status != Status::CHANGED_QOS_PARTICIPANT) return;
    {
      std::lock_guard lock(mutex);
      discovered.insert(info.info.m_guid.guidPrefix);
    }
    for (const auto& p : info.info.identity_token_.properties())
      if (p.name() == "dds.cert.sn") {
        std::lock_guard lock(mutex);
        subjects[info.info.m_guid.guidPrefix] = rfc2253(p.value());
      }
  }
  // A participant whose handshake failed (no identity of this lab's CA, expired, revoked,
  // or permissions that do not verify): Fast DDS ignores it; the log says so once per
  // participant, so a lab sees who knocked rather than silence.
  void onParticipantAuthentication(dds::DomainParticipant*,
                                   eprosima::fastrtps::rtps::ParticipantAuthenticationInfo&& info) override {
    if (info.status != eprosima::fastrtps::rtps::ParticipantAuthenticationInfo::UNAUTHORIZED_PARTICIPANT) return;
    {
      std::lock_guard lock(mutex);
      if (refused.size() > 4096) refused.clear();  // a rogue with ever new GUIDs: bounded
      if (!refused.insert(info.guid.guidPrefix).second) return;
    }
    std::ostringstream guid;
    guid << info.guid.guidPrefix;
    spdlog::warn("refused participant {}: it failed authentication (an identity of another CA, expired, revoked, "
                 "or permissions that do not verify); nothing it sends is accepted",
                 guid.str());
  }
  // The token carries OpenSSL's one-line form ("/O=lab/CN=stand1"); the keystore and the
  // permissions use RFC 2253 ("CN=stand1,O=lab"): the same RDNs, last first.
  static std::string rfc2253(const std::string& oneline) {
    if (oneline.empty() || oneline[0] != '/') return oneline;
    std::vector<std::string> rdns;
    size_t start = 1;
    while (start <= oneline.size()) {
      const size_t slash = oneline.find('/', start);
      rdns.push_back(oneline.substr(start, slash == std::string::npos ? std::string::npos : slash - start));
      if (slash == std::string::npos) break;
      start = slash + 1;
    }
    std::string out;
    for (auto it = rdns.rbegin(); it != rdns.rend(); ++it) out += (out.empty() ? "" : ",") + *it;
    return out;
  }
  mutable std::mutex mutex;
  std::map<eprosima::fastrtps::rtps::GuidPrefix_t, std::string> subjects;
  std::set<eprosima::fastrtps::rtps::GuidPrefix_t> refused;
  std::set<eprosima::fastrtps::rtps::GuidPrefix_t> discovered;
};

size_t Participant::discovered_participants() const {
  std::lock_guard lock(identities_->mutex);
  return identities_->discovered.size();
}

std::string Participant::subject_of(const eprosima::fastrtps::rtps::InstanceHandle_t& publication) const {
  if (!identities_ || !secured()) return "";  // unsecured, a peer's token proves nothing
  const auto guid = eprosima::fastrtps::rtps::iHandle2GUID(publication);
  std::lock_guard lock(identities_->mutex);
  auto it = identities_->subjects.find(guid.guidPrefix);
  return it == identities_->subjects.end() ? "" : it->second;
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
  dds::DomainParticipantQos qos;
  if (factory->get_participant_qos_from_profile("modalab_participant", qos) != ReturnCode_t::RETCODE_OK)
    throw std::runtime_error("no participant profile modalab_participant in " + g_loaded_profiles);
  if (!options.keystore.empty()) {
    // Checked here: Fast DDS refuses a bad identity, signature or grant without saying why.
    if (options.identity.empty())
      throw std::invalid_argument("--keystore " + options.keystore + " needs --identity NAME (env MODALAB_IDENTITY)");
    if (options.domain > security::kMaxSecuredDomain)
      throw std::invalid_argument("domain id " + std::to_string(options.domain) + ": a secured lab uses domains 0.." +
                                  std::to_string(security::kMaxSecuredDomain) + " (the keystore's governance covers those)");
    const security::ParticipantIdentity id = security::load_identity(options.keystore, options.identity);
    role_ = id.role;
    if (!id.partitions.empty() && std::none_of(id.partitions.begin(), id.partitions.end(), [&](const std::string& p) {
          return ::fnmatch(p.c_str(), options.partition.c_str(), 0) == 0;
        }))
      throw std::invalid_argument(refused("join", "partition '" + options.partition + "'"));
    for (const auto& [name, value] : security::participant_properties(id))
      qos.properties().properties().emplace_back(name, value);
  }
  identities_ = std::make_unique<Identities>();
  participant_ = factory->create_participant(uint32_t(options.domain), qos, identities_.get(), dds::StatusMask::none());
  if (!participant_)
    throw std::runtime_error("Fast DDS could not create a participant on domain " +
                             std::to_string(options.domain) + " with profile " +
                             "modalab_participant of " + g_loaded_profiles +
                             (options.keystore.empty() ? "" : " and the identity " + options.identity + " of " + options.keystore));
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
  if (!w && secured()) throw std::invalid_argument(refused("publish", topic->get_name()));
  if (!w)
    throw std::runtime_error("Fast DDS could not create a writer on " + topic->get_name() +
                             " with profile " + profile);
  return w;
}

dds::DataReader* Participant::reader(dds::Topic* topic, const std::string& profile,
                                     dds::DataReaderListener* l) {
  dds::DataReader* r = subscriber_->create_datareader_with_profile(topic, profile, l);
  if (!r && secured()) throw std::invalid_argument(refused("subscribe to", topic->get_name()));
  if (!r)
    throw std::runtime_error("Fast DDS could not create a reader on " + topic->get_name() +
                             " with profile " + profile);
  return r;
}

std::string Participant::unanswered_hint() const {
  if (!secured()) return "; a secured lab answers only participants with --keystore DIR --identity NAME";
  return "; secured as " + options_.identity + " of " + options_.keystore +
         ": the lab's services may use another keystore, or refuse this identity (revoked, expired)";
}

std::string Participant::refused(const char* action, const std::string& what) const {
  return "identity " + options_.identity + " (" + (role_.empty() ? "no role" : role_) + ") may not " + action + " " +
         what + (options_.partition.empty() ? "" : " in partition '" + options_.partition + "'") +
         " (its permissions in " + options_.keystore + "/identities/" + options_.identity + "/permissions.xml)";
}

void Participant::remove(dds::DataWriter* w) {
  if (w) publisher_->delete_datawriter(w);
}
void Participant::remove(dds::DataReader* r) {
  if (r) subscriber_->delete_datareader(r);
}

}  // namespace modalab::services
