// modalab reduce on journal note 3's example, in process and through modalab-reduced.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/io/uff.h"
#include "core/modal/uff_modes.h"

#include "lab_fixture.h"

namespace modalab::testing {
namespace {
using nlohmann::json;

class Reduce : public Lab {
 protected:
  json report(std::vector<std::string> extra, int expect = 0) {
    auto a = dds();
    a.insert(a.end(), {"reduce", std::string(MODALAB_SOURCE_DIR) + "/examples/flexible-structure-42.json",
                       "--order", "20", "--json"});
    a.insert(a.end(), extra.begin(), extra.end());
    std::string out;
    EXPECT_EQ(run("modalab", a, &out), expect) << out;
    return expect == 0 ? json::parse(last_json_line(out)) : json();
  }
};

TEST_F(Reduce, NotesExampleLocallyAndThroughTheService) {
  const json local = report({});
  ASSERT_EQ(local["hankel_singular_values"].size(), 42u);
  ASSERT_EQ(local["hankel_singular_values_from_resonances"].size(), 21u);
  // Every exact HSV is about 1 by construction; the note's indices agree for low modes.
  for (int i = 0; i < 16; ++i)
    EXPECT_NEAR(local["hankel_singular_values_from_resonances"][i].get<double>(), 1.0, 0.01) << i;
  EXPECT_EQ(local["order"], 20);
  const double err = local["hinf_error"], bound = local["error_bound"];
  EXPECT_GE(err, local["hankel_singular_values"][20].get<double>() * (1 - 1e-6));  // sigma_{r+1} <= error
  EXPECT_LE(err, bound);
  EXPECT_EQ(local["model"]["A"].size(), 20u);

  services::ChildProcess reduced(bin("modalab-reduced"), dds(), path("reduced.log"));
  EXPECT_EQ(report({"--remote"}), local) << "the service and the CLI are one code path";
  // A bad model gets an error that says what is wrong; the service keeps serving.
  const std::string bad = path("bad.json");
  std::ofstream(bad) << R"({"A": [[0, 1, 2], [1, 0, 0]], "B": [[1], [0]], "C": [[1, 0]]})";
  auto b = dds();
  b.insert(b.end(), {"reduce", bad, "--order", "1", "--remote"});
  std::string out;
  EXPECT_EQ(run("modalab", b, &out), 3);
  EXPECT_NE(out.find("must be square"), std::string::npos) << out;
  EXPECT_EQ(report({"--remote"}), local);
}

// Test data: UFF 55 modes of a known modal model with an actuator and a sensor DOF. The
// note's HSVs read off the model's resonances agree with the exact ones within a few %,
// and --plot writes the note's Fig. 3 and the full-vs-reduced FRF.
TEST_F(Reduce, Uff55ModesWithActuatorAndSensor) {
  core::modal::ModalModel m;
  m.method = "test";
  m.dofs = {{1, 3}, {2, 3}, {3, 3}};
  const double f[] = {10, 25, 47}, z[] = {0.01, 0.02, 0.015}, mass[] = {2.0, 1.5, 0.5};
  const double shapes[3][3] = {{1.0, 0.8, 0.4}, {0.7, -0.3, -1.0}, {0.9, -0.5, 0.8}};
  for (int r = 0; r < 3; ++r) {
    core::modal::Mode mode;
    mode.frequency_hz = f[r];
    mode.damping_ratio = z[r];
    mode.pole = core::modal::pole_from(f[r], z[r]);
    mode.shape = Eigen::VectorXcd(3);
    for (int k = 0; k < 3; ++k) mode.shape(k) = shapes[r][k];
    mode.modal_mass = mass[r];
    m.modes.push_back(mode);
  }
  const std::string modes = path("modes.uff"), plots = path("plots");
  core::io::write_uff(modes, core::modal::uff_from_modal_model(m, {}));
  auto a = dds();
  a.insert(a.end(), {"reduce", modes, "--actuator", "1:+Z", "--sensor", "3:Z", "--output", "velocity",
                     "--order", "4", "--json", "--plot", plots});
  std::string out;
  ASSERT_EQ(run("modalab", a, &out), 0) << out;
  const json r = json::parse(last_json_line(out));
  EXPECT_EQ(r["source"], "uff55");
  EXPECT_EQ(r["states"], 6);
  EXPECT_EQ(r["order"], 4);
  const auto exact = r["hankel_singular_values"].get<std::vector<double>>();
  const auto td = r["hankel_singular_values_from_resonances"].get<std::vector<double>>();
  ASSERT_EQ(exact.size(), 6u);
  ASSERT_EQ(td.size(), 3u);
  for (double g : td) {
    const double nearest = *std::min_element(exact.begin(), exact.end(), [&](double x, double y) {
      return std::abs(x - g) < std::abs(y - g);
    });
    EXPECT_NEAR(g, nearest, 0.03 * nearest);
  }
  ASSERT_TRUE(r.contains("frequency_response"));
  EXPECT_EQ(r["frequency_response"]["full"].size(), r["frequency_response"]["frequency_hz"].size());
  for (const char* png : {"reduce-hsv.png", "reduce-frf.png"})
    EXPECT_GT(std::filesystem::file_size(plots + "/" + png), 1000u) << png;

  // Missing sensor, and a DOF that is not in the modes: errors that say so.
  auto b = dds();
  b.insert(b.end(), {"reduce", modes, "--actuator", "1:+Z", "--order", "2"});
  EXPECT_EQ(run("modalab", b, &out), 3);
  EXPECT_NE(out.find("--sensor"), std::string::npos) << out;
  b.insert(b.end(), {"--sensor", "9:+X"});
  EXPECT_EQ(run("modalab", b, &out), 3);
  EXPECT_NE(out.find("sensor DOF 9:+X is not in the modal model"), std::string::npos) << out;
}

}  // namespace
}  // namespace modalab::testing
