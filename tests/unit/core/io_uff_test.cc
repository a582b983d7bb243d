// core/io UFF reader and writer: other tools' files, hand-written fixtures, round trips
// and bad input.
#include <gtest/gtest.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <functional>
#include <numbers>
#include <random>

#include "core/io/uff.h"
#include "io_test_util.h"

namespace modalab::core::io {
namespace {

using testing::ScratchDir;
using testing::shared_uff;
using testing::slurp;
using testing::spit;
using testing::test_data;
using testing::Throws;

// ---------------------------------------------------------------------------------------
// Files from other tools

TEST(UffSharedFiles, EverySampleFileReads) {
  const std::filesystem::path dir = std::filesystem::path(MODALAB_SHARED_DATA) / "uff";
  int count = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    if (e.path().extension() != ".uff") continue;
    ++count;
    SCOPED_TRACE(e.path().filename().string());
    UffFile f;
    ASSERT_NO_THROW(f = read_uff(e.path()));
    EXPECT_GT(f.functions.size() + f.nodes.size() + f.modes.size() + f.traces.size() +
                  f.skipped_datasets.size(),
              0u);
  }
  EXPECT_GE(count, 14);
}

TEST(UffSharedFiles, Binary58bFloat32) {
  UffFile f = read_uff(shared_uff("Sample_UFF58b_bin.uff"));
  ASSERT_EQ(f.functions.size(), 1u);
  const UffFunction& fn = f.functions[0];
  EXPECT_TRUE(fn.binary);
  EXPECT_EQ(fn.ordinate_precision, 2);
  EXPECT_EQ(fn.function_type, 1);
  EXPECT_EQ(fn.size(), 79292u);
  EXPECT_TRUE(fn.im.empty());
  EXPECT_TRUE(fn.even);
  EXPECT_DOUBLE_EQ(fn.dx, 1.52588e-05);
  EXPECT_EQ(sample_rate_hz(fn), 65536.0);
  EXPECT_EQ(fn.id[0], "Mic 01.0Scalar");
  EXPECT_EQ(fn.id[2], "18-Apr-16 13:49:58");
  EXPECT_EQ(fn.response_entity, "Mic 01");
  EXPECT_EQ(fn.response_direction, 1);
  EXPECT_EQ(fn.abscissa.spec_data_type, 17);
  EXPECT_EQ(fn.abscissa.unit_label, "s");
  EXPECT_EQ(fn.ordinate.spec_data_type, 21);
  EXPECT_EQ(fn.ordinate.label, "Pressure");
  EXPECT_EQ(fn.ordinate.unit_label, "Pa");
  EXPECT_TRUE(f.warnings.empty());
}

TEST(UffSharedFiles, AsciiAndBinarySamplesAgree) {
  UffFile b = read_uff(shared_uff("Sample_UFF58b_bin.uff"));
  UffFile a = read_uff(shared_uff("Sample_UFF58_ascii.uff"));
  ASSERT_EQ(a.functions.size(), 1u);
  const UffFunction& fa = a.functions[0];
  const UffFunction& fb = b.functions[0];
  ASSERT_EQ(fa.size(), fb.size());
  EXPECT_FALSE(fa.binary);
  EXPECT_NEAR(fa.re[0], -1.47553E-02, 1e-12);
  EXPECT_NEAR(fa.re[5], -1.53669E-02, 1e-12);
  // The ASCII file is the binary one printed as E13.5: 6 significant digits.
  for (size_t i = 0; i < fa.size(); ++i)
    ASSERT_NEAR(fa.re[i], fb.re[i], 5e-6 * std::abs(fb.re[i]) + 1e-12) << "point " << i;
  EXPECT_EQ(fa.id, fb.id);
  EXPECT_EQ(fa.ordinate, fb.ordinate);
}

TEST(UffSharedFiles, Binary58bFloat64) {
  UffFile f = read_uff(shared_uff("binary8byte.uff"));
  ASSERT_EQ(f.functions.size(), 1u);
  const UffFunction& fn = f.functions[0];
  EXPECT_EQ(fn.ordinate_precision, 4);
  EXPECT_EQ(fn.size(), 250u);
  EXPECT_EQ(sample_rate_hz(fn), 100.0);
  EXPECT_EQ(fn.response_entity, "sine 5 Hz");
  EXPECT_EQ(fn.response_node, 1);
  EXPECT_EQ(fn.ordinate.spec_data_type, 12);
  EXPECT_EQ(fn.ordinate.unit_label, "g");
  // A 5 Hz sine computed in float32 (its phase error grows to ~1e-5 over 250 points).
  for (size_t i = 0; i < fn.size(); ++i)
    ASSERT_NEAR(fn.re[i], std::sin(2 * std::numbers::pi * 5 * 0.01 * static_cast<double>(i)), 2e-5)
        << i;
}

TEST(UffSharedFiles, ShortLastDataLine) {
  UffFile f = read_uff(shared_uff("time-history-not-all-columns-filled.uff"));
  ASSERT_EQ(f.functions.size(), 1u);
  const UffFunction& fn = f.functions[0];
  ASSERT_EQ(fn.size(), 13u);
  EXPECT_DOUBLE_EQ(fn.re[0], -3.81956);
  EXPECT_DOUBLE_EQ(fn.re[12], -5.84096);
  EXPECT_EQ(sample_rate_hz(fn), 20000.0);
  EXPECT_EQ(fn.ordinate.unit_label, "m/s\xc2\xb2");  // UTF-8 in the file, kept
  EXPECT_TRUE(f.warnings.empty());
}

TEST(UffSharedFiles, Latin1LabelsBecomeUtf8) {
  UffFile f = read_uff(shared_uff("sample_dataset58_psd.uff"));
  ASSERT_EQ(f.functions.size(), 1u);
  const UffFunction& fn = f.functions[0];
  EXPECT_EQ(fn.function_type, 9);  // PSD
  EXPECT_EQ(fn.ordinate_precision, 5);
  EXPECT_FALSE(fn.even);
  ASSERT_EQ(fn.size(), 3201u);
  ASSERT_EQ(fn.x.size(), 3201u);
  ASSERT_EQ(fn.im.size(), 3201u);
  EXPECT_DOUBLE_EQ(fn.x[1], 1.0);
  EXPECT_DOUBLE_EQ(fn.re[1], 1.255863e-06);
  EXPECT_DOUBLE_EQ(fn.x[3200], 3200.0);
  EXPECT_EQ(fn.ordinate.unit_label, "g\xc2\xb2/Hz");
  EXPECT_EQ(fn.response_entity, "Pilot 1");
  EXPECT_THROW(sample_rate_hz(fn), std::invalid_argument);
}

TEST(UffSharedFiles, NonAsciiHeader) {
  UffFile f = read_uff(shared_uff("non_ascii_header.uff"));
  ASSERT_EQ(f.functions.size(), 1u);
  const UffFunction& fn = f.functions[0];
  EXPECT_EQ(fn.function_type, 4);
  EXPECT_TRUE(fn.is_complex());
  ASSERT_EQ(fn.size(), 6u);
  EXPECT_DOUBLE_EQ(fn.re[0], 4.07994e-01);
  EXPECT_DOUBLE_EQ(fn.im[1], -5.53260e-02);
  EXPECT_DOUBLE_EQ(fn.im[5], 2.93363e+00);
  EXPECT_EQ(fn.ordinate.unit_label, "(1/N)*(m/s\xc2\xb2)");
  EXPECT_EQ(fn.id[4], "H1 : #  2 / #  1");
}

TEST(UffSharedFiles, DataEndingBeforeDeclaredCountIsKeptWithWarning) {
  UffFile f = read_uff(shared_uff("dataset_milestone_in_header.uff"));
  ASSERT_EQ(f.functions.size(), 1u);
  const UffFunction& fn = f.functions[0];
  EXPECT_EQ(fn.size(), 42u);  // record 7 declares 2 508 876
  EXPECT_EQ(fn.response_entity, "PWL Mic");
  EXPECT_EQ(fn.ordinate.label, "Sound Pressure");
  EXPECT_EQ(fn.x_start, 1.11858E-05);
  EXPECT_EQ(sample_rate_hz(fn), 51200.0);  // dx written as 1.95312E-05
  ASSERT_EQ(f.warnings.size(), 1u);
  EXPECT_NE(f.warnings[0].find("dataset #1 (type 58)"), std::string::npos) << f.warnings[0];
  EXPECT_NE(f.warnings[0].find("2508876"), std::string::npos) << f.warnings[0];
}

TEST(UffSharedFiles, TestLabGeometry) {
  UffFile f = read_uff(shared_uff("TestLab_161_164_18_15_82.uff"));
  ASSERT_EQ(f.header_lines.size(), 7u);
  EXPECT_EQ(f.header_lines[0], "AME_Test");
  EXPECT_EQ(f.header_lines[2], "LMS Test.Lab Rev project-15A");
  ASSERT_TRUE(f.units.has_value());
  EXPECT_EQ(f.units->code, 9);
  EXPECT_EQ(f.units->description, "USER_DEFINED");
  EXPECT_DOUBLE_EQ(f.units->length_factor, 1.0);
  EXPECT_DOUBLE_EQ(f.units->temperature_offset, -273.14999999999996);  // D exponent
  EXPECT_EQ(f.skipped_datasets, std::vector<int>{18});
  ASSERT_EQ(f.nodes.size(), 36u);
  EXPECT_EQ(f.nodes[0].id, 1);
  EXPECT_EQ(f.nodes[0].disp_system, 1);
  EXPECT_EQ(f.nodes[0].color, 8);
  EXPECT_DOUBLE_EQ(f.nodes[0].xyz[0], -2.4);
  EXPECT_DOUBLE_EQ(f.nodes[0].xyz[1], -0.95);
  ASSERT_EQ(f.traces.size(), 3u);
  EXPECT_EQ(f.traces[0].name, "Massif");
  EXPECT_EQ(f.traces[0].color, 8);
  EXPECT_EQ(f.traces[0].nodes, (std::vector<int>{2, 5, 6, 3, 4, 1, 2, 3, 0}));
  EXPECT_EQ(f.traces[1].nodes.size(), 32u);
  EXPECT_EQ(f.traces[2].name, "Dalle");
}

TEST(UffSharedFiles, ArtemisGeometry) {
  UffFile f = read_uff(shared_uff("Artemis_export_-_Geometry_RPBC_setup_05_14102016_105117.uff"));
  EXPECT_EQ(f.nodes.size(), 74u);
  EXPECT_EQ(f.nodes[0].id, 16);
  EXPECT_DOUBLE_EQ(f.nodes[1].xyz[0], 1.53);
  ASSERT_EQ(f.traces.size(), 2u);
  EXPECT_EQ(f.traces[0].nodes.size(), 249u);
  EXPECT_EQ(f.traces[0].nodes[0], 0);
  EXPECT_EQ(f.traces[0].nodes[1], 16);
  EXPECT_EQ(f.skipped_datasets, std::vector<int>{2412});
}

TEST(UffSharedFiles, Dataset2411And164) {
  UffFile f = read_uff(shared_uff("heat_engine_housing.uff"));
  ASSERT_EQ(f.nodes.size(), 10u);
  EXPECT_DOUBLE_EQ(f.nodes[0].xyz[0], -1.711755676269531E+02);
  EXPECT_EQ(f.nodes[0].color, 11);
  ASSERT_TRUE(f.units.has_value());
  EXPECT_EQ(f.units->code, 5);
  EXPECT_DOUBLE_EQ(f.units->length_factor, 1000.0);
  EXPECT_DOUBLE_EQ(f.units->temperature_offset, 273.15);
  EXPECT_EQ(f.skipped_datasets, (std::vector<int>{2412, 2414}));
  EXPECT_EQ(f.header_lines.size(), 7u);
}

TEST(UffSharedFiles, ModeShapes55) {
  UffFile f = read_uff(shared_uff("uff55_translation.uff"));
  ASSERT_EQ(f.modes.size(), 3u);
  EXPECT_EQ(f.modes[0].analysis_type, 2);
  EXPECT_EQ(f.modes[0].values_per_node, 3);
  EXPECT_DOUBLE_EQ(f.modes[0].frequency_hz, 10.0);
  EXPECT_DOUBLE_EQ(f.modes[1].frequency_hz, 12.0);
  EXPECT_EQ(f.modes[1].mode_number, 2);
  ASSERT_EQ(f.modes[0].shape.size(), 4u);
  EXPECT_EQ(f.modes[0].shape[0].node, 1);
  EXPECT_EQ(f.modes[0].shape[0].re, (std::vector<double>{-1.46518, -1.46518, -1.46518}));
  EXPECT_TRUE(f.modes[0].shape[0].im.empty());

  UffFile r = read_uff(shared_uff("uff55_translation_rotation.uff"));
  ASSERT_EQ(r.modes.size(), 1u);
  EXPECT_EQ(r.modes[0].data_characteristic, 3);
  EXPECT_EQ(r.modes[0].values_per_node, 6);
  EXPECT_DOUBLE_EQ(r.modes[0].frequency_hz, 97.013);
  EXPECT_EQ(r.modes[0].shape.size(), 43u);
  EXPECT_EQ(r.modes[0].shape[0].re.size(), 6u);
  EXPECT_DOUBLE_EQ(r.modes[0].shape[0].re[1], 2.0271e-02);

  UffFile c = read_uff(shared_uff("uff55_sample_test_record10.uff"));
  ASSERT_EQ(c.modes.size(), 1u);
  const UffModeShape& m = c.modes[0];
  EXPECT_EQ(m.analysis_type, 3);
  EXPECT_TRUE(m.is_complex());
  EXPECT_EQ(m.mode_number, 1);
  EXPECT_DOUBLE_EQ(m.eigenvalue.real(), -1.111111E-01);
  EXPECT_DOUBLE_EQ(m.eigenvalue.imag(), 4.111111E+01);  // fused fields in record 8
  EXPECT_DOUBLE_EQ(m.modal_a.imag(), -3.111111E+03);
  EXPECT_NEAR(m.frequency_hz, std::abs(m.eigenvalue) / (2 * std::numbers::pi), 1e-12);
  EXPECT_NEAR(m.damping, 1.111111E-01 / std::abs(m.eigenvalue), 1e-12);
  ASSERT_EQ(m.shape.size(), 2u);
  EXPECT_EQ(m.shape[0].node, 111111);
  EXPECT_DOUBLE_EQ(m.shape[0].re[1], 1.111111E-01);
  EXPECT_DOUBLE_EQ(m.shape[0].im[1], 9.111111E-02);
  EXPECT_EQ(m.shape[1].node, 60101);
  EXPECT_DOUBLE_EQ(m.shape[1].im[2], -1.111111E-02);
}

TEST(UffSharedFiles, UnknownDatasetsAreSkipped) {
  UffFile f = read_uff(shared_uff("1858.uff"));
  EXPECT_EQ(f.skipped_datasets, (std::vector<int>{1858, 1858}));
  EXPECT_TRUE(f.functions.empty());
}

TEST(UffSharedFiles, EveryFileSurvivesRewriting) {
  ScratchDir dir;
  const std::filesystem::path src = std::filesystem::path(MODALAB_SHARED_DATA) / "uff";
  for (const auto& e : std::filesystem::directory_iterator(src)) {
    if (e.path().extension() != ".uff") continue;
    SCOPED_TRACE(e.path().filename().string());
    UffFile a = read_uff(e.path());
    for (bool binary : {false, true}) {
      UffWriteOptions o;
      o.binary58 = binary;
      write_uff(dir / "copy.uff", a, o);
      UffFile b = read_uff(dir / "copy.uff");
      EXPECT_TRUE(b.warnings.empty());
      EXPECT_EQ(b.header_lines, a.header_lines);
      EXPECT_EQ(b.units, a.units);
      EXPECT_EQ(b.traces, a.traces);
      ASSERT_EQ(b.nodes.size(), a.nodes.size());
      ASSERT_EQ(b.modes.size(), a.modes.size());
      ASSERT_EQ(b.functions.size(), a.functions.size());
      for (size_t i = 0; i < a.functions.size(); ++i) {
        EXPECT_EQ(b.functions[i].id, a.functions[i].id);
        EXPECT_EQ(b.functions[i].ordinate, a.functions[i].ordinate);
        EXPECT_EQ(b.functions[i].size(), a.functions[i].size());
      }
    }
  }
}

// ---------------------------------------------------------------------------------------
// Hand-written fixtures (tests/data, written column by column from the dataset layouts)

TEST(UffFixture, TwoChannelTimeHistoryAndFrf) {
  UffFile f = read_uff(test_data("uff_two_channel_58.uff"));
  ASSERT_EQ(f.functions.size(), 3u);
  EXPECT_TRUE(f.warnings.empty());
  const UffFunction& a = f.functions[0];
  EXPECT_EQ(a.id[0], "acc n12+Z");
  EXPECT_EQ(a.id[1], "r-fixture");
  EXPECT_EQ(a.function_type, 1);
  EXPECT_EQ(a.function_id, 1);
  EXPECT_EQ(a.version, 1);
  EXPECT_EQ(a.response_entity, "NONE");
  EXPECT_EQ(a.response_node, 12);
  EXPECT_EQ(a.response_direction, 3);
  EXPECT_EQ(a.ordinate_precision, 2);
  EXPECT_EQ(a.dx, 1.95312E-05);
  EXPECT_EQ(sample_rate_hz(a), 51200.0);
  EXPECT_EQ(a.abscissa, (UffAxis{17, 0, 0, 0, "Time", "s"}));
  EXPECT_EQ(a.ordinate, (UffAxis{12, 1, 0, 0, "Acceleration", "m/s^2"}));
  EXPECT_EQ(a.re, (std::vector<double>{0.1, -0.2, 0.3, -0.4, 0.5}));
  EXPECT_EQ(a.dataset_ordinal, 1);
  EXPECT_EQ(a.line, 1);

  const UffFunction& b = f.functions[1];
  EXPECT_EQ(b.ordinate_precision, 4);
  EXPECT_EQ(b.response_node, 1);
  EXPECT_EQ(b.response_direction, -3);
  EXPECT_EQ(b.dx, 1.95313E-05);
  EXPECT_EQ(sample_rate_hz(b), 51200.0);
  EXPECT_EQ(b.ordinate, (UffAxis{13, 0, 1, 0, "Force", "N"}));
  EXPECT_EQ(b.re, (std::vector<double>{1.5, 2.25, -3.125, 4.0625, 1e-3}));
  EXPECT_EQ(b.dataset_ordinal, 2);

  const UffFunction& h = f.functions[2];
  EXPECT_EQ(h.function_type, 4);
  EXPECT_TRUE(h.is_complex());
  EXPECT_EQ(h.reference_node, 1);
  EXPECT_EQ(h.reference_direction, -3);
  EXPECT_EQ(h.ordinate_denominator, (UffAxis{13, 0, 1, 0, "Force", "N"}));
  EXPECT_EQ(h.re, (std::vector<double>{1.0, 0.5, -0.125}));
  EXPECT_EQ(h.im, (std::vector<double>{0.0, -0.25, 0.0625}));
  EXPECT_EQ(h.dx, 0.5);
  EXPECT_EQ(sample_rate_hz(h), 2.0);  // 1/df: the record length in s^-1
}

TEST(UffFixture, ModesNodesTracesHeaderUnits) {
  UffFile f = read_uff(test_data("uff_modes_55.uff"));
  EXPECT_TRUE(f.warnings.empty());
  ASSERT_EQ(f.header_lines.size(), 7u);
  EXPECT_EQ(f.header_lines[0], "fixture model");
  ASSERT_TRUE(f.units.has_value());
  EXPECT_EQ(*f.units, (UffUnits{1, "SI", 2, 1, 1, 1, 273.15}));
  ASSERT_EQ(f.nodes.size(), 3u);
  EXPECT_EQ(f.nodes[2], (UffNode{3, 0, 0, 1, {0.5, 0.25, -0.125}}));
  ASSERT_EQ(f.traces.size(), 1u);
  EXPECT_EQ(f.traces[0], (UffTraceLine{1, 8, "outline", {1, 2, 0, 2, 3}}));
  ASSERT_EQ(f.modes.size(), 3u);

  const UffModeShape& m1 = f.modes[0];
  EXPECT_EQ(m1.id[0], "mode 1");
  EXPECT_EQ(m1.analysis_type, 2);
  EXPECT_EQ(m1.load_case, 1);
  EXPECT_EQ(m1.mode_number, 1);
  EXPECT_EQ(m1.frequency_hz, 12.5);
  EXPECT_EQ(m1.modal_mass, 2.0);
  EXPECT_EQ(m1.damping, 0.02);
  ASSERT_EQ(m1.shape.size(), 3u);
  EXPECT_EQ(m1.shape[2], (UffNodeValues{3, {0.1, 0, -0.25}, {}}));
  EXPECT_EQ(f.modes[1].hysteretic_damping, 0.001);
  EXPECT_EQ(f.modes[1].frequency_hz, 31.25);

  const UffModeShape& m3 = f.modes[2];
  EXPECT_EQ(m3.analysis_type, 3);
  EXPECT_EQ(m3.data_characteristic, 3);
  EXPECT_EQ(m3.values_per_node, 6);
  EXPECT_TRUE(m3.is_complex());
  EXPECT_EQ(m3.mode_number, 3);
  EXPECT_NEAR(m3.frequency_hz, 40.0, 40.0 * 1e-5);
  EXPECT_NEAR(m3.damping, 0.05, 1e-5);
  EXPECT_EQ(m3.modal_a, std::complex<double>(0, 1e-3));
  ASSERT_EQ(m3.shape.size(), 2u);
  EXPECT_EQ(m3.shape[0], (UffNodeValues{1, {1, 0, 0, 0, 0, 0.5}, {0, 0, 0, 0, 0, -0.5}}));
  EXPECT_EQ(m3.shape[1], (UffNodeValues{3, {0, 0.25, 0, 0, 0, 0}, {0, 0.125, 0, 0, 0, 0}}));
}

TEST(UffFixture, CrlfAndLatin1ReadLikeLfAndUtf8) {
  ScratchDir dir;
  std::string text = slurp(test_data("uff_two_channel_58.uff"));
  std::string crlf;
  for (char ch : text) {
    if (ch == '\n') crlf += '\r';
    crlf += ch;
  }
  // A Latin-1 superscript two in the first ordinate unit label ("m/s\xb2" instead of "m/s^2").
  size_t p = crlf.find("m/s^2");
  ASSERT_NE(p, std::string::npos);
  crlf.replace(p, 5, "m/s\xb2 ");
  spit(dir / "crlf.uff", crlf);
  UffFile a = read_uff(test_data("uff_two_channel_58.uff"));
  UffFile b = read_uff(dir / "crlf.uff");
  ASSERT_EQ(b.functions.size(), 3u);
  EXPECT_EQ(b.functions[0].ordinate.unit_label, "m/s\xc2\xb2");
  EXPECT_EQ(b.functions[0].id, a.functions[0].id);
  for (size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(b.functions[i].re, a.functions[i].re);
    EXPECT_EQ(b.functions[i].im, a.functions[i].im);
    EXPECT_EQ(b.functions[i].abscissa, a.functions[i].abscissa);
  }
}

// ---------------------------------------------------------------------------------------
// dx precision

TEST(UffSampleRate, SnapsWithinE13Precision) {
  UffFunction f;
  f.dx = 1.95312E-05;
  EXPECT_EQ(sample_rate_hz(f), 51200.0);
  f.dx = 1.95313E-05;
  EXPECT_EQ(sample_rate_hz(f), 51200.0);
  f.dx = 1.52588E-05;
  EXPECT_EQ(sample_rate_hz(f), 65536.0);
  f.dx = 1.0 / 1000.5;  // not an integer rate: not snapped
  EXPECT_DOUBLE_EQ(sample_rate_hz(f), 1000.5);
  f.dx = 0.195313;  // 1/5.12 in E13.5: not near an integer
  EXPECT_NEAR(sample_rate_hz(f), 5.12, 1e-4);
  EXPECT_NE(sample_rate_hz(f), 5.0);
  f.dx = 0;
  EXPECT_THROW(sample_rate_hz(f), std::invalid_argument);
}

TEST(UffSampleRate, WrittenDxReadsBackAsTheRate) {
  ScratchDir dir;
  for (double fs : {51200.0, 65536.0, 25600.0, 48000.0, 1.0e6, 8192.0, 3.0}) {
    UffFile u;
    UffFunction fn;
    fn.dx = 1.0 / fs;
    fn.re = {1, 2, 3};
    u.functions.push_back(fn);
    write_uff(dir / "r.uff", u);
    UffFunction back = read_uff(dir / "r.uff").functions.at(0);
    EXPECT_EQ(sample_rate_hz(back), fs);
    // E13.6 keeps one more digit than E13.5.
    EXPECT_NEAR(back.dx, 1.0 / fs, 5e-7 / fs);
  }
  // Record 7 still parses as fixed 13-column fields (pyuff, Test.Lab).
  std::string text = slurp(dir / "r.uff");
  size_t p = text.find("\n         4         3         1");
  ASSERT_NE(p, std::string::npos) << text;
  std::string rec7 = text.substr(p + 1, text.find('\n', p + 1) - p - 1);
  ASSERT_EQ(rec7.size(), 69u);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(rec7[30 + 13 * i], ' ') << rec7;
}

// ---------------------------------------------------------------------------------------
// Round trips

UffFunction random_function(int precision, bool even, size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> g(0.0f, 3.0f);
  UffFunction f;
  f.id = {"channel \xc2\xb5 one", "run-7", "12-Mar-24 10:00:00", "id four", "NONE"};
  f.function_type = (precision == 5 || precision == 6) ? 4 : 1;
  f.function_id = 7;
  f.version = 2;
  f.load_case = 3;
  f.response_entity = "Mic 01";
  f.response_node = 120;
  f.response_direction = -6;
  f.reference_entity = "REF";
  f.reference_node = 4;
  f.reference_direction = 2;
  f.ordinate_precision = precision;
  f.even = even;
  f.x_start = even ? 0.125 : 0.0;
  f.dx = even ? 1.0 / 51200 : 0.0;
  f.z_value = 0.5;
  f.abscissa = {17, 0, 0, 0, "Time", "s"};
  f.ordinate = {12, 1, 0, 0, "Acceleration", "m/s\xc2\xb2"};
  f.ordinate_denominator = {13, 0, 1, 0, "Force", "N"};
  f.z_axis = {0, 0, 0, 0, "NONE", "NONE"};
  const bool cplx = precision == 5 || precision == 6;
  const bool single = precision == 2 || precision == 5;
  for (size_t i = 0; i < n; ++i) {
    double v = single ? static_cast<double>(g(rng)) : static_cast<double>(g(rng)) / 3.0;
    f.re.push_back(v);
    if (cplx) f.im.push_back(single ? static_cast<double>(g(rng)) : -v / 7.0);
    if (!even) f.x.push_back(0.5 * static_cast<double>(i));
  }
  if (single && n > 4) {  // the edges of float32
    f.re[0] = std::numeric_limits<float>::max();
    f.re[1] = std::numeric_limits<float>::denorm_min();
    f.re[2] = -0.0;
    f.re[3] = 1.0f + std::numeric_limits<float>::epsilon();
  }
  return f;
}

void expect_same_header(const UffFunction& a, const UffFunction& b) {
  EXPECT_EQ(a.id, b.id);
  EXPECT_EQ(a.function_type, b.function_type);
  EXPECT_EQ(a.function_id, b.function_id);
  EXPECT_EQ(a.version, b.version);
  EXPECT_EQ(a.load_case, b.load_case);
  EXPECT_EQ(a.response_entity, b.response_entity);
  EXPECT_EQ(a.response_node, b.response_node);
  EXPECT_EQ(a.response_direction, b.response_direction);
  EXPECT_EQ(a.reference_entity, b.reference_entity);
  EXPECT_EQ(a.reference_node, b.reference_node);
  EXPECT_EQ(a.reference_direction, b.reference_direction);
  EXPECT_EQ(a.even, b.even);
  EXPECT_EQ(a.x_start, b.x_start);
  EXPECT_EQ(a.z_value, b.z_value);
  EXPECT_EQ(a.abscissa, b.abscissa);
  EXPECT_EQ(a.ordinate, b.ordinate);
  EXPECT_EQ(a.ordinate_denominator, b.ordinate_denominator);
  EXPECT_EQ(a.z_axis, b.z_axis);
  if (a.even) {
    EXPECT_EQ(sample_rate_hz(a), sample_rate_hz(b));
  }
}

void expect_float32_identical(const std::vector<double>& a, const std::vector<double>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    uint32_t x = std::bit_cast<uint32_t>(static_cast<float>(a[i]));
    uint32_t y = std::bit_cast<uint32_t>(static_cast<float>(b[i]));
    ASSERT_EQ(x, y) << "value " << i << ": " << a[i] << " vs " << b[i];
  }
}

TEST(UffRoundTrip, AsciiFloat32IsBitExact) {
  ScratchDir dir;
  UffFile u;
  u.functions.push_back(random_function(2, true, 1001, 1));
  write_uff(dir / "a.uff", u);
  UffFile back = read_uff(dir / "a.uff");
  ASSERT_EQ(back.functions.size(), 1u);
  const UffFunction& b = back.functions[0];
  expect_same_header(u.functions[0], b);
  EXPECT_FALSE(b.binary);
  EXPECT_EQ(b.ordinate_precision, 4);  // ASCII is written in double precision
  expect_float32_identical(u.functions[0].re, b.re);
  EXPECT_TRUE(back.warnings.empty());
}

TEST(UffRoundTrip, BinaryFloat32AndFloat64AreBitExact) {
  ScratchDir dir;
  UffFile u;
  u.functions.push_back(random_function(2, true, 1001, 2));
  u.functions.push_back(random_function(4, true, 333, 3));
  u.functions.push_back(random_function(5, true, 10, 4));
  u.functions.push_back(random_function(6, true, 11, 5));
  u.functions.push_back(random_function(2, false, 7, 6));
  u.functions.push_back(random_function(6, false, 9, 7));
  UffWriteOptions o;
  o.binary58 = true;
  write_uff(dir / "b.uff", u, o);
  UffFile back = read_uff(dir / "b.uff");
  ASSERT_EQ(back.functions.size(), u.functions.size());
  EXPECT_TRUE(back.warnings.empty());
  for (size_t i = 0; i < u.functions.size(); ++i) {
    SCOPED_TRACE(i);
    const UffFunction& a = u.functions[i];
    const UffFunction& b = back.functions[i];
    expect_same_header(a, b);
    EXPECT_TRUE(b.binary);
    EXPECT_EQ(b.ordinate_precision, a.ordinate_precision);
    EXPECT_EQ(b.re, a.re);  // float32 values widen exactly; float64 are stored as is
    EXPECT_EQ(b.im, a.im);
    EXPECT_EQ(b.x, a.x);
  }
}

TEST(UffRoundTrip, AsciiDoubleComplexAndUneven) {
  ScratchDir dir;
  UffFile u;
  u.functions.push_back(random_function(6, true, 13, 8));
  u.functions.push_back(random_function(4, false, 9, 9));
  u.functions.push_back(random_function(5, false, 5, 10));
  write_uff(dir / "c.uff", u);
  UffFile back = read_uff(dir / "c.uff");
  ASSERT_EQ(back.functions.size(), 3u);
  for (size_t i = 0; i < 3; ++i) {
    SCOPED_TRACE(i);
    const UffFunction& a = u.functions[i];
    const UffFunction& b = back.functions[i];
    expect_same_header(a, b);
    ASSERT_EQ(b.re.size(), a.re.size());
    ASSERT_EQ(b.im.size(), a.im.size());
    for (size_t k = 0; k < a.re.size(); ++k) {
      EXPECT_NEAR(b.re[k], a.re[k], 1e-12 * std::abs(a.re[k]));  // E20.12
      if (!a.im.empty()) {
        EXPECT_NEAR(b.im[k], a.im[k], 1e-12 * std::abs(a.im[k]));
      }
    }
    EXPECT_EQ(b.x, a.x);  // exact halves
  }
  expect_float32_identical(u.functions[2].re, back.functions[2].re);
  expect_float32_identical(u.functions[2].im, back.functions[2].im);
}

TEST(UffRoundTrip, ModesNodesTracesHeaderUnits) {
  ScratchDir dir;
  UffFile a = read_uff(test_data("uff_modes_55.uff"));
  for (bool as2411 : {false, true}) {
    UffWriteOptions o;
    o.nodes_as_2411 = as2411;
    write_uff(dir / "m.uff", a, o);
    UffFile b = read_uff(dir / "m.uff");
    EXPECT_EQ(b.header_lines, a.header_lines);
    EXPECT_EQ(b.units, a.units);
    EXPECT_EQ(b.nodes, a.nodes);
    EXPECT_EQ(b.traces, a.traces);
    ASSERT_EQ(b.modes.size(), a.modes.size());
    for (size_t i = 0; i < a.modes.size(); ++i) {
      const UffModeShape& x = a.modes[i];
      const UffModeShape& y = b.modes[i];
      EXPECT_EQ(y.id, x.id);
      EXPECT_EQ(y.analysis_type, x.analysis_type);
      EXPECT_EQ(y.data_characteristic, x.data_characteristic);
      EXPECT_EQ(y.values_per_node, x.values_per_node);
      EXPECT_EQ(y.mode_number, x.mode_number);
      EXPECT_EQ(y.load_case, x.load_case);
      EXPECT_EQ(y.frequency_hz, x.frequency_hz);
      EXPECT_EQ(y.damping, x.damping);
      EXPECT_EQ(y.modal_mass, x.modal_mass);
      EXPECT_EQ(y.eigenvalue, x.eigenvalue);
      EXPECT_EQ(y.shape, x.shape);
    }
  }
}

TEST(UffRoundTrip, NodesIn2411KeepDoublePrecision) {
  ScratchDir dir;
  UffFile a;
  a.nodes = {{1, 0, 0, 1, {0.1234567890123, -2.5e-7, 1e3 / 3}}, {22, 1, 2, 3, {0, 0, 0}}};
  UffWriteOptions o;
  o.nodes_as_2411 = true;
  write_uff(dir / "n.uff", a, o);
  EXPECT_EQ(read_uff(dir / "n.uff").nodes, a.nodes);
  write_uff(dir / "n15.uff", a);
  UffFile b = read_uff(dir / "n15.uff");
  ASSERT_EQ(b.nodes.size(), 2u);
  EXPECT_NEAR(b.nodes[0].xyz[2], 1e3 / 3, 1e-3);  // E13.5
}

// ---------------------------------------------------------------------------------------
// Bad input

TEST(UffBadInput, MissingFile) {
  EXPECT_TRUE(Throws<UffError>([] { read_uff("/nonexistent/dir/none.uff"); },
                               {"/nonexistent/dir/none.uff", "cannot open file: No such file"}));
  ScratchDir dir;
  EXPECT_TRUE(
      Throws<UffError>([&] { read_uff(dir / ""); }, {"cannot open file: it is a directory"}));
}

TEST(UffBadInput, TruncatedAsciiFile) {
  ScratchDir dir;
  std::string text = slurp(test_data("uff_two_channel_58.uff"));
  // Cut inside the data of the second dataset.
  size_t p = text.find("  2.250000000000E+00");
  ASSERT_NE(p, std::string::npos);
  spit(dir / "cut.uff", text.substr(0, p + 10));
  const std::string name = (dir / "cut.uff").string();
  EXPECT_TRUE(Throws<UffError>(
      [&] { read_uff(dir / "cut.uff"); },
      {name, "dataset #2 (type 58)", "line 29", "line 16", "not terminated by -1"}));
}

TEST(UffBadInput, TruncatedBinaryFile) {
  ScratchDir dir;
  UffFile u;
  u.functions.push_back(random_function(2, true, 100, 11));
  UffWriteOptions o;
  o.binary58 = true;
  write_uff(dir / "b.uff", u, o);
  std::string text = slurp(dir / "b.uff");
  spit(dir / "cut.uff", text.substr(0, text.size() - 200));
  EXPECT_TRUE(Throws<UffError>(
      [&] { read_uff(dir / "cut.uff"); },
      {(dir / "cut.uff").string(), "dataset #1 (type 58)", "line 14", "record 12", "truncated"}));
  // Cut in the header.
  spit(dir / "cut2.uff", text.substr(0, text.find("Time")));
  EXPECT_TRUE(Throws<UffError>([&] { read_uff(dir / "cut2.uff"); },
                               {"cut2.uff", "dataset #1 (type 58)", "record 9", "missing"}));
}

TEST(UffBadInput, GarbageNumberInData) {
  ScratchDir dir;
  std::string text = slurp(test_data("uff_two_channel_58.uff"));
  size_t p = text.find("-4.00000E-01");
  ASSERT_NE(p, std::string::npos);
  text.replace(p, 12, "-4.0x000E-01");
  spit(dir / "bad.uff", text);
  EXPECT_TRUE(Throws<UffError>([&] { read_uff(dir / "bad.uff"); },
                               {(dir / "bad.uff").string(), "dataset #1 (type 58)", "line 14",
                                "record 12 value 4", "'-4.0x000E-01'"}));
}

TEST(UffBadInput, GarbageNumberInHeader) {
  ScratchDir dir;
  std::string text = slurp(test_data("uff_two_channel_58.uff"));
  size_t p = text.find("         4         5         1");
  ASSERT_NE(p, std::string::npos);
  text.replace(p + 19, 1, "Q");
  spit(dir / "bad.uff", text);
  EXPECT_TRUE(Throws<UffError>([&] { read_uff(dir / "bad.uff"); },
                               {"bad.uff", "dataset #2 (type 58)", "line 24",
                                "record 7 field 2 (number of points)", "'Q'"}));
  // A node coordinate in dataset 15.
  std::string m = slurp(test_data("uff_modes_55.uff"));
  p = m.find("5.00000E-01  2.50000E-01");
  ASSERT_NE(p, std::string::npos);
  m.replace(p, 4, "5.0Q");
  spit(dir / "badnode.uff", m);
  EXPECT_TRUE(
      Throws<UffError>([&] { read_uff(dir / "badnode.uff"); },
                       {"badnode.uff", "dataset #3 (type 15)", "line 21", "record 1 field"}));
}

TEST(UffBadInput, BadDatasetNumberAndWriterChecks) {
  ScratchDir dir;
  spit(dir / "t.uff", "    -1\n  fifty\n    -1\n");
  EXPECT_TRUE(Throws<UffError>([&] { read_uff(dir / "t.uff"); },
                               {"t.uff", "dataset #1", "line 2", "dataset number"}));
  UffFile u;
  UffFunction f;
  f.re = {1, 2};
  f.im = {1};
  f.ordinate_precision = 6;
  u.functions.push_back(f);
  EXPECT_TRUE(Throws<UffError>([&] { write_uff(dir / "w.uff", u); },
                               {"w.uff", "dataset #1 (type 58)", "record 12"}));
  u.functions[0].im = {1, 2};
  u.functions[0].response_entity = "much too long entity";
  EXPECT_TRUE(Throws<UffError>([&] { write_uff(dir / "w.uff", u); },
                               {"w.uff", "dataset #1 (type 58)", "response entity"}));
}

}  // namespace
}  // namespace modalab::core::io

namespace modalab::core::io::testing {
namespace {

// In a child: caps the address space 256 MiB above what it uses, reads `file` (a 5-point
// function whose header claims 200 million), exits 0 when all was read and warned of.
[[noreturn]] void read_capped_and_exit(const std::filesystem::path& file) {
  std::ifstream statm("/proc/self/statm");
  size_t pages = 0;
  statm >> pages;
  const rlim_t cap = rlim_t(pages) * rlim_t(::sysconf(_SC_PAGESIZE)) + (rlim_t(256) << 20);
  const rlimit limit{cap, cap};
  if (::setrlimit(RLIMIT_AS, &limit) != 0) std::_Exit(3);
  const UffFile u = read_uff(file);
  const bool warned = std::any_of(u.warnings.begin(), u.warnings.end(), [](const std::string& w) {
    return w.find("declares 200000000 points") != std::string::npos;
  });
  std::_Exit(u.functions.size() == 3 && u.functions[1].re.size() == 5 && warned ? 0 : 4);
}

// Issue 15: a header's count is not trusted. A count above the limit is refused naming
// the field and the limit; a count within it but far above what the file holds makes
// the reader allocate only what is there. The second runs in a child whose address
// space is capped 256 MiB above what it already uses: reserving the 200 million points
// the header claims (1.6 GB) would fail there.
TEST(UffBadInput, PointCountsInAHeaderAreNotTrusted) {
  ScratchDir dir;
  const std::string text = slurp(test_data("uff_two_channel_58.uff"));
  const std::string record7 = "         4         5         1";
  const size_t p = text.find(record7);
  ASSERT_NE(p, std::string::npos);
  std::string huge = text;
  huge.replace(p + 10, 10, " 999999999");
  spit(dir / "huge.uff", huge);
  EXPECT_TRUE(
      Throws<UffError>([&] { read_uff(dir / "huge.uff"); },
                       {"huge.uff", "dataset #2 (type 58)", "record 7 field 2 (number of points)",
                        "999999999, more than the limit of 268435456"}));

  std::string claims = text;
  claims.replace(p + 10, 10, " 200000000");
  spit(dir / "claims.uff", claims);
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_EXIT(read_capped_and_exit(dir / "claims.uff"), ::testing::ExitedWithCode(0), "");
}

}  // namespace
}  // namespace modalab::core::io::testing
