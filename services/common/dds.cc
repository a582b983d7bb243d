#include "services/common/dds.h"

#include <fastdds/rtps/common/InstanceHandle.h>
#include <fastdds/rtps/transport/shared_mem/SharedMemTransportDescriptor.h>
#include <fcntl.h>
#include <fnmatch.h>
#include <spdlog/spdlog.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/dds/log/Log.hpp>
#include <fastdds/dds/log/StdoutErrConsumer.hpp>
#include <fastdds/dds/publisher/qos/DataWriterQos.hpp>
#include <fastdds/dds/publisher/qos/PublisherQos.hpp>
#include <fastdds/dds/subscriber/qos/DataReaderQos.hpp>
#include <fastdds/dds/subscriber/qos/SubscriberQos.hpp>
#include <fastdds/dds/topic/IContentFilter.hpp>
#include <fastdds/dds/topic/IContentFilterFactory.hpp>
#include <filesystem>
#include <optional>
#include <set>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "services/common/keystore.h"
#include "services/common/process.h"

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

// Each participant created, and each remote one's discovery and authentication, are logged
// at debug, and at info while Fast DDS's own log is on (MODALAB_FASTDDS_LOG): a service's log
// then says which participant never authenticated which.
namespace {
spdlog::level::level_enum g_discovery_log_level = spdlog::level::debug;

std::string guid_text(const eprosima::fastrtps::rtps::GuidPrefix_t& prefix) {
  std::ostringstream out;
  out << prefix;
  return out.str();
}
}  // namespace

// The participants discovered, and (secured) the subject in each one's identity token,
// by GUID prefix. Fast DDS 2.9.1 reports a secured participant's discovery before its
// handshake (the token is then only claimed), but nothing it sends is accepted until the
// handshake has proved the certificate, and its GUID prefix is derived from the
// certificate's subject: the subject of a publication's GUID is what the handshake proved.
class Participant::Identities : public dds::DomainParticipantListener {
 public:
  void on_participant_discovery(
      dds::DomainParticipant*, eprosima::fastrtps::rtps::ParticipantDiscoveryInfo&& info) override {
    using Status = eprosima::fastrtps::rtps::ParticipantDiscoveryInfo;
    static const char* kStatus[] = {"discovered", "changed", "removed", "dropped", "ignored"};
    spdlog::log(g_discovery_log_level, "participant {} {}", guid_text(info.info.m_guid.guidPrefix),
                unsigned(info.status) < 5 ? kStatus[unsigned(info.status)] : "?");
    if (info.status == Status::REMOVED_PARTICIPANT || info.status == Status::DROPPED_PARTICIPANT) {
      std::lock_guard lock(mutex);
      discovered.erase(info.info.m_guid.guidPrefix);
      subjects.erase(info.info.m_guid.guidPrefix);
      announced.erase(info.info.m_guid.guidPrefix);
      handshaking.erase(info.info.m_guid.guidPrefix);
      authorized.erase(info.info.m_guid.guidPrefix);
      return;
    }
    if (info.status != Status::DISCOVERED_PARTICIPANT &&
        info.status != Status::CHANGED_QOS_PARTICIPANT)
      return;
    std::string subject;  // as its identity token claims it (proven only by the handshake)
    for (const auto& p : info.info.identity_token_.properties())
      if (p.name() == "dds.cert.sn") subject = rfc2253(p.value());
    const auto& guid = info.info.m_guid.guidPrefix;
    std::lock_guard lock(mutex);
    discovered.insert(guid);
    if (!subject.empty()) subjects[guid] = subject;
    // A participant of this lab (its certificate's O= is the lab's) has a handshake to
    // finish with this one; another lab's, or one refused, never will (Fast DDS reports
    // nothing when the other side refuses the handshake this one began).
    if (!lab.empty() && organisation_of(subject) == lab && !authorized.count(guid) &&
        !refused.count(guid))
      handshaking.emplace(guid, std::chrono::steady_clock::now());
    const auto& ud = info.info.m_userData.data_vec();
    if (auto a = parse_announcement(std::string(ud.begin(), ud.end()))) announced[guid] = *a;
  }
  // The O= of an RFC 2253 subject ("CN=stand1,O=lab" -> "lab"); "" without one.
  static std::string organisation_of(const std::string& subject) {
    size_t at = 0;
    while (at < subject.size()) {
      const size_t comma = subject.find(',', at);
      const std::string rdn = subject.substr(at, comma == std::string::npos ? comma : comma - at);
      if (rdn.rfind("O=", 0) == 0) return rdn.substr(2);
      if (comma == std::string::npos) break;
      at = comma + 1;
    }
    return "";
  }
  // A participant whose handshake failed (no identity of this lab's CA, expired, revoked,
  // or permissions that do not verify): Fast DDS ignores it; the log says so once per
  // participant, so a lab sees who knocked rather than silence.
  void onParticipantAuthentication(
      dds::DomainParticipant*,
      eprosima::fastrtps::rtps::ParticipantAuthenticationInfo&& info) override {
    spdlog::log(g_discovery_log_level, "participant {} {}", guid_text(info.guid.guidPrefix),
                info.status == info.AUTHORIZED_PARTICIPANT ? "authorized" : "unauthorized");
    {
      std::lock_guard lock(mutex);
      handshaking.erase(info.guid.guidPrefix);  // done, either way
      if (info.status == info.AUTHORIZED_PARTICIPANT && authorized.size() < 4096)
        authorized.insert(info.guid.guidPrefix);
    }
    if (info.status !=
        eprosima::fastrtps::rtps::ParticipantAuthenticationInfo::UNAUTHORIZED_PARTICIPANT)
      return;
    {
      std::lock_guard lock(mutex);
      if (refused.size() > 4096) refused.clear();  // a rogue with ever new GUIDs: bounded
      if (!refused.insert(info.guid.guidPrefix).second) return;
    }
    spdlog::warn(
        "refused participant {}: it failed authentication (an identity of another CA, expired, "
        "revoked, "
        "or permissions that do not verify); nothing it sends is accepted",
        guid_text(info.guid.guidPrefix));
  }
  // The token carries OpenSSL's one-line form ("/O=lab/CN=stand1"); the keystore and the
  // permissions use RFC 2253 ("CN=stand1,O=lab"): the same RDNs, last first.
  static std::string rfc2253(const std::string& oneline) {
    if (oneline.empty() || oneline[0] != '/') return oneline;
    std::vector<std::string> rdns;
    size_t start = 1;
    while (start <= oneline.size()) {
      const size_t slash = oneline.find('/', start);
      rdns.push_back(
          oneline.substr(start, slash == std::string::npos ? std::string::npos : slash - start));
      if (slash == std::string::npos) break;
      start = slash + 1;
    }
    std::string out;
    for (auto it = rdns.rbegin(); it != rdns.rend(); ++it) out += (out.empty() ? "" : ",") + *it;
    return out;
  }
  // What DdsOptions::service announces: {service, partition}.
  static std::string announcement(const DdsOptions& o) {
    return o.service.empty() ? "" : "modalab\nservice=" + o.service + "\npartition=" + o.partition;
  }
  static std::optional<std::pair<std::string, std::string>> parse_announcement(
      const std::string& text) {
    const std::string head = "modalab\nservice=", mid = "\npartition=";
    if (text.rfind(head, 0) != 0) return std::nullopt;
    const size_t m = text.find(mid, head.size());
    if (m == std::string::npos) return std::nullopt;
    return std::pair{text.substr(head.size(), m - head.size()), text.substr(m + mid.size())};
  }
  std::string lab;  // secured: this participant's lab (its certificate's O=), set before use
  mutable std::mutex mutex;
  std::map<eprosima::fastrtps::rtps::GuidPrefix_t, std::pair<std::string, std::string>> announced;
  std::map<eprosima::fastrtps::rtps::GuidPrefix_t, std::string> subjects;
  std::set<eprosima::fastrtps::rtps::GuidPrefix_t> refused;
  std::set<eprosima::fastrtps::rtps::GuidPrefix_t> discovered;
  // Secured participants discovered whose handshake has not ended (since when), and those
  // whose handshake succeeded (an authorization may be reported before the discovery).
  std::map<eprosima::fastrtps::rtps::GuidPrefix_t, std::chrono::steady_clock::time_point>
      handshaking;
  std::set<eprosima::fastrtps::rtps::GuidPrefix_t> authorized;
  // The handshakes begun more than `limit` ago that have not ended.
  std::vector<std::string> stalled(std::chrono::steady_clock::duration limit) const {
    std::lock_guard lock(mutex);
    std::vector<std::string> out;
    const auto now = std::chrono::steady_clock::now();
    for (const auto& [guid, since] : handshaking)
      if (now - since > limit) out.push_back(guid_text(guid));
    return out;
  }
  bool any_discovered() const {
    std::lock_guard lock(mutex);
    return !discovered.empty();
  }
  bool handshakes_pending() const {
    std::lock_guard lock(mutex);
    return !handshaking.empty();
  }
};

size_t Participant::discovered_participants() const {
  std::lock_guard lock(identities_->mutex);
  return identities_->discovered.size();
}

std::vector<std::string> Participant::discovered_service_partitions(
    const std::string& service) const {
  std::lock_guard lock(identities_->mutex);
  std::vector<std::string> out;
  for (const auto& [guid, a] : identities_->announced)
    if (a.first == service && identities_->discovered.count(guid)) out.push_back(a.second);
  return out;
}

std::string Participant::subject_of(
    const eprosima::fastrtps::rtps::InstanceHandle_t& publication) const {
  if (!identities_ || !secured()) return "";  // unsecured, a peer's token proves nothing
  const auto guid = eprosima::fastrtps::rtps::iHandle2GUID(publication);
  std::lock_guard lock(identities_->mutex);
  auto it = identities_->subjects.find(guid.guidPrefix);
  return it == identities_->subjects.end() ? "" : it->second;
}

// The filter of reader_for_client: a sample passes when its second string field (CDR,
// after the 4-byte encapsulation header: uint32 length with the NUL, the bytes, padding
// to 4) equals the reader's client id. Evaluated by the writer's participant for each
// matched filtered reader, or by the reader's when the writer's does not know the class.
class Participant::ClientFilterFactory : public dds::IContentFilterFactory {
 public:
  struct Filter final
      : dds::IContentFilter {  // final: deleted as itself (the interface has no virtual destructor)
    std::string client_id;
    bool evaluate(const SerializedPayload& payload, const FilterSampleInfo&,
                  const GUID_t&) const override {
      const uint8_t* d = payload.data;
      const uint32_t n = payload.length;
      if (n < 8) return true;  // not ours to judge: let the reader see it
      const bool le = d[1] == 0x01 || d[1] == 0x03;
      auto u32 = [&](uint64_t at) {
        return le ? uint32_t(d[at]) | uint32_t(d[at + 1]) << 8 | uint32_t(d[at + 2]) << 16 |
                        uint32_t(d[at + 3]) << 24
                  : uint32_t(d[at + 3]) | uint32_t(d[at + 2]) << 8 | uint32_t(d[at + 1]) << 16 |
                        uint32_t(d[at]) << 24;
      };
      // 64-bit offsets: a length field near 2^32 must not wrap around into the payload.
      uint64_t at = 4;  // the first string: request_id
      at += 4 + uint64_t(u32(at));
      at = 4 + ((at - 4 + 3) & ~uint64_t(3));
      if (at + 4 > n) return true;
      const uint32_t len2 = u32(at);
      at += 4;
      if (len2 == 0 || at + len2 > n) return true;
      return len2 - 1 == client_id.size() &&
             std::memcmp(d + at, client_id.data(), client_id.size()) == 0;
    }
  };
  ReturnCode_t create_content_filter(const char*, const char*,
                                     const eprosima::fastdds::dds::TopicDataType*, const char*,
                                     const ParameterSeq& parameters,
                                     dds::IContentFilter*& filter) override {
    if (parameters.length() != 1) return ReturnCode_t::RETCODE_BAD_PARAMETER;
    auto* f = filter ? static_cast<Filter*>(filter) : new Filter();
    f->client_id = parameters[0];
    filter = f;
    return ReturnCode_t::RETCODE_OK;
  }
  ReturnCode_t delete_content_filter(const char*, dds::IContentFilter* filter) override {
    delete static_cast<Filter*>(filter);
    return ReturnCode_t::RETCODE_OK;
  }
};

namespace {
std::once_flag g_profiles_once;
std::string g_loaded_profiles;

// Participant ids this process released, and when: the GUID prefix of a participant is the
// host, this process and its participant id, so a participant made again with the id of one
// just deleted here would have that one's GUID, and the others may not yet have dropped it
// (they would take the newcomer for the old one, keys and all). An id released here is
// taken again only after the lease of the profile (4 s) and a margin.
std::mutex g_released_ids_mutex;
std::map<uint32_t, std::chrono::steady_clock::time_point> g_released_ids;
constexpr auto kReleasedIdQuarantine = std::chrono::seconds(10);

// How long a handshake may stay unfinished before a participant joins again, and how many
// joins it makes in all.
constexpr auto kHandshakeStall = std::chrono::seconds(5);
constexpr int kJoinAttempts = 3;

std::string join_names(const std::vector<std::string>& names) {
  std::string out;
  for (const auto& n : names) out += (out.empty() ? "" : ", ") + n;
  return out;
}

void release_participant_id(int id) {
  if (id < 0) return;
  std::lock_guard lock(g_released_ids_mutex);
  g_released_ids[uint32_t(id)] = std::chrono::steady_clock::now();
}

// Deletes `participant` (without entities) and quarantines its id.
void leave_domain(dds::DomainParticipant* participant) {
  const int id = participant->get_qos().wire_protocol().participant_id;
  dds::DomainParticipantFactory::get_instance()->delete_participant(participant);
  release_participant_id(id);
}

bool released_recently(uint32_t id) {
  std::lock_guard lock(g_released_ids_mutex);
  auto it = g_released_ids.find(id);
  return it != g_released_ids.end() &&
         std::chrono::steady_clock::now() - it->second < kReleasedIdQuarantine;
}

// Fast DDS 2.9.1 gives a new participant the lowest participant id whose ports are free,
// and with it that id's shared-memory ports (/dev/shm/fastrtps_port<N>). A port whose
// listener was killed (SIGKILL, a crash) still has its lock file, unlocked; the new
// participant takes it for abandoned, removes the segment and creates another of the
// same name, while every process that wrote to the killed one keeps the removed segment
// mapped and goes on writing into it: the restarted process is discovered (multicast)
// but never receives a sample, an acknowledgement or a discovery reply. (The survivors
// notice only when the killed listener was idle when it died; eProsima/Fast-DDS#4728
// fixed it after 2.9.) So a participant here takes the first id none of whose two
// unicast ports has a lock file (and that this process did not release just now): a live
// participant's (Fast DDS would move on anyway) or a killed one's (left alone for `fastdds shm
// clean`, which removes it when no process has it mapped, e.g. after a reboot). Returns -1 (Fast
// DDS chooses) when the profile sets an id, uses no shared memory, or every id of the domain has
// one.
int participant_id_clear_of_killed_ports(const dds::DomainParticipantQos& qos, int domain) {
  if (qos.wire_protocol().participant_id >= 0) return -1;
  bool shm = qos.transport().use_builtin_transports;
  for (const auto& t : qos.transport().user_transports)
    shm = shm || std::dynamic_pointer_cast<eprosima::fastdds::rtps::SharedMemTransportDescriptor>(
                     t) != nullptr;
  if (!shm) return -1;
  const auto& port = qos.wire_protocol().port;
  const uint32_t domain_base = port.portBase + port.domainIDGain * uint32_t(domain);
  auto lock_file = [](uint32_t n) { return "/dev/shm/fastrtps_port" + std::to_string(n) + "_el"; };
  for (uint32_t id = 0;; ++id) {
    const uint32_t meta = domain_base + port.offsetd1 + port.participantIDGain * id;
    const uint32_t user = domain_base + port.offsetd3 + port.participantIDGain * id;
    // Stay within the domain's own port range (the next domain's starts there).
    if (std::max(meta, user) >= domain_base + port.domainIDGain || std::max(meta, user) > 65535)
      return -1;
    if (::access(lock_file(meta).c_str(), F_OK) != 0 &&
        ::access(lock_file(user).c_str(), F_OK) != 0 && !released_recently(id))
      return int(id);
  }
}

// Fast DDS logs only its errors unless told otherwise; MODALAB_FASTDDS_LOG=warning (or info,
// which this Debian build mostly compiles out) shows its warnings, and logs at info each
// participant's discoveries and authorizations (a handshake that never finishes).
void set_fastdds_log_verbosity(const char* level) {
  // Everything Fast DDS logs to stderr: its default consumer writes to stdout, where a
  // command's --json output goes.
  auto to_stderr = std::make_unique<dds::StdoutErrConsumer>();
  to_stderr->stderr_threshold(dds::Log::Kind::Info);
  dds::Log::ClearConsumers();
  dds::Log::RegisterConsumer(std::move(to_stderr));
  if (!level || !*level) return;
  const std::string l = level;
  if (l != "error" && l != "warning" && l != "info") {
    spdlog::warn("MODALAB_FASTDDS_LOG={} ignored: error, warning or info", l);
    return;
  }
  g_discovery_log_level = spdlog::level::info;
  if (l == "error")
    dds::Log::SetVerbosity(dds::Log::Kind::Error);
  else if (l == "warning")
    dds::Log::SetVerbosity(dds::Log::Kind::Warning);
  else
    dds::Log::SetVerbosity(dds::Log::Kind::Info);
}

// Held while a participant's id is chosen and its ports opened, so two modalab processes
// starting at once on one host do not choose the same id (the second would then be moved
// by Fast DDS onto the next ports, which may be a killed process's). Released at the end
// of the scope; no lock (an unwritable /dev/shm) only loses that guarantee.
class HostParticipantLock {
 public:
  HostParticipantLock() {
    // Read-only is enough for flock, and lets another user's processes lock a file this
    // user created (made 0666 at creation, whatever the umask).
    const char* path = "/dev/shm/modalab_participant_ids.lock";
    fd_ = ::open(path, O_RDONLY | O_CLOEXEC);
    if (fd_ < 0 && (fd_ = ::open(path, O_CREAT | O_RDONLY | O_CLOEXEC, 0666)) >= 0)
      ::fchmod(fd_, 0666);
    int rc = -1;
    while (fd_ >= 0 && (rc = ::flock(fd_, LOCK_EX)) != 0 && errno == EINTR) {
    }
    if (fd_ >= 0 && rc != 0) {
      ::close(fd_);
      fd_ = -1;
    }
    if (fd_ < 0) spdlog::debug("no host-wide participant id lock ({}): ids chosen unlocked", path);
  }
  ~HostParticipantLock() {
    if (fd_ >= 0) ::close(fd_);
  }
  HostParticipantLock(const HostParticipantLock&) = delete;
  HostParticipantLock& operator=(const HostParticipantLock&) = delete;

 private:
  int fd_ = -1;
};
}  // namespace

Participant::Participant(const DdsOptions& options) : options_(options) {
  auto* factory = dds::DomainParticipantFactory::get_instance();
  std::string file = options.qos_file.empty() ? find_qos_file() : options.qos_file;
  std::call_once(g_profiles_once, [&] {
    set_fastdds_log_verbosity(std::getenv("MODALAB_FASTDDS_LOG"));
    if (factory->load_XML_profiles_file(file) != ReturnCode_t::RETCODE_OK)
      throw std::runtime_error("Fast DDS could not load the QoS profiles in " + file);
    g_loaded_profiles = file;
  });
  if (options.domain < 0 || options.domain > 232)
    throw std::invalid_argument("domain id " + std::to_string(options.domain) + " outside 0..232");
  dds::DomainParticipantQos qos;
  std::string lab;  // secured: the lab of its identity
  if (factory->get_participant_qos_from_profile("modalab_participant", qos) !=
      ReturnCode_t::RETCODE_OK)
    throw std::runtime_error("no participant profile modalab_participant in " + g_loaded_profiles);
  if (!options.keystore.empty()) {
    // Checked here: Fast DDS refuses a bad identity, signature or grant without saying why.
    if (options.identity.empty())
      throw std::invalid_argument("--keystore " + options.keystore +
                                  " needs --identity NAME (env MODALAB_IDENTITY)");
    if (options.domain > security::kMaxSecuredDomain)
      throw std::invalid_argument("domain id " + std::to_string(options.domain) +
                                  ": a secured lab uses domains 0.." +
                                  std::to_string(security::kMaxSecuredDomain) +
                                  " (the keystore's governance covers those)");
    const security::ParticipantIdentity id =
        security::load_identity(options.keystore, options.identity);
    lab = id.lab;
    role_ = id.role;
    granted_partitions_ = id.partitions;
    if (!id.partitions.empty() &&
        std::none_of(id.partitions.begin(), id.partitions.end(), [&](const std::string& p) {
          return ::fnmatch(p.c_str(), options.partition.c_str(), 0) == 0;
        }))
      throw std::invalid_argument(refused("join", "partition '" + options.partition + "'"));
    for (const auto& [name, value] : security::participant_properties(id))
      qos.properties().properties().emplace_back(name, value);
  }
  if (const std::string a = Identities::announcement(options); !a.empty())
    qos.user_data().data_vec(std::vector<eprosima::fastrtps::rtps::octet>(a.begin(), a.end()));
  auto join = [&] {
    identities_ = std::make_unique<Identities>();
    identities_->lab = lab;
    HostParticipantLock host_lock;
    if (const int id = participant_id_clear_of_killed_ports(qos, options.domain); id >= 0) {
      qos.wire_protocol().participant_id = id;
      participant_ = factory->create_participant(uint32_t(options.domain), qos, identities_.get(),
                                                 dds::StatusMask::none());
      qos.wire_protocol().participant_id = -1;  // refused (another process's id?): Fast DDS chooses
    }
    if (!participant_)
      participant_ = factory->create_participant(uint32_t(options.domain), qos, identities_.get(),
                                                 dds::StatusMask::none());
    if (!participant_)
      throw std::runtime_error(
          "Fast DDS could not create a participant on domain " + std::to_string(options.domain) +
          " with profile " + "modalab_participant of " + g_loaded_profiles +
          (options.keystore.empty()
               ? ""
               : " and the identity " + options.identity + " of " + options.keystore));
    // The QoS keeps the id given; one Fast DDS chose (no shared memory) it does not show.
    const int id = participant_->get_qos().wire_protocol().participant_id;
    spdlog::log(g_discovery_log_level, "participant {} ({}) on domain {}",
                guid_text(participant_->guid().guidPrefix),
                id >= 0 ? "id " + std::to_string(id) : std::string("id chosen by Fast DDS"),
                options.domain);
  };
  try {
    join();
    const auto& period =
        qos.wire_protocol().builtin.discovery_config.leaseDuration_announcementperiod;
    const auto announced_within = std::chrono::seconds(period.seconds) +
                                  std::chrono::nanoseconds(period.nanosec) +
                                  std::chrono::milliseconds(100);
    auto wait_for_handshakes = [&]() -> std::vector<std::string> {
      // The others are discovered within milliseconds (their replies to the first
      // announcement), a handshake then takes 10-50 ms (up to 1 s measured under load); with
      // nobody discovered yet, until their next announcement.
      constexpr auto kSettle = std::chrono::milliseconds(300);
      const auto t0 = std::chrono::steady_clock::now();
      const auto horizon = t0 + announced_within;
      for (;;) {
        std::vector<std::string> stalled = identities_->stalled(kHandshakeStall);
        if (!stalled.empty()) return stalled;
        const auto now = std::chrono::steady_clock::now();
        if ((now - t0 >= kSettle && !identities_->handshakes_pending() &&
             (now >= horizon || identities_->any_discovered())) ||
            now > horizon + kHandshakeStall + std::chrono::seconds(1) || stop_requested() ||
            now >= options.deadline)
          return {};
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
    };
    // Fast DDS 2.9.1 sometimes leaves the security handshake of two participants unfinished for
    // good, both having discovered the other (3 of 99 secured demos failed so on a loaded
    // 2-core host, SHM or UDP alike; every other pair done within 1 s): they never match, and the
    // request or run waits out its timeout. A participant whose handshake with another of its
    // lab has not ended 5 s after the discovery joins again under a new GUID (a new handshake with
    // everyone), at most twice and once per stalled partner; the others drop the old one at
    // its dispose or lease end.
    std::set<std::string> stalled_before;
    for (int attempt = 2; secured() && attempt <= kJoinAttempts; ++attempt) {
      const std::vector<std::string> stalled = wait_for_handshakes();
      if (stalled.empty()) break;
      const std::string guid = guid_text(participant_->guid().guidPrefix);
      // The same ones again: not a lost handshake but a participant that never finishes one
      // (e.g. its permissions refused after its authentication, which Fast DDS reports to no
      // listener): joining again would only delay this one.
      if (std::all_of(stalled.begin(), stalled.end(),
                      [&](const std::string& g) { return stalled_before.count(g) > 0; })) {
        spdlog::warn(
            "participant {}: the security handshake with {} did not finish within {} s again; "
            "going on without it (a participant whose permissions were refused, or that does "
            "not answer)",
            guid, join_names(stalled),
            std::chrono::duration_cast<std::chrono::seconds>(kHandshakeStall).count());
        break;
      }
      stalled_before.insert(stalled.begin(), stalled.end());
      spdlog::warn(
          "participant {}: the security handshake with {} did not finish within {} s; joining "
          "domain {} again as a new participant (attempt {} of {})",
          guid, join_names(stalled),
          std::chrono::duration_cast<std::chrono::seconds>(kHandshakeStall).count(), options.domain,
          attempt, kJoinAttempts);
      leave_domain(participant_);
      participant_ = nullptr;
      join();
    }
    discovery_horizon_ = std::chrono::steady_clock::now() + announced_within;
    client_filters_ = std::make_unique<ClientFilterFactory>();
    if (participant_->register_content_filter_factory(kClientFilterClass, client_filters_.get()) !=
        ReturnCode_t::RETCODE_OK)
      throw std::runtime_error("Fast DDS refused the content filter " +
                               std::string(kClientFilterClass));
    dds::PublisherQos pq = dds::PUBLISHER_QOS_DEFAULT;
    dds::SubscriberQos sq = dds::SUBSCRIBER_QOS_DEFAULT;
    if (!options.partition.empty()) {
      pq.partition().push_back(options.partition.c_str());
      sq.partition().push_back(options.partition.c_str());
    }
    publisher_ = participant_->create_publisher(pq);
    subscriber_ = participant_->create_subscriber(sq);
    if (!publisher_ || !subscriber_) throw std::runtime_error("Fast DDS: no publisher/subscriber");
  } catch (...) {
    // Thrown once the participant exists (a rejoin, the content filter, the publisher): it
    // goes now, while its listener (identities_) lives; a constructor that throws runs no
    // destructor.
    leave();
    throw;
  }
}

Participant::~Participant() { leave(); }

void Participant::leave() {
  if (!participant_) return;
  participant_->delete_contained_entities();
  participant_->unregister_content_filter_factory(kClientFilterClass);
  leave_domain(participant_);
  participant_ = nullptr;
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

Participant::Scope Participant::scope(const std::vector<std::string>& partitions) {
  if (partitions.empty()) return {publisher_, subscriber_};
  std::lock_guard lock(mutex_);
  Scope& s = scopes_[partitions];
  if (!s.publisher) {
    dds::PublisherQos pq = dds::PUBLISHER_QOS_DEFAULT;
    dds::SubscriberQos sq = dds::SUBSCRIBER_QOS_DEFAULT;
    if (partitions != std::vector<std::string>{""})  // {""}: the default partition, no names
      for (const auto& p : partitions) {
        pq.partition().push_back(p.c_str());
        sq.partition().push_back(p.c_str());
      }
    s.publisher = participant_->create_publisher(pq);
    s.subscriber = participant_->create_subscriber(sq);
    if (!s.publisher || !s.subscriber)
      throw std::runtime_error("Fast DDS: no publisher/subscriber for other partitions");
  }
  return s;
}

std::vector<std::vector<std::string>> Participant::lab_scopes() const {
  if (!granted_partitions_.empty()) return {granted_partitions_};
  return {{"*"}, {""}};
}

std::chrono::milliseconds DdsOptions::left(std::chrono::milliseconds full) const {
  if (deadline == std::chrono::steady_clock::time_point::max()) return full;
  const auto rest = std::chrono::duration_cast<std::chrono::milliseconds>(
      deadline - std::chrono::steady_clock::now());
  return std::clamp(rest, std::chrono::milliseconds(0), full);
}

size_t Participant::announced_in_lab(const std::string& service) const {
  const auto partitions = discovered_service_partitions(service);
  return size_t(std::count_if(partitions.begin(), partitions.end(),
                              [&](const std::string& p) { return lab_reaches(p); }));
}

bool Participant::lab_reaches(const std::string& partition) const {
  for (const auto& scope : lab_scopes())
    for (const auto& q :
         scope)  // Fast DDS: a pattern matches by fnmatch, "" only the default partition
      if (q.empty() || partition.empty() ? q == partition
                                         : ::fnmatch(q.c_str(), partition.c_str(), 0) == 0)
        return true;
  return false;
}

dds::DataWriter* Participant::writer(dds::Topic* topic, const std::string& profile,
                                     dds::DataWriterListener* l,
                                     const std::vector<std::string>& partitions) {
  dds::DataWriter* w =
      scope(partitions).publisher->create_datawriter_with_profile(topic, profile, l);
  if (!w && secured()) throw std::invalid_argument(refused("publish", topic->get_name()));
  if (!w)
    throw std::runtime_error("Fast DDS could not create a writer on " + topic->get_name() +
                             " with profile " + profile);
  return w;
}

dds::DataReader* Participant::reader(dds::Topic* topic, const std::string& profile,
                                     dds::DataReaderListener* l,
                                     const std::vector<std::string>& partitions) {
  return make_reader(topic, topic->get_name(), profile, l, partitions);
}

dds::DataReader* Participant::make_reader(dds::TopicDescription* topic,
                                          const std::string& topic_name, const std::string& profile,
                                          dds::DataReaderListener* l,
                                          const std::vector<std::string>& partitions) {
  dds::DataReader* r =
      scope(partitions).subscriber->create_datareader_with_profile(topic, profile, l);
  if (!r && secured()) throw std::invalid_argument(refused("subscribe to", topic_name));
  if (!r)
    throw std::runtime_error("Fast DDS could not create a reader on " + topic_name +
                             " with profile " + profile);
  return r;
}

std::string Participant::unanswered_hint() const {
  if (!secured())
    return "; a secured lab answers only participants with --keystore DIR --identity NAME";
  return "; secured as " + options_.identity + " of " + options_.keystore +
         ": the lab's services may use another keystore, or refuse this identity (revoked, "
         "expired)";
}

std::string Participant::refused(const char* action, const std::string& what) const {
  return "identity " + options_.identity + " (" + (role_.empty() ? "no role" : role_) +
         ") may not " + action + " " + what +
         (options_.partition.empty() ? "" : " in partition '" + options_.partition + "'") +
         " (its permissions in " + options_.keystore + "/identities/" + options_.identity +
         "/permissions.xml)";
}

dds::DataReader* Participant::reader_for_client(dds::Topic* topic, const std::string& profile,
                                                const std::string& client_id,
                                                const std::vector<std::string>& partitions) {
  dds::ContentFilteredTopic* cft = nullptr;
  {
    std::lock_guard lock(mutex_);
    const std::string name = topic->get_name() + "|client|" + std::to_string(++filtered_count_);
    cft = participant_->create_contentfilteredtopic(name, topic, "client_id = %0", {client_id},
                                                    kClientFilterClass);
  }
  if (!cft)
    throw std::runtime_error("Fast DDS could not filter " + topic->get_name() + " by client id");
  dds::DataReader* r = nullptr;
  try {
    r = make_reader(cft, topic->get_name(), profile, nullptr, partitions);
  } catch (...) {
    participant_->delete_contentfilteredtopic(cft);
    throw;
  }
  std::lock_guard lock(mutex_);
  filtered_[r] = cft;
  return r;
}

// Through the entity's own publisher or subscriber: it may be in other partitions.
void Participant::remove(dds::DataWriter* w) {
  if (w) const_cast<dds::Publisher*>(w->get_publisher())->delete_datawriter(w);
}
void Participant::remove(dds::DataReader* r) {
  if (!r) return;
  const_cast<dds::Subscriber*>(r->get_subscriber())->delete_datareader(r);
  std::lock_guard lock(mutex_);
  if (auto it = filtered_.find(r); it != filtered_.end()) {
    participant_->delete_contentfilteredtopic(it->second);
    filtered_.erase(it);
  }
}

}  // namespace modalab::services
