// Conversion between the shared modal model (core/modal/modal_model.h) and universal-file
// mode shapes (dataset 55) with their nodes (15/2411). Used by synthesis (component modes
// measured elsewhere), by the identification methods' UFF export, and by the services.
#pragma once

#include <filesystem>
#include <vector>

#include "core/io/uff.h"
#include "core/modal/modal_model.h"

namespace modalab::core::modal {

// The modes (datasets 55) of a universal file as a ModalModel, method "uff55".
//
// Each dataset 55 is one mode, in file order (then sorted by ascending frequency). The
// response DOFs are (node, direction) for every node of the first mode and every value of
// record 10: directions 1..3 (X, Y, Z) for 3 values per node, 1..6 (X..RZ) for 6. Every
// value is kept, including components that are zero in every mode (a file cannot say
// "not measured"; consumers such as synthesis decide what a zero row means).
//   - analysis type 2 (real normal mode): frequency and viscous damping ratio of record 8,
//     shape real. modal_mass is set when record 8 carries one > 0 (kg, for the shape as
//     stored); mass_normalised is true when it is 1 (within 1e-6).
//   - analysis type 3 or 7 (complex eigenvalue): pole = the eigenvalue (rad/s, taken in
//     the upper half plane), shape complex; no modal mass.
// The mode name is ID line 4 (record 4) when it is not "NONE".
// Throws std::invalid_argument naming `file_for_errors` and the mode (1-based dataset 55
// ordinal) when: there are no datasets 55; a mode's analysis type is not 2, 3 or 7; its
// values per node is not 3 or 6; its nodes differ from the first mode's; a frequency is
// negative or not finite.
ModalModel modal_model_from_uff(const io::UffFile& uff,
                                const std::filesystem::path& file_for_errors);

// The modal model as universal-file datasets: `nodes` (copied as given; may be empty) and
// one dataset 55 per mode. Values per node is 3 when every DOF direction is translational
// (|direction| 1..3), else 6; values of DOFs the model does not hold are 0; a negative
// direction stores the negated value. Modes with real shapes (imaginary parts 0) are
// written as analysis type 2 (frequency, modal mass when known else 0, damping ratio),
// others as type 3 with the pole as eigenvalue. The mode name goes to ID line 4.
// Throws std::invalid_argument when a DOF direction is 0 or |direction| > 6, a DOF appears
// twice, or a mode's shape size differs from the number of DOFs.
io::UffFile uff_from_modal_model(const ModalModel& model, const std::vector<io::UffNode>& nodes);

}  // namespace modalab::core::modal
