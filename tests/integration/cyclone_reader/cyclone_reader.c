/* cyclone_reader: reads one run's description (modalab/runs, modalab/channels) with
 * Eclipse Cyclone DDS, from types that idlc generated out of the same idl/modalab.idl
 * that fastddsgen compiles for modalab. It proves that a second DDS implementation can
 * read what modalab publishes (tests/integration/cyclone_interop.sh, docs/interop.md).
 *
 *   cyclone_reader --domain N --partition P --run RUN --seconds S [--stored-through K]
 *
 * Prints one JSON object per line on stdout for every received sample of RUN (other runs
 * are ignored), and exits 0 as soon as it holds the RunSpec and channel_count distinct
 * ChannelSpecs (and, with --stored-through K, an ingest service's IngestAck of RUN on
 * modalab/acks saying every block 0..K is stored), 1 when S seconds pass first (or on
 * SIGINT/SIGTERM), 2 on bad arguments or a DDS error. Diagnostics (matches, incompatible QoS) go to stderr. Transport and
 * discovery are Cyclone's own configuration (CYCLONEDDS_URI).
 */
#include <errno.h>
#include <inttypes.h>
#include <math.h>
#include <signal.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dds/dds.h"
#include "modalab.h"

#define MAX_CHANNELS 4096
#define MAX_SAMPLES 64

static volatile sig_atomic_t g_stop = 0;

static void on_signal(int sig) {
  (void)sig;
  g_stop = 1; /* the main loop wakes at least every 100 ms to look */
}

static void usage(FILE* f) {
  fprintf(f,
          "usage: cyclone_reader --domain N --partition P --run RUN --seconds S [--stored-through K]\n"
          "  Reads modalab/runs, modalab/channels and modalab/acks (RELIABLE, TRANSIENT_LOCAL,\n"
          "  partition P) with Cyclone DDS and prints one JSON line per sample of run RUN. Exit 0\n"
          "  once the RunSpec and all its ChannelSpecs arrived (and with --stored-through K, an\n"
          "  ack that blocks 0..K are stored), 1 on timeout, 2 on errors. Security (a keystore\n"
          "  identity) is Cyclone's configuration too (CYCLONEDDS_URI).\n");
}

static void json_string(FILE* f, const char* s) {
  fputc('"', f);
  for (const unsigned char* p = (const unsigned char*)(s ? s : ""); *p; ++p) {
    switch (*p) {
      case '"': fputs("\\\"", f); break;
      case '\\': fputs("\\\\", f); break;
      case '\n': fputs("\\n", f); break;
      case '\r': fputs("\\r", f); break;
      case '\t': fputs("\\t", f); break;
      case '\b': fputs("\\b", f); break;
      case '\f': fputs("\\f", f); break;
      default:
        if (*p < 0x20)
          fprintf(f, "\\u%04x", *p);
        else
          fputc(*p, f);
    }
  }
  fputc('"', f);
}

static void json_double(FILE* f, double v) {
  if (isfinite(v))
    fprintf(f, "%.17g", v);
  else
    fputs("null", f);
}

static const char* kind_name(modalab_msg_ChannelKind k) {
  switch (k) {
    case modalab_msg_ACCELERATION: return "ACCELERATION";
    case modalab_msg_FORCE: return "FORCE";
    case modalab_msg_ENCODER_ANGLE: return "ENCODER_ANGLE";
    case modalab_msg_TACHO_SPEED: return "TACHO_SPEED";
    case modalab_msg_TORQUE: return "TORQUE";
    case modalab_msg_DISPLACEMENT: return "DISPLACEMENT";
    case modalab_msg_VELOCITY: return "VELOCITY";
  }
  return "UNKNOWN";
}

static void print_run(const modalab_msg_RunSpec* r) {
  printf("{\"topic\":\"modalab/runs\",\"run_id\":");
  json_string(stdout, r->run_id);
  printf(",\"rig\":");
  json_string(stdout, r->rig);
  printf(",\"component_name\":");
  json_string(stdout, r->component_name);
  printf(",\"test_kind\":");
  json_string(stdout, r->test_kind);
  printf(",\"source\":");
  json_string(stdout, r->source);
  printf(",\"description\":");
  json_string(stdout, r->description);
  printf(",\"start_time_ns\":%" PRId64 ",\"channel_count\":%" PRIu32 "}\n", r->start_time_ns,
         r->channel_count);
  fflush(stdout);
}

static void print_channel(const modalab_msg_ChannelSpec* c) {
  printf("{\"topic\":\"modalab/channels\",\"run_id\":");
  json_string(stdout, c->run_id);
  printf(",\"index\":%" PRIu32 ",\"name\":", c->index);
  json_string(stdout, c->name);
  printf(",\"kind\":%d,\"kind_name\":\"%s\",\"node\":%" PRId32 ",\"direction\":%" PRId32
         ",\"unit\":",
         (int)c->kind, kind_name(c->kind), c->node, c->direction);
  json_string(stdout, c->unit);
  printf(",\"sensitivity\":");
  json_double(stdout, c->sensitivity);
  printf(",\"sample_rate_hz\":");
  json_double(stdout, c->sample_rate_hz);
  printf(",\"counts_per_rev\":%" PRIu32 "}\n", c->counts_per_rev);
  fflush(stdout);
}

static const char* ack_status_name(modalab_msg_AckStatus s) {
  switch (s) {
    case modalab_msg_ACK_OK: return "ACK_OK";
    case modalab_msg_ACK_REJECTED: return "ACK_REJECTED";
    case modalab_msg_ACK_UNKNOWN_RUN: return "ACK_UNKNOWN_RUN";
    case modalab_msg_ACK_STORE_ERROR: return "ACK_STORE_ERROR";
  }
  return "UNKNOWN";
}

static void print_ack(const modalab_msg_IngestAck* a) {
  printf("{\"topic\":\"modalab/acks\",\"run_id\":");
  json_string(stdout, a->run_id);
  printf(",\"source\":");
  json_string(stdout, a->source);
  printf(",\"stored_through\":%" PRId64 ",\"blocks_stored\":%" PRIu64 ",\"duplicates\":%" PRIu64
         ",\"status\":\"%s\",\"ingest_id\":",
         a->stored_through, a->blocks_stored, a->duplicates, ack_status_name(a->status));
  json_string(stdout, a->ingest_id);
  printf("}\n");
  fflush(stdout);
}

static bool parse_long(const char* s, long lo, long hi, long* out) {
  char* end = NULL;
  errno = 0;
  long v = strtol(s, &end, 10);
  if (errno || !*s || *end || v < lo || v > hi) return false;
  *out = v;
  return true;
}

static void report_status(const char* what, dds_entity_t reader) {
  dds_subscription_matched_status_t m;
  dds_requested_incompatible_qos_status_t q;
  memset(&m, 0, sizeof m);
  memset(&q, 0, sizeof q);
  dds_get_subscription_matched_status(reader, &m);
  dds_get_requested_incompatible_qos_status(reader, &q);
  fprintf(stderr, "cyclone_reader: %s: %" PRIu32 " writer(s) matched (%" PRIu32
          " current), %" PRIu32 " incompatible-QoS offer(s) (last policy id %" PRIu32 ")\n",
          what, m.total_count, m.current_count, q.total_count, q.last_policy_id);
}

int main(int argc, char** argv) {
  long domain = -1;
  const char* partition = NULL;
  const char* run = NULL;
  double seconds = -1;
  long stored_through = -1; /* -1: acks not awaited */
  for (int i = 1; i < argc; ++i) {
    const char* a = argv[i];
    if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
      usage(stdout);
      return 0;
    }
    if (i + 1 >= argc) {
      fprintf(stderr, "cyclone_reader: %s needs a value\n", a);
      usage(stderr);
      return 2;
    }
    const char* v = argv[++i];
    if (!strcmp(a, "--domain")) {
      if (!parse_long(v, 0, 232, &domain)) {
        fprintf(stderr, "cyclone_reader: --domain '%s' is not a domain id 0..232\n", v);
        return 2;
      }
    } else if (!strcmp(a, "--partition")) {
      partition = v;
    } else if (!strcmp(a, "--run")) {
      run = v;
    } else if (!strcmp(a, "--seconds")) {
      char* end = NULL;
      seconds = strtod(v, &end);
      if (!*v || *end || !(seconds > 0) || seconds > 86400) {
        fprintf(stderr, "cyclone_reader: --seconds '%s' is not a positive number\n", v);
        return 2;
      }
    } else if (!strcmp(a, "--stored-through")) {
      if (!parse_long(v, 0, 1000000000L, &stored_through)) {
        fprintf(stderr, "cyclone_reader: --stored-through '%s' is not a block sequence number >= 0\n", v);
        return 2;
      }
    } else {
      fprintf(stderr, "cyclone_reader: unknown option %s\n", a);
      usage(stderr);
      return 2;
    }
  }
  if (domain < 0 || !partition || !run || !*run || seconds <= 0) {
    fprintf(stderr, "cyclone_reader: --domain, --partition, --run and --seconds are required\n");
    usage(stderr);
    return 2;
  }

  int rc = 2;
  dds_entity_t pp = dds_create_participant((dds_domainid_t)domain, NULL, NULL);
  if (pp < 0) {
    fprintf(stderr, "cyclone_reader: dds_create_participant: %s\n", dds_strretcode(-pp));
    return 2;
  }

  /* The same partition modalab's publishers and subscribers carry (empty: the default
   * partition, as Fast DDS does when --partition is not given). */
  dds_qos_t* sq = dds_create_qos();
  if (*partition) dds_qset_partition1(sq, partition);
  dds_entity_t sub = dds_create_subscriber(pp, sq, NULL);
  dds_delete_qos(sq);

  /* modalab's "state_reader": RELIABLE, TRANSIENT_LOCAL, the latest sample per instance.
   * Data representation XCDR1 explicitly: Fast DDS 2.9 writes these final types as XCDR1
   * (plain CDR) and its writers offer XCDR1; a reader that accepted only XCDR2 would
   * never match. (Cyclone's default for these types, XCDR1 or XCDR2, would match too.) */
  dds_qos_t* rq = dds_create_qos();
  dds_qset_reliability(rq, DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
  dds_qset_durability(rq, DDS_DURABILITY_TRANSIENT_LOCAL);
  dds_qset_history(rq, DDS_HISTORY_KEEP_LAST, 1);
  const dds_data_representation_id_t xcdr1 = DDS_DATA_REPRESENTATION_XCDR1;
  dds_qset_data_representation(rq, 1, &xcdr1);

  /* Topic names as modalab uses them; the type names come from the IDL modules
   * ("modalab::msg::RunSpec"), the same strings fastddsgen registers. */
  dds_entity_t runs_topic = dds_create_topic(pp, &modalab_msg_RunSpec_desc, "modalab/runs", NULL, NULL);
  dds_entity_t chan_topic =
      dds_create_topic(pp, &modalab_msg_ChannelSpec_desc, "modalab/channels", NULL, NULL);
  dds_entity_t ack_topic = dds_create_topic(pp, &modalab_msg_IngestAck_desc, "modalab/acks", NULL, NULL);
  dds_entity_t runs = runs_topic > 0 ? dds_create_reader(sub, runs_topic, rq, NULL) : runs_topic;
  dds_entity_t chans = chan_topic > 0 ? dds_create_reader(sub, chan_topic, rq, NULL) : chan_topic;
  dds_entity_t acks = ack_topic > 0 ? dds_create_reader(sub, ack_topic, rq, NULL) : ack_topic;
  dds_delete_qos(rq);
  if (sub < 0 || runs < 0 || chans < 0 || acks < 0) {
    fprintf(stderr, "cyclone_reader: could not create the subscriber/topics/readers: %s\n",
            dds_strretcode(-(sub < 0 ? sub : runs < 0 ? runs : chans < 0 ? chans : acks)));
    dds_delete(pp);
    return 2;
  }

  dds_entity_t waitset = dds_create_waitset(pp);
  dds_entity_t runs_rc = dds_create_readcondition(runs, DDS_ANY_STATE);
  dds_entity_t chans_rc = dds_create_readcondition(chans, DDS_ANY_STATE);
  dds_waitset_attach(waitset, runs_rc, runs);
  dds_waitset_attach(waitset, chans_rc, chans);
  dds_entity_t acks_rc = dds_create_readcondition(acks, DDS_ANY_STATE);
  dds_waitset_attach(waitset, acks_rc, acks);
  signal(SIGINT, on_signal);
  signal(SIGTERM, on_signal);
  fprintf(stderr,
          "cyclone_reader: listening on domain %ld, partition '%s' for run '%s' (%.1f s)\n",
          domain, partition, run, seconds);

  bool have_run = false;
  uint32_t channel_count = 0;
  static bool seen[MAX_CHANNELS];
  uint32_t channels_seen = 0;
  uint32_t out_of_range = 0;
  bool stored = stored_through < 0; /* an ack of RUN says blocks 0..stored_through are stored */
  const dds_time_t started = dds_time();
  const dds_time_t deadline = started + (dds_duration_t)(seconds * 1e9);

  for (;;) {
    void* buf[MAX_SAMPLES];
    dds_sample_info_t info[MAX_SAMPLES];
    dds_return_t n;

    buf[0] = NULL;
    while ((n = dds_take(runs, buf, info, MAX_SAMPLES, MAX_SAMPLES)) > 0) {
      for (int i = 0; i < n; ++i) {
        const modalab_msg_RunSpec* r = buf[i];
        if (!info[i].valid_data || strcmp(r->run_id, run) != 0) continue;
        print_run(r);
        have_run = true;
        channel_count = r->channel_count;
      }
      dds_return_loan(runs, buf, n);
      buf[0] = NULL;
    }
    buf[0] = NULL;
    while ((n = dds_take(chans, buf, info, MAX_SAMPLES, MAX_SAMPLES)) > 0) {
      for (int i = 0; i < n; ++i) {
        const modalab_msg_ChannelSpec* c = buf[i];
        if (!info[i].valid_data || strcmp(c->run_id, run) != 0) continue;
        print_channel(c);
        if (c->index < MAX_CHANNELS) {
          if (!seen[c->index]) {
            seen[c->index] = true;
            ++channels_seen;
          }
        } else {
          ++out_of_range;
        }
      }
      dds_return_loan(chans, buf, n);
      buf[0] = NULL;
    }

    buf[0] = NULL;
    while ((n = dds_take(acks, buf, info, MAX_SAMPLES, MAX_SAMPLES)) > 0) {
      for (int i = 0; i < n; ++i) {
        const modalab_msg_IngestAck* a = buf[i];
        if (!info[i].valid_data || strcmp(a->run_id, run) != 0) continue;
        print_ack(a);
        if (stored_through >= 0 && a->status == modalab_msg_ACK_OK && a->stored_through >= stored_through)
          stored = true;
      }
      dds_return_loan(acks, buf, n);
      buf[0] = NULL;
    }

    if (have_run && stored) {
      uint32_t in_range = 0;
      for (uint32_t k = 0; k < channel_count && k < MAX_CHANNELS; ++k) in_range += seen[k];
      if (in_range == channel_count) {
        fprintf(stderr, "cyclone_reader: run '%s': RunSpec and %" PRIu32 " ChannelSpecs%s after %.3f s\n",
                run, channel_count, stored_through >= 0 ? " and its stored ack" : "",
                (double)(dds_time() - started) / 1e9);
        rc = 0;
        break;
      }
    }
    if (g_stop) {
      fprintf(stderr, "cyclone_reader: interrupted\n");
      rc = 1;
      break;
    }
    const dds_time_t now = dds_time();
    if (now >= deadline) {
      fprintf(stderr,
              "cyclone_reader: timeout after %.1f s: RunSpec %s, %" PRIu32
              " distinct ChannelSpecs of %" PRIu32 " (%" PRIu32 " with an index >= %d)%s\n",
              seconds, have_run ? "received" : "missing", channels_seen, channel_count,
              out_of_range, MAX_CHANNELS,
              stored_through < 0 ? "" : stored ? ", stored ack received" : ", stored ack missing");
      rc = 1;
      break;
    }
    const dds_time_t wake = now + DDS_MSECS(100) < deadline ? now + DDS_MSECS(100) : deadline;
    dds_return_t w = dds_waitset_wait_until(waitset, NULL, 0, wake);
    if (w < 0) {
      fprintf(stderr, "cyclone_reader: dds_waitset_wait: %s\n", dds_strretcode(-w));
      rc = 2;
      break;
    }
  }

  report_status("modalab/runs", runs);
  report_status("modalab/channels", chans);
  report_status("modalab/acks", acks);
  dds_delete(pp);
  return rc;
}
