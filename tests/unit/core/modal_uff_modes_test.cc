// core/modal/uff_modes: modal models to and from UFF 55 (journal note 1).
// Each routine: a known answer, the invariant that defines it, and bad input.
#include "synthesis_test_util.h"

TEST(UffModes, RoundTripKeepsFrequencyModalMassNameAndShape) {
  const modal::ModalModel m = sim::paddle_modes(kPaddle, {1}, {500, 0, 1});
  ASSERT_GE(m.modes.size(), 3u);
  const auto dir = scratch("uff");
  io::write_uff(dir / "b.uff",
                modal::uff_from_modal_model(m, sim::paddle_measurement_nodes(kPaddle, 1)));
  const io::UffFile back_file = io::read_uff(dir / "b.uff");
  EXPECT_EQ(back_file.nodes.size(), 35u);
  const modal::ModalModel back = modal::modal_model_from_uff(back_file, dir / "b.uff");
  // The DOFs are X, Y, Z of every node (values per node 3); X and Y are zero.
  ASSERT_EQ(back.dofs.size(), 3 * m.dofs.size());
  ASSERT_EQ(back.modes.size(), m.modes.size());
  for (size_t k = 0; k < m.modes.size(); ++k) {
    // E13.5 fields: 6 significant digits.
    EXPECT_NEAR(back.modes[k].frequency_hz, m.modes[k].frequency_hz,
                1e-5 * m.modes[k].frequency_hz);
    EXPECT_NEAR(*back.modes[k].modal_mass, *m.modes[k].modal_mass, 1e-5 * *m.modes[k].modal_mass);
    EXPECT_EQ(back.modes[k].name, m.modes[k].name);
    for (size_t i = 0; i < m.dofs.size(); ++i)
      EXPECT_NEAR(back.modes[k].shape(3 * i + 2).real(), m.modes[k].shape(i).real(), 1e-5);
  }
  modal::ModalModel bad = m;
  bad.dofs[0].direction = 0;
  EXPECT_THROW(modal::uff_from_modal_model(bad, {}), std::invalid_argument);
  EXPECT_THROW(modal::modal_model_from_uff(io::UffFile{}, "empty.uff"), std::invalid_argument);
}
