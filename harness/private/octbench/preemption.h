// Preemption: SLURM (and any job system) asks a job to stop with SIGTERM
// (preemption, `scontrol requeue`, the time limit) or a signal chosen with
// `--signal=B:USR1@120`. octbench then stops at the next training-step
// boundary, writes a checkpoint that resumes to the same numbers, and exits
// with kRequeueExitCode (docs/cluster.md).
//
// Contract: start_signal_watcher(), called by main() before any other thread
// exists, blocks SIGTERM and SIGUSR1 in every thread but one, which takes them
// with sigwait: no signal interrupts a computation (interrupted training steps
// corrupted the heap in 3 of 42 tries). Until
// install_preemption_handlers() is called the watcher gives a signal its default
// action (the process ends by it, as without the watcher); after it, a signal
// only sets a flag that preemption_requested() reads. Code that does long work
// polls the flag at points where it can save its state, saves, and throws
// Preempted. Further signals change nothing (SLURM may signal the batch script
// and every process of the job); SIGINT (Ctrl-C) still stops at once. A child
// process starts with both signals unblocked and at their default action
// (reset_preemption_signals_in_child after fork; posix_spawn with SpawnAttr,
// subprocess.h).
#pragma once
#include <stdexcept>
#include <string>

namespace octb {

/// The exit status of a process that stopped for preemption after saving
/// its state: EX_TEMPFAIL, "try again later". The array script requeues on it.
constexpr int kRequeueExitCode = 75;

/// Blocks SIGTERM and SIGUSR1 in this thread (and the threads it starts) and
/// starts the thread that takes them; once per process, before other threads.
void start_signal_watcher();
/// From now on SIGTERM and SIGUSR1 set the flag (they no longer end the process).
void install_preemption_handlers();
/// In a forked child: both signals unblocked and at their default action
/// (async-signal-safe).
void reset_preemption_signals_in_child();
bool preemption_requested();
/// The signal that set the flag (0 if none).
int preemption_signal();
/// For tests: set (or clear) the flag as a signal would.
void request_preemption_for_test(bool on);

/// Thrown after the state was saved; the command exits with kRequeueExitCode.
class Preempted : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace octb
