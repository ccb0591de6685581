// What a cell cost, as the tables and report.html give it.
#pragma once
#include <optional>

#include "octbench/results.h"

namespace octb {

/// The cell's training time by the trainer's own clock (its summary's
/// "seconds": a resumed cell's earlier parts included); for a cell that
/// trains nothing (an ensemble), its wall seconds in the run.
double cell_training_seconds(const CellResult& c);

/// The process CPU time of the cell's training, every thread (its summary's
/// "cpu_seconds", kept since 2026-12-24); nothing for a cell that has none
/// (trained by an older octbench, resumed from an older checkpoint, or a
/// method that trains nothing).
std::optional<double> cell_cpu_seconds(const CellResult& c);

}  // namespace octb
