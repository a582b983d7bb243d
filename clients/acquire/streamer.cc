#include "clients/acquire/streamer.h"

#include <spdlog/spdlog.h>

#include <chrono>
#include <cmath>
#include <deque>
#include <fastdds/dds/core/status/PublicationMatchedStatus.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <thread>

#include "idl/modalabPubSubTypes.h"
#include "services/common/cli.h"
#include "services/common/convert.h"
#include "services/common/dds.h"
#include "services/common/process.h"

namespace modalab::clients {
namespace dds = eprosima::fastdds::dds;
using Clock = std::chrono::steady_clock;
using services::now_ns;

void StreamerOptions::validate() const {
  if (run_id.empty()) throw std::invalid_argument("--run is required");
  if (source_id.empty()) throw std::invalid_argument("--source is empty");
  if (!(block_ms >= 10 && block_ms <= 100))
    throw std::invalid_argument("--block-ms must be 10..100 ms, is " + std::to_string(block_ms));
  if (!(timeout_s > 0)) throw std::invalid_argument("--timeout must be positive");
  if (window_blocks == 0) throw std::invalid_argument("window must hold at least one block");
}

namespace {

struct Pending {
  msg::SampleBlock block;
  bool sent = false;
};

double seconds_since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

}  // namespace

StreamSummary stream_run(services::Participant& p, BlockSource& src, const StreamerOptions& o) {
  o.validate();
  StreamSummary sum;
  core::data::RunSpec spec = src.spec();
  spec.run_id = o.run_id;
  spec.source = o.source_id;
  if (spec.start_time_ns == 0) spec.start_time_ns = now_ns();
  core::data::validate_run(spec);
  const double fs = spec.sample_rate_hz();
  const uint32_t per_block = std::max<uint32_t>(1, uint32_t(std::lround(fs * o.block_ms / 1000)));
  const uint64_t total = src.total_samples();
  const uint64_t total_blocks = (total + per_block - 1) / per_block;
  const uint32_t nch = uint32_t(spec.channels.size());

  auto* runs = p.writer(p.topic<msg::RunSpecPubSubType>(services::kRunsTopic), "state_writer");
  auto* chans =
      p.writer(p.topic<msg::ChannelSpecPubSubType>(services::kChannelsTopic), "state_writer");
  auto* samples =
      p.writer(p.topic<msg::SampleBlockPubSubType>(services::kSamplesTopic), "samples_writer");
  auto* acks = p.reader(p.topic<msg::IngestAckPubSubType>(services::kAcksTopic), "state_reader");
  struct Cleanup {
    services::Participant& p;
    std::vector<dds::DataWriter*> w;
    dds::DataReader* r;
    ~Cleanup() {
      for (auto* x : w) p.remove(x);
      p.remove(r);
    }
  } cleanup{p, {runs, chans, samples}, acks};

  msg::RunSpec rm = services::to_msg(spec);
  runs->write(&rm);
  for (const auto& c : spec.channels) {
    msg::ChannelSpec cm = services::to_msg(spec.run_id, c);
    chans->write(&cm);
  }
  spdlog::info("run {}: {} channels at {} Hz, {} samples in {} blocks of {} ({} ms)", spec.run_id,
               nch, fs, total, total_blocks, per_block, o.block_ms);

  std::deque<Pending> pending;  // in sequence order
  uint64_t next_seq = 0;
  int64_t stored_through = -1;
  bool acked_once = false;
  std::string ingest_id;
  auto last_ack = Clock::now();
  auto last_progress = Clock::now();
  auto last_print = Clock::now();
  auto started = Clock::now();
  int64_t last_through_seen = -2;
  std::string last_store_error;

  auto fail = [&](int code, const std::string& m) {
    sum.exit_code = code;
    sum.message = m;
    sum.stored_through = stored_through;
    sum.seconds = seconds_since(started);
    return sum;
  };

  auto beat = [&] {
    if (o.heartbeat) o.heartbeat();
  };
  double resend_after = o.resend_after_s;
  bool resend_now = false;  // the ingest lost a batch (store error): re-send at once
  auto last_store_error_resend = Clock::now() - std::chrono::seconds(10);
  auto handle_acks = [&]() -> int {
    msg::IngestAck a;
    dds::SampleInfo info;
    while (acks->take_next_sample(&a, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data || a.run_id() != spec.run_id || a.source() != o.source_id) continue;
      last_ack = Clock::now();
      if (!acked_once && a.status() == msg::ACK_STORE_ERROR) {
        // The ingest has our description but cannot store it yet (a full or read-only
        // disk): not registered. Wait, saying why once.
        if (a.message() != last_store_error) {
          last_store_error = a.message();
          spdlog::warn("ingest cannot register run {} yet: {} (waiting)", spec.run_id, a.message());
        }
        continue;
      }
      if (!acked_once) {
        acked_once = true;
        ingest_id = a.ingest_id();
      } else if (a.ingest_id() != ingest_id) {
        spdlog::warn("ingest changed ({} -> {}): re-sending {} unacknowledged blocks", ingest_id,
                     a.ingest_id(), pending.size());
        ingest_id = a.ingest_id();
        for (auto& b : pending) b.sent = false;
        resend_after = o.resend_after_s;
      }
      sum.duplicates_at_ingest = a.duplicates();
      if (a.stored_through() > stored_through) {
        stored_through = a.stored_through();
        last_progress = Clock::now();
      }
      while (!pending.empty() && int64_t(pending.front().block.sequence_number()) <= stored_through)
        pending.pop_front();
      if (a.status() == msg::ACK_REJECTED) {
        sum.message = a.message();
        return services::kExitBadInput;
      }
      if (a.status() == msg::ACK_STORE_ERROR) {
        if (a.message() != last_store_error) {
          last_store_error = a.message();
          spdlog::warn("ingest could not store: {} (blocks kept, re-sending)", a.message());
        }
        // The batch is gone at the ingest. Re-send, at most twice a second so that a
        // full disk is not hammered.
        if (seconds_since(last_store_error_resend) > 0.5) {
          resend_now = true;
          last_store_error_resend = Clock::now();
        }
      }
    }
    return 0;
  };

  // 1. Wait until an ingest service has registered the run.
  while (!acked_once) {
    beat();
    if (services::stop_requested()) return fail(services::kExitTimeout, "interrupted");
    if (int rc = handle_acks())
      return fail(rc, "run " + spec.run_id + " refused by ingest: " + sum.message);
    if (acked_once) break;
    if (seconds_since(last_ack) > o.timeout_s)
      return fail(services::kExitTimeout, "no ingest service acknowledged run " + spec.run_id +
                                              " within " + std::to_string(int(o.timeout_s)) +
                                              " s (is modalab-ingestd running on domain " +
                                              std::to_string(p.options().domain) + ", partition '" +
                                              p.options().partition + "'?" + p.unanswered_hint() +
                                              ")");
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  // The samples topic is VOLATILE: wait until the ingest's reader has matched our writer,
  // or the first blocks would go to nobody (they would be re-sent, but only after a stall).
  for (dds::PublicationMatchedStatus st;;) {
    beat();
    samples->get_publication_matched_status(st);
    if (st.current_count > 0) break;
    if (services::stop_requested()) return fail(services::kExitTimeout, "interrupted");
    if (seconds_since(last_ack) > o.timeout_s)
      return fail(services::kExitTimeout, "the ingest service acknowledged run " + spec.run_id +
                                              " but never subscribed to its samples");
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  // 2. Resume after what is already stored (a restart of this client).
  if (stored_through >= 0) {
    const uint64_t skip = uint64_t(stored_through + 1);
    sum.skipped_on_resume = skip;
    std::vector<float> buf;  // the skipped blocks, generated again to keep the source in step
    for (uint64_t s = 0; s < skip && next_seq < total_blocks; ++s, ++next_seq) {
      const uint64_t first = next_seq * per_block;
      src.next(uint32_t(std::min<uint64_t>(per_block, total - first)), buf);
    }
    spdlog::info("run {}: ingest already stores blocks 0..{}; resuming at {}", spec.run_id,
                 stored_through, next_seq);
  }
  const auto t0 = Clock::now();
  const uint64_t first_block_sent = next_seq;

  // 3. Stream, keep, re-send.
  auto last_stall_resend = Clock::now();
  for (;;) {
    beat();
    if (services::stop_requested())
      return fail(services::kExitTimeout, "interrupted with " + std::to_string(pending.size()) +
                                              " blocks not yet acknowledged");
    // Produce blocks into the window.
    while (pending.size() < o.window_blocks && next_seq < total_blocks) {
      const uint64_t first = next_seq * per_block;
      const uint32_t n = uint32_t(std::min<uint64_t>(per_block, total - first));
      if (o.realtime) {
        // Block k is complete (its last sample acquired) at t0 + (k+1) * block time.
        const auto due =
            t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(
                     double(first + n - first_block_sent * per_block) / fs));
        const auto now = Clock::now();
        if (now < due) break;
        sum.max_lag_s = std::max(sum.max_lag_s, std::chrono::duration<double>(now - due).count());
      }
      Pending pb;
      src.next(n, pb.block.samples());  // straight into the block: no copy of 4 MB per block
      pb.block.run_id(spec.run_id);
      pb.block.source(o.source_id);
      pb.block.sequence_number(next_seq);
      pb.block.first_sample(first);
      pb.block.channel_count(nch);
      pb.block.sample_count(n);
      pb.block.sample_rate_hz(fs);
      pending.push_back(std::move(pb));
      ++next_seq;
      sum.samples += n;
    }
    sum.max_pending = std::max(sum.max_pending, pending.size());
    if (pending.size() >= o.window_blocks && next_seq < total_blocks) sum.window_full = true;
    // Send what is unsent, in order.
    for (auto& pb : pending) {
      if (pb.sent) continue;
      pb.block.sent_time_ns(now_ns());
      if (!samples->write(&pb.block)) break;  // history full (write() is bool in 2.9)
      pb.sent = true;
      ++sum.blocks;
      sum.megabytes += double(pb.block.samples().size()) * 4 / 1e6;
    }
    if (int rc = handle_acks()) return fail(rc, "ingest rejected a block: " + sum.message);
    if (pending.empty() && next_seq >= total_blocks) break;
    // Stalled: nothing new stored for a while although blocks are out. Re-send them all
    // (the store drops duplicates), and wait twice as long before the next such re-send:
    // DDS delivers reliably to a live reader, so a stall is far more often a slow ingest
    // than a lost block, and re-sending everything to a slow ingest makes it slower.
    // Progress again, as long after the last stall re-send as the stall time: the ingest
    // has caught up, back to the base stall time.
    if (resend_after > o.resend_after_s && stored_through > last_through_seen &&
        seconds_since(last_stall_resend) > resend_after)
      resend_after = o.resend_after_s;
    const bool stalled =
        !pending.empty() && pending.front().sent && seconds_since(last_progress) > resend_after;
    if (stalled || resend_now) {
      spdlog::info("{}: re-sending {} blocks from {}",
                   resend_now ? std::string("ingest lost a batch")
                              : fmt::format("no progress for {:.1f} s", resend_after),
                   pending.size(), pending.empty() ? 0 : pending.front().block.sequence_number());
      for (auto& pb : pending) {
        if (pb.sent) ++sum.resent;
        pb.sent = false;
      }
      if (stalled) {
        resend_after = std::min(2 * resend_after, std::max(o.resend_after_s, o.timeout_s / 2));
        last_stall_resend = Clock::now();
      }
      resend_now = false;
      last_progress = Clock::now();
    }
    if (seconds_since(last_ack) > o.timeout_s)
      return fail(services::kExitTimeout,
                  "no acknowledgement for " + std::to_string(int(o.timeout_s)) + " s; " +
                      std::to_string(pending.size()) + " blocks from " +
                      (pending.empty() ? std::string("-")
                                       : std::to_string(pending.front().block.sequence_number())) +
                      " not acknowledged as stored");
    if (o.progress && seconds_since(last_print) >= 1.0) {
      last_print = Clock::now();
      const double frac = total_blocks ? double(stored_through + 1) / double(total_blocks) : 1;
      spdlog::info("run {}: {:5.1f} % stored (through block {} of {}), {} pending, {:.1f} MB/s",
                   spec.run_id, 100 * frac, stored_through, total_blocks, pending.size(),
                   sum.megabytes / std::max(1e-9, seconds_since(started)));
    }
    if (last_through_seen == stored_through)
      std::this_thread::sleep_for(std::chrono::milliseconds(o.realtime ? 2 : 1));
    last_through_seen = stored_through;
  }
  sum.stored_through = stored_through;
  sum.seconds = seconds_since(started);
  sum.message = "all " + std::to_string(total_blocks) + " blocks of run " + spec.run_id +
                " stored (through block " + std::to_string(stored_through) + ")";
  return sum;
}

}  // namespace modalab::clients
