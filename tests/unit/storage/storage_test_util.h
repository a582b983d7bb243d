// Shared helpers of the storage tests: a temporary directory, runs and blocks whose
// samples are a known function of (channel, sample index).
#pragma once

#include <gtest/gtest.h>
#include <stdlib.h>

#include <filesystem>
#include <string>
#include <vector>

#include "core/data/run.h"
#include "storage/sqlite_store.h"

namespace modalab::storage::test {

// The value of sample i of channel c in the test blocks: exact in float32 below 2^24.
inline float sample_value(uint32_t c, uint64_t i, float offset = 0) {
  return float(c) * 100000.0f + float(i % 100000) + offset;
}

inline core::data::RunSpec make_run(const std::string& id, uint32_t channels = 3,
                                    double rate = 2560) {
  core::data::RunSpec run;
  run.run_id = id;
  run.rig = "isogrid paddle rig";
  run.component = "open isogrid paddle";
  run.test_kind = "random";
  run.source = "acq-1";
  run.description = "unit test run " + id;
  run.start_time_ns = 1'700'000'000'123'456'789;
  for (uint32_t c = 0; c < channels; ++c) {
    core::data::ChannelSpec ch;
    ch.index = c;
    ch.name = "n" + std::to_string(c + 1) + "+Z acc";
    ch.kind = c == 0 ? core::data::ChannelKind::kForce : core::data::ChannelKind::kAcceleration;
    ch.node = int32_t(c + 1);
    ch.direction = c % 2 ? -3 : 3;
    ch.unit = c == 0 ? "N" : "m/s^2";
    ch.sensitivity = 10.2 + 0.1 * c;
    ch.sample_rate_hz = rate;
    run.channels.push_back(ch);
  }
  return run;
}

inline core::data::SampleBlock make_block(const core::data::RunSpec& run, uint64_t sequence,
                                          uint32_t samples = 256, const std::string& source = "",
                                          float offset = 0) {
  core::data::SampleBlock b;
  b.run_id = run.run_id;
  b.source = source.empty() ? run.source : source;
  b.sequence = sequence;
  b.first_sample = sequence * samples;
  b.channel_count = uint32_t(run.channels.size());
  b.sample_count = samples;
  b.sample_rate_hz = run.sample_rate_hz();
  b.samples.resize(size_t(b.channel_count) * samples);
  for (uint32_t c = 0; c < b.channel_count; ++c)
    for (uint32_t i = 0; i < samples; ++i)
      b.samples[size_t(c) * samples + i] = sample_value(c, b.first_sample + i, offset);
  return b;
}

inline std::vector<core::data::SampleBlock> make_blocks(const core::data::RunSpec& run,
                                                        uint64_t first_sequence, size_t n,
                                                        uint32_t samples = 256) {
  std::vector<core::data::SampleBlock> out;
  for (size_t k = 0; k < n; ++k) out.push_back(make_block(run, first_sequence + k, samples));
  return out;
}

class TempDirTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (std::filesystem::temp_directory_path() / "modalab-storage-XXXXXX").string();
    ASSERT_NE(mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
  }
  void TearDown() override {
    std::error_code ec;
    std::filesystem::permissions(dir_, std::filesystem::perms::owner_all,
                                 std::filesystem::perm_options::add, ec);
    std::filesystem::remove_all(dir_, ec);
  }
  std::filesystem::path path(const std::string& name = "store.db") const { return dir_ / name; }

  std::filesystem::path dir_;
};

// Runs `f` and returns the StoreError kind it threw; fails the test when it throws
// nothing or something else. The message goes to *message when given.
template <class F>
StoreError::Kind error_kind(F&& f, std::string* message = nullptr) {
  try {
    f();
  } catch (const StoreError& e) {
    if (message) *message = e.what();
    return e.kind();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "expected a StoreError, got: " << e.what();
    return StoreError::Kind::kIo;
  }
  ADD_FAILURE() << "expected a StoreError, nothing was thrown";
  return StoreError::Kind::kIo;
}

}  // namespace modalab::storage::test
