// The one reader of test files (core/modal/test_file.h), on the shared pyuff files and on
// the project's fixtures: each file is what it holds, in the order modes, FRFs, time history
// among the kinds the caller accepts, and the result equals what the format's own reader
// makes of it; a file holding none of the accepted kinds is refused naming the file.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>

#include "core/io/uff.h"
#include "core/modal/test_file.h"
#include "core/modal/uff_modes.h"
#include "io_test_util.h"

namespace modalab::core::modal {
namespace {
using Kind = TestFile::Kind;
using io::testing::ScratchDir;
using io::testing::shared_uff;
using io::testing::test_data;

TEST(LoadTestFile, EachSharedFileIsWhatItHoldsAndEqualsItsFormatsReader) {
  const auto modes_file = shared_uff("uff55_translation.uff");
  const TestFile m = load_test_file(modes_file, {Kind::kModes, Kind::kFrfs});
  ASSERT_EQ(m.kind, Kind::kModes);
  const ModalModel direct = modal_model_from_uff(io::read_uff(modes_file), modes_file);
  ASSERT_EQ(m.modes.modes.size(), 3u);
  EXPECT_EQ(m.modes.dofs, direct.dofs);
  for (size_t r = 0; r < 3; ++r) {
    EXPECT_EQ(m.modes.modes[r].frequency_hz, direct.modes[r].frequency_hz);
    EXPECT_EQ(m.modes.modes[r].shape, direct.modes[r].shape);
  }
  EXPECT_EQ(m.modes.modes[0].frequency_hz, 10.0);

  const auto frf_file = shared_uff("non_ascii_header.uff");
  const TestFile f = load_test_file(frf_file, {Kind::kFrfs, Kind::kTimeHistory});
  ASSERT_EQ(f.kind, Kind::kFrfs);
  EXPECT_EQ(f.frfs.data, signal::frf_set_from_uff(io::read_uff(frf_file), frf_file).data);
  EXPECT_EQ(f.path, frf_file);

  const auto time_file = shared_uff("Sample_UFF58b_bin.uff");
  const TestFile t = load_test_file(time_file, {Kind::kFrfs, Kind::kTimeHistory});
  ASSERT_EQ(t.kind, Kind::kTimeHistory);
  const io::TimeHistory th = io::read_uff_time_history(time_file);
  EXPECT_EQ(t.time_history.samples, th.samples);
  EXPECT_EQ(t.time_history.spec.channels[0].sample_rate_hz, 65536.0);
}

TEST(LoadTestFile, TheAcceptedKindsDecideAMixedFileAndTheNameDoesNot) {
  // The fixture holds two time responses and one FRF.
  ScratchDir dir;
  std::filesystem::copy_file(test_data("uff_two_channel_58.uff"), dir / "mixed.dat");
  EXPECT_EQ(load_test_file(dir / "mixed.dat", {Kind::kTimeHistory, Kind::kFrfs}).kind, Kind::kFrfs);
  const TestFile t = load_test_file(dir / "mixed.dat", {Kind::kTimeHistory});
  ASSERT_EQ(t.kind, Kind::kTimeHistory);
  EXPECT_EQ(t.time_history.spec.channels.size(), 2u);  // the FRF is not a channel
}

TEST(LoadTestFile, ACsvFileInAnyCaseIsATimeHistory) {
  ScratchDir dir;
  io::testing::spit(dir / "p.CSV", "time_s,acc_x,force_in\n0,1,2\n0.001,1.5,2.5\n0.002,-1,-2\n");
  const TestFile t = load_test_file(dir / "p.CSV", {Kind::kFrfs, Kind::kTimeHistory});
  ASSERT_EQ(t.kind, Kind::kTimeHistory);
  ASSERT_EQ(t.time_history.samples.size(), 2u);
  EXPECT_EQ(t.time_history.samples[1], (std::vector<float>{2, 2.5, -2}));
  EXPECT_NE(modalab::test::error_message([&] {
              load_test_file(dir / "p.CSV", {Kind::kModes});
            }).find("p.CSV: a CSV file is a time history; modes are needed"),
            std::string::npos);
}

// Every universal file of other tools' in ../shared/data/uff: read as one of the three
// kinds, or refused with an error naming the file, never anything else.
TEST(LoadTestFile, EveryOtherToolsFileIsReadOrRefusedNamingIt) {
  int read = 0;
  for (const auto& entry : std::filesystem::directory_iterator(shared_uff("").parent_path())) {
    if (entry.path().extension() != ".uff") continue;
    const std::string name = entry.path().filename().string();
    try {
      const TestFile t =
          load_test_file(entry.path(), {Kind::kModes, Kind::kFrfs, Kind::kTimeHistory});
      ++read;
      if (t.kind == Kind::kModes) EXPECT_FALSE(t.modes.modes.empty()) << name;
      if (t.kind == Kind::kFrfs) EXPECT_GT(t.frfs.lines(), 0) << name;
      if (t.kind == Kind::kTimeHistory) EXPECT_FALSE(t.time_history.samples.empty()) << name;
      std::printf("%-60s %s\n", name.c_str(), to_string(t.kind));
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
      std::printf("%-60s refused: %s\n", name.c_str(), e.what());
    }
  }
  EXPECT_GE(read, 6);  // 3 mode files, 1 FRF, 3 time histories at least
}

TEST(LoadTestFileBadInput, AFileWithNoneOfTheAcceptedKindsIsRefusedNamingIt) {
  const auto psd = shared_uff("sample_dataset58_psd.uff");  // function type 9: neither
  const std::string both = modalab::test::error_message([&] {
    load_test_file(psd, {Kind::kModes, Kind::kFrfs});
  });
  EXPECT_EQ(both,
            psd.string() +
                ": a universal file with datasets 55 (modes) or 58 with function type 4 (FRFs) "
                "is needed; this one has neither (function types present: 9)");
  EXPECT_EQ(
      modalab::test::error_message([] {
        load_test_file(shared_uff("1858.uff"), {Kind::kModes, Kind::kFrfs, Kind::kTimeHistory});
      }),
      shared_uff("1858.uff").string() +
          ": a universal file with datasets 55 (modes) or 58 with function type 4 (FRFs) or 58 "
          "with function "
          "type 1 (a time history) is needed; this one has none (no dataset 58 at all)");
  // One kind accepted: that reader's own error, naming the file.
  const std::string modes =
      modalab::test::error_message([&] { load_test_file(psd, {Kind::kModes}); });
  EXPECT_NE(modes.find("sample_dataset58_psd.uff: no mode shapes (dataset 55)"), std::string::npos)
      << modes;
  EXPECT_NE(modalab::test::error_message([&] {
              load_test_file(psd, {Kind::kFrfs, Kind::kTimeHistory});
            }).find("this one has neither"),
            std::string::npos);
  EXPECT_NE(modalab::test::error_message([] {
              load_test_file("/nonexistent/x.uff", {Kind::kModes});
            }).find("/nonexistent/x.uff"),
            std::string::npos);
  EXPECT_NE(modalab::test::error_message([] {
              load_test_file("x.uff", {});
            }).find("no kind of file accepted"),
            std::string::npos);
}

// A file whose dataset 164 says mm (as heat_engine_housing.uff does) holds values 1000
// times the SI ones for every length: refused naming the file and its units, never read
// as SI; the same file with SI factors (TestLab writes "user defined", factors 1) reads.
TEST(LoadTestFileBadInput, AFileInOtherUnitsThanSiIsRefusedNamingItsUnits) {
  ScratchDir dir;
  io::UffFile modes = io::read_uff(shared_uff("uff55_translation.uff"));
  io::UffUnits mm;
  mm.code = 5;
  mm.description = "mm (milli newton)";
  mm.length_factor = 1000;
  mm.force_factor = 1000;
  modes.units = mm;
  io::write_uff(dir / "modes-mm.uff", modes);
  const std::string refused = modalab::test::error_message([&] {
    load_test_file(dir / "modes-mm.uff", {Kind::kModes, Kind::kFrfs});
  });
  EXPECT_EQ(refused, (dir / "modes-mm.uff").string() +
                         ": dataset 164 says its units are MM (mm, millinewton) 'mm (milli "
                         "newton)' (code 5: length factor 1000, force factor 1000); modalab "
                         "reads universal files in SI units only (export the file in SI, metre "
                         "and newton)");
  io::UffUnits user_si;
  user_si.code = 9;
  user_si.description = "USER_DEFINED";
  modes.units = user_si;
  io::write_uff(dir / "modes-si.uff", modes);
  EXPECT_EQ(load_test_file(dir / "modes-si.uff", {Kind::kModes}).modes.modes.size(), 3u);

  io::UffFile time = io::read_uff(shared_uff("Sample_UFF58b_bin.uff"));
  mm.code = 7;  // inch, pound-force
  mm.description = "";
  mm.length_factor = 39.37007874015748;
  mm.force_factor = 0.2248089430997105;
  time.units = mm;
  io::write_uff(dir / "time-in.uff", time);
  const std::string inch =
      modalab::test::error_message([&] { io::read_uff_time_history(dir / "time-in.uff"); });
  EXPECT_NE(inch.find("time-in.uff: dataset 164 says its units are IN (inch, pound-force) (code "
                      "7: length factor 39.37007874, force factor 0.2248089431)"),
            std::string::npos)
      << inch;
  EXPECT_NE(modalab::test::error_message([&] {
              load_test_file(dir / "time-in.uff", {Kind::kTimeHistory});
            }).find("SI units only"),
            std::string::npos);
}

}  // namespace
}  // namespace modalab::core::modal
