// One DDS participant per process, created from the XML profiles in deploy/qos, with the
// domain and partition of the command line or the environment (CONTRACT.md "Binaries").
// Includes Fast DDS headers: include it from .cc files of services and clients only.
#pragma once

#include <chrono>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/ContentFilteredTopic.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace modalab::services {

// Topic names (docs/dds.md).
inline constexpr const char* kRunsTopic = "modalab/runs";
inline constexpr const char* kChannelsTopic = "modalab/channels";
inline constexpr const char* kSamplesTopic = "modalab/samples";
inline constexpr const char* kAcksTopic = "modalab/acks";
inline constexpr const char* kStatusTopic = "modalab/status";
std::string request_topic(const std::string& service);  // "modalab/<service>/request"
std::string progress_topic(const std::string& service);
std::string reply_topic(const std::string& service);
std::string data_topic(const std::string& service);
std::string claims_topic(const std::string& service);  // "modalab/<service>/claims"

struct DdsOptions {
  int domain = 0;
  std::string partition;  // empty: the default partition
  std::string qos_file;   // empty: find_qos_file()
  // DDS Security (services/common/keystore.h): a lab keystore and the identity to join
  // with; keystore empty: unsecured (identity ignored).
  std::string keystore, identity;
  // The service this process runs ("ingest"), announced with the partition in the
  // participant's user data ("modalab\nservice=ingest\npartition=stand1"), so that a
  // client knows which shards to wait for before discovery has matched their endpoints.
  std::string service;
  // A secured participant waits for its handshakes while it is made (and joins again when
  // one stalls, docs/dds.md): never past this instant. A command sets it from its
  // --timeout, so that the whole command keeps to it; a service leaves it open.
  std::chrono::steady_clock::time_point deadline = std::chrono::steady_clock::time_point::max();
  // What is left of `full` before the deadline: `full` when there is none, else
  // min(full, deadline − now), never below zero.
  std::chrono::milliseconds left(std::chrono::milliseconds full) const;
};

// --domain / --partition defaults: MODALAB_DOMAIN (else 0), MODALAB_PARTITION (else none).
int default_domain();
std::string default_partition();
// MODALAB_QOS, else FASTRTPS_DEFAULT_PROFILES_FILE, else ../share/modalab/qos/modalab.xml
// beside the executable, else the source tree's deploy/qos/modalab.xml. Throws
// std::runtime_error naming the places looked in when none exists.
std::string find_qos_file();

// The process's participant, its one publisher and one subscriber (both in the
// partition), and the topics created so far. Throws std::runtime_error when Fast DDS
// refuses (bad profile file, domain id out of range). With a keystore: the identity is
// checked first (std::invalid_argument naming the file and the rule), and a writer or
// reader its permissions refuse throws std::invalid_argument ("identity alice (viewer)
// may not publish modalab/samples").
class Participant {
 public:
  explicit Participant(const DdsOptions& options);
  ~Participant();
  Participant(const Participant&) = delete;
  Participant& operator=(const Participant&) = delete;

  // Registers PubSubType T once and creates (or returns) the topic `name`.
  template <class T>
  eprosima::fastdds::dds::Topic* topic(const std::string& name) {
    return topic_impl(name, [] { return eprosima::fastdds::dds::TypeSupport(new T()); });
  }
  // Writer/reader with the named QoS profile of deploy/qos/modalab.xml, in the
  // participant's own partition, or in `partitions` when given ({""}: the default
  // partition, an empty partition QoS) (a publisher and a
  // subscriber per set of partitions, made on first use: how a client reaches the ingest
  // shards of other stands, docs/dds.md "Ingest shards").
  eprosima::fastdds::dds::DataWriter* writer(
      eprosima::fastdds::dds::Topic* topic, const std::string& profile,
      eprosima::fastdds::dds::DataWriterListener* l = nullptr,
      const std::vector<std::string>& partitions = {});
  eprosima::fastdds::dds::DataReader* reader(
      eprosima::fastdds::dds::Topic* topic, const std::string& profile,
      eprosima::fastdds::dds::DataReaderListener* l = nullptr,
      const std::vector<std::string>& partitions = {});
  // A reader of `topic` that receives only the samples whose second field, a string,
  // equals `client_id` (the request/reply topics' client_id: a reply's bulk data goes to
  // the client that asked, not to every client's reader). The filter runs in the writer's
  // participant (every modalab participant registers it), so the others' samples are not
  // even sent; a KEEP_ALL reader of an idle client can then never fill up and stall the
  // writer for everyone.
  eprosima::fastdds::dds::DataReader* reader_for_client(
      eprosima::fastdds::dds::Topic* topic, const std::string& profile,
      const std::string& client_id, const std::vector<std::string>& partitions = {});
  void remove(eprosima::fastdds::dds::DataWriter* w);
  void remove(eprosima::fastdds::dds::DataReader* r);
  // The content filter class reader_for_client uses.
  static constexpr const char* kClientFilterClass = "MODALAB_CLIENT_ID";

  eprosima::fastdds::dds::DomainParticipant* get() { return participant_; }
  const DdsOptions& options() const { return options_; }
  // The partition sets that together reach every partition of the lab this participant
  // may use: {{"*"}, {""}} (every named partition, and the default one, which "*" does
  // not match in Fast DDS 2.9), or, for an identity confined to some partitions by its
  // keystore grant, {those}, so that no lab-wide endpoint is one its permissions refuse.
  // Two sets, not one {"*", ""}: through a Discovery Server an endpoint in both was
  // matched by the client but not by the service in the default partition (measured), so
  // requests went unanswered.
  std::vector<std::vector<std::string>> lab_scopes() const;
  // Whether an endpoint in `partition` is reached by the lab_scopes() endpoints.
  bool lab_reaches(const std::string& partition) const;
  // How many discovered participants announce `service` in a partition the lab_scopes()
  // endpoints reach: the instances a lab-wide call waits for.
  size_t announced_in_lab(const std::string& service) const;
  bool secured() const { return !options_.keystore.empty(); }
  // The certificate subject ("CN=stand1,O=lab") of the authenticated participant that
  // wrote a sample (SampleInfo::publication_handle); "" unsecured or not yet discovered.
  std::string subject_of(const eprosima::fastrtps::rtps::InstanceHandle_t& publication) const;
  // How many other participants are discovered now (secured: authenticated).
  size_t discovered_participants() const;
  // When every participant that was alive when this one was made has announced itself to
  // it: creation + the announcement period of the profile + 0.1 s. Before that, a
  // lab-wide listing may miss some (SIMPLE discovery found ~1 in 10 only at their next
  // announcement, 1 s later, on loopback).
  std::chrono::steady_clock::time_point discovery_horizon() const { return discovery_horizon_; }
  // The partitions of the discovered participants that announce `service`, one entry each.
  std::vector<std::string> discovered_service_partitions(const std::string& service) const;
  // What to add when nobody answers: unsecured, that the lab may require --keystore;
  // secured, that the lab may not accept this identity. Starts with "; ".
  std::string unanswered_hint() const;

 private:
  std::string refused(const char* action, const std::string& topic) const;
  // reader() and reader_for_client(): `topic_name` for messages (a filtered topic's own
  // name is an internal one).
  eprosima::fastdds::dds::DataReader* make_reader(eprosima::fastdds::dds::TopicDescription* topic,
                                                  const std::string& topic_name,
                                                  const std::string& profile,
                                                  eprosima::fastdds::dds::DataReaderListener* l,
                                                  const std::vector<std::string>& partitions);
  eprosima::fastdds::dds::Topic* topic_impl(
      const std::string& name, const std::function<eprosima::fastdds::dds::TypeSupport()>& make);

  // Deletes the participant and what it contains (the destructor; a constructor that throws).
  void leave();

  DdsOptions options_;
  std::string role_;                             // of the identity, when secured
  std::vector<std::string> granted_partitions_;  // of the identity; empty: every partition
  std::chrono::steady_clock::time_point discovery_horizon_;
  class Identities;  // the discovered participants and (secured) their subjects
  std::unique_ptr<Identities> identities_;
  eprosima::fastdds::dds::DomainParticipant* participant_ = nullptr;
  eprosima::fastdds::dds::Publisher* publisher_ = nullptr;
  eprosima::fastdds::dds::Subscriber* subscriber_ = nullptr;
  struct Scope {
    eprosima::fastdds::dds::Publisher* publisher = nullptr;
    eprosima::fastdds::dds::Subscriber* subscriber = nullptr;
  };
  Scope scope(const std::vector<std::string>& partitions);  // {} : the own one
  std::map<std::vector<std::string>, Scope> scopes_;  // other partitions' publishers, subscribers
  class ClientFilterFactory;
  std::unique_ptr<ClientFilterFactory> client_filters_;
  std::map<eprosima::fastdds::dds::DataReader*, eprosima::fastdds::dds::ContentFilteredTopic*>
      filtered_;
  uint64_t filtered_count_ = 0;
  std::mutex mutex_;
  std::map<std::string, eprosima::fastdds::dds::Topic*> topics_;
};

}  // namespace modalab::services
