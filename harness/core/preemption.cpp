#include "octbench/preemption.h"

#include <unistd.h>

#include <atomic>
#include <csignal>

namespace octb {
namespace {

std::atomic<int> g_signal{0};

extern "C" void on_preemption_signal(int sig) {
  if (g_signal.exchange(sig) != 0) return;  // SLURM may signal every process of the job
  static const char msg[] = "octbench: stop requested, checkpointing at the next step\n";
  (void)!::write(STDERR_FILENO, msg, sizeof msg - 1);
}

}  // namespace

void install_preemption_handlers() {
  struct sigaction sa {};
  sa.sa_handler = on_preemption_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;
  sigaction(SIGTERM, &sa, nullptr);
  sigaction(SIGUSR1, &sa, nullptr);
}

bool preemption_requested() { return g_signal.load(std::memory_order_relaxed) != 0; }

int preemption_signal() { return g_signal.load(std::memory_order_relaxed); }

void request_preemption_for_test(bool on) { g_signal.store(on ? SIGUSR1 : 0); }

}  // namespace octb
