// modalab reduce on journal note 3's example, in process and through modalab-reduced.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numbers>

#include "core/io/uff.h"
#include "core/modal/uff_modes.h"
#include "core/reduction/balanced.h"
#include "core/reduction/channel_dynamics.h"
#include "core/reduction/modal.h"
#include "core/reduction/resonance_indices.h"
#include "lab_fixture.h"
#include "storage/sqlite_store.h"

namespace modalab::testing {
namespace {
using nlohmann::json;

class Reduce : public Lab {
 protected:
  json report(std::vector<std::string> extra, int expect = 0) {
    auto a = dds();
    a.insert(a.end(),
             {"reduce", std::string(MODALAB_SOURCE_DIR) + "/examples/flexible-structure-42.json",
              "--order", "20", "--json"});
    a.insert(a.end(), extra.begin(), extra.end());
    std::string out;
    EXPECT_EQ(run("modalab", a, &out), expect) << out;
    return expect == 0 ? json::parse(last_json_line(out)) : json();
  }
  // `modalab reduce` of three_modes() (its UFF 55 file, or a stored fit): `head` (the
  // subcommand and MODEL), then the actuator, the velocity sensor, order 4 and --json.
  std::vector<std::string> modes_args(const std::vector<std::string>& head,
                                      const std::vector<std::string>& tail = {}) const {
    auto a = dds();
    a.insert(a.end(), head.begin(), head.end());
    a.insert(a.end(), {"--actuator", "1:+Z", "--sensor", "3:Z", "--output", "velocity", "--order",
                       "4", "--json"});
    a.insert(a.end(), tail.begin(), tail.end());
    return a;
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
  EXPECT_GE(
      err, local["hankel_singular_values"][20].get<double>() * (1 - 1e-6));  // sigma_{r+1} <= error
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

// Three modes at 10, 25, 47 Hz on DOFs 1..3 +Z, mass-normalised shapes: the structure
// of the UFF 55 and channel-dynamics tests.
core::modal::ModalModel three_modes() {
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
  return m;
}

// Test data: UFF 55 modes of a known modal model with an actuator and a sensor DOF. The
// note's HSVs read off the model's resonances agree with the exact ones within a few %,
// and --plot writes the note's Fig. 3 and the full-vs-reduced FRF.
TEST_F(Reduce, Uff55ModesWithActuatorAndSensor) {
  const core::modal::ModalModel m = three_modes();
  const std::string modes = path("modes.uff"), plots = path("plots");
  core::io::write_uff(modes, core::modal::uff_from_modal_model(m, {}));
  auto a = dds();
  a.insert(a.end(), {"reduce", modes, "--actuator", "1:+Z", "--sensor", "3:Z", "--output",
                     "velocity", "--order", "4", "--json", "--plot", plots});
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

// Every number of `a` equals `b`'s to `rel` (relative, absolute below 1e-300), every other
// value exactly; keys and array sizes the same.
void expect_json_near(const json& a, const json& b, double rel, const std::string& at = "$") {
  if (a.is_number() && b.is_number()) {
    const double x = a.get<double>(), y = b.get<double>();
    EXPECT_LE(std::abs(x - y), rel * std::max(std::abs(y), 1e-300))
        << at << ": " << x << " vs " << y;
    return;
  }
  ASSERT_EQ(a.type(), b.type()) << at;
  if (a.is_object()) {
    ASSERT_EQ(a.size(), b.size()) << at << " keys";
    for (auto it = a.begin(); it != a.end(); ++it) {
      ASSERT_TRUE(b.contains(it.key())) << at << "." << it.key();
      expect_json_near(it.value(), b[it.key()], rel, at + "." + it.key());
    }
  } else if (a.is_array()) {
    ASSERT_EQ(a.size(), b.size()) << at;
    for (size_t k = 0; k < a.size(); ++k)
      expect_json_near(a[k], b[k], rel, at + "[" + std::to_string(k) + "]");
  } else {
    EXPECT_EQ(a, b) << at;
  }
}

constexpr double kPi = std::numbers::pi;

// Actuator 1/(τs+1), corner 20 Hz, and a second-order sensor at 100 Hz, ζ 0.1, as the
// channel model files.
void write_channel_models(const std::string& act, const std::string& sen) {
  const double tau = 1 / (2 * kPi * 20), ws = 2 * kPi * 100;
  std::ofstream a(act), s(sen);
  a.precision(17);
  s.precision(17);
  a << R"({"num": [1], "den": [)" << tau << ", 1]}";
  s << R"({"A": [[0, 1], [)" << -ws * ws << ", " << -0.2 * ws << R"(]], "B": [[0], [)" << ws * ws
    << R"(]], "C": [[1, 0]], "D": [[0]]})";
}

// UFF 58 FRFs measured through the actuator and the sensor (S·G·A on a 0.02 Hz grid), and
// the same structure's UFF 55 modes: `modalab reduce --actuator-model --sensor-model`
// reports the joint and the structure's indices; the FRFs' recovered structure indices
// match the structure's own (from its modes) to the estimator's 1 % (γ) and 2 % (ζ, cost);
// the ranking changes. Through modalab-reduced (--remote) the results equal the local ones.
TEST_F(Reduce, ActuatorAndSensorDynamicsRemovedFromUffFrfsAndModes) {
  namespace red = core::reduction;
  const core::modal::ModalModel m = three_modes();
  const std::string modes = path("modes.uff"), frfs = path("frfs.uff"), act = path("act.json"),
                    sen = path("sen.json");
  core::io::write_uff(modes, core::modal::uff_from_modal_model(m, {}));
  write_channel_models(act, sen);
  const core::control::StateSpace g =
      red::modal_state_space(m, {1, 3}, {3, 3}, red::OutputQuantity::kVelocity);
  red::ChannelDynamics ad = red::channel_dynamics_from_json(log_text("act.json"), "a"),
                       sd = red::channel_dynamics_from_json(log_text("sen.json"), "s");
  const red::FrequencyResponse joint(red::joint_model(g, ad, sd));
  core::io::UffFile uff;
  core::io::UffFunction fn;
  fn.function_type = 4;
  fn.ordinate_precision = 6;
  fn.response_node = 3;
  fn.response_direction = 3;
  fn.reference_node = 1;
  fn.reference_direction = 3;
  fn.x_start = fn.dx = 0.02;
  fn.abscissa.spec_data_type = 18;
  fn.ordinate.spec_data_type = 11;
  fn.ordinate_denominator.spec_data_type = 13;
  for (int k = 1; k <= 4000; ++k) {
    const std::complex<double> h = joint(2 * kPi * 0.02 * k)(0, 0);
    fn.re.push_back(h.real());
    fn.im.push_back(h.imag());
  }
  uff.functions.push_back(fn);
  core::io::write_uff(frfs, uff);

  auto reduce = [&](std::vector<std::string> args) {
    auto a = dds();
    a.push_back("reduce");
    a.insert(a.end(), args.begin(), args.end());
    a.insert(a.end(), {"--order", "4", "--json"});
    std::string out;
    EXPECT_EQ(run("modalab", a, &out), 0) << out;
    return json::parse(last_json_line(out));
  };
  const json from_frfs = reduce({frfs, "--actuator-model", act, "--sensor-model", sen});
  const json from_modes = reduce({modes, "--actuator", "1:+Z", "--sensor", "3:+Z", "--output",
                                  "velocity", "--actuator-model", act, "--sensor-model", sen});
  // Every CONTRACT key is still there.
  for (const json* r : {&from_frfs, &from_modes})
    for (const char* key :
         {"hankel_singular_values", "component_costs", "hankel_singular_values_from_resonances",
          "order", "error_bound", "hinf_error", "model"})
      EXPECT_TRUE(r->contains(key)) << key;
  const json& cf = from_frfs["channel_dynamics"];
  const json& cm = from_modes["channel_dynamics"];
  ASSERT_EQ(cf["modes"].size(), 3u);
  ASSERT_EQ(cm["modes"].size(), 3u);
  EXPECT_TRUE(cf["ranking_changed"].get<bool>());
  EXPECT_TRUE(cm["ranking_changed"].get<bool>());
  EXPECT_EQ(cm["joint_hankel_singular_values"].size(),
            9u);  // 6 structure + 1 actuator + 2 sensor states
  EXPECT_EQ(from_modes["hankel_singular_values"].size(), 6u);
  for (size_t i = 0; i < 3; ++i) {
    const json &f = cf["modes"][i], &e = cm["modes"][i];
    // The exact model: recovered structure indices are the structure's own, up to the
    // rounding of evaluating S·G·A near a pole, n·ε·‖A‖/(ζω) ≈ 9·2e-16·4e5/0.63 ≈ 1e-12.
    EXPECT_NEAR(e["structure"]["hsv"].get<double>(),
                from_modes["resonance_indices"][i]["hsv"].get<double>(),
                1e-10 * e["structure"]["hsv"].get<double>());
    // The FRFs: within the estimator's accuracy of the exact model's.
    const double gs = e["structure"]["hsv"], cs = e["structure"]["cost"], gj = e["joint"]["hsv"];
    EXPECT_NEAR(f["structure"]["hsv"].get<double>(), gs, 0.01 * gs) << i;
    EXPECT_NEAR(f["structure"]["cost"].get<double>(), cs, 0.02 * cs) << i;
    EXPECT_NEAR(f["joint"]["hsv"].get<double>(), gj, 0.01 * gj) << i;
    EXPECT_EQ(f["rank_joint"], e["rank_joint"]) << i;
    EXPECT_EQ(f["rank_structure"], e["rank_structure"]) << i;
    // The main keys are the structure's.
    EXPECT_NEAR(from_frfs["hankel_singular_values_from_resonances"][i].get<double>(), gs, 0.01 * gs)
        << i;
  }
  EXPECT_EQ(cm["modes"][0]["rank_joint"], 1);
  EXPECT_EQ(cm["modes"][2]["rank_structure"], 1);
  // A state-space JSON model works the same way: 42 structure states + 3 channel states.
  // Rounding as above with n = 45 and ζω = 0.005 1/s at the lowest mode: ≈ 1e-6.
  const json ss = reduce({std::string(MODALAB_SOURCE_DIR) + "/examples/flexible-structure-42.json",
                          "--actuator-model", act, "--sensor-model", sen});
  EXPECT_EQ(ss["source"], "state-space");
  EXPECT_EQ(ss["channel_dynamics"]["modes"].size(), 21u);
  EXPECT_EQ(ss["channel_dynamics"]["joint_hankel_singular_values"].size(), 45u);
  for (size_t i = 0; i < 21; ++i)
    EXPECT_NEAR(ss["channel_dynamics"]["modes"][i]["structure"]["hsv"].get<double>(),
                ss["resonance_indices"][i]["hsv"].get<double>(), 1e-5)
        << i;

  // --remote with UFF input (parsed by the client, sent as data): the same numbers.
  services::ChildProcess reduced(bin("modalab-reduced"), dds(), path("reduced.log"));
  expect_json_near(reduce({frfs, "--actuator-model", act, "--sensor-model", sen, "--remote"}),
                   from_frfs, 1e-12);
  expect_json_near(reduce({modes, "--actuator", "1:+Z", "--sensor", "3:+Z", "--output", "velocity",
                           "--actuator-model", act, "--sensor-model", sen, "--remote"}),
                   from_modes, 1e-12);
  expect_json_near(reduce({frfs, "--remote"}), reduce({frfs}), 1e-12);
  expect_json_near(reduce({modes, "--actuator", "1:+Z", "--sensor", "3:+Z", "--remote"}),
                   reduce({modes, "--actuator", "1:+Z", "--sensor", "3:+Z"}), 1e-12);

  // Bad channel models: errors that name the file and what is wrong.
  const std::string bad = path("bad.json");
  std::ofstream(bad) << R"({"num": [1, 0, 0], "den": [1, 1]})";
  auto b = dds();
  b.insert(b.end(), {"reduce", frfs, "--actuator-model", bad, "--order", "2"});
  std::string out;
  EXPECT_EQ(run("modalab", b, &out), 3);
  EXPECT_NE(out.find("--actuator-model " + bad + ": not proper"), std::string::npos) << out;
}

// `modalab reduce fit:N`: modalab-reduced reads the stored fit from its store and builds the
// modal model as for UFF 55 modes; the result equals the UFF 55 one of the same modes.
TEST_F(Reduce, StoredFitResultThroughTheService) {
  const core::modal::ModalModel m = three_modes();
  {
    auto st = storage::open_sqlite_store(store());
    storage::StoredResult fit;
    fit.kind = "fit";
    fit.source = "test";
    fit.json = core::modal::modal_model_to_json(m).dump();
    ASSERT_EQ(st->put_result(fit), "fit-1");
    storage::StoredResult other;
    other.kind = "synth";
    other.source = "test";
    other.json = R"({"modes": []})";
    ASSERT_EQ(st->put_result(other), "synth-1");
  }
  const std::string modes = path("modes.uff");
  core::io::write_uff(modes, core::modal::uff_from_modal_model(m, {}));
  auto with = [&](const std::vector<std::string>& head) { return modes_args(head); };
  std::string out;
  ASSERT_EQ(run("modalab", with({"reduce", modes}), &out), 0) << out;
  const json local = json::parse(last_json_line(out));

  auto sa = dds();
  sa.insert(sa.end(), {"--store", store()});
  services::ChildProcess reduced(bin("modalab-reduced"), sa, path("reduced.log"));
  ASSERT_EQ(run("modalab", with({"reduce", "fit:1"}), &out), 0) << out;
  json remote = json::parse(last_json_line(out));
  EXPECT_EQ(remote["source"], "fit");
  EXPECT_EQ(remote["fit_result"], "fit-1");
  EXPECT_EQ(remote["modes"], 3);
  remote.erase("fit_result");
  remote["source"] = "uff55";
  expect_json_near(remote, local, 1e-12);

  // Unknown id, another kind, a DOF not in the fit: errors naming them.
  EXPECT_EQ(run("modalab", with({"reduce", "fit:7"}), &out), 3);
  EXPECT_NE(out.find("result 'fit-7' is not in the store"), std::string::npos) << out;
  EXPECT_NE(out.find("fit-1"), std::string::npos) << out;  // lists what is there
  EXPECT_EQ(run("modalab", with({"reduce", "fit:synth-1"}), &out), 3);
  EXPECT_NE(out.find("'synth-1' is a 'synth' result, not a fit"), std::string::npos) << out;
  auto c = dds();
  c.insert(c.end(), {"reduce", "fit:1", "--actuator", "1:+Z", "--sensor", "9:+X", "--order", "2"});
  EXPECT_EQ(run("modalab", c, &out), 3);
  EXPECT_NE(out.find("fit-1: sensor DOF 9:+X is not in the modal model"), std::string::npos) << out;
}

// Fits stored by analysis hosts with stores of their own: `modalab reduce fit:N` finds the
// fit in whichever modalab-modald's store holds it (the lookup every instance answers), not
// only in modalab-reduced's. Two stores numbering a different fit 1 are refused, naming
// both, and fit:1@STORE picks one; instances sharing one store count once.
TEST_F(Reduce, StoredFitFoundInAnotherAnalysisHostsStore) {
  const core::modal::ModalModel m = three_modes();
  core::modal::ModalModel other = m;  // another fit numbered 1 in the other store
  for (auto& mode : other.modes) {
    mode.frequency_hz *= 1.5;
    mode.pole = core::modal::pole_from(mode.frequency_hz, mode.damping_ratio);
  }
  const std::string store_a = path("host-a.db"), store_b = path("host-b.db"),
                    store_r = path("reduced.db");
  auto put_fit = [](const std::string& store, const core::modal::ModalModel& model) {
    auto st = storage::open_sqlite_store(store);
    storage::StoredResult fit;
    fit.kind = "fit";
    fit.source = "test";
    fit.json = core::modal::modal_model_to_json(model).dump();
    return st->put_result(fit);
  };
  ASSERT_EQ(put_fit(store_a, m), "fit-1");
  ASSERT_EQ(put_fit(store_b, other), "fit-1");
  ASSERT_EQ(put_fit(store_b, m), "fit-2");
  const std::string modes = path("modes.uff");
  core::io::write_uff(modes, core::modal::uff_from_modal_model(m, {}));
  auto with = [&](const std::vector<std::string>& head) {
    return modes_args(head, {"--timeout", "20"});
  };
  std::string out;
  ASSERT_EQ(run("modalab", with({"reduce", modes}), &out), 0) << out;
  const json local = json::parse(last_json_line(out));

  // Host A: two modald on one store; host B: one modald; reduced with a store of its own.
  auto service = [&](const std::string& program, const std::string& store, const std::string& log) {
    auto a = dds();
    a.insert(a.end(), {"--store", store});
    return std::make_unique<services::ChildProcess>(bin(program), a, path(log));
  };
  auto a1 = service("modalab-modald", store_a, "modald-a1.log");
  auto a2 = service("modalab-modald", store_a, "modald-a2.log");
  auto b = service("modalab-modald", store_b, "modald-b.log");
  auto reduced = service("modalab-reduced", store_r, "reduced.log");
  for (const char* log : {"modald-a1.log", "modald-a2.log", "modald-b.log", "reduced.log"})
    ASSERT_TRUE(log_shows(log, "ready on domain", std::chrono::seconds(20))) << log;

  // `reduce MODEL` of a fit of three_modes() found in `store`: the UFF 55 file's report.
  auto expect_fit_of_store = [&](const std::string& model, const std::string& id,
                                 const std::string& store) {
    ASSERT_EQ(run("modalab", with({"reduce", model}), &out), 0) << out;
    json remote = json::parse(last_json_line(out));
    EXPECT_EQ(remote["source"], "fit");
    EXPECT_EQ(remote["fit_result"], id);
    EXPECT_EQ(remote["fit_stored_by"]["store"], store);
    remote.erase("fit_result");
    remote.erase("fit_stored_by");
    remote["source"] = "uff55";
    expect_json_near(remote, local, 1e-12);
  };
  // fit-2 is only in B's store: reduced's own store has no fit at all.
  expect_fit_of_store("fit:2", "fit-2", store_b);

  // fit-1 is a different fit in A's store and in B's: refused, naming both stores.
  EXPECT_EQ(run("modalab", with({"reduce", "fit:1"}), &out), 3) << out;
  EXPECT_NE(out.find("result 'fit-1' is a different result in 2 stores"), std::string::npos) << out;
  EXPECT_NE(out.find(store_a), std::string::npos) << out;
  EXPECT_NE(out.find(store_b), std::string::npos) << out;
  EXPECT_NE(out.find("choose one with fit:1@"), std::string::npos) << out;

  // Chosen by store: A's is the same modes as the UFF file.
  expect_fit_of_store("fit:1@" + store_a, "fit-1", store_a);
  // B's is the other fit: its resonances are 1.5 times higher.
  ASSERT_EQ(run("modalab", with({"reduce", "fit:1@" + store_b}), &out), 0) << out;
  EXPECT_NE(json::parse(last_json_line(out)).dump(), local.dump());

  // A place that holds no copy, and an id no store holds.
  EXPECT_EQ(run("modalab", with({"reduce", "fit:1@nowhere"}), &out), 3) << out;
  EXPECT_NE(out.find("no store on or of 'nowhere' holds result 'fit-1'"), std::string::npos) << out;
  EXPECT_EQ(run("modalab", with({"reduce", "fit:9"}), &out), 3) << out;
  EXPECT_NE(out.find("fit-9: cannot read modalab-reduced's store"), std::string::npos) << out;
  EXPECT_NE(out.find("nor in any store of the lab (3 modalab-modald answered)"), std::string::npos)
      << out;

  // With B gone, fit 1 is A's alone (its two instances answer alike).
  b->terminate();
  b.reset();
  expect_fit_of_store("fit:1", "fit-1", store_a);
}

}  // namespace
}  // namespace modalab::testing
