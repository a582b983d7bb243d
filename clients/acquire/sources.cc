#include <algorithm>
#include <cmath>
#include <filesystem>
#include <stdexcept>

#include "clients/acquire/streamer.h"
#include "core/detail/format.h"
#include "core/io/time_history.h"
#include "core/modal/test_file.h"
#include "core/sim/rig.h"

namespace modalab::clients {
namespace {

class FileSource : public BlockSource {
 public:
  explicit FileSource(core::io::TimeHistory th) : th_(std::move(th)) {
    total_ = th_.samples.empty() ? 0 : th_.samples[0].size();
  }
  const core::data::RunSpec& spec() const override { return th_.spec; }
  uint64_t total_samples() const override { return total_; }
  void next(uint32_t n, std::vector<float>& out) override {
    const size_t c = th_.samples.size();
    out.resize(c * n);
    for (size_t k = 0; k < c; ++k)
      std::copy_n(th_.samples[k].begin() + long(pos_), n, out.begin() + long(k * n));
    pos_ += n;
  }

 private:
  core::io::TimeHistory th_;
  uint64_t total_ = 0, pos_ = 0;
};

class RigSource : public BlockSource {
 public:
  RigSource(std::unique_ptr<core::sim::Rig> rig, uint64_t total)
      : rig_(std::move(rig)), total_(total) {}
  const core::data::RunSpec& spec() const override { return rig_->spec(); }
  uint64_t total_samples() const override { return total_; }
  void next(uint32_t n, std::vector<float>& out) override { rig_->generate(n, out); }

 private:
  std::unique_ptr<core::sim::Rig> rig_;
  uint64_t total_;
};

}  // namespace

std::unique_ptr<BlockSource> open_file_source(const std::string& file, const std::string& run_id,
                                              const std::string& test_kind) {
  if (!test_kind.empty()) core::data::validate_test_kind(test_kind, "--test-kind");
  if (!std::filesystem::exists(file)) throw std::invalid_argument(file + ": no such file");
  core::io::TimeHistory th =
      core::modal::load_test_file(file, {core::modal::TestFile::Kind::kTimeHistory}).time_history;
  if (th.samples.empty() || th.samples[0].empty())
    throw std::invalid_argument(file + ": no time-history samples (UFF 58 function type 1 or CSV)");
  th.spec.run_id = run_id;
  if (!test_kind.empty()) th.spec.test_kind = test_kind;
  if (th.spec.test_kind.empty()) th.spec.test_kind = "replay";
  if (th.spec.rig.empty()) th.spec.rig = std::filesystem::path(file).filename().string();
  if (th.spec.description.empty()) th.spec.description = "replay of " + file;
  core::data::validate_run(th.spec);
  return std::make_unique<FileSource>(std::move(th));
}

std::unique_ptr<BlockSource> open_rig_source(const std::string& rig, double seconds, double fs,
                                             double noise_percent, uint64_t seed) {
  if (!(seconds > 0) || !std::isfinite(seconds))
    throw std::invalid_argument("--seconds must be positive, is " + core::detail::precise(seconds));
  core::sim::RigOptions o;
  o.sample_rate_hz = fs;
  o.noise_percent = noise_percent;
  o.seed = seed;
  auto r = core::sim::make_rig(rig, o);
  return std::make_unique<RigSource>(std::move(r), uint64_t(std::llround(seconds * fs)));
}

}  // namespace modalab::clients
