// dds_peer: one end of a reliable modalab/samples stream, for the participant-restart
// tests (participant_restart_test.cc). Prints one line per event, flushed, so a test
// can follow it in its log.
//
//   dds_peer write DOMAIN PARTITION        writes a block every 10 ms until SIGTERM
//   dds_peer read DOMAIN PARTITION         prints "received SEQ" for every block
//   dds_peer read DOMAIN PARTITION --stall takes one block, prints "stalled", and then
//                                          never returns from its data callback, which
//                                          holds the shared-memory receive thread busy:
//                                          how a process under load is caught by SIGKILL
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <fastdds/dds/publisher/DataWriterListener.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <string>
#include <thread>

#include "idl/modalabPubSubTypes.h"
#include "services/common/dds.h"

namespace {

volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }

namespace dds = eprosima::fastdds::dds;
using namespace modalab;

class Printer : public dds::DataReaderListener {
 public:
  explicit Printer(bool stall) : stall_(stall) {}
  void on_data_available(dds::DataReader* r) override {
    msg::SampleBlock b;
    dds::SampleInfo info;
    while (r->take_next_sample(&b, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      std::printf("received %llu\n", static_cast<unsigned long long>(b.sequence_number()));
      std::fflush(stdout);
      if (stall_) {
        std::printf("stalled\n");
        std::fflush(stdout);
        for (;;) std::this_thread::sleep_for(std::chrono::hours(1));
      }
    }
  }

 private:
  bool stall_;
};

class MatchPrinter : public dds::DataWriterListener {
 public:
  void on_publication_matched(dds::DataWriter*, const dds::PublicationMatchedStatus& s) override {
    std::printf("matched %d\n", s.current_count);
    std::fflush(stdout);
  }
};

}  // namespace

int main(int argc, char** argv) {
  const std::string mode = argc > 1 ? argv[1] : "";
  if (argc < 4 || (mode != "write" && mode != "read")) {
    std::fprintf(stderr, "usage: dds_peer write|read DOMAIN PARTITION [--stall]\n");
    return 2;
  }
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  services::DdsOptions o;
  o.domain = std::atoi(argv[2]);
  o.partition = argv[3];
  services::Participant p(o);
  auto* topic = p.topic<msg::SampleBlockPubSubType>(services::kSamplesTopic);
  if (mode == "write") {
    MatchPrinter matches;
    auto* w = p.writer(topic, "samples_writer", &matches);
    msg::SampleBlock b;
    b.run_id("restart");
    b.source("dds_peer");
    b.channel_count(1);
    b.sample_count(16);
    b.samples().assign(16, 0.5f);
    for (uint64_t k = 0; !g_stop; ++k) {
      b.sequence_number(k);
      if (!w->write(&b)) std::printf("write %llu timed out\n", static_cast<unsigned long long>(k));
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    p.remove(w);
    return 0;
  }
  Printer printer(argc > 4 && std::string(argv[4]) == "--stall");
  auto* r = p.reader(topic, "samples_reader", &printer);
  std::printf("reading\n");
  std::fflush(stdout);
  while (!g_stop) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  p.remove(r);
  return 0;
}
