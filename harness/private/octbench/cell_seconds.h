// What a cell cost, as the tables and report.html give it.
#pragma once
#include "octbench/results.h"

namespace octb {

/// The cell's training time by the trainer's own clock (its summary's
/// "seconds": a resumed cell's earlier parts included); for a cell that
/// trains nothing (an ensemble), its wall seconds in the run.
double cell_training_seconds(const CellResult& c);

}  // namespace octb
