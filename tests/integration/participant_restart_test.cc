// A process killed with SIGKILL and started again must be reached by the processes that
// survived it (docs/dds.md, "A restarted participant"). Fast DDS 2.9.1's shared-memory
// transport does not ensure it by itself: the new participant takes the lowest free
// participant id, hence the killed one's shared-memory ports; finding them abandoned, it
// removes and recreates them, while a survivor keeps writing into the removed segment it
// has mapped, unnoticed unless the killed process's receive thread happened to be idle
// when it died (eProsima/Fast-DDS#4728, fixed after 2.9). modalab's participants
// therefore never take an id whose ports a killed process left (services/common/dds.cc).
//
// The killed reader here is caught inside its data callback, its receive thread busy: the
// case in which a restarted ingestd or acquisition client under load was never matched by
// the process that survived (session 14's note).
#include <csignal>

#include "lab_fixture.h"

namespace modalab::testing {
namespace {

using namespace std::chrono_literals;

class ParticipantRestart : public Lab {
 protected:
  services::ChildProcess peer(const std::vector<std::string>& mode_args, const std::string& log) {
    std::vector<std::string> a{mode_args.front(), std::to_string(domain_), partition_};
    a.insert(a.end(), mode_args.begin() + 1, mode_args.end());
    return services::ChildProcess(bin("dds_peer"), a, path(log));
  }
};

TEST_F(ParticipantRestart, AReaderKilledInItsCallbackIsReplacedByOneTheWriterStillReaches) {
  auto writer = peer({"write"}, "writer.log");
  for (int round = 1; round <= 3; ++round) {
    const std::string stalled_log = "stalled-" + std::to_string(round) + ".log";
    auto stalled = peer({"read", "--stall"}, stalled_log);
    ASSERT_TRUE(log_shows(stalled_log, "stalled", 30s))
        << "round " << round << ": the reader to be killed never received a block\n"
        << log_text(stalled_log) << log_text("writer.log");
    stalled.signal(SIGKILL);
    stalled.wait(10s);
    // Its successor, started at once: the writer must reach it, within the killed
    // reader's lease (4 s) and the writer's blocking time, with margin.
    const std::string next_log = "next-" + std::to_string(round) + ".log";
    auto next = peer({"read"}, next_log);
    EXPECT_TRUE(log_shows(next_log, "received", 30s))
        << "round " << round << ": the reader started after a killed one received nothing in 30 s\n"
        << log_text(next_log) << log_text("writer.log");
    next.terminate();
  }
  EXPECT_TRUE(writer.running()) << log_text("writer.log");
}

}  // namespace
}  // namespace modalab::testing
