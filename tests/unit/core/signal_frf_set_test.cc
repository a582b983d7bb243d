// FRF sets read from universal files and carried as JSON (core/signal/frf_set.h): an
// analytic FRF matrix written as UFF 58 in a scrambled order comes back in FrfSet's layout
// exactly; the JSON form is the identity both ways; the pyuff sample FRF reads as written;
// bad files and documents name the file, the dataset or the key.
#include <gtest/gtest.h>

#include <complex>
#include <nlohmann/json.hpp>
#include <numbers>

#include "core/signal/frf_set.h"
#include "io_test_util.h"

namespace modalab::core::signal {
namespace {
using Cd = std::complex<double>;
using io::testing::ScratchDir;
using io::testing::shared_uff;

// Receptance of mass m, stiffness k, damping c at f Hz: 1 / (k - m w^2 + j c w), m/N.
Cd sdof(double f, double m, double k, double c) {
  const double w = 2 * std::numbers::pi * f;
  return 1.0 / Cd(k - m * w * w, c * w);
}

io::UffFunction frf(int out_node, int out_dir, int in_node, int in_dir, int spec_type, int lines,
                    double scale) {
  io::UffFunction fn;
  fn.function_type = 4;
  fn.ordinate_precision = 6;  // complex double: exact
  fn.response_node = out_node;
  fn.response_direction = out_dir;
  fn.reference_node = in_node;
  fn.reference_direction = in_dir;
  fn.x_start = 0.5;
  fn.dx = 0.5;
  fn.abscissa.spec_data_type = 18;
  fn.ordinate.spec_data_type = spec_type;
  fn.ordinate_denominator.spec_data_type = 13;
  for (int k = 0; k < lines; ++k) {
    const Cd h = scale * sdof(0.5 + 0.5 * k, 2.0, 8e4, 12.0);
    fn.re.push_back(h.real());
    fn.im.push_back(h.imag());
  }
  return fn;
}

TEST(FrfSetFromUff, AScrambledFrfMatrixComesBackInTheSetsLayoutExactly) {
  // Two responses (1:+Z, 2:-Y) to two references (10:+Z, 11:+X), scale 1 + o + 10 i, written
  // reference-major in the reverse order.
  io::UffFile uff;
  const int lines = 200;
  uff.functions.push_back(frf(2, -2, 11, 1, 8, lines, 1 + 1 + 10));
  uff.functions.push_back(frf(1, 3, 11, 1, 8, lines, 1 + 0 + 10));
  uff.functions.push_back(frf(2, -2, 10, 3, 8, lines, 1 + 1));
  uff.functions.push_back(frf(1, 3, 10, 3, 8, lines, 1 + 0));
  ScratchDir dir;
  io::UffWriteOptions binary;  // 58b: the doubles as they are (ASCII 58 keeps 13 digits)
  binary.binary58 = true;
  io::write_uff(dir / "h.uff", uff, binary);
  const FrfSet s = frf_set_from_uff(io::read_uff(dir / "h.uff"), dir / "h.uff");
  EXPECT_EQ(s.type, FrfType::kReceptance);
  ASSERT_EQ(s.lines(), lines);
  ASSERT_EQ(s.outputs, (std::vector<data::Dof>{{2, -2}, {1, 3}}));  // first-seen order
  ASSERT_EQ(s.inputs, (std::vector<data::Dof>{{11, 1}, {10, 3}}));
  EXPECT_EQ(s.averages, 0);
  EXPECT_EQ(s.coherence.size(), 0);
  for (int k = 0; k < lines; ++k) {
    EXPECT_EQ(s.frequency_hz(k), 0.5 + 0.5 * k);
    for (int o = 0; o < 2; ++o)
      for (int i = 0; i < 2; ++i) {
        const int node_o = s.outputs[size_t(o)].node, node_i = s.inputs[size_t(i)].node;
        const double scale = 1 + (node_o == 2 ? 1 : 0) + (node_i == 11 ? 10 : 0);
        EXPECT_EQ(s.data(k, s.column(o, i)), scale * sdof(0.5 + 0.5 * k, 2.0, 8e4, 12.0))
            << k << " " << o << " " << i;
      }
  }
}

// An export whose record 9 says only "general" (1) and whose unit label, in Latin-1, says
// "(1/N)*(m/s²)": an accelerance, read as written.
TEST(FrfSetFromUff, ThePyuffSampleFrfReadsAsWritten) {
  const auto file = shared_uff("non_ascii_header.uff");
  const FrfSet s = frf_set_from_uff(io::read_uff(file), file);
  EXPECT_EQ(s.type, FrfType::kAccelerance);
  EXPECT_EQ(s.outputs, (std::vector<data::Dof>{{0, 0}}));
  EXPECT_EQ(s.frequency_hz(1), 1.95313e-01);
  ASSERT_EQ(s.lines(), 6);
  ASSERT_EQ(s.data.cols(), 1);
  EXPECT_EQ(s.data(0, 0).real(), 4.07994e-01);
  EXPECT_EQ(s.data(1, 0).imag(), -5.53260e-02);
  EXPECT_EQ(s.data(5, 0).imag(), 2.93363e+00);
}

TEST(FrfSetJson, ToJsonAndBackIsTheIdentity) {
  FrfSet s;
  s.type = FrfType::kMobility;
  s.frequency_hz = Eigen::VectorXd::LinSpaced(17, 1.0 / 3, 40.0 / 3);
  s.outputs = {{1, 3}, {2, -1}, {3, 6}};
  s.inputs = {{1, 3}, {9, 2}};
  s.data = Eigen::MatrixXcd::Random(17, 6) * Cd(1e-7, 3e5);
  const FrfSet back = frf_set_from_json(nlohmann::json::parse(frf_set_to_json(s).dump()), "x");
  EXPECT_EQ(back.type, s.type);
  EXPECT_EQ(back.outputs, s.outputs);
  EXPECT_EQ(back.inputs, s.inputs);
  EXPECT_EQ(back.frequency_hz, s.frequency_hz);  // bit-exact through the text
  EXPECT_EQ(back.data, s.data);
}

TEST(FrfSetBadInput, ErrorsNameTheFileTheDatasetOrTheKey) {
  io::UffFile none;
  EXPECT_NE(
      modalab::test::error_message([&] { frf_set_from_uff(none, "x.uff"); }).find("x.uff: no FRF"),
      std::string::npos);
  // Two responses, each to another reference: the 2 x 2 matrix lacks two FRFs.
  io::UffFile partial;
  partial.functions = {frf(1, 3, 10, 3, 12, 4, 1), frf(2, 3, 11, 3, 12, 4, 1)};
  EXPECT_NE(modalab::test::error_message([&] {
              frf_set_from_uff(partial, "p.uff");
            }).find("p.uff: the FRF matrix is incomplete"),
            std::string::npos);
  partial.functions[1].ordinate.spec_data_type = 13;
  EXPECT_NE(modalab::test::error_message([&] {
              frf_set_from_uff(partial, "p.uff");
            }).find("ordinate type 13"),
            std::string::npos);
  io::UffFile twice;
  twice.functions = {frf(1, 3, 10, 3, 12, 4, 1), frf(1, 3, 10, 3, 12, 4, 2)};
  twice.functions[1].dataset_ordinal = 2;
  EXPECT_NE(
      modalab::test::error_message([&] {
        frf_set_from_uff(twice, "t.uff");
      }).find("t.uff: dataset #2 (FRF 1:3 / 10:3): this response/reference pair appears twice"),
      std::string::npos)
      << modalab::test::error_message([&] { frf_set_from_uff(twice, "t.uff"); });
  // "General" ordinates: the unit label decides, and must name a response per force.
  io::UffFile general;
  general.functions = {frf(1, 3, 10, 3, 1, 4, 1), frf(2, 3, 10, 3, 1, 4, 1)};
  for (const char* label : {"m/s^2/N", "(m/s^2)/N", "(1/N)*(m/s\xc2\xb2)", "m/s2*1/N"}) {
    general.functions[0].ordinate.unit_label = general.functions[1].ordinate.unit_label = label;
    EXPECT_EQ(frf_set_from_uff(general, "u.uff").type, FrfType::kAccelerance) << label;
  }
  general.functions[0].ordinate.unit_label = general.functions[1].ordinate.unit_label = "(m/s)/N";
  EXPECT_EQ(frf_set_from_uff(general, "u.uff").type, FrfType::kMobility);
  general.functions[0].ordinate.unit_label = general.functions[1].ordinate.unit_label = "m/N";
  EXPECT_EQ(frf_set_from_uff(general, "u.uff").type, FrfType::kReceptance);
  general.functions[1].ordinate.unit_label = "m/s^2/N";
  EXPECT_NE(modalab::test::error_message([&] {
              frf_set_from_uff(general, "u.uff");
            }).find("unit label 'm/s^2/N' is another response quantity"),
            std::string::npos);
  // Not SI (read as written, g/N would scale every modal mass by 9.81), not per force, not
  // a response: refused naming the label.
  for (const char* label : {"g/N", "in/lbf", "mm/N", "m/s^2", "Pa/N", "NONE"}) {
    general.functions[0].ordinate.unit_label = general.functions[1].ordinate.unit_label = label;
    EXPECT_NE(modalab::test::error_message([&] {
                frf_set_from_uff(general, "u.uff");
              }).find("(unknown/general) with unit label '" + std::string(label) + "'"),
              std::string::npos)
        << label;
  }
  general.functions[0].ordinate.spec_data_type = general.functions[1].ordinate.spec_data_type = -1;
  EXPECT_NE(modalab::test::error_message([&] {
              frf_set_from_uff(general, "u.uff");
            }).find("-1 is not displacement (8), velocity (11) or acceleration (12)"),
            std::string::npos);
  io::UffFile grid;
  grid.functions = {frf(1, 3, 10, 3, 12, 4, 1), frf(2, 3, 10, 3, 12, 4, 1)};
  grid.functions[1].dx = 0.25;
  EXPECT_NE(modalab::test::error_message([&] {
              frf_set_from_uff(grid, "g.uff");
            }).find("frequency grid differs from the first FRF's at line 2"),
            std::string::npos);

  FrfSet s;
  s.frequency_hz = Eigen::VectorXd::LinSpaced(3, 1, 3);
  s.outputs = {{1, 3}};
  s.inputs = {{1, 3}};
  s.data = Eigen::MatrixXcd::Ones(3, 1);
  const nlohmann::json good = frf_set_to_json(s);
  auto without = [&](const char* key) {
    nlohmann::json j = good;
    j.erase(key);
    return modalab::test::error_message([&] { frf_set_from_json(j, "frfs_json"); });
  };
  EXPECT_EQ(without("type"), "frfs_json: 'type' is missing");
  EXPECT_EQ(without("inputs"), "frfs_json: 'inputs' is missing");
  nlohmann::json j = good;
  j["type"] = "inertance";
  EXPECT_EQ(modalab::test::error_message([&] { frf_set_from_json(j, "frfs_json"); }),
            "frfs_json: 'type' must be receptance, mobility or accelerance");
  j = good;
  j["re"][0][1] = "x";
  EXPECT_EQ(modalab::test::error_message([&] { frf_set_from_json(j, "frfs_json"); }),
            "frfs_json: re[0][1] is not a number");
  j = good;
  j["im"][0].erase(0);
  EXPECT_EQ(modalab::test::error_message([&] { frf_set_from_json(j, "frfs_json"); }),
            "frfs_json: im[0] has 2 lines, the grid 3");
}

}  // namespace
}  // namespace modalab::core::signal
