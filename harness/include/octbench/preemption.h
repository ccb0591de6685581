// Preemption: SLURM (and any job system) asks a job to stop with SIGTERM
// (preemption, `scontrol requeue`, the time limit) or a signal chosen with
// `--signal=B:USR1@120`. octbench then stops at the next training-step
// boundary, writes a checkpoint that resumes to the same numbers, and exits
// with kRequeueExitCode (docs/cluster.md).
//
// Contract: install_preemption_handlers() sets SIGTERM and SIGUSR1 handlers
// that only set a flag; preemption_requested() reads it. Code that does long
// work polls the flag at points where it can save its state, saves, and throws
// Preempted. Further signals change nothing (SLURM may signal the batch
// script and every process of the job); SIGINT (Ctrl-C) still stops at once.
#pragma once
#include <stdexcept>
#include <string>

namespace octb {

/// The exit status of a process that stopped for preemption after saving
/// its state: EX_TEMPFAIL, "try again later". The array script requeues on it.
constexpr int kRequeueExitCode = 75;

void install_preemption_handlers();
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
