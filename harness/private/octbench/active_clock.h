// A clock for the times octbench reports (an epoch's, a cell's): steady
// seconds less the time the process spent stopped (SIGSTOP or SIGTSTP until
// SIGCONT), so that pausing a run while something else is timed on the same
// cores leaves its figures as if it had not been paused.
#pragma once

namespace octb {

/// Seconds since an arbitrary origin, on the steady clock, less every stop of
/// the process longer than about 2 s. A thread started at the first call
/// ticks every 200 ms; a gap between two ticks of more than 2 s is a stop
/// (a thread so starved that it misses 2 s of ticks is counted as stopped
/// too). A stop still going on, or not yet seen by the ticker, counts as well.
/// Thread-safe. Only differences of two calls mean anything.
double active_seconds();

/// The seconds of stops active_seconds() has left out since the first call.
double stopped_seconds();

/// The CPU seconds of the whole process (every thread) since it started
/// (CLOCK_PROCESS_CPUTIME_ID). A stopped or starved process adds nothing, so
/// the difference of two calls is the CPU time spent in between, whatever else
/// shared the cores; with LibTorch at N threads it can run up to N times the
/// active seconds. Only differences of two calls mean anything.
double process_cpu_seconds();

}  // namespace octb
