// Camera measurement end to end: a rendered recording of a speckled cantilever in free
// decay (Photron .cih + 12-bit .mraw, core/sim/camera.h), tracked and streamed by
// `modalab-acquire video` into modalab-ingestd, fitted by modalab-modald on request, gives
// the cantilever's two modes; the run carries its points; bad input exits 3 naming it.
#include "core/sim/camera.h"

#include <cmath>
#include <nlohmann/json.hpp>

#include "lab_fixture.h"

namespace modalab::testing {
namespace {
using nlohmann::json;

class CameraLab : public Lab {
 protected:
  void TearDown() override {
    if (modald_) modald_->terminate();
    modald_.reset();
    Lab::TearDown();
  }
  json run_json(const std::string& program, std::vector<std::string> args, int expect,
                std::string* text = nullptr) {
    auto a = dds();
    a.insert(a.end(), args.begin(), args.end());
    std::string out;
    EXPECT_EQ(run(program, a, &out, std::chrono::seconds(240)), expect) << out;
    if (text) *text = out;
    // A one-line document (acquire's summary) or a pretty-printed one (runs, fit).
    const std::string line = last_json_line(out);
    if (!line.empty() && json::accept(line)) return json::parse(line);
    const auto start = out.find("\n{");
    if (start != std::string::npos && json::accept(out.substr(start + 1)))
      return json::parse(out.substr(start + 1));
    return out.rfind('{', 0) == 0 && json::accept(out) ? json::parse(out) : json();
  }
  std::optional<services::ChildProcess> modald_;
};

TEST_F(CameraLab, AFilmedCantileverStreamedFromItsRecordingGivesItsModes) {
  core::sim::CantileverCameraOptions o;
  o.frames = 800;
  const auto rec = core::sim::write_cantilever_recording(path("beam.cih"), o);
  start_ingest();
  auto a = dds();
  a.insert(a.end(), {"--store", store()});
  modald_.emplace(bin("modalab-modald"), a, path("modald.log"));

  const json acq = run_json("modalab-acquire",
                            {"video", path("beam.cih"), "--run", "cam1", "--grid", rec.grid,
                             "--test-kind", "free_decay", "--quiet", "--json"},
                            0);
  ASSERT_EQ(acq["exit_code"], 0) << acq.dump();
  EXPECT_EQ(acq["samples"], 800);
  ASSERT_EQ(acq["tracking"]["points"].size(), 10u);
  for (const auto& p : acq["tracking"]["points"]) {
    EXPECT_EQ(p["lost_frames"], 0) << p.dump();
    EXPECT_GT(p["min_quality"].get<double>(), 0.95) << p.dump();
  }

  // The run: 20 displacement channels in pixels at the recording's frame rate, each named
  // with its point's reference position.
  const json runs = run_json("modalab", {"runs", "--json"}, 0);
  json run;
  for (const auto& r : runs["runs"])
    if (r["run_id"] == "cam1") run = r;
  ASSERT_FALSE(run.is_null()) << runs.dump();
  EXPECT_EQ(run["test_kind"], "free_decay");
  ASSERT_EQ(run["channels"].size(), 20u) << run.dump();
  EXPECT_EQ(run["channels"][1]["unit"], "px");
  EXPECT_EQ(run["channels"][1]["kind"], "displacement");
  EXPECT_EQ(run["channels"][1]["direction"], "+Y");
  EXPECT_EQ(run["channels"][1]["node"], 1);
  EXPECT_EQ(run["sample_rate_hz"], 1000.0);

  ASSERT_EQ(
      run_json("modalab", {"export", "cam1", "--format", "csv", "-o", path("cam1.csv")}, 0).dump(),
      "null");
  std::ifstream csv(path("cam1.csv"));
  std::stringstream text;
  text << csv.rdbuf();
  EXPECT_NE(text.str().find("p1+Y @ 45,30"), std::string::npos) << text.str().substr(0, 2000);

  const json fit =
      run_json("modalab", {"fit", "run:cam1", "--method", "era", "--band", "5:300", "--json"}, 0);
  ASSERT_TRUE(fit.contains("modes")) << fit.dump();
  for (double f : rec.frequencies_hz) {
    double best = 1e9;
    for (const auto& m : fit["modes"])
      best = std::min(best, std::abs(m["frequency_hz"].get<double>() - f) / f);
    EXPECT_LE(best, 0.005) << "mode at " << f << " Hz: " << fit.dump();
  }

  // The first mode magnified over the recording (the stored fit, from the store file).
  const json video = run_json("modalab",
                              {"export", "cam1", "--store", store(), "--format", "mp4", "--mode",
                               "1", "--fit", fit["result_id"].get<std::string>(), "--magnify", "6",
                               "-o", path("cam1-mode1.mp4"), "--json"},
                              0);
  EXPECT_EQ(video["mode"], 1) << video.dump();
  EXPECT_GT(std::filesystem::file_size(path("cam1-mode1.mp4")), 10000u);
  std::string out;
  run_json("modalab",
           {"export", "cam1", "--store", store(), "--format", "mp4", "-o", path("x.mp4")}, 3, &out);
  EXPECT_NE(out.find("--format mp4 needs --mode N"), std::string::npos) << out;
  run_json("modalab",
           {"export", "cam1", "--store", store(), "--format", "mp4", "--mode", "9", "--fit",
            fit["result_id"].get<std::string>(), "-o", path("x.mp4")},
           3, &out);
  EXPECT_NE(out.find("--mode 9: the modes have"), std::string::npos) << out;
}

TEST_F(CameraLab, BadVideoInputExitsThreeNamingIt) {
  start_ingest();
  std::string out;
  run_json("modalab-acquire",
           {"video", path("missing.cih"), "--run", "v1", "--grid", "10,10,50,50,10"}, 3, &out);
  EXPECT_NE(out.find("missing.cih: cannot open: No such file or directory"), std::string::npos)
      << out;
  core::sim::CantileverCameraOptions o;
  o.frames = 20;
  core::sim::write_cantilever_recording(path("beam.cih"), o);
  run_json(
      "modalab-acquire",
      {"video", path("beam.cih"), "--run", "v1", "--grid", "10,10,50,50,10", "--points", "40,30"},
      3, &out);
  EXPECT_NE(out.find("exactly one of --points, --grid and --features"), std::string::npos) << out;
  run_json("modalab-acquire", {"video", path("beam.cih"), "--run", "v1", "--points", "40,x"}, 3,
           &out);
  EXPECT_NE(out.find("--points '40,x': 'x' is not a number"), std::string::npos) << out;
  run_json("modalab-acquire", {"video", path("beam.cih"), "--run", "v1", "--points", "3,30"}, 3,
           &out);
  EXPECT_NE(out.find("point 1 (3, 30): its 21 px subset"), std::string::npos) << out;
  run_json("modalab-acquire",
           {"video", path("beam.cih"), "--run", "v1", "--points", "60,30", "--frames", "5:40"}, 3,
           &out);
  EXPECT_NE(out.find("has frames 0..19"), std::string::npos) << out;
  // A truncated .mraw: refused before anything is published.
  std::filesystem::resize_file(path("beam.mraw"),
                               std::filesystem::file_size(path("beam.mraw")) - 100);
  run_json("modalab-acquire", {"video", path("beam.cih"), "--run", "v1", "--points", "60,30"}, 3,
           &out);
  EXPECT_NE(out.find("truncated raw data"), std::string::npos) << out;
  std::filesystem::create_directories(path("frames"));
  run_json("modalab-acquire", {"video", path("frames"), "--run", "v1", "--points", "60,30"}, 3,
           &out);
  EXPECT_NE(out.find("holds no PNG or TIFF"), std::string::npos) << out;
  // Nothing was stored by any of them.
  const json runs = run_json("modalab", {"runs", "--json"}, 0);
  EXPECT_TRUE(runs["runs"].empty()) << runs.dump();
}

}  // namespace
}  // namespace modalab::testing
